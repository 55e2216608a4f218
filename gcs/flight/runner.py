"""The control loop and what it records.

The loop reads the vehicle states, computes the first commands and sends
them, engages the vehicles (OFFBOARD, armed), and then at each control period
reads, computes, sends and advances: in lockstep the plant moves exactly one
period, in real time the loop waits for the vehicles' next samples.  In
lockstep, given a seed, it is deterministic.  The loop sees only the
:class:`~gcs.flight.transport.Transport` interface, so the same code flies the
embedded emulator and real links.  Ctrl-C ends the flight early; the record
is then marked incomplete.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import numpy as np
import threadpoolctl
from scipy.spatial import cKDTree

from mission import Mission

from ..control import model
from ..control.controller import ControlOutput
from ..control.graph import TopologyError
from . import assemble
from .transport import Telemetry, Transport

QP_STATUS = {"inactive": 0, "solved": 1, "relaxed": 2, "fallback": 3, "apf": 4}
GUARD_STATUS = {"none": 0, "solved": 1, "widened": 2, "relaxed": 3, "fallback": 4}
"""The robust filter's step outcome (gcs.control.robust); 'none' without one."""
CHUNK_DISTANCES = 1 << 20
"""Vehicle-obstacle distances held at once by :func:`surface_distances`: memory stays bounded at any K, N, M."""


def surface_distances(points: np.ndarray, centers: np.ndarray, radii: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distances from points to sphere surfaces, a chunk of samples at a time.

    Parameters
    ----------
    points : array_like, shape (K, N, 3)
    centers : array_like, shape (M, 3)
    radii : array_like, shape (M,)

    Returns
    -------
    nearest : ndarray, shape (K, N)
        Distance from each point to the nearest surface (negative inside; inf without spheres).
    closest : ndarray, shape (N, M)
        Smallest distance over the K samples from each point to each surface.
    """
    k, n = points.shape[:2]
    m = len(radii)
    nearest, closest = np.full((k, n), np.inf), np.full((n, m), np.inf)
    if m == 0 or k == 0:
        return nearest, closest
    step = max(1, CHUNK_DISTANCES // max(n * m, 1))
    for a in range(0, k, step):
        chunk = points[a : a + step, :, None, :]
        # np.linalg.norm's sum in its order, (x^2 + y^2) + z^2, in place and without its slow reduction over 3
        gap = np.square(chunk[..., 0] - centers[:, 0])
        for axis in (1, 2):
            gap += np.square(chunk[..., axis] - centers[:, axis])
        np.sqrt(gap, out=gap)
        gap -= radii
        nearest[a : a + step] = gap.min(axis=2)
        closest = np.minimum(closest, gap.min(axis=0))  # NaN propagates, as a dense minimum would
    return nearest, closest


DENSE_NEIGHBOURS = 16
"""Up to this many vehicles, :func:`nearest_neighbour_distance` takes every pair of every sample at once (the same
numbers as a k-d tree per sample, whose set-up dominates at a few vehicles)."""


def nearest_neighbour_distance(points: np.ndarray) -> np.ndarray:
    """Distance from each point to the nearest other point of its sample, (K, N) from (K, N, 3); inf alone.

    One k-d tree per sample (O(N log N) each, not N^2); up to DENSE_NEIGHBOURS
    vehicles, every pair of every sample at once, in the same arithmetic; a sample
    with a non-finite position, which a tree cannot hold, is computed densely.
    """
    k, n = points.shape[:2]
    out = np.full((k, n), np.inf)
    if n < 2:
        return out
    if n <= DENSE_NEIGHBOURS:  # a few vehicles: every pair at once, in the tree's arithmetic
        finite = np.isfinite(points).all(axis=(1, 2))
        rows = np.flatnonzero(finite)
        step = max(1, CHUNK_DISTANCES // (n * n))
        diagonal = np.arange(n)
        for a in range(0, len(rows), step):
            p = points[rows[a:a + step]]
            d = p[:, :, None, :] - p[:, None, :, :]
            square = np.square(d[..., 0])  # (dx^2 + dy^2) + dz^2, then the root: what cKDTree computes
            square += np.square(d[..., 1])
            square += np.square(d[..., 2])
            dist = np.sqrt(square)
            dist[:, diagonal, diagonal] = np.inf
            out[rows[a:a + step]] = dist.min(axis=2)
        if finite.all():
            return out
    for s, p in enumerate(points):
        if n <= DENSE_NEIGHBOURS and np.isfinite(p).all():
            continue
        if np.isfinite(p).all():
            out[s] = cKDTree(p).query(p, k=2)[0][:, 1]  # the nearest is the point itself
        else:
            dist = np.linalg.norm(p[:, None, :] - p[None, :, :], axis=2)
            np.fill_diagonal(dist, np.inf)
            out[s] = dist.min(axis=1)
    return out


@dataclass
class Record:
    """Time series of one flight, arrays with the sample index first (K samples, N vehicles)."""

    mission: Mission
    config: assemble.Configuration
    time: np.ndarray
    leader: np.ndarray
    slot: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    disturbance: np.ndarray
    ido_lower: np.ndarray
    ido_upper: np.ndarray
    eso: np.ndarray
    estimate: np.ndarray
    requested_input: np.ndarray
    thrust: np.ndarray
    lift: np.ndarray
    bank: np.ndarray
    speed: np.ndarray
    course: np.ndarray
    flight_path_angle: np.ndarray
    virtual_velocity: np.ndarray
    safe_velocity: np.ndarray
    saturated: np.ndarray
    qp_rows: np.ndarray
    qp_status: np.ndarray
    qp_time: np.ndarray
    qp_active: np.ndarray
    lost: np.ndarray
    """(K, N) bool: the link had lost the vehicle at that sample (Telemetry.lost)."""
    state_age: np.ndarray
    """(K, N) how old each state was at its control instant, s (Telemetry.age)."""
    guard_status: np.ndarray | None = None
    """(K,) the robust filter's outcome per step (GUARD_STATUS); zeros without one."""
    guard_causes: list[list[str]] = field(default_factory=list)
    """Per relaxed or fallback step of the robust filter: (step index, the rows that gave)."""
    saturation_acted: np.ndarray | None = None
    """(K, N) bool: the projection onto the flyable inputs changed the command (after any robust filter)."""
    departure: np.ndarray | None = None
    """(K, N) how far the input applied within the period strayed from what the robust filter took it to be, g
    (ControlOutput.departure)."""
    substep_time: np.ndarray | None = None
    """(S,) times of the plant's integration substeps, where the transport reports them (lockstep)."""
    substep_position: np.ndarray | None = None
    """(S, N, 3) the plant's true positions at those substeps."""
    complete: bool = True
    events: list[str] = field(default_factory=list)
    tlog: Path | None = None
    """The run's MAVLink log, while it waits to be written into the results folder."""
    telemetry: Path | None = None
    """The run's live telemetry table (:mod:`gcs.results.live`), holding every tick of this record, while it waits to be
    written into the results folder; None if there is none, or it lacks ticks."""
    link: dict | None = None
    """How the flight went over the link (Transport.summary)."""

    @property
    def names(self) -> list[str]:
        return [v.label for v in self.mission.vehicles]

    @property
    def mass(self) -> np.ndarray:
        return np.array([self.mission.mass(v) for v in self.mission.vehicles])

    @property
    def load_factor(self) -> np.ndarray:
        """n = L / (m g), (K, N)."""
        return self.lift / (self.mass * self.mission.gravity_mps2)

    @cached_property
    def _obstacle_distances(self) -> tuple[np.ndarray, np.ndarray]:
        centers = np.array([o.center_m for o in self.mission.obstacles]).reshape(-1, 3)
        radii = np.array([o.radius_m for o in self.mission.obstacles])
        return surface_distances(self.position, centers, radii)

    @property
    def obstacle_clearance(self) -> np.ndarray:
        """Distance from each vehicle to the nearest obstacle surface, (K, N), m (inf without obstacles)."""
        return self._obstacle_distances[0]

    @property
    def min_clearance(self) -> np.ndarray:
        """Smallest distance over the flight from each vehicle to each obstacle's surface, (N, M), m."""
        return self._obstacle_distances[1]

    @cached_property
    def separation(self) -> np.ndarray:
        """Distance from each vehicle to its nearest other follower, (K, N), m (inf alone)."""
        return nearest_neighbour_distance(self.position)

    @property
    def slot_error(self) -> np.ndarray:
        return self.position - self.slot


class _Recorder:
    def __init__(self, mission: Mission, steps: int):
        n, k = len(mission.vehicles), steps
        self.v_floor = mission.vehicle_defaults.v_floor_mps
        self.k = 0
        vec = lambda: np.full((k, n, 3), np.nan)  # noqa: E731
        sca = lambda: np.full((k, n), np.nan)  # noqa: E731
        self.arrays = dict(
            time=np.full(k, np.nan), leader=np.full((k, 3), np.nan), slot=vec(), position=vec(), velocity=vec(),
            disturbance=vec(), ido_lower=vec(), ido_upper=vec(), eso=vec(), estimate=vec(), requested_input=vec(),
            thrust=sca(), lift=sca(), bank=sca(), speed=sca(), course=sca(), flight_path_angle=sca(),
            virtual_velocity=vec(), safe_velocity=vec(), saturated=np.zeros((k, n), bool),
            qp_rows=np.zeros(k, int), qp_status=np.zeros(k, int), qp_time=np.zeros(k), qp_active=np.zeros((k, n), int),
            lost=np.zeros((k, n), bool), state_age=np.zeros((k, n)), guard_status=np.zeros(k, int),
            saturation_acted=np.zeros((k, n), bool), departure=np.zeros((k, n)),
        )
        self.guard_causes: list = []
        self.substeps: list[tuple[np.ndarray, np.ndarray]] = []
        self.offsets = np.array([v.offset_m for v in mission.vehicles])

    def add(self, tel: Telemetry, out: ControlOutput, leader: np.ndarray) -> None:
        a, k = self.arrays, self.k
        a["time"][k] = tel.time
        a["leader"][k] = leader
        a["slot"][k] = leader + self.offsets
        a["position"][k] = tel.position
        a["velocity"][k] = tel.velocity
        if tel.disturbance is not None:
            a["disturbance"][k] = tel.disturbance
        if out.ido_bounds is not None:
            a["ido_lower"][k], a["ido_upper"][k] = out.ido_bounds
        if out.eso_estimate is not None:
            a["eso"][k] = out.eso_estimate
        a["estimate"][k] = out.disturbance_estimate
        a["state_age"][k] = tel.age
        if tel.lost is not None:
            a["lost"][k] = tel.lost
        a["requested_input"][k] = out.requested_input
        a["thrust"][k], a["lift"][k], a["bank"][k] = out.command.thrust, out.command.lift, out.command.bank
        a["course"][k], a["flight_path_angle"][k] = out.frame_chi, out.frame_gamma  # fallbacks; see record()
        a["virtual_velocity"][k] = out.virtual_velocity
        a["safe_velocity"][k] = out.safe_velocity
        a["saturated"][k] = out.saturation.any
        a["saturation_acted"][k] = out.saturation.any
        if out.departure is not None:
            a["departure"][k] = out.departure
        if out.guard is not None:
            a["guard_status"][k] = GUARD_STATUS[out.guard.status]
            if out.guard.status in ("relaxed", "fallback"):
                self.guard_causes.append((k, list(out.guard.causes)))
        if out.safety is None:
            a["qp_status"][k] = QP_STATUS["apf"]
        else:
            s = out.safety
            a["qp_rows"][k], a["qp_status"][k] = s.rows, QP_STATUS[s.status]
            a["qp_time"][k], a["qp_active"][k] = s.solve_time_s, s.active
        self.k += 1

    def record(self, mission: Mission, config, complete: bool, events: list[str], start: int = 0) -> Record:
        """The ticks from ``start`` to now as a Record."""
        arrays = {key: val[start: self.k] for key, val in self.arrays.items()}
        causes = [(k - start, c) for k, c in self.guard_causes if k >= start]
        sub_t = sub_p = None
        if self.substeps and start == 0:
            sub_t = np.concatenate([t for t, _ in self.substeps])
            sub_p = np.concatenate([p for _, p in self.substeps])
        # V, chi, gamma of every sample at once; below v_floor the commanded direction stands
        vel = arrays["velocity"]
        speed, chi, gamma = model.flight_path(vel.reshape(-1, 3), arrays["course"].ravel(),
                                              arrays["flight_path_angle"].ravel(), self.v_floor)
        arrays["speed"], arrays["course"], arrays["flight_path_angle"] = (
            x.reshape(vel.shape[:2]) for x in (speed, chi, gamma))
        return Record(mission=mission, config=config, complete=complete, events=events, guard_causes=causes,
                      substep_time=sub_t, substep_position=sub_p, **arrays)


def guard_event(guard) -> str:
    """The event of a robust filter step that was relaxed or fell back (``RobustResult``)."""
    what = ", ".join(guard.causes) or "no row named"
    if guard.status == "relaxed" and not guard.max_slack:  # feasible, but the autopilot's ramp starts past a row
        return f"robust filter relaxed: infeasible where the autopilot's ramp starts, gave way on {what}"
    return (f"robust filter {guard.status}: infeasible, gave way on {what}"
            + (f" (largest slack {guard.max_slack:.3g} g)" if guard.status == "relaxed" else ""))


def one_blas_thread() -> threadpoolctl.threadpool_limits:
    """A context in which numpy's and scipy's BLAS run on one thread.

    The control step's matrices are small; OpenBLAS's worker threads gain nothing on them, and where
    another process shares the cores (a second flight, a test worker, the emulator) they wait for CPU
    inside every call: a 3 x 3 ``expm`` then takes 3 to 8 ms instead of 0.02 ms.
    """
    import scipy.linalg  # noqa: F401  (loads scipy's own OpenBLAS, so that the limit reaches it too)
    return threadpoolctl.threadpool_limits(1, user_api="blas")


def fly(mission: Mission, config: assemble.Configuration, transport: Transport,
        progress: Callable[[float], None] | None = None,
        sink: Callable[[int, Callable[[int], Record]], None] | None = None,
        on_start: Callable[[object], None] | None = None) -> Record:
    """Fly a mission through a transport and return what happened; BLAS runs on one thread meanwhile
    (:func:`one_blas_thread`).

    Parameters
    ----------
    progress : callable, optional
        Called with the flown fraction (0..1) every few ticks.
    sink : callable, optional
        Called after every tick as ``sink(ticks, flown)``: the ticks recorded so far, and
        ``flown(start)``, the Record of ticks ``start`` onwards, for the sink to take in batches
        (:class:`gcs.results.live.LiveTable` writes them to disk).  It must be cheap: it runs in the loop.
    on_start : callable, optional
        Called once with the flight's controller before it flies (the page, gcs.ui, reads its events).
    """
    with one_blas_thread():
        return _fly(mission, config, transport, progress, sink, on_start)


def _fly(mission, config, transport, progress, sink, on_start) -> Record:
    ctrl = assemble.controller(mission, config)
    if on_start is not None:
        on_start(ctrl)
    dt = 1.0 / mission.run.control_rate_hz
    steps = int(round(mission.run.duration_s * mission.run.control_rate_hz))
    bound = mission.disturbance.initial_state_bound
    reference = assemble.reference(mission)
    rec = _Recorder(mission, steps + 1)
    flown = lambda start: rec.record(mission, config, True, [], start)  # noqa: E731
    events: list[tuple[float, str]] = []
    stall = np.array([mission.limits_si(v)["stall_speed_mps"] for v in mission.vehicles])
    names = [v.label for v in mission.vehicles]
    stalled = np.zeros(len(stall), bool)

    def begin(held=None):
        tel = transport.read_states()
        ctrl.reset(tel.time, tel.velocity, (np.asarray(bound.lower), np.asarray(bound.upper)),
                   heading=mission.leader.initial_heading(), held=held)
        return tel, *command(tel)

    def command(tel):
        out = ctrl.step(tel.time, tel.position, tel.velocity, sample_time=tel.sample_time, lost=tel.lost)
        applied = transport.send_commands(out.command, out.frame_chi, out.frame_gamma, out.disturbance_estimate)
        ctrl.commit(applied, transport.last_delay)
        return out, (applied, (out.frame_chi, out.frame_gamma))

    complete = True
    trace = getattr(transport, "substep_positions", None)
    try:
        tel, out, held = begin()
        if transport.engage():  # time passed while the vehicles flew those commands: start again from now
            tel, out, _ = begin(held)
        if trace is not None:
            trace()  # what the plant did before the flight began is not the flight's
            rec.substeps.append((np.array([tel.time]), tel.position[None].copy()))
        for k in range(steps + 1):
            if k:
                transport.advance(dt)
                if trace is not None:
                    rec.substeps.append(trace())
                tel = transport.read_states()
                out, _ = command(tel)
            rec.add(tel, out, reference(tel.time).position)
            if sink is not None:
                sink(rec.k, flown)
            now = np.linalg.norm(tel.velocity, axis=1) < stall
            for i in np.flatnonzero(now != stalled):
                state = "below" if now[i] else "back above"
                events.append((tel.time, f"{names[i]} {state} its stall speed {stall[i]:g} m/s"))
            stalled = now
            if out.safety is not None and out.safety.status in ("relaxed", "fallback"):
                events.append((tel.time, f"safety QP {out.safety.status} (max slack {out.safety.max_slack:.3g})"))
            if out.guard is not None and out.guard.status in ("relaxed", "fallback"):
                events.append((tel.time, guard_event(out.guard)))
            if progress is not None and k % 50 == 0:
                progress(k / steps)
    except KeyboardInterrupt:
        if rec.k == 0:
            raise  # before the flight began: nothing to report
        complete = False
        events.append((tel.time, "interrupted: the flight stops here"))
    except TopologyError as exc:  # a lost vehicle cut followers off the leader and re-pinning is not allowed
        complete = False
        events.append((tel.time, f"stopped: {exc}"))
    events += ctrl.events
    if progress is not None and complete:
        progress(1.0)
    lines = [f"t={t:.2f}s: {text}" for t, text in sorted(events + transport.events, key=lambda e: e[0])]
    record = rec.record(mission, config, complete, lines)
    record.link = transport.summary()
    return record
