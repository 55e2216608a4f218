"""`gcs check` warns where a follower's slot lies inside a barrier: at the end of the run, or on the way.

The geometry (``gcs.flight.assemble.slot_crossings``) is checked against the
analytic chord of a straight slot path through a sphere, and on the shipped
missions against a dense sampling of the slot path; the command line against
``mission/slot-in-obstacle.yaml``, which has one slot of each kind.
"""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest
import yaml

from gcs.flight import assemble
from mission import Mission, load_mission

from .support import MISSION_DIR, SHIPPED, line_of, parse_problem

SLOT = MISSION_DIR / "slot-in-obstacle.yaml"
TRAP = yaml.safe_load((MISSION_DIR / "apf-trap.yaml").read_text())


def straight(obstacles: list[dict], *, speed: float = 4.0, duration: float = 20.0, offsets=None, **safety) -> Mission:
    """apf-trap's fleet behind a leader at ``speed`` along +x from (0, 0, 20), with these obstacles."""
    data = copy.deepcopy(TRAP)
    data["leader"] = {"reference": {"kind": "straight", "start_m": [0, 0, 20], "velocity_mps": [speed, 0, 0]}}
    data["run"]["duration_s"] = duration
    data["obstacles"] = obstacles
    data["safety"].update(safety)
    for vehicle, offset in zip(data["vehicles"], offsets or []):
        vehicle["offset_m"] = offset
    return Mission.model_validate(data)


def dense_crossings(mission: Mission, rate_hz: float = 2000.0) -> dict:
    """Oracle: (vehicle, obstacle) -> [(start, end, depth)] of each run of samples inside the barrier."""
    times = np.linspace(0.0, mission.run.duration_s, int(mission.run.duration_s * rate_hz) + 1)
    ref = assemble.reference(mission)
    leader = np.array([ref(t).position for t in times])
    out = {}
    for i, v in enumerate(mission.vehicles):
        slot = leader + np.asarray(v.offset_m, float)
        for j, ob in enumerate(mission.obstacles):
            depth = ob.radius_m + mission.safety.margin_m - np.linalg.norm(slot - ob.center_m, axis=1)
            inside = depth > 0
            edges = np.flatnonzero(np.diff(np.r_[0, inside.astype(int), 0]))
            runs = [(times[a], times[b - 1], depth[a:b].max()) for a, b in zip(edges[::2], edges[1::2])]
            if runs:
                out[(i, j)] = runs
    return out


# -- the geometry ----------------------------------------------------------------------------------------------

def test_a_straight_slot_path_crosses_for_the_chord_of_the_barrier():
    # UAV1's slot runs along y = 6 at 4 m/s; the barrier (radius 3 + margin 1) is centred 1.5 m off its line
    mission = straight([{"name": "Post", "center_m": [40, 7.5, 20], "radius_m": 3}])
    (c,) = assemble.slot_crossings(mission)
    half = math.sqrt(4.0**2 - 1.5**2)
    assert (c.vehicle, c.obstacle, c.final) == (0, 0, False)
    np.testing.assert_allclose([c.start_s, c.end_s], [(40 - half) / 4, (40 + half) / 4], atol=1e-9)
    np.testing.assert_allclose([c.depth_m, c.deepest_s], [4.0 - 1.5, 10.0], atol=1e-9)


def test_a_barrier_grazed_between_two_samples_is_found():
    # a chord of 0.2 m, passed in 0.05 s: both 10 Hz samples around it lie outside the barrier
    mission = straight([{"center_m": [40.2, 6 + math.sqrt(4.0**2 - 0.1**2), 20], "radius_m": 3}])
    _, slots = assemble.slot_paths(mission)
    centre = np.asarray(mission.obstacles[0].center_m)
    assert (np.linalg.norm(slots[:, 0] - centre, axis=1) > 4.0).all()
    (c,) = assemble.slot_crossings(mission)
    np.testing.assert_allclose([c.start_s, c.end_s], [10.025, 10.075], atol=1e-9)


def test_a_slot_path_just_outside_the_barrier_gives_no_warning():
    mission = straight([{"center_m": [40, 6 + 4.01, 20], "radius_m": 3}])
    assert assemble.slot_crossings(mission) == []
    assert assemble.slot_warnings(mission) == []


def test_a_slot_still_inside_at_the_end_is_a_final_slot():
    # the leader holds still over the last 5 s of the run (min_jerk, then hold), UAV2's slot 2 m from the centre
    data = copy.deepcopy(TRAP)
    data["obstacles"] = [{"name": "Trap", "center_m": [58, -6, 20], "radius_m": 4}]
    mission = Mission.model_validate(data)
    (c,) = assemble.slot_crossings(mission)
    assert (c.vehicle, c.final) == (1, True)
    assert c.end_s == pytest.approx(30.0)
    assert c.depth_m == pytest.approx(5.0, abs=1e-9)  # on its way the slot runs through the centre
    (w,) = assemble.slot_warnings(mission)  # and at the end it is 2 m past it: 3 m deep
    assert w.key == "vehicles[1].offset_m"
    assert w.message.startswith("warning: UAV2's final slot (60, -6, 20) at t = 30 s lies 3.00 m inside the barrier "
                                "of obstacles[0] (Trap)")
    assert "hold UAV2 outside" in w.message and "cannot be reached" in w.message


def test_the_depth_is_measured_from_the_barrier_not_the_obstacle():
    # margin 2.5: a slot 1 m outside the obstacle's surface is 1.5 m inside its barrier
    mission = straight([{"center_m": [40, 10, 20], "radius_m": 3}], margin_m=2.5)
    (c,) = assemble.slot_crossings(mission)
    assert c.depth_m == pytest.approx(1.5, abs=1e-9)


def test_offsets_closer_than_the_pair_barrier_warn_once_per_pair():
    # UAV3 2.5 m from UAV1: inside min_separation 2 + margin 1
    mission = straight([], offsets=[[0, 6, 0], [0, -6, 0], [0, 3.5, 0]])
    (w,) = assemble.slot_warnings(mission)
    assert w.key == "vehicles[2].offset_m"
    assert "UAV3's slot is 2.50 m from UAV1's (vehicles[0]), 0.50 m inside their pair barrier" in w.message


@pytest.mark.parametrize("name", ["paper.yaml", "cruise.yaml"])
def test_shipped_slot_paths_agree_with_dense_sampling(name):
    """The shipped missions' followers fly round obstacles their slots pass through: each stretch is found, with
    its times and depth, and none is taken for a final slot."""
    mission = load_mission(MISSION_DIR / name)
    expected = dense_crossings(mission)
    found: dict = {}
    for c in assemble.slot_crossings(mission):
        assert not c.final
        found.setdefault((c.vehicle, c.obstacle), []).append((c.start_s, c.end_s, c.depth_m))
    assert found.keys() == expected.keys()
    for key, runs in expected.items():
        np.testing.assert_allclose(found[key], runs, atol=5e-3)  # the oracle's sample spacing, up to 5.5 mm


def test_apf_trap_has_no_slot_inside_a_barrier():
    mission = load_mission(MISSION_DIR / "apf-trap.yaml")
    assert assemble.slot_warnings(mission, str(MISSION_DIR / "apf-trap.yaml")) == []


def test_slot_in_obstacle_crossings_are_the_ones_its_comments_give():
    mission = load_mission(SLOT)
    path, final = assemble.slot_crossings(mission)
    assert (mission.vehicles[path.vehicle].label, mission.obstacles[path.obstacle].name, path.final) == (
        "UAV1", "Pillar", False)
    assert (round(path.start_s, 1), round(path.end_s, 1), round(path.depth_m, 2)) == (9.3, 10.7, 3.0)
    assert (mission.vehicles[final.vehicle].label, mission.obstacles[final.obstacle].name, final.final) == (
        "UAV2", "Trap", True)
    assert round(final.start_s, 1) == 14.8
    text = SLOT.read_text()
    assert "from t = 9.3 s" in text and "to 10.7 s" in text and "from t = 14.8 s" in text


# -- the command line ------------------------------------------------------------------------------------------

def test_check_warns_about_both_slots_and_passes(gcs_check):
    result = gcs_check(SLOT)
    assert result.code == 0, result.err
    assert result.out == f"{SLOT}: ok (3 followers, 2 obstacles, 30 s at 50 Hz); 2 warnings\n"
    text = SLOT.read_text()
    lines = result.err_lines
    assert len(lines) == 2, result.err
    parsed = [parse_problem(line, str(SLOT)) for line in lines]
    (l1, k1, m1), (l2, k2, m2) = parsed
    assert (k1, l1) == ("vehicles[0].offset_m", line_of(text, "name: UAV1"))
    assert m1 == ("warning: UAV1's slot crosses the barrier of obstacles[1] (Pillar) (radius 3 m + safety.margin_m "
                  "1 m) from t = 9.3 s to 10.7 s, up to 3.00 m deep (t = 10.0 s); the safety filter will hold UAV1 "
                  "outside, so the slot cannot be reached then")
    assert (k2, l2) == ("vehicles[1].offset_m", line_of(text, "name: UAV2"))
    assert m2 == ("warning: UAV2's final slot (60, -6, 20) at t = 30 s lies 3.00 m inside the barrier of "
                  "obstacles[0] (Trap) (radius 4 m + safety.margin_m 1 m), from t = 14.8 s on; the safety filter "
                  "will hold UAV2 outside, so the slot cannot be reached")


def test_check_without_warnings_prints_nothing_on_stderr(gcs_check):
    path = MISSION_DIR / "apf-trap.yaml"
    result = gcs_check(path)
    assert (result.code, result.err) == (0, "")
    assert result.out == f"{path}: ok (3 followers, 2 obstacles, 30 s at 50 Hz)\n"


def test_a_warning_names_the_line_in_a_file_of_another_layout(gcs_check, write):
    # the same mission written by yaml.safe_dump: block style, so the offsets stand on lines of their own
    path = write(yaml.safe_load(SLOT.read_text()))
    text = path.read_text()
    result = gcs_check(path)
    assert result.code == 0
    offsets = [n for n, line in enumerate(text.splitlines(), 1) if line.strip().startswith("offset_m:")]
    assert [parse_problem(line, str(path))[0] for line in result.err_lines] == offsets[:2]


def test_errors_still_fail_and_warnings_of_other_files_do_not(gcs_check, write):
    data = yaml.safe_load(SLOT.read_text())
    data["formation"]["pinned"] = [9]
    bad = write(data, name="bad.yaml")
    result = gcs_check(SLOT, bad)
    assert result.code == 1
    assert result.out == f"{SLOT}: ok (3 followers, 2 obstacles, 30 s at 50 Hz); 2 warnings\n"
    assert [line.startswith(f"{SLOT}:") for line in result.err_lines[:2]] == [True, True]
    (error,) = result.err_lines[2:]
    assert error.startswith(f"{bad}:") and "formation.pinned[0]: vehicle 9 is not in vehicles" in error


@pytest.mark.parametrize("name", SHIPPED)
def test_every_shipped_warning_is_one_keyed_line(gcs_check, name):
    path = MISSION_DIR / name
    result = gcs_check(path)
    assert result.code == 0
    warnings = assemble.slot_warnings(load_mission(path), str(path))
    assert result.err_lines == [str(w) for w in warnings]
    for line in result.err_lines:
        number, key, message = parse_problem(line, str(path))
        assert number is not None and key.endswith(".offset_m") and message.startswith("warning: ")
