"""Fly several independent missions as one vectorised fleet, and split what happened back into one Record each.

``gcs sweep`` flies a campaign's flights in batches (:mod:`gcs.campaign.engine`): the B flights of a
batch are one fleet of all their vehicles under one controller, so each control step is one vectorised
step of the batch instead of B small ones.  The flights stay apart by construction, not by distance
(:mod:`gcs.control.batch`): every vehicle and obstacle has its flight's group, the formation graph is
block-diagonal with one leader reference per flight, rows are built only within a group, and each
flight's QPs are its own, solved by its own filter.  The plant is the emulated point mass of every
flight at once, behind :class:`gcs.flight.embedded.BatchTransport`, which computes what the lockstep byte
pipes carry (float32 telemetry, the set-point encoding and its decoding by the emulated vehicle).

The same flight.  A flight in a batch poses, step by step, the QPs it poses alone over MAVLink: the
same rows in the same order from the same float32 states, solved by an OSQP object with the same
history.  So OSQP's tolerance (1e-7) does not come between the two: they are the same computation, and
the bound on their difference is zero.  tests/test_campaign_batch.py holds every recorded array of
batched flights equal to the lone MAVLink flight's, and their rows equal, value for value.  (Solving
the flights' QPs as one block-diagonal problem would not be: OSQP's stopping rule and step size are
taken over the whole problem, so each flight's answer would move within the tolerance.)

Which flights can share a batch: :func:`batch_key`.
"""

from __future__ import annotations

import json

import numpy as np

from mission import Mission

from ..control import model
from ..control.batch import GroupedCBF, GroupedRobust, GroupReference, block_graph
from ..control.formation import FormationLaw
from ..control.graph import TopologyError
from . import assemble
from .embedded import BatchTransport
from .runner import GUARD_STATUS, QP_STATUS, Record, _Recorder, guard_event, one_blas_thread

BATCH_SIZE = 128
"""Flights per batch (at most).  Each flight's QPs are solved one by one and the rest of a control step is
shared by the batch, so a larger batch flies faster (docs/campaigns.md, Throughput); 128 (512 vehicles of a
4-vehicle mission) keeps a batch's record to a few hundred MB."""
MAX_FLEET = 64
"""A mission of more vehicles than this (or more vehicle-obstacle pairs than this squared) flies alone: its own
fleet is large enough to be vectorised, and the batch's candidate lists grow with its square."""

VARYING = ("vehicles[*].position_m", "vehicles[*].velocity_mps", "vehicles[*].disturbance_initial_state",
           "obstacles", "disturbance.input", "disturbance.initial_state", "leader", "run.seed", "name",
           "description")
"""What may differ between the flights of one batch: each vehicle's initial state, each flight's obstacles,
true disturbance and leader, and the seed.  Everything else (vehicle count, control rate, duration, plant
substep, gains, safety and observer settings, limits) must be the same."""


def batch_key(mission: Mission, config: assemble.Configuration) -> str | None:
    """The compatibility key of a flight: flights of equal keys can fly as one batch; None: it flies alone.

    A flight flies alone under link faults (the observers then act on each vehicle's own late samples), with
    the APF baseline, or with a fleet larger than MAX_FLEET.  Flights of a batch share the set-point profile and
    the aircraft models (``vehicle_defaults``) and the telemetry noise's bounds (``run``), each with its own draw.
    """
    n, m = len(mission.vehicles), len(mission.obstacles)
    if (mission.link_faults.active or config.avoidance not in ("robust", "cbf")
            or n > MAX_FLEET or n * m > MAX_FLEET * MAX_FLEET):
        return None
    d = mission.model_dump(mode="json")
    for v in d["vehicles"]:
        for k in ("position_m", "velocity_mps", "disturbance_initial_state"):
            v.pop(k, None)
    for k in ("obstacles", "leader", "name", "description"):
        d.pop(k, None)
    d["disturbance"].pop("input", None)
    d["disturbance"].pop("initial_state", None)
    d["run"].pop("seed", None)
    d.get("link_faults", {}).pop("seed", None)
    return json.dumps([config.avoidance, config.observer, d], sort_keys=True)


def controller(missions: list[Mission], config: assemble.Configuration):
    """One controller (43) for the vehicles of every mission, each flight a group (module docstring)."""
    first = missions[0]
    counts = [len(m.vehicles) for m in missions]
    law = FormationLaw(block_graph([assemble.graph(m) for m in missions]),
                       np.concatenate([[v.offset_m for v in m.vehicles] for m in missions]),
                       first.formation.position_gain)
    safety = GroupedCBF([assemble.safety_filter(m, config) for m in missions], counts)
    guard = GroupedRobust([assemble.robust_filter(m) for m in missions], counts) \
        if config.avoidance == "robust" else None
    leaders, index = {}, []
    for b, m in enumerate(missions):
        key = json.dumps(m.leader.model_dump(mode="json"), sort_keys=True)
        leaders.setdefault(key, (len(leaders), m))
        index += [leaders[key][0]] * counts[b]
    ref = GroupReference([assemble.reference(m) for _, m in leaders.values()], index)
    return assemble.controller_of(
        first, config, law, safety, ref, guard, sum(counts), [m.mass(v) for m in missions for v in m.vehicles],
        sum((assemble.input_limits(m) for m in missions), []),
        [f"{b}/{v.label}" for b, m in enumerate(missions) for v in m.vehicles])


class _BatchRecorder(_Recorder):
    """:class:`gcs.flight.runner._Recorder` for a batch: the fleet's series, and each flight's QP outcome."""

    def __init__(self, missions: list[Mission], steps: int):
        n, k, b = sum(len(m.vehicles) for m in missions), steps, len(missions)
        self.v_floor = missions[0].vehicle_defaults.v_floor_mps
        self.k = 0
        vec = lambda: np.full((k, n, 3), np.nan)  # noqa: E731
        sca = lambda: np.full((k, n), np.nan)  # noqa: E731
        self.arrays = dict(
            time=np.full(k, np.nan), leader=np.full((k, n, 3), np.nan), slot=vec(), position=vec(), velocity=vec(),
            disturbance=vec(), ido_lower=vec(), ido_upper=vec(), eso=vec(), estimate=vec(), requested_input=vec(),
            thrust=sca(), lift=sca(), bank=sca(), speed=sca(), course=sca(), flight_path_angle=sca(),
            virtual_velocity=vec(), safe_velocity=vec(), saturated=np.zeros((k, n), bool),
            qp_rows=np.zeros((k, b), int), qp_status=np.zeros((k, b), int), qp_time=np.zeros((k, b)),
            qp_active=np.zeros((k, n), int), lost=np.zeros((k, n), bool), state_age=np.zeros((k, n)),
            guard_status=np.zeros((k, b), int), saturation_acted=np.zeros((k, n), bool), departure=np.zeros((k, n)),
        )
        self.guard_causes: list = [[] for _ in missions]
        self.substeps: list[tuple[np.ndarray, np.ndarray]] = []
        self.offsets = np.concatenate([[v.offset_m for v in m.vehicles] for m in missions])

    def add(self, tel, out, leader: np.ndarray) -> None:
        a, k = self.arrays, self.k
        guard, safety = out.guard, out.safety
        out.guard, out.safety = None, None
        try:
            super().add(tel, out, leader)  # the per-vehicle series; the per-flight ones below
        finally:
            out.guard, out.safety = guard, safety
        groups = safety.groups
        a["qp_rows"][k] = [s.rows for s in groups]
        a["qp_status"][k] = [QP_STATUS[s.status] for s in groups]
        a["qp_time"][k] = [s.solve_time_s for s in groups]
        a["qp_active"][k] = safety.active
        if guard is not None:
            a["guard_status"][k] = [GUARD_STATUS[g.status] for g in guard.groups]
            for b, g in enumerate(guard.groups):
                if g.status in ("relaxed", "fallback"):
                    self.guard_causes[b].append((k, list(g.causes)))

    def records(self, missions: list[Mission], config, complete: bool, events: list[list[str]]) -> list[Record]:
        arrays = {key: val[: self.k] for key, val in self.arrays.items()}
        vel = arrays["velocity"]
        speed, chi, gamma = model.flight_path(vel.reshape(-1, 3), arrays["course"].ravel(),
                                              arrays["flight_path_angle"].ravel(), self.v_floor)
        arrays["speed"], arrays["course"], arrays["flight_path_angle"] = (
            x.reshape(vel.shape[:2]) for x in (speed, chi, gamma))
        sub_t = np.concatenate([t for t, _ in self.substeps]) if self.substeps else None
        sub_p = np.concatenate([p for _, p in self.substeps]) if self.substeps else None
        out, start = [], 0
        per_flight = ("qp_rows", "qp_status", "qp_time", "guard_status")
        for b, m in enumerate(missions):
            end = start + len(m.vehicles)
            own = {key: (val[:, b] if key in per_flight else val if key == "time" else val[:, start:end])
                   for key, val in arrays.items()}
            own["leader"] = arrays["leader"][:, start]
            out.append(Record(mission=m, config=config, complete=complete, events=events[b],
                              guard_causes=self.guard_causes[b],
                              substep_time=sub_t, substep_position=None if sub_p is None else sub_p[:, start:end],
                              **own))
            start = end
        return out


def fly_batch(missions: list[Mission], config: assemble.Configuration) -> list[Record]:
    """Fly missions of one :func:`batch_key` as one fleet; one Record per mission, as :func:`gcs.flight.runner.fly`
    gives it for the mission alone (module docstring).

    A KeyboardInterrupt ends every flight of the batch, each record marked incomplete with the event.
    BLAS runs on one thread meanwhile: a batch's arrays are large enough for OpenBLAS to start its threads,
    which gain nothing on them and spin, taking the CPU the flights need.
    """
    with one_blas_thread():
        return _fly_batch(missions, config)


def _fly_batch(missions: list[Mission], config: assemble.Configuration) -> list[Record]:
    keys = {batch_key(m, config) for m in missions}
    if len(keys) != 1 or None in keys:
        raise ValueError("these missions cannot fly as one batch (gcs.flight.batch.batch_key)")
    first = missions[0]
    counts = [len(m.vehicles) for m in missions]
    transport = BatchTransport(missions)
    ctrl = controller(missions, config)
    dt = 1.0 / first.run.control_rate_hz
    steps = int(round(first.run.duration_s * first.run.control_rate_hz))
    bound = first.disturbance.initial_state_bound
    reference = ctrl.reference
    rec = _BatchRecorder(missions, steps + 1)
    events: list[list[tuple[float, str]]] = [[] for _ in missions]
    stall = np.concatenate([[m.limits_si(v)["stall_speed_mps"] for v in m.vehicles] for m in missions])
    names = [v.label for m in missions for v in m.vehicles]
    flight = np.repeat(np.arange(len(missions)), counts)
    stalled = np.zeros(len(stall), bool)
    heading = tuple(np.concatenate([np.full(c, h) for c, h in zip(counts, hs)])
                    for hs in zip(*[m.leader.initial_heading() for m in missions]))

    def command(tel):
        out = ctrl.step(tel.time, tel.position, tel.velocity, sample_time=tel.sample_time, lost=tel.lost)
        applied = transport.send_commands(out.command, out.frame_chi, out.frame_gamma, out.disturbance_estimate)
        ctrl.commit(applied, transport.last_delay)
        return out

    complete = True
    tel = transport.read_states()
    try:
        ctrl.reset(tel.time, tel.velocity, (np.asarray(bound.lower), np.asarray(bound.upper)), heading=heading)
        out = command(tel)
        transport.engage()  # lockstep: no time passes
        transport.substep_positions()
        rec.substeps.append((np.array([tel.time]), tel.position[None].copy()))
        for k in range(steps + 1):
            if k:
                transport.advance(dt)
                rec.substeps.append(transport.substep_positions())
                tel = transport.read_states()
                out = command(tel)
            rec.add(tel, out, reference(tel.time).position)
            now = np.linalg.norm(tel.velocity, axis=1) < stall
            for i in np.flatnonzero(now != stalled):
                state = "below" if now[i] else "back above"
                events[flight[i]].append((tel.time, f"{names[i]} {state} its stall speed {stall[i]:g} m/s"))
            stalled = now
            for b, s in enumerate(out.safety.groups):
                if s.status in ("relaxed", "fallback"):
                    events[b].append((tel.time, f"safety QP {s.status} (max slack {s.max_slack:.3g})"))
            if out.guard is not None:
                for b, g in enumerate(out.guard.groups):
                    if g.status in ("relaxed", "fallback"):
                        events[b].append((tel.time, guard_event(g)))
    except KeyboardInterrupt:
        if rec.k == 0:
            raise
        complete = False
        for e in events:
            e.append((tel.time, "interrupted: the flight stops here"))
    except TopologyError as exc:  # not without link faults, which fly alone; as the runner, should it come
        complete = False
        for e in events:
            e.append((tel.time, f"stopped: {exc}"))
    for t, text in ctrl.events:  # each names its vehicle as "flight/label"
        b = int(text.split("/", 1)[0]) if text.split("/", 1)[0].isdigit() else None
        for i in range(len(missions)) if b is None else [b]:
            events[i].append((t, text.split("/", 1)[1] if b is not None else text))
    lines = [[f"t={t:.2f}s: {text}" for t, text in sorted(e, key=lambda e: e[0])] for e in events]
    return rec.records(missions, config, complete, lines)
