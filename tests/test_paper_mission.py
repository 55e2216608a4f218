"""What the paper mission must show, end to end.

Each test flies the shipped mission files through the lockstep runner and
the embedded emulator, exactly as `gcs compare` does.
"""

from __future__ import annotations

import numpy as np


def followers(doc, run):
    return doc["runs"][run]["followers"]


def test_ido_interval_contains_true_disturbance_from_t0(paper_flights):
    records, doc = paper_flights
    for run, rec in records.items():
        inside = (rec.ido_lower <= rec.disturbance) & (rec.disturbance <= rec.ido_upper)
        assert inside.all(), f"{run}: {np.count_nonzero(~inside)} samples outside the IDO interval"
        assert rec.time[0] == 0.0
        for name, f in followers(doc, run).items():
            assert f["ido_coverage"] == [1.0, 1.0, 1.0], (run, name)


def test_cbf_ido_has_no_collisions_and_keeps_separation(paper_flights):
    records, doc = paper_flights
    mission = records["cbf_ido"].mission
    summary = doc["runs"]["cbf_ido"]["summary"]
    assert summary["collisions"] == 0
    assert summary["min_clearance_m"] > 0.0
    assert summary["min_separation_m"] >= mission.safety.min_separation_m
    # docs/scheme.md: a velocity-level barrier on a second-order plant leaks a little inside d_safe;
    # the leak stays well inside the 1 m margin.
    assert summary["min_clearance_m"] > 0.5 * mission.safety.margin_m


def test_formation_converges_within_5s(paper_flights):
    _, doc = paper_flights
    for name, f in followers(doc, "cbf_ido").items():
        assert f["formation_converged_s"] is not None and f["formation_converged_s"] <= 5.0, name


def test_final_slot_error_below_10cm(paper_flights):
    _, doc = paper_flights
    for name, f in followers(doc, "cbf_ido").items():
        assert f["final_slot_error_m"] < 0.1, name


def test_ido_midpoint_beats_eso_at_stated_bandwidth(paper_flights):
    records, doc = paper_flights
    assert records["cbf_ido"].mission.observer.eso.bandwidth_radps == 10
    for run in ("cbf_ido", "cbf_eso"):
        for name, f in followers(doc, run).items():
            ido, eso = np.array(f["estimator_rmse"]["ido"]), np.array(f["estimator_rmse"]["eso"])
            assert np.all(ido < eso), (run, name, ido, eso)


def test_observer_improves_tracking_over_no_observer(paper_flights):
    _, doc = paper_flights
    ido = doc["runs"]["cbf_ido"]["summary"]["final_slot_error_max_m"]
    none = doc["runs"]["cbf_none"]["summary"]["final_slot_error_max_m"]
    assert ido < none


def test_apf_trap_goal_non_reachability(trap_flights):
    _, doc = trap_flights
    errors = doc["trapped_vehicle"]["final_slot_error_m"]
    assert errors["apf_ido"] > 1.0, "APF should stall short of the trapped slot"
    assert errors["cbf_ido"] < 0.1, "CBF should reach the trapped slot"
    assert doc["runs"]["cbf_ido"]["summary"]["collisions"] == 0
