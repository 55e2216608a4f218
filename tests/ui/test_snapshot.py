"""What the loop hands the page: the per-vehicle count of the steps on which the safety filter gave way, and the
pacing of a lockstep flight."""

from __future__ import annotations

import types

import numpy as np
import pytest

from gcs.ui.snapshot import FlightView, Publisher, relaxed_by_vehicle, scene
from mission import load_mission
from tests.conftest import MISSIONS

NAMES = ["UAV1", "UAV2", "UAV3", "UAV-4"]


def test_a_robust_step_counts_for_the_vehicles_its_causes_name():
    gave_way = np.array([False, True, True, False, True])
    causes = [(1, ["obstacle UAV1-Obstacle5"]), (2, ["pair UAV2-UAV-4", "speed UAV1"]), (4, ["speed UAV3"])]
    np.testing.assert_array_equal(relaxed_by_vehicle(NAMES, gave_way, causes), [2, 1, 1, 1])


def test_a_step_that_names_no_vehicle_counts_for_all():
    """The paper's CBF-QP is one problem for the formation: its relaxed steps name no vehicle."""
    np.testing.assert_array_equal(relaxed_by_vehicle(NAMES, np.array([True, False, True]), []), [2, 2, 2, 2])


def test_a_name_inside_another_is_not_counted():
    """UAV1 is not UAV10: a cause names a vehicle only as a whole name."""
    names = ["UAV1", "UAV10"]
    np.testing.assert_array_equal(relaxed_by_vehicle(names, np.array([True]), [(0, ["obstacle UAV10-O1"])]), [0, 1])


class FakeClock:
    """A clock that moves only when the flight works (``work``) or the pacing sleeps."""

    def __init__(self):
        self.now, self.slept = 100.0, []

    def __call__(self) -> float:
        return self.now

    def sleep(self, seconds: float) -> None:
        self.slept.append(seconds)
        self.now += seconds

    def work(self, seconds: float) -> None:
        self.now += seconds


def _paced(pace: float, work_s: float, ticks: int = 101, realtime: bool = False) -> FakeClock:
    """The wall clock after ``ticks`` ticks of ``work_s`` each, paced at ``pace`` by FlightView."""
    mission = load_mission(MISSIONS / "paper.yaml")  # 50 Hz
    clock = FakeClock()
    transport = types.SimpleNamespace(realtime=realtime)
    view = FlightView(mission, transport, Publisher(scene(mission, "cbf_ido", control=False)), pace=pace,
                      clock=clock, sleep=clock.sleep)
    for k in range(1, ticks + 1):
        clock.work(work_s)
        view._wait_for_pace(k)
    return clock


def test_pace_2_flies_at_twice_real_time():
    """100 periods of 20 ms at pace 2: 1 s of wall time (0.5 s of flight per second), the sleeps filling what the
    work leaves of each 10 ms."""
    clock = _paced(2.0, work_s=0.003)
    assert clock.now - 100.0 == pytest.approx(0.003 + 100 * 0.010)  # the first tick's work, then 100 periods
    assert len(clock.slept) == 100 and clock.slept == pytest.approx([0.007] * 100)
    assert _paced(1.0, work_s=0.003).now - 100.0 == pytest.approx(0.003 + 100 * 0.020)
    assert _paced(0.5, work_s=0.003).now - 100.0 == pytest.approx(0.003 + 100 * 0.040)


def test_pacing_only_ever_waits():
    """Work longer than the paced period (15 ms against 10 ms at pace 2): no sleep, as fast as it goes; over a real
    link (real time already) nothing is paced."""
    assert _paced(2.0, work_s=0.015).slept == []
    assert _paced(1.0, work_s=0.003, realtime=True).slept == []


def test_the_account_of_a_served_page_is_its_tick_timing():
    mission = load_mission(MISSIONS / "paper.yaml")
    publisher = Publisher(scene(mission, "cbf_ido", control=False))
    transport = types.SimpleNamespace(realtime=False)
    view = FlightView(mission, transport, publisher, pace=2.0, served=True)
    view.tick_s = [(0.004, True, True), (0.002, True, False), (0.003, True, False), (0.001, False, True)]
    assert view.account() == {"pace": 2.0, "snapshots": 2, "tick_work_ms": {
        "page_open": {"ticks": 3, "p50": 3.0, "p99": pytest.approx(3.98), "max": 4.0},
        "page_closed": {"ticks": 1, "p50": 1.0, "p99": 1.0, "max": 1.0}}}
    view.tick_s = [(0.002, False, True)]  # never opened: its class is empty, not zero
    assert view.account()["tick_work_ms"]["page_open"] == {"ticks": 0, "p50": None, "p99": None, "max": None}
    assert FlightView(mission, transport, publisher, pace=1.0).account() is None  # --pace without --ui
