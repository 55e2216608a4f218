"""Turn a validated mission into the control objects of ``gcs.control``.

This is where the file's units meet the code's: degrees become radians and
``null`` limits become infinities.  It also runs the checks that need the
ground station's own math: the spanning tree (Assumption 2) and the IDO
design (Metzler and Hurwitz H).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mission import Mission, MissionError, Problem, locate, locator

from ..control import model
from ..control.apf import APFConfig, PotentialFieldFilter
from ..control.cbf import CBFConfig, CBFSafetyFilter
from ..control.controller import FormationController
from ..control.eso import ExtendedStateObserver
from ..control.faults import FaultPolicy
from ..control.formation import FormationLaw
from ..control.graph import GraphError, build_graph
from ..control.ido import IDODesignError, IntervalObserver, design_ido
from ..control.reference import MinimumJerkReference, PolynomialReference, StraightReference
from ..control.robust import RobustBarrierFilter, RobustConfig
from ..control.tracking import StateTracker, TrackingConfig

AVOIDANCE = ("robust", "cbf", "apf")
"""robust: the paper's chain with the velocity CBF (41), then the robust barrier filter on the input
(gcs.control.robust); cbf: the paper's chain alone; apf: potential fields instead of (41)."""


def input_limits(mission: Mission) -> list[model.InputLimits]:
    """Per-vehicle limits in SI and radians; the paper's idealised model has none."""
    return [model.InputLimits(**mission.limits_si(v)) for v in mission.vehicles]


def reference(mission: Mission):
    """The virtual leader's reference l_d(t)."""
    ref = mission.leader.reference
    if ref.kind == "polynomial":
        return PolynomialReference(ref.coefficients)
    if ref.kind == "straight":
        return StraightReference(ref.start_m, ref.velocity_mps)
    return MinimumJerkReference(ref.start_m, ref.goal_m, ref.duration_s)


def graph(mission: Mission):
    index = {vid: k for k, vid in enumerate(mission.ids)}
    edges = [(index[a], index[b]) for a, b in mission.formation.edges]
    return build_graph(len(index), edges, [index[v] for v in mission.formation.pinned])


def ido_design(mission: Mission):
    d, spec = mission.disturbance, mission.observer.ido
    return design_ido(d.A, d.B, d.C, spec.Q, d.input_bound, W=spec.W, H=spec.H)


def check(mission: Mission, file: str) -> None:
    """Raise MissionError for what the schema cannot see: the graph, the IDO design, MAVLink's id range."""
    problems = []
    for k, v in enumerate(mission.vehicles):
        if v.id > 255:
            key = f"vehicles[{k}].id"
            problems.append(Problem(file, key, f"{v.id} is not a MAVLink system id (1..255), and every flight "
                                               "goes over MAVLink", locate(file, key)))
    try:
        g = graph(mission)
        g.check_spanning_tree([v.label for v in mission.vehicles])
    except GraphError as exc:
        problems.append(Problem(file, "formation.edges", str(exc), locate(file, "formation.edges")))
    try:
        ido_design(mission)
    except IDODesignError as exc:
        problems.append(Problem(file, "observer.ido", f"invalid IDO design: {exc}", locate(file, "observer.ido")))
    if problems:
        raise MissionError(problems)


def input_hold_s(mission: Mission) -> float | None:
    """How long a set-point may stay in effect after its latest arrival (see ``observer.ido.input_hold_s``);
    None without link faults: the exact IDO step."""
    faults = mission.link_faults
    if not faults.active:
        return None
    if mission.observer.ido.input_hold_s is not None:
        return mission.observer.ido.input_hold_s
    if faults.loss or faults.burst_probability or faults.outages:
        return mission.vehicle_defaults.offboard_loss_timeout_s
    return 3.0 / mission.run.control_rate_hz + faults.jitter_ms * 1e-3


def fault_policy(mission: Mission) -> FaultPolicy:
    s = mission.safety
    return FaultPolicy(stale_after_s=s.stale_after_s, speed_bound_mps=s.stale_speed_bound_mps,
                       cruise_speed_mps=mission.vehicle_defaults.cruise_speed_mps, grow_max_m=s.stale_grow_max_m,
                       repin_lost=mission.formation.repin_lost, input_hold_s=input_hold_s(mission),
                       predict_commands=mission.observer.tracking.predict_commands)


def tracker(mission: Mission, n: int | None = None) -> StateTracker | None:
    """The state tracker of ``observer.tracking`` for the mission's vehicles (or ``n`` of them), or None."""
    spec = mission.observer.tracking
    if not spec.enabled:
        return None
    return StateTracker(len(mission.vehicles) if n is None else n, TrackingConfig(
        jerk_noise_density=spec.jerk_noise_density_m2ps5, position_noise_m=spec.position_noise_m,
        velocity_noise_mps=spec.velocity_noise_mps, initial_acceleration_std_mps2=spec.initial_acceleration_std_mps2))


@dataclass(frozen=True)
class Configuration:
    """One way of flying a mission: the safety layer and the observer."""

    avoidance: str = "robust"
    observer: str = "ido"

    @property
    def name(self) -> str:
        return f"{self.avoidance}_{self.observer}"


def interval_observer(mission: Mission) -> IntervalObserver:
    """The IDO with the mission's noise bound, model constants and stated input bounds (``observer.ido``)."""
    spec, d = mission.observer.ido, mission.vehicle_defaults
    ido = IntervalObserver(ido_design(mission), velocity_noise=spec.velocity_noise_mps, gravity=mission.gravity_mps2,
                           drag_per_m=d.drag_per_m, v_floor=d.v_floor_mps, input_rate_bound=spec.input_rate_bound_mps3,
                           input_curvature_bound=spec.input_curvature_bound_mps4)
    ido.model_error = np.array(spec.model_error_mps2, dtype=float)
    return ido


def controller(mission: Mission, config: Configuration) -> FormationController:
    """The controller (43) for a mission and configuration.

    Both observers are always built, so each run can evaluate the IDO and
    the ESO on the same flight; ``config.observer`` chooses which one feeds
    (43).
    """
    law = FormationLaw(graph(mission), np.array([v.offset_m for v in mission.vehicles]), mission.formation.position_gain)
    safety = safety_filter(mission, config)
    guard = robust_filter(mission) if config.avoidance == "robust" else None
    return controller_of(mission, config, law, safety, reference(mission), guard, len(mission.vehicles),
                         [mission.mass(v) for v in mission.vehicles], input_limits(mission),
                         [v.label for v in mission.vehicles])


def controller_of(mission: Mission, config: Configuration, law, safety, ref, guard, n: int, mass, limits,
                  names) -> FormationController:
    """The controller (43) of a mission's settings around a law, filters, reference and vehicles (given apart,
    so that a batch of flights, :mod:`gcs.flight.batch`, can give its own)."""
    r = mission.safety.robust
    return FormationController(
        law, mission.formation.velocity_gain, safety, ref, mass, limits, observer=config.observer,
        guard=guard, period_s=1.0 / mission.run.control_rate_hz, disturbance_bound=r.disturbance_bound_mps2,
        disturbance_rate_bound=r.disturbance_rate_bound_mps3,
        ido=interval_observer(mission), eso=ExtendedStateObserver(mission.observer.eso.bandwidth_radps),
        command_filter_s=mission.formation.command_filter_s, v_floor=mission.vehicle_defaults.v_floor_mps,
        g=mission.gravity_mps2, drag_per_m=mission.vehicle_defaults.drag_per_m,
        tracker=tracker(mission, n), faults=fault_policy(mission), names=names,
    )


def safety_filter(mission: Mission, config: Configuration):
    """The velocity-level filter of a configuration: the CBF-QP (41) (cbf, robust) or the APF (apf)."""
    centers = np.array([o.center_m for o in mission.obstacles], dtype=float).reshape(-1, 3)
    radii = np.array([o.radius_m for o in mission.obstacles], dtype=float)
    s = mission.safety
    if config.avoidance in ("cbf", "robust"):
        safety = CBFSafetyFilter(centers, radii, CBFConfig(
            class_k_gain=s.cbf.class_k_gain_per_s, margin_m=s.margin_m, min_separation_m=s.min_separation_m,
            activation_range_m=s.cbf.activation_range_m, pair_activation_range_m=s.cbf.pair_activation_range_m),
            min_speed=speed_floors(mission))
    elif config.avoidance == "apf":
        safety = PotentialFieldFilter(centers, radii, APFConfig(
            obstacle_gain=s.apf.obstacle_gain, influence_m=s.apf.influence_m, vehicle_gain=s.apf.vehicle_gain,
            margin_m=s.margin_m, min_separation_m=s.min_separation_m, max_push_mps=s.apf.max_push_mps))
    else:
        raise ValueError(f"avoidance must be one of {AVOIDANCE}, got {config.avoidance!r}")
    return safety


def speed_floors(mission: Mission) -> np.ndarray:
    """Per vehicle, the speed it keeps: its stall speed plus ``safety.robust.stall_margin_mps``, or 0 for a
    vehicle without a stall speed; m/s."""
    return model.speed_floor([mission.limits_si(v)["stall_speed_mps"] for v in mission.vehicles],
                             mission.safety.robust.stall_margin_mps)


def robust_filter(mission: Mission) -> RobustBarrierFilter:
    """The robust barrier filter on u for a mission (``safety.robust``)."""
    s, r = mission.safety, mission.safety.robust
    limits = model.FleetLimits.of(input_limits(mission))
    config = RobustConfig(
        position_gain=r.position_gain_per_s, velocity_gain=r.velocity_gain_per_s, speed_gain=r.speed_gain_per_s,
        margin_m=s.margin_m, min_separation_m=s.min_separation_m, stall_margin_mps=r.stall_margin_mps,
        max_speed_mps=np.inf if r.max_speed_mps is None else r.max_speed_mps,
        nominal_box_g=r.nominal_box_g, ideal_input_bound_g=r.ideal_input_bound_g,
        velocity_noise_mps=max(mission.observer.ido.velocity_noise_mps), position_noise_m=r.position_noise_m,
        autopilot_lag=r.autopilot_lag, lag_tolerance_g=r.lag_tolerance_g)
    centers = np.array([o.center_m for o in mission.obstacles], dtype=float).reshape(-1, 3)
    radii = np.array([o.radius_m for o in mission.obstacles], dtype=float)
    return RobustBarrierFilter(
        centers, radii, config, limits, [mission.mass(v) for v in mission.vehicles],
        [mission.limits_si(v)["stall_speed_mps"] for v in mission.vehicles], mission.gravity_mps2,
        mission.vehicle_defaults.v_floor_mps, mission.vehicle_defaults.drag_per_m,
        [v.label for v in mission.vehicles], [o.name or f"obstacle{j}" for j, o in enumerate(mission.obstacles)])


SLOT_SAMPLE_HZ = 10.0
"""Rate at which :func:`slot_crossings` samples the leader's reference.  The slot path between samples is taken
as straight and each straight piece is intersected with the barrier exactly, so a barrier grazed between
samples is still found."""
CHUNK_PIECES = 1 << 20
"""Piece-barrier pairs held at once by :func:`slot_crossings`: memory stays bounded for any mission."""


@dataclass(frozen=True)
class SlotCrossing:
    """One stretch of time during which a follower's slot ``l_d(t) + kappa_i`` lies inside an obstacle's barrier."""

    vehicle: int
    """Index of the follower in ``mission.vehicles``."""
    obstacle: int
    """Index of the obstacle in ``mission.obstacles``."""
    start_s: float
    end_s: float
    depth_m: float
    """Deepest inside the barrier surface (radius + ``safety.margin_m``) over the stretch, m."""
    deepest_s: float
    """When it is deepest, s."""
    final: bool
    """The stretch lasts to the end of the run: the final slot lies inside the barrier."""


def slot_paths(mission: Mission) -> tuple[np.ndarray, np.ndarray]:
    """The followers' slots ``l_d(t) + kappa_i`` over the run, sampled at SLOT_SAMPLE_HZ and at the end.

    Returns
    -------
    times : ndarray, shape (K,)
    slots : ndarray, shape (K, N, 3)
    """
    duration = mission.run.duration_s
    times = np.linspace(0.0, duration, max(2, int(np.ceil(duration * SLOT_SAMPLE_HZ)) + 1))
    ref = reference(mission)
    leader = np.array([ref(t).position for t in times])
    offsets = np.array([v.offset_m for v in mission.vehicles], dtype=float)
    return times, leader[:, None, :] + offsets[None, :, :]


def _pieces_inside(start: np.ndarray, step: np.ndarray, centers: np.ndarray, radii: np.ndarray):
    """The straight pieces ``start + s step`` (s in [0, 1]) that run inside spheres.

    ``start`` and ``step`` are (K, N, 3), the spheres (M, 3) and (M,).  Returns the piece k, follower i and
    sphere j of each piece inside, with the fractions s at which it enters and leaves the sphere and the
    fraction of its closest approach to the centre (roots of ``|start + s step - c|^2 = R^2``).
    """
    rel = start[:, :, None, :] - centers
    step = step[:, :, None, :]
    a = np.broadcast_to(np.einsum("...k,...k", step, step), rel.shape[:3])
    b = 2.0 * np.einsum("...k,...k", rel, step)
    q = np.einsum("...k,...k", rel, rel) - radii**2
    still = a < 1e-12  # the slot stands still over this piece
    a_safe = np.where(still, 1.0, a)
    disc = b * b - 4.0 * a * q
    root = np.sqrt(np.maximum(disc, 0.0))
    enter = np.where(still, 0.0, np.maximum((-b - root) / (2 * a_safe), 0.0))
    leave = np.where(still, 1.0, np.minimum((-b + root) / (2 * a_safe), 1.0))
    inside = np.where(still, q < 0, (disc > 0) & (enter < leave))
    deepest = np.where(still, 0.0, np.clip(-b / (2 * a_safe), 0.0, 1.0))
    k, i, j = np.nonzero(inside)
    return k, i, j, enter[k, i, j], leave[k, i, j], deepest[k, i, j]


def slot_crossings(mission: Mission) -> list[SlotCrossing]:
    """Every stretch of the run during which a follower's slot lies inside an obstacle's barrier.

    The slot is the leader's reference plus the follower's offset, ``l_d(t) + kappa_i``; the barrier is the
    obstacle's radius plus ``safety.margin_m``.  Ordered by follower, then obstacle, then time.
    """
    times, slots = slot_paths(mission)
    centers = np.array([o.center_m for o in mission.obstacles], dtype=float).reshape(-1, 3)
    radii = np.array([o.radius_m for o in mission.obstacles], dtype=float) + mission.safety.margin_m
    start, step = slots[:-1], np.diff(slots, axis=0)
    n_pieces, n = start.shape[:2]
    chunk = max(1, CHUNK_PIECES // max(n * len(radii), 1))
    found = [_pieces_inside(start[a:a + chunk], step[a:a + chunk], centers, radii) for a in range(0, n_pieces, chunk)]
    k, i, j, enter, leave, deepest = (np.concatenate(x) for x in zip(*found))
    k += np.repeat(np.arange(0, n_pieces, chunk), [len(f[0]) for f in found])
    dt = np.diff(times)
    out: list[SlotCrossing] = []
    span = None
    for m in np.lexsort((k, j, i)):
        t0, t1 = times[k[m]] + enter[m] * dt[k[m]], times[k[m]] + leave[m] * dt[k[m]]
        t_deep = times[k[m]] + deepest[m] * dt[k[m]]
        depth = radii[j[m]] - float(np.linalg.norm(start[k[m], i[m]] + deepest[m] * step[k[m], i[m]] - centers[j[m]]))
        if span is not None and (span[0], span[1]) == (i[m], j[m]) and t0 <= span[3] + 1e-9:  # goes on
            span[3] = t1
            if depth > span[4]:
                span[4], span[5] = depth, t_deep
            continue
        if span is not None:
            out.append(_crossing(span, times[-1]))
        span = [i[m], j[m], t0, t1, depth, t_deep]
    if span is not None:
        out.append(_crossing(span, times[-1]))
    return out


def _crossing(span: list, end: float) -> SlotCrossing:
    i, j, t0, t1, depth, t_deep = span
    return SlotCrossing(int(i), int(j), float(t0), float(t1), float(depth), float(t_deep), t1 >= end - 1e-9)


def slot_warnings(mission: Mission, file: str | None = None) -> list[Problem]:
    """Slots the safety filter will not let a follower reach: inside an obstacle's barrier or a pair's.

    One warning per :func:`slot_crossings` stretch: a final slot (at ``run.duration_s``) inside an
    obstacle's barrier, or a slot path that crosses one earlier.  And one per pair of offsets closer than
    the pair barrier, ``safety.min_separation_m`` + ``safety.margin_m``, where neither slot can ever be
    reached.  These are warnings, not errors: the safety filter holds each vehicle outside every barrier.

    Parameters
    ----------
    mission : Mission
    file : str, optional
        The mission file, for the line of each warning's key (``vehicles[k].offset_m``).

    Returns
    -------
    list of Problem
        ``FILE:LINE: vehicles[k].offset_m: warning: ...`` as text; without ``file`` the file and line are empty.
    """
    margin, end = mission.safety.margin_m, mission.run.duration_s
    line = locator(file) if file else (lambda key: None)
    out = []

    def warn(k: int, text: str) -> None:
        key = f"vehicles[{k}].offset_m"
        out.append(Problem(file or "", key, "warning: " + text, line(key)))

    crossings = slot_crossings(mission)
    final_slots = slot_paths(mission)[1][-1] if crossings else None
    for c in crossings:
        name, ob = mission.vehicles[c.vehicle].label, mission.obstacles[c.obstacle]
        what = (f"the barrier of obstacles[{c.obstacle}]" + (f" ({ob.name})" if ob.name else "")
                + f" (radius {ob.radius_m:g} m + safety.margin_m {margin:g} m)")
        if c.final:
            slot = final_slots[c.vehicle]
            depth = ob.radius_m + margin - float(np.linalg.norm(slot - ob.center_m))
            where = ", ".join(f"{x:g}" for x in np.round(slot, 2))
            warn(c.vehicle, f"{name}'s final slot ({where}) at t = {end:g} s lies {depth:.2f} m inside {what}, "
                            f"from t = {c.start_s:.1f} s on; the safety filter will hold {name} outside, so the "
                            "slot cannot be reached")
        else:
            warn(c.vehicle, f"{name}'s slot crosses {what} from t = {c.start_s:.1f} s to {c.end_s:.1f} s, up to "
                            f"{c.depth_m:.2f} m deep (t = {c.deepest_s:.1f} s); the safety filter will hold {name} "
                            "outside, so the slot cannot be reached then")
    pair = mission.safety.min_separation_m + margin
    for k, v in enumerate(mission.vehicles):
        for j, other in enumerate(mission.vehicles[:k]):
            gap = float(np.linalg.norm(np.subtract(v.offset_m, other.offset_m)))
            if gap < pair:
                warn(k, f"{v.label}'s slot is {gap:.2f} m from {other.label}'s (vehicles[{j}]), {pair - gap:.2f} m "
                        f"inside their pair barrier (safety.min_separation_m {mission.safety.min_separation_m:g} m "
                        f"+ safety.margin_m {margin:g} m); the safety filter will hold them apart, so neither "
                        "slot can be reached")
    return out
