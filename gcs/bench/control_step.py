"""Time one control step (observer, formation law, safety QP, allocation) against the naive baseline.

Ours is :meth:`gcs.control.controller.FormationController.step` on the
synthetic fleet of :mod:`gcs.bench.fleet`, the formation moving with the
leader between calls (so the QP's rows change as they would in flight).  The
baseline is :mod:`gcs.bench.naive`.  Both run in this process on the same
states, interleaved; the ratio is baseline / ours of the medians.  The
baseline is the safety filter alone, so two ratios are given: against our
whole step (observers, law, QP, allocation) and against our safety filter
alone (the like-for-like part, timed inside the same steps).
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable

import numpy as np

from mission import Mission

from ..flight import assemble
from .fleet import fleet_mission, scatter_state
from .naive import BENCH_TIME_S, NaiveStep
from .timing import over_grid, time_calls

NAIVE_SAMPLE = 100
"""Above this many vehicles the naive baseline solves a sample of this many and scales by N / sample."""


class OurStep:
    """The whole controller on a mission's benchmark state; each :meth:`time_once` is the next control period."""

    def __init__(self, mission: Mission):
        self.ctrl = assemble.controller(mission, assemble.Configuration("cbf", "ido"))
        self.dt = 1.0 / mission.run.control_rate_hz
        self.position, self.velocity = scatter_state(mission, BENCH_TIME_S)
        self.reference = assemble.reference(mission)
        b = mission.disturbance.initial_state_bound
        self.ctrl.reset(BENCH_TIME_S, self.velocity, (np.asarray(b.lower), np.asarray(b.upper)))
        self.k = 0
        self.rows: list[int] = []
        self.safety_s: list[float] = []
        """Seconds of the safety filter alone in each step (the part the naive baseline does)."""
        time_calls(self.ctrl.safety, "filter", self.safety_s.append)
        self.time_once()  # warm up: the first factorisations and the OSQP setup
        self.rows.clear()
        self.safety_s.clear()

    def time_once(self) -> float:
        """Seconds of one controller step."""
        self.k += 1
        t = BENCH_TIME_S + self.k * self.dt
        moved = self.position + self.reference(t).position - self.reference(BENCH_TIME_S).position
        start = time.perf_counter()
        out = self.ctrl.step(t, moved, self.velocity)
        elapsed = time.perf_counter() - start
        self.ctrl.commit(out.command)
        if out.safety is not None:
            self.rows.append(out.safety.rows)
        return elapsed


def naive_repeats(n: int, repeats: int) -> int:
    """How often to time the naive baseline: it costs about 30 us per vehicle and row, so less often for large N."""
    return max(3, repeats // (10 if n >= 1000 else 3))


def measure(n: int, m: int, repeats: int = 30, naive_count: int | None = None,
            sample: int | None = NAIVE_SAMPLE) -> dict:
    """Ours and the naive baseline at N vehicles and M obstacles, interleaved; medians in the units of the keys."""
    mission = fleet_mission(n, m)
    ours, naive = OurStep(mission), NaiveStep(mission, sample)
    naive_count = naive_count or naive_repeats(n, repeats)
    ours_s, naive_s = [], []
    chunk = max(1, repeats // naive_count)
    for _ in range(naive_count + 1):  # a chunk of ours, one naive step, and so on
        ours_s += [ours.time_once() for _ in range(min(chunk, repeats - len(ours_s)))]
        if len(naive_s) < naive_count:
            naive_s.append(naive.time_once())
    med, med_naive = statistics.median(ours_s), statistics.median(naive_s)
    p10, p90 = np.percentile(ours_s, [10, 90])
    return {"vehicles": n, "obstacles": m, "repeats": len(ours_s), "ours_median_ms": med * 1e3,
            "ours_p10_ms": float(p10) * 1e3, "ours_p90_ms": float(p90) * 1e3, "ours_per_vehicle_us": med / n * 1e6,
            "qp_rows_median": statistics.median(ours.rows) if ours.rows else 0,
            "naive_median_ms": med_naive * 1e3, "naive_repeats": len(naive_s),
            "naive_vehicles_solved": naive.solved, "naive_scaled_by": naive.scale,
            "naive_over_ours": med_naive / med,
            "ours_safety_median_ms": statistics.median(ours.safety_s) * 1e3,
            "naive_over_ours_safety": med_naive / statistics.median(ours.safety_s)}


def measure_all(vehicles, obstacles, repeats: int = 30,
                progress: Callable[[str], None] | None = None) -> list[dict]:
    """:func:`measure` for every (N, M)."""
    return over_grid(measure, "control step", vehicles, obstacles, repeats, progress)
