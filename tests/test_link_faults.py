"""Acceptance under injected link faults: the paper mission, flown over the faulty wire.

Each test flies the whole paper mission in lockstep through the embedded
emulator, with the faults on every packet between the ground station and
the vehicles.
"""

from __future__ import annotations

import numpy as np
import pytest

from gcs.flight import assemble
from gcs.flight.embedded import lockstep_pair
from gcs.flight.runner import fly
from gcs.results.metrics import run_metrics
from mission import load_mission
from mission.schema import LinkFaults
from tests.conftest import MISSIONS

CUT_VEHICLE, CUT_START_S, CUT_S = 2, 10.0, 3.0


def _fly(faults: LinkFaults, watch_modes: bool = False):
    mission = load_mission(MISSIONS / "paper.yaml").model_copy(update={"link_faults": faults})
    transport, emulator = lockstep_pair(mission)
    modes = []
    if watch_modes:  # the vehicles' own modes, as the emulator has them, after every step
        step = transport._step_plant

        def watched(dt):
            step(dt)
            modes.append((emulator.time_us * 1e-6, [emulator.mode(i) for i in range(len(emulator.vehicles))]))
        transport._step_plant = watched
    try:
        rec = fly(mission, assemble.Configuration("cbf", "ido"), transport)
    finally:
        transport.close()
    return mission, rec, run_metrics(rec), modes


@pytest.fixture(scope="module")
def cut():
    return _fly(LinkFaults(outages=[{"vehicle": CUT_VEHICLE, "start_s": CUT_START_S, "duration_s": CUT_S}]),
                watch_modes=True)


@pytest.mark.parametrize("seed", [1, 2])
def test_random_loss_and_latency_keep_the_scheme_safe_converged_and_bounded(seed):
    """The reference case: 20% loss, 50 ms latency with 20 ms jitter, each way, on every link."""
    mission, rec, doc, _ = _fly(LinkFaults(loss=0.2, latency_ms=50, jitter_ms=20, seed=seed))
    s = doc["summary"]
    faults = rec.link["faults"]["packets"]
    assert faults["uplink dropped (loss)"] > 1000 and faults["downlink dropped (loss)"] > 2000
    assert s["collisions"] == 0
    assert s["min_separation_m"] > mission.safety.min_separation_m
    assert s["formation_converged_s"] is not None and s["formation_converged_s"] < 8.0
    assert s["final_slot_error_max_m"] < 1.0  # 0.74 / 0.96 m: the field ends at 29 s, 2.6 s before the end
    assert s["ido_coverage_min"] == 1.0


def test_a_cut_follower_fails_safe_into_hold_within_one_and_a_half_seconds(cut):
    mission, rec, doc, modes = cut
    i = mission.index_of(CUT_VEHICLE)
    hold = [t for t, m in modes if t >= CUT_START_S and m[i] == "HOLD"]
    assert hold and hold[0] - CUT_START_S <= 1.5
    others = [m[j] for _, m in modes for j in range(len(m)) if j != i]
    assert set(others) == {"OFFBOARD"}


def test_the_ground_station_marks_it_lost_and_the_others_keep_formation_and_clearance(cut):
    mission, rec, doc, _ = cut
    name = mission.vehicles[mission.index_of(CUT_VEHICLE)].label
    lost = [e for e in rec.events if f"{name} (sysid {CUT_VEHICLE}) lost" in e]
    assert lost, rec.events
    t_lost = float(lost[0].split("s:")[0][2:])
    assert CUT_START_S + 2.0 < t_lost <= CUT_START_S + CUT_S + 0.1  # 3 s without a heartbeat, 1 Hz
    assert doc["summary"]["collisions"] == 0
    i = mission.index_of(CUT_VEHICLE)
    during = (rec.time >= CUT_START_S) & (rec.time <= CUT_START_S + CUT_S + 1.0)
    err = np.linalg.norm(rec.slot_error[during], axis=2)
    others = np.delete(err, i, axis=1)
    assert others.max() < 1.0, f"the others left their slots by {others.max():.2f} m"


def test_when_the_link_returns_the_vehicle_rejoins_and_reaches_its_slot(cut):
    mission, rec, doc, modes = cut
    i = mission.index_of(CUT_VEHICLE)
    back = [t for t, m in modes if t > CUT_START_S + CUT_S and m[i] == "OFFBOARD"]
    assert back and back[0] < CUT_START_S + CUT_S + 1.5
    assert modes[-1][1][i] == "OFFBOARD"
    assert any("rejoins" in e for e in rec.events), rec.events
    err = np.linalg.norm(rec.slot_error[:, i], axis=1)
    after = rec.time > CUT_START_S + CUT_S
    assert err[after].max() > 5.0  # it was far away: the HOLD loiter took it off
    assert err[after & (rec.time < 21.0)].min() < 0.2  # back in its slot, before the obstacle field
    assert err[-1] < 0.5


@pytest.mark.parametrize("faults", [
    LinkFaults(loss=0.2, seed=1),
    LinkFaults(loss=0.05, burst_probability=0.005, burst_length=5, latency_ms=10, jitter_ms=5, duplicate=0.02,
               reorder=0.02, seed=1),
], ids=["loss-20pc", "every-kind-mild"])
def test_loss_and_mild_faults_of_every_kind_keep_the_scheme_safe_converged_and_bounded(faults):
    mission, rec, doc, _ = _fly(faults)
    s = doc["summary"]
    dropped = sum(n for fate, n in rec.link["faults"]["packets"].items() if "dropped" in fate)
    assert dropped > 1500
    assert s["collisions"] == 0 and s["min_separation_m"] > mission.safety.min_separation_m
    assert s["formation_converged_s"] is not None and s["final_slot_error_max_m"] < 0.5
    assert s["ido_coverage_min"] == 1.0


def test_a_burst_outage_of_every_link_in_the_obstacle_field_leaves_no_collision():
    mission, rec, doc, _ = _fly(LinkFaults(outages=[{"start_s": 19.75, "duration_s": 0.5}]))
    assert rec.link["faults"]["packets"]["uplink dropped (outage)"] >= 4 * 25  # set-points, and heartbeats
    assert rec.complete
    assert doc["summary"]["collisions"] == 0
    assert doc["summary"]["min_clearance_m"] > 0
