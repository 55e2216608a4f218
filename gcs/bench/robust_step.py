"""Time the robust barrier filter on u beside the velocity filter, in one closed-loop flight.

Both configurations, ``cbf`` (the paper's chain with the velocity CBF-QP
(41)) and ``robust`` (the same chain, then
:class:`gcs.control.robust.RobustBarrierFilter` on the equivalent input u),
step on the same telemetry of one plant, in turn, every control period: the
plant flies the robust controller's command, and both controllers are told
that command was applied, so both observers see a consistent flight.  The
mission is the synthetic fleet of :mod:`gcs.bench.fleet` started
:data:`START_S` into the paper's reference, under way, with its obstacles on
the vehicles' paths :data:`AHEAD_S` ahead; the timing starts after
:data:`WARMUP_STEPS` periods, as the fleet reaches them.

Timed on each period, each in its own controller: the whole controller
step, the velocity filter's ``CBFSafetyFilter.filter`` call, and the robust
filter's ``RobustBarrierFilter.filter`` call (building its rows, and every
OSQP solve it needed).  The order of the two controllers alternates from
period to period.  For the robust filter the bench also counts its OSQP
solves: how many set up a new problem (the rows' sparsity changed) and how
many updated the previous one, and the relaxed solves, which always set up;
for the velocity filter, how many of its calls set up a new problem, updated
the last, or had no rows (no QP).
"""

from __future__ import annotations

import copy
import statistics
import time
from collections import Counter
from collections.abc import Callable

import numpy as np

from ..flight import assemble
from ..flight.embedded import DirectTransport
from .fleet import fleet_mission
from .naive import BENCH_TIME_S
from .timing import over_grid, time_calls

START_S = BENCH_TIME_S
"""How far into the paper's reference the flight starts, s."""
AHEAD_S = (1.2, 2.2)
"""The obstacles lie on the vehicles' paths this far ahead at the start (a range, s)."""
WARMUP_STEPS = 50
"""Control periods flown before the timing starts (1 s at 50 Hz): the first OSQP set-up, the observers' start, and
the approach to the obstacles ahead."""
TARGET_RATIO = 1.5
"""At N = 100, M = 20 the robust filter's step should take at most this many times the velocity filter's."""
TARGET_MS_AT_1000 = 15.0
"""At N = 1000 the robust filter's step should take at most this long, ms."""


class _Timed:
    """Seconds of each call of an instance's method, wrapped on the instance only."""

    def __init__(self, owner, name: str):
        self.seconds: list[float] = []
        time_calls(owner, name, self.seconds.append)


class _SolveCounter:
    """Counts a robust filter's OSQP solves by whether they set up a new problem or updated the last one."""

    def __init__(self, guard):
        self.setups = self.updates = self.relaxed = 0
        self.qp_rows: list[int] = []
        solve, relaxed = guard._solve, guard._solve_relaxed

        def counted(qp, nominal):
            before = guard._solver
            try:
                return solve(qp, nominal)
            finally:
                self.qp_rows.append(int(qp["rows"]))
                if before is not None and guard._solver is before:
                    self.updates += 1
                elif guard._solver is not None:
                    self.setups += 1

        def counted_relaxed(qp, nominal):
            self.relaxed += 1
            return relaxed(qp, nominal)
        guard._solve, guard._solve_relaxed = counted, counted_relaxed

    def reset(self) -> None:
        self.setups = self.updates = self.relaxed = 0
        self.qp_rows.clear()


class _SetupCounter:
    """Counts a velocity filter's calls: without rows (no QP), OSQP set up again, or OSQP updated."""

    def __init__(self, safety):
        self.setups = self.updates = self.without_qp = 0
        inner = safety.filter

        def counted(*args, **kwargs):
            before, result = safety._solver, None
            try:
                result = inner(*args, **kwargs)
                return result
            finally:
                if result is not None and result.rows == 0:
                    self.without_qp += 1
                elif before is not None and safety._solver is before:
                    self.updates += 1
                elif safety._solver is not None:
                    self.setups += 1
        safety.filter = counted

    def reset(self) -> None:
        self.setups = self.updates = self.without_qp = 0


class PairedFlight:
    """The plant flown by the robust controller, with the cbf controller stepping on the same telemetry."""

    def __init__(self, n: int, m: int, seed: int = 0, start_s: float = START_S, ahead_s=AHEAD_S):
        self.mission = fleet_mission(n, m, seed, start_s, ahead_s)
        self.plant = DirectTransport(self.mission)
        self.dt = 1.0 / self.mission.run.control_rate_hz
        self.cbf = assemble.controller(self.mission, assemble.Configuration("cbf", "ido"))
        self.robust = assemble.controller(self.mission, assemble.Configuration("robust", "ido"))
        bound = self.mission.disturbance.initial_state_bound
        self.tel = self.plant.read_states()
        for ctrl in (self.cbf, self.robust):
            ctrl.reset(self.tel.time, self.tel.velocity, (np.asarray(bound.lower), np.asarray(bound.upper)),
                       heading=self.mission.leader.initial_heading())
        self.velocity_setups = _SetupCounter(self.cbf.safety)
        self.velocity_filter = _Timed(self.cbf.safety, "filter")
        self.robust_filter = _Timed(self.robust.guard, "filter")
        self.solves = _SolveCounter(self.robust.guard)
        self.cbf_step: list[float] = []
        self.robust_step: list[float] = []
        self.rows: list[int] = []
        self.status: Counter = Counter()
        self.k = 0

    def _step(self, ctrl):
        tel = self.tel
        start = time.perf_counter()
        out = ctrl.step(tel.time, tel.position, tel.velocity)
        return out, time.perf_counter() - start

    def fly(self, steps: int) -> None:
        """Fly ``steps`` control periods, timing both controllers on each."""
        for _ in range(steps):
            self.k += 1
            if self.k % 2:
                ours, t_robust = self._step(self.robust)
                _, t_cbf = self._step(self.cbf)
            else:
                _, t_cbf = self._step(self.cbf)
                ours, t_robust = self._step(self.robust)
            applied = self.plant.send_commands(ours.command, ours.frame_chi, ours.frame_gamma,
                                               ours.disturbance_estimate)
            self.robust.commit(applied)
            self.cbf.commit(applied)
            self.cbf_step.append(t_cbf)
            self.robust_step.append(t_robust)
            self.rows.append(ours.guard.rows)
            self.status[ours.guard.status] += 1
            self.plant.advance(self.dt)
            self.tel = self.plant.read_states()

    def filter_calls(self, steps: int) -> list[tuple[tuple, dict]]:
        """Fly ``steps`` periods and return a deep copy of the robust filter's arguments on each, to replay."""
        guard, calls = self.robust.guard, []
        inner = guard.filter

        def recorded(*args, **kwargs):
            calls.append(copy.deepcopy((args, kwargs)))
            return inner(*args, **kwargs)
        guard.filter = recorded
        try:
            self.fly(steps)
        finally:
            guard.filter = inner
        return calls

    def clear(self) -> None:
        """Forget what was timed and counted so far (after the warm-up)."""
        for series in (self.cbf_step, self.robust_step, self.rows, self.velocity_filter.seconds,
                       self.robust_filter.seconds):
            series.clear()
        self.status.clear()
        self.solves.reset()
        self.velocity_setups.reset()


def _ms(seconds: list[float]) -> dict:
    p10, p50, p90 = np.percentile(seconds, [10, 50, 90]) * 1e3
    return {"median": float(p50), "p10": float(p10), "p90": float(p90)}


def measure(n: int, m: int, repeats: int = 40, warmup: int = WARMUP_STEPS, seed: int = 0) -> dict:
    """Both filters at N vehicles and M obstacles over ``repeats`` periods; times in ms (module docstring)."""
    flight = PairedFlight(n, m, seed)
    flight.fly(warmup)
    flight.clear()
    flight.fly(repeats)
    vel, rob = _ms(flight.velocity_filter.seconds), _ms(flight.robust_filter.seconds)
    cbf_step, rob_step = _ms(flight.cbf_step), _ms(flight.robust_step)
    s = flight.solves
    return {"vehicles": n, "obstacles": m, "repeats": repeats, "flown_from_s": START_S + warmup * flight.dt,
            "velocity_filter_median_ms": vel["median"], "velocity_filter_p10_ms": vel["p10"],
            "velocity_filter_p90_ms": vel["p90"],
            "robust_filter_median_ms": rob["median"], "robust_filter_p10_ms": rob["p10"],
            "robust_filter_p90_ms": rob["p90"],
            "robust_over_velocity_filter": rob["median"] / vel["median"],
            "cbf_step_median_ms": cbf_step["median"], "robust_step_median_ms": rob_step["median"],
            "robust_step_p10_ms": rob_step["p10"], "robust_step_p90_ms": rob_step["p90"],
            "robust_step_over_cbf_step": rob_step["median"] / cbf_step["median"],
            "robust_barrier_rows_median": float(statistics.median(flight.rows)),
            "robust_barrier_rows_max": int(max(flight.rows)),
            "robust_qp_rows_median": float(statistics.median(s.qp_rows)) if s.qp_rows else 0.0,
            "robust_osqp_setups": s.setups, "robust_osqp_updates": s.updates, "robust_relaxed_solves": s.relaxed,
            "robust_status": dict(sorted(flight.status.items())),
            "velocity_filter_osqp_setups": flight.velocity_setups.setups,
            "velocity_filter_osqp_updates": flight.velocity_setups.updates,
            "velocity_filter_without_qp": flight.velocity_setups.without_qp}


def targets(rows: list[dict]) -> list[dict]:
    """The speed targets that the measured (N, M) allow to check: the ratio at N = 100, M = 20, and 15 ms at
    N = 1000 (each M)."""
    out = []
    for r in rows:
        if (r["vehicles"], r["obstacles"]) == (100, 20):
            out.append({"vehicles": 100, "obstacles": 20, "what": "robust_over_velocity_filter",
                        "target": TARGET_RATIO, "measured": r["robust_over_velocity_filter"],
                        "met": r["robust_over_velocity_filter"] <= TARGET_RATIO})
        if r["vehicles"] == 1000:
            out.append({"vehicles": 1000, "obstacles": r["obstacles"], "what": "robust_filter_median_ms",
                        "target": TARGET_MS_AT_1000, "measured": r["robust_filter_median_ms"],
                        "met": r["robust_filter_median_ms"] <= TARGET_MS_AT_1000})
    return out


def measure_all(vehicles, obstacles, repeats: int = 40,
                progress: Callable[[str], None] | None = None) -> list[dict]:
    """:func:`measure` for every (N, M)."""
    return over_grid(measure, "robust filter beside the velocity filter", vehicles, obstacles, repeats, progress)
