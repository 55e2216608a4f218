"""Whole flights with the robust filter (the default of ``gcs run``), in lockstep over MAVLink bytes.

The barrier is measured on the plant's true positions at every integration substep (``min_barrier_m``), not
only at the control samples; an infeasible step must show up in the metrics and as an event.
"""

from __future__ import annotations

import re

import numpy as np
import pytest
import yaml

from gcs.control.controller import FormationController
from gcs.flight import assemble
from gcs.flight.embedded import lockstep_transport
from gcs.flight.runner import GUARD_STATUS, fly, nearest_neighbour_distance, surface_distances
from gcs.results.metrics import run_metrics
from mission import load_mission
from tests.conftest import MISSIONS

ROBUST_IDO = assemble.Configuration("robust", "ido")


def flown(path, config=ROBUST_IDO):
    mission = load_mission(path)
    transport = lockstep_transport(mission)
    try:
        rec = fly(mission, config, transport)
    finally:
        transport.close()
    return rec, run_metrics(rec)


def variant(tmp_path, name, edit):
    data = yaml.safe_load((MISSIONS / name).read_text())
    edit(data)
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def reported(rec, metrics) -> bool:
    """Every infeasible step of the robust filter is an event naming what gave."""
    summary = metrics["summary"]
    events = [e for e in rec.events if "robust filter" in e and "infeasible" in e]
    return len(events) == summary["relaxed_steps"]


GAVE_WAY = re.compile(r"^t=([0-9.]+)s: robust filter (?:relaxed|fallback): infeasible(?: where the autopilot's ramp "
                      r"starts)?, gave way on (.*)$")


def crossings_reported(rec) -> bool:
    """No vehicle is inside a barrier (obstacle radius + margin, or the pair separation + margin) at any plant
    substep unless an infeasible step that names it was reported at or before that instant (the events give
    times to 0.01 s)."""
    m, points, times = rec.mission, rec.substep_position, rec.substep_time
    inside = np.zeros(points.shape[:2], bool)
    if m.obstacles:
        centers = np.array([o.center_m for o in m.obstacles]).reshape(-1, 3)
        radii = np.array([o.radius_m for o in m.obstacles]) + m.safety.margin_m
        inside |= surface_distances(points, centers, radii)[0] < 0
    if len(m.vehicles) > 1:
        inside |= nearest_neighbour_distance(points) < m.safety.min_separation_m + m.safety.margin_m
    gave_way = [(float(t), what) for t, what in (GAVE_WAY.match(e).groups() for e in rec.events if GAVE_WAY.match(e))]
    for i in np.flatnonzero(inside.any(axis=0)):
        first = times[np.argmax(inside[:, i])]
        name = re.compile(rf"\b{re.escape(rec.names[i])}\b")
        if not any(t <= first + 0.005 and name.search(what) for t, what in gave_way):
            return False
    return True


def test_paper_mission_with_the_robust_filter():
    """The paper mission under the robust filter: no barrier crossed at any substep, every step feasible, and it
    still converges within 5 s to a final slot error below 0.1 m with 100 % IDO coverage."""
    rec, metrics = flown(MISSIONS / "paper.yaml")
    s = metrics["summary"]
    assert s["barrier_measured_on"] == "plant substeps"
    assert s["min_barrier_m"] >= 0.0 and s["collisions"] == 0 and s["margin_used_m"] == 0.0
    assert s["relaxed_steps"] == 0 and s["saturated_steps"] == 0
    assert s["formation_converged_s"] <= 5.0 and s["final_slot_error_max_m"] < 0.1
    assert s["ido_coverage_min"] == 1.0
    assert s["disturbance_bound"] == "the IDO's guaranteed interval"


def at_10_hz_with_telemetry_noise(data):
    """A 10 Hz control rate, and bounded telemetry noise that the observer and the filter are told of."""
    data["run"]["control_rate_hz"] = 10
    data["run"]["telemetry_noise"] = {"velocity_mps": [0.02, 0.02, 0.02]}
    data["observer"]["ido"]["velocity_noise_mps"] = [0.02, 0.02, 0.02]


@pytest.mark.slow
@pytest.mark.parametrize("name", ["paper.yaml", "apf-trap.yaml", "slot-in-obstacle.yaml", "cruise.yaml",
                                  "cruise-6dof.yaml"])
def test_shipped_missions_at_10_hz_with_telemetry_noise(tmp_path, name):
    """Every shipped formation mission at 10 Hz with telemetry noise (but swarm-100, whose 10 Hz flight takes
    minutes): no barrier crossed at any plant substep, no collision, no sample below stall, IDO coverage
    100 %, and every infeasible step reported."""
    rec, metrics = flown(variant(tmp_path, name, at_10_hz_with_telemetry_noise))
    s = metrics["summary"]
    assert s["min_barrier_m"] >= 0.0
    assert s["collisions"] == 0 and s["samples_below_stall"] == 0 and reported(rec, metrics)
    assert s["ido_coverage_min"] == 1.0 and crossings_reported(rec)
    assert saturation_only_where_infeasible(rec)


@pytest.mark.slow
def test_at_10_hz_the_relaxed_steps_keep_the_paper_formation_together(tmp_path):
    """The paper mission at 10 Hz: from rest the sampled-data bound leaves the QP infeasible on most steps (each
    reported).  The least violation is sought near the flyable nominal, so the barriers still hold on the true
    positions and the followers end near their slots, instead of an input that walks from step to step to the
    edge of its box and flings the vehicles away."""
    rec, metrics = flown(variant(tmp_path, "paper.yaml", lambda data: data["run"].update(control_rate_hz=10)))
    s = metrics["summary"]
    assert reported(rec, metrics) and s["relaxed_steps"] > len(rec.time) / 2
    assert s["min_barrier_m"] >= 0.0 and s["final_slot_error_max_m"] < 5.0


def test_slot_inside_an_obstacle_is_held_outside():
    """A final slot 2 m behind an obstacle's centre: the vehicle is held outside the barrier at every substep,
    and each step the QP could not solve exactly is in the events."""
    rec, metrics = flown(MISSIONS / "slot-in-obstacle.yaml")
    s = metrics["summary"]
    assert s["min_barrier_m"] >= 0.0 and s["collisions"] == 0 and reported(rec, metrics)
    assert s["final_slot_error_max_m"] > 1.0  # the slot cannot be reached
    # the vehicles held at the barrier creep about v_floor: the QP stays feasible there only because the wind
    # axes cannot jump within a held command (245 relaxed steps where they switched at v_floor), the IDO
    # knows that a vehicle below v_floor when its command takes effect does not turn (107 without that), and
    # the filter's disturbance box moves only at d's rate where the IDO's widens at v_floor (4 without that)
    assert s["relaxed_steps"] == 0 and s["ido_coverage_min"] == 1.0


def test_without_the_continued_box_the_slot_in_obstacle_relaxes(monkeypatch):
    """Negative control for the disturbance box continued from the last sample: with the IDO's box alone, the
    steps on which a vehicle held at the Trap's barrier crosses v_floor leave the QP infeasible."""
    monkeypatch.setattr(FormationController, "_continued", lambda self, t, d_lo, d_hi, lo, hi: (d_lo, d_hi))
    _, metrics = flown(MISSIONS / "slot-in-obstacle.yaml")
    assert metrics["summary"]["relaxed_steps"] > 0


def _boxes_and_truth(path, monkeypatch):
    """Fly ``path`` and return the filter's disturbance box at each sample with the true d then (DEBUG_VECT)."""
    boxes = {}
    real = FormationController._disturbance_box

    def spy(self, velocity, ido_bounds, sampled_at):
        box, rate = real(self, velocity, ido_bounds, sampled_at)
        boxes[sampled_at] = (box[0].copy(), box[1].copy())
        return box, rate
    monkeypatch.setattr(FormationController, "_disturbance_box", spy)
    rec, _ = flown(path)
    times = np.asarray(rec.time)
    missed = 0
    for t, (lo, hi) in boxes.items():
        k = int(np.argmin(np.abs(times - t)))
        assert abs(times[k] - t) < 1e-9
        truth = np.asarray(rec.disturbance)[k]
        slack = 1e-5 * (1.0 + np.abs(truth))  # the wire's float32
        missed += int(np.sum((truth < lo - slack) | (truth > hi + slack)))
    return len(boxes), missed


@pytest.mark.parametrize("name", ["slot-in-obstacle.yaml", "paper.yaml"])
def test_the_filters_disturbance_box_holds_the_true_disturbance(monkeypatch, name):
    """The box the robust filter takes d to lie in, the IDO's interval continued from the last sample's box,
    holds the plant's true disturbance at every sample (the IDO's own coverage is checked elsewhere)."""
    count, missed = _boxes_and_truth(MISSIONS / name, monkeypatch)
    assert count > 1000 and missed == 0


def test_a_box_continued_without_d_s_rate_misses_the_disturbance(monkeypatch):
    """Negative control for the growth by d's rate: continued as if d did not move between samples, the box
    misses the true disturbance."""
    monkeypatch.setattr(FormationController, "_d_moved", lambda self, step, lo, hi: np.zeros((len(lo), 3)))
    count, missed = _boxes_and_truth(MISSIONS / "paper.yaml", monkeypatch)
    assert missed > 0


def test_the_printed_eq43_drags_the_vehicle_through(tmp_path, monkeypatch):
    """Negative control for the fix of (43): with its -z_l term restored and no robust filter, the same mission
    flies a vehicle into the barrier."""
    real = assemble.controller

    def printed(mission, config):
        ctrl = real(mission, config)
        ctrl.slot_feedback = True
        return ctrl
    monkeypatch.setattr(assemble, "controller", printed)
    rec, metrics = flown(MISSIONS / "slot-in-obstacle.yaml", assemble.Configuration("cbf", "ido"))
    assert metrics["summary"]["min_barrier_m"] < 0.0
    assert not crossings_reported(rec)  # and the check of crossings_reported sees it: no event names it


def test_apf_trap_with_the_robust_filter():
    """The APF-trap mission, whose obstacle sits on the formation's path: no barrier crossed at any substep,
    every step feasible, no sample below stall."""
    rec, metrics = flown(MISSIONS / "apf-trap.yaml")
    s = metrics["summary"]
    assert s["min_barrier_m"] >= 0.0 and s["collisions"] == 0 and s["samples_below_stall"] == 0
    assert s["relaxed_steps"] == 0 and crossings_reported(rec)


def test_cruise_commands_keep_within_the_bank_limit(tmp_path):
    """Every bank the ground station commands on cruise is within the aircraft's bank limit: the filter's
    answers on the lift floor (zero lift, u_z a rounding error below 0) keep the last bank instead of swinging
    the roll set-point to 180 degrees."""
    path = variant(tmp_path, "cruise.yaml", lambda d: d["run"].update(duration_s=1.0))
    rec, _ = flown(path)
    limit = np.radians(load_mission(path).vehicle_defaults.limits.bank_max_deg)
    assert np.abs(rec.bank).max() <= limit + 1e-9


def test_the_report_counts_the_steps_the_lag_kept_the_input_from_the_command(tmp_path):
    """On the px4 profile the autopilot ramps the applied input from the attitude reached to the one
    commanded: metrics.json counts the steps on which it strayed beyond the stated model error, and the
    report no longer says every barrier held by construction; the idealised paper vehicles apply the command
    as it is (no such step)."""
    from gcs.results.report import _safety_lines
    lagging = variant(tmp_path, "cruise.yaml", lambda d: d["run"].update(duration_s=1.0))
    _, cruise = flown(lagging)
    assert cruise["summary"]["departure_steps"] > 0 and cruise["summary"]["departure_max_g"] > 0.01
    assert cruise["summary"]["relaxed_steps"] == 0
    line = _safety_lines({"robust_ido": cruise})[2]
    assert "by construction" not in line and f"on {cruise['summary']['departure_steps']} steps" in line
    ideal = variant(tmp_path, "paper.yaml", lambda d: d["run"].update(duration_s=1.0))
    _, paper = flown(ideal)
    assert paper["summary"]["departure_steps"] == 0
    assert "by construction" in _safety_lines({"robust_ido": paper})[2]


@pytest.mark.slow
def test_cruise_with_the_robust_filter():
    """The cruise mission at its real input limits (bank, load factor, thrust, stall): the robust filter finds an
    input on every step (the velocity CBF turns the aircraft away early instead of slowing it below what it
    flies), no barrier is crossed at any substep, no collision and no sample below stall."""
    rec, metrics = flown(MISSIONS / "cruise.yaml")
    s = metrics["summary"]
    assert s["collisions"] == 0 and s["samples_below_stall"] == 0 and reported(rec, metrics)
    assert s["relaxed_steps"] == 0 and crossings_reported(rec)
    assert s["min_barrier_m"] >= 0.0  # with its 1.5 m margin
    assert saturation_only_where_infeasible(rec)


def saturation_only_where_infeasible(rec) -> bool:
    """The saturation after the robust filter changed a command only on steps the filter could not solve: its
    answer is flyable as it is."""
    acted = rec.saturation_acted.any(axis=1)
    infeasible = np.isin(rec.guard_status, [GUARD_STATUS["relaxed"], GUARD_STATUS["fallback"]])
    return not (acted & ~infeasible).any()

