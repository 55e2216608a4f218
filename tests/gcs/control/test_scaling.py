"""How the control step scales: no dense N x N work, and one factorisation of L_r + S per topology."""

from __future__ import annotations

import tracemalloc

import numpy as np

from gcs.bench.control_step import OurStep
from gcs.bench.fleet import fleet_mission
from gcs.bench.naive import BENCH_TIME_S
from gcs.control import graph


def _step_peak_bytes(n: int, steps: int = 5) -> int:
    """The most memory Python and numpy held at once during ``steps`` control steps of an N-vehicle fleet."""
    fleet = OurStep(fleet_mission(n, 20))
    for _ in range(3):
        fleet.time_once()  # past the first QP setups
    tracemalloc.start()
    try:
        for _ in range(steps):
            fleet.time_once()
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


def test_the_control_step_holds_no_n_by_n_array_and_its_memory_grows_linearly():
    """At N = 2000 a dense N x N array would be 32 MB of floats or 4 MB of booleans; a step holds far less,
    and four times the vehicles hold at most about four times the memory."""
    small, large = _step_peak_bytes(500), _step_peak_bytes(2000)
    assert large < 2000 * 2000 // 2, large  # below half of even a boolean N x N
    assert large < 6 * small, (small, large)


def test_the_pinned_laplacian_is_factorised_once_per_topology(monkeypatch):
    """Steps on an unchanged graph reuse the sparse LU of L_r + S; a vehicle lost (and back) refactors once."""
    fleet = OurStep(fleet_mission(10, 5))
    made = []
    real = graph.spla.splu
    monkeypatch.setattr(graph.spla, "splu", lambda m: made.append(m.shape) or real(m))
    for _ in range(20):
        fleet.time_once()
    assert made == []
    ctrl, t = fleet.ctrl, BENCH_TIME_S + (fleet.k + 1) * fleet.dt  # on from where the steps above ended
    lost = np.zeros(10, bool)
    lost[3] = True
    for k in range(3):
        ctrl.step(t + fleet.dt * k, fleet.position, fleet.velocity, lost=lost)
    assert len(made) == 1
    for k in range(3, 6):
        ctrl.step(t + fleet.dt * k, fleet.position, fleet.velocity)
    assert len(made) == 2
