"""Turn a validated mission into the control objects of ``gcs.control``.

This is where the file's units meet the code's: degrees become radians and
``null`` limits become infinities.  It also runs the checks that need the
ground station's own math: the spanning tree (Assumption 2) and the IDO
design (Metzler and Hurwitz H).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mission import Mission, MissionError, Problem, locate

from .control import model
from .control.apf import APFConfig, PotentialFieldFilter
from .control.cbf import CBFConfig, CBFSafetyFilter
from .control.controller import FormationController
from .control.eso import ExtendedStateObserver
from .control.faults import FaultPolicy
from .control.formation import FormationLaw
from .control.graph import GraphError, build_graph
from .control.ido import IDODesignError, IntervalObserver, design_ido
from .control.robust import RobustBarrierFilter, RobustConfig
from .control.reference import MinimumJerkReference, PolynomialReference, StraightReference
from .control.tracking import StateTracker, TrackingConfig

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


def tracker(mission: Mission) -> StateTracker | None:
    spec = mission.observer.tracking
    if not spec.enabled:
        return None
    return StateTracker(len(mission.vehicles), TrackingConfig(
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
    return IntervalObserver(ido_design(mission), velocity_noise=spec.velocity_noise_mps, gravity=mission.gravity_mps2,
                            drag_per_m=d.drag_per_m, v_floor=d.v_floor_mps, input_rate_bound=spec.input_rate_bound_mps3,
                            input_curvature_bound=spec.input_curvature_bound_mps4)


def controller(mission: Mission, config: Configuration) -> FormationController:
    """The controller (43) for a mission and configuration.

    Both observers are always built, so each run can evaluate the IDO and
    the ESO on the same flight; ``config.observer`` chooses which one feeds
    (43).
    """
    law = FormationLaw(graph(mission), np.array([v.offset_m for v in mission.vehicles]), mission.formation.position_gain)
    centers = np.array([o.center_m for o in mission.obstacles], dtype=float).reshape(-1, 3)
    radii = np.array([o.radius_m for o in mission.obstacles], dtype=float)
    s = mission.safety
    if config.avoidance in ("cbf", "robust"):
        safety = CBFSafetyFilter(centers, radii, CBFConfig(
            class_k_gain=s.cbf.class_k_gain_per_s, margin_m=s.margin_m, min_separation_m=s.min_separation_m,
            activation_range_m=s.cbf.activation_range_m, pair_activation_range_m=s.cbf.pair_activation_range_m))
    elif config.avoidance == "apf":
        safety = PotentialFieldFilter(centers, radii, APFConfig(
            obstacle_gain=s.apf.obstacle_gain, influence_m=s.apf.influence_m, vehicle_gain=s.apf.vehicle_gain,
            margin_m=s.margin_m, min_separation_m=s.min_separation_m, max_push_mps=s.apf.max_push_mps))
    else:
        raise ValueError(f"avoidance must be one of {AVOIDANCE}, got {config.avoidance!r}")
    r = s.robust
    guard = robust_filter(mission) if config.avoidance == "robust" else None
    return FormationController(
        law, mission.formation.velocity_gain, safety, reference(mission),
        [mission.mass(v) for v in mission.vehicles], input_limits(mission), observer=config.observer,
        guard=guard, period_s=1.0 / mission.run.control_rate_hz, disturbance_bound=r.disturbance_bound_mps2,
        disturbance_rate_bound=r.disturbance_rate_bound_mps3,
        ido=interval_observer(mission), eso=ExtendedStateObserver(mission.observer.eso.bandwidth_radps),
        command_filter_s=mission.formation.command_filter_s, v_floor=mission.vehicle_defaults.v_floor_mps,
        g=mission.gravity_mps2, drag_per_m=mission.vehicle_defaults.drag_per_m,
        tracker=tracker(mission), faults=fault_policy(mission), names=[v.label for v in mission.vehicles],
    )


def robust_filter(mission: Mission) -> RobustBarrierFilter:
    """The robust barrier filter on u for a mission (``safety.robust``)."""
    s, r = mission.safety, mission.safety.robust
    limits = model.FleetLimits.of(input_limits(mission))
    config = RobustConfig(
        position_gain=r.position_gain_per_s, velocity_gain=r.velocity_gain_per_s, speed_gain=r.speed_gain_per_s,
        margin_m=s.margin_m, min_separation_m=s.min_separation_m, stall_margin_mps=r.stall_margin_mps,
        max_speed_mps=np.inf if r.max_speed_mps is None else r.max_speed_mps,
        nominal_box_g=r.nominal_box_g, ideal_input_bound_g=r.ideal_input_bound_g,
        velocity_noise_mps=max(mission.observer.ido.velocity_noise_mps), position_noise_m=r.position_noise_m)
    centers = np.array([o.center_m for o in mission.obstacles], dtype=float).reshape(-1, 3)
    radii = np.array([o.radius_m for o in mission.obstacles], dtype=float)
    return RobustBarrierFilter(
        centers, radii, config, limits, [mission.mass(v) for v in mission.vehicles],
        [mission.limits_si(v)["stall_speed_mps"] for v in mission.vehicles], mission.gravity_mps2,
        mission.vehicle_defaults.v_floor_mps, mission.vehicle_defaults.drag_per_m,
        [v.label for v in mission.vehicles], [o.name or f"obstacle{j}" for j, o in enumerate(mission.obstacles)])
