"""The control side flown through the runner over a faulty link (tests/gcs/faulty_link.py), with the plant math.

Each flight is a few seconds of a shipped mission with a ``link_faults``
section (which sets the IDO's lossy-link mode), flown through the small fake
transport rather than MAVLink, so the faults are exactly the scripted ones.
"""

from __future__ import annotations

import numpy as np
import pytest

from gcs.flight import assemble
from gcs.flight.runner import fly
from gcs.results.metrics import run_metrics
from mission import Mission, load_mission
from tests.conftest import MISSIONS, mission_variant
from tests.gcs.faulty_link import FaultyPlant

LOSSY = {"loss": 0.2, "latency_ms": 50, "jitter_ms": 20}


def flight(tmp_path, name, duration, faults, tracking=None, config=("cbf", "ido"), predict=True, **plant):
    changes = {"run": {"duration_s": duration}, "link_faults": faults}
    if tracking is not None or not predict:
        observer = load_mission(MISSIONS / name).observer.model_dump(exclude_none=True)
        changes["observer"] = {**observer, "tracking": {"enabled": bool(tracking), "predict_commands": predict}}
    mission = load_mission(mission_variant(tmp_path, name, ideal=True, **changes))  # FaultyPlant: a point mass
    link = FaultyPlant(mission, **plant)
    return fly(mission, assemble.Configuration(*config), link), link


def inside(rec):
    return (rec.ido_lower <= rec.disturbance) & (rec.disturbance <= rec.ido_upper)


@pytest.mark.parametrize("seed", [1, 2])
def test_ido_keeps_full_coverage_under_loss_latency_and_jitter(tmp_path, seed):
    """20 % of packets lost both ways, 50 ms latency with 20 ms jitter (set-points reordered): every sample in.

    The same link with the observer told nothing of it (no link_faults: the exact step, every state taken
    as of the control instant) loses coverage: the lossy-link step is what keeps it.
    """
    plant = dict(latency_s=0.05, uplink_latency_s=0.05, jitter_s=0.02, loss=0.2, seed=seed)
    rec, link = flight(tmp_path, "cruise.yaml", 8.0, LOSSY, **plant)
    assert 0.15 < link.dropped / link.sent < 0.25
    assert rec.state_age.max() >= 0.08  # stale states did reach the controller
    assert inside(rec).all(), f"{np.count_nonzero(~inside(rec))} samples outside"
    assert run_metrics(rec)["summary"]["ido_coverage_min"] == 1.0
    told_nothing, _ = flight(tmp_path, "cruise.yaml", 8.0, {}, **plant)
    assert inside(told_nothing).mean() < 0.99


def test_tracker_reduces_true_formation_error_under_100ms_latency(tmp_path):
    """Telemetry 100 ms late: predicting the states to the control instant puts the vehicles on their slots.

    Judged against the plant's true positions at the control instants (the record's positions are the
    stale telemetry, which lags by the speed times the latency).
    """
    errors = {}
    for tracking, predict in ((False, False), (True, False), (False, True)):
        rec, link = flight(tmp_path, "cruise.yaml", 12.0, {"latency_ms": 100}, tracking=tracking, latency_s=0.1,
                           predict=predict)
        truth = np.array([s[1] for s in link.samples[:len(rec.time)]])
        late = rec.time > 6.0
        errors[tracking, predict] = np.sqrt((np.linalg.norm(truth - rec.slot, axis=2)[late] ** 2).mean())
        assert inside(rec).all()
    assert errors[True, False] < 0.5 * errors[False, False], errors  # the Kalman filter against raw telemetry
    assert errors[False, True] < 0.5 * errors[False, False], errors  # the Smith predictor likewise


def test_outage_takes_a_vehicle_out_and_back(tmp_path):
    """UAV1 (the pinned one) is cut off both ways from 2 s to 7 s; it flies an unknown HOLD meanwhile.

    Untrusted once its state ages, lost once in HOLD (1 s without set-points): out of the graph, the others
    re-pinned; back once it flies the ground station's set-points again, with its IDO restarted from the exosystem bound.
    Coverage, over the samples it was not lost, stays complete.
    """
    rec, link = flight(tmp_path, "cruise.yaml", 11.0, {"outages": [{"vehicle": 1, "start_s": 2.0,
                                                                     "duration_s": 5.0}]},
                       outages=[(0, 2.0, 7.0)])
    lost = rec.lost[:, 0]
    assert lost.any() and not lost[-1] and not rec.lost[:, 1:].any()
    assert 2.9 < rec.time[lost][0] < 3.1  # in HOLD from 1 s without set-points: not under the GCS's control
    text = "\n".join(rec.events)
    for line in ("UAV1 untrusted by the safety filter (state", "UAV1 lost: taken out of the formation graph",
                 "re-pinned to the leader (no other path from it): UAV2, UAV3, UAV4",
                 "UAV1 back: rejoins the formation graph", "UAV1: observers restarted from the exosystem bound",
                 "UAV1 trusted again by the safety filter"):
        assert line in text, line
    metrics = run_metrics(rec)
    assert metrics["followers"]["UAV1"]["lost_samples"] == int(lost.sum()) > 0
    assert metrics["followers"]["UAV2"]["lost_samples"] == 0
    assert metrics["summary"]["ido_coverage_min"] == 1.0
    assert inside(rec)[~lost].all()
    assert np.all(np.isfinite(rec.thrust)) and np.all(np.isfinite(rec.bank))


def test_outage_without_repinning_stops_the_flight(tmp_path):
    changes = {"formation": {"repin_lost": False}}
    mission = load_mission(mission_variant(tmp_path, "cruise.yaml", ideal=True, run={"duration_s": 8.0},
                                           link_faults={"outages": [{"vehicle": 1, "start_s": 1.0,
                                                                      "duration_s": 5.0}]}, **changes))
    rec = fly(mission, assemble.Configuration("cbf", "ido"), FaultyPlant(mission, outages=[(0, 1.0, 6.0)]))
    assert not rec.complete
    assert any("stopped: the formation cannot continue safely: without UAV1 no path from the leader reaches "
               "UAV2, UAV3, UAV4" in e for e in rec.events)
    assert rec.time[-1] < 5.0


def test_boxed_in_pair_flight_records_every_relaxed_step(tmp_path):
    """UAV1 and UAV3 start 2.5 m apart, inside their pair barrier (3 m), each just outside the barrier of a
    wall behind it: they must part at 0.55 m/s and may back towards the walls at 0.05 m/s each, so the QP is
    infeasible.  Each such step is relaxed, is a line in events and counts in safety_events, and no
    command is ever non-finite (the walls giving less than the pair: test_cbf_stress.py).  ``gcs check``
    rejects a start inside a pair barrier; a flight can still get there (a lost vehicle, a disturbance past
    its bound), so the scene is built past the check to pin what the loop does then."""
    data = load_mission(mission_variant(tmp_path, "paper.yaml", run={"duration_s": 1.0})).model_dump(mode="json")
    vehicles = data["vehicles"]
    vehicles[0]["position_m"], vehicles[2]["position_m"] = [-2.0, 4.0, 4.0], [-2.0, 6.5, 4.0]
    data["obstacles"] = [{"name": "wall1", "center_m": [-2.0, 4.0 - 2.55, 4.0], "radius_m": 1.5},
                         {"name": "wall3", "center_m": [-2.0, 6.5 + 2.55, 4.0], "radius_m": 1.5}]
    mission = Mission.model_validate(data)
    assert any("inside their pair barrier" in why for _, why in mission.problems())
    rec = fly(mission, assemble.Configuration("cbf", "ido"), FaultyPlant(mission))
    events = run_metrics(rec)["safety_events"]
    relaxed_lines = [e for e in rec.events if "safety QP relaxed" in e]
    assert events["relaxed_steps"] > 0 and events["relaxed_steps"] == len(relaxed_lines)
    assert events["fallback_steps"] == 0
    assert events["relaxed_first_s"] == 0.0
    assert np.all(np.isfinite(rec.thrust)) and np.all(np.isfinite(rec.safe_velocity))
    assert rec.qp_status[0] == 2  # QP_STATUS["relaxed"]
