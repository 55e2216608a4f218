"""The 100-vehicle swarm mission (mission/swarm-100.yaml): its design, and `gcs run` flying it cleanly.

The flight is the shipped mission with its first 6 s of cruise cut (the
leader and every vehicle start 120 m further on, 4 s before the first
obstacle) and 8 s instead of 12 after the field, so it still passes the
whole field and re-forms after it: 43 s of flight, about 30 s of lockstep
over MAVLink on a quiet core.
"""

from __future__ import annotations

import importlib.util
import json
import math

import numpy as np
import pytest
import yaml

from gcs import cli
from gcs.flight import assemble
from mission import load_mission

from .conftest import MISSIONS, mission_variant

SWARM = MISSIONS / "swarm-100.yaml"
SKIP_M = 120.0
"""Metres of the approach the flight test leaves out (6 s at 20 m/s)."""
TAIL_S = 8.0
"""Seconds the flight test goes on once the formation has passed the last obstacle (the mission: 12)."""


def _generator():
    path = MISSIONS / "tools" / "make_swarm.py"
    spec = importlib.util.spec_from_file_location("make_swarm", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def swarm():
    return load_mission(SWARM)


def test_the_file_is_what_its_generator_writes():
    assert _generator().main(["--check", "--out", str(SWARM)]) == 0


def test_gcs_check_passes(capsys):
    assert cli.main(["check", str(SWARM)]) == 0
    assert "ok (100 followers, 45 obstacles" in capsys.readouterr().out


def test_fleet_is_100_realistic_fixed_wings(swarm):
    assert len(swarm.vehicles) == 100
    speed = np.linalg.norm(swarm.leader.reference.velocity_mps)
    assert 18.0 <= speed <= 25.0
    for v in swarm.vehicles:
        lim = swarm.limits(v)
        assert lim.bank_max_deg is not None and lim.load_factor_max is not None and lim.thrust_max_n is not None
        assert not lim.reverse_thrust and 0 < lim.stall_speed_mps < speed


def test_graph_is_sparse_with_a_spanning_tree_from_the_leader(swarm):
    assemble.check(swarm, str(SWARM))  # raises on a graph the leader does not span
    talks = {v.id: set() for v in swarm.vehicles}
    for a, b in swarm.formation.edges:
        talks[a].add(b)
        talks[b].add(a)
    assert max(len(n) for n in talks.values()) <= 4
    assert 1 <= len(swarm.formation.pinned) <= 4


def test_obstacle_field_lies_on_the_path_and_leaves_room_to_sidestep(swarm):
    """Every obstacle is inside the formation's cross-section, most stand across a track (within their barrier),
    none head-on, and no track needs more sidestep than two arcs at the bank limit give before its next obstacle."""
    assert len(swarm.obstacles) >= 40
    radii = [o.radius_m for o in swarm.obstacles]
    assert max(radii) > 2 * min(radii)
    offsets = np.array([v.offset_m for v in swarm.vehicles])
    start = np.array(swarm.leader.reference.start_m)
    tracks = offsets[:, 1:] + start[1:]
    speed = np.linalg.norm(swarm.leader.reference.velocity_mps)
    lim = swarm.vehicle_defaults.limits
    turn_radius = speed**2 / (swarm.gravity_mps2 * math.tan(math.radians(lim.bank_max_deg)))
    margin = swarm.safety.margin_m
    blocked_by, blocking = {}, 0
    for o in swarm.obstacles:
        c = np.array(o.center_m)
        assert np.all(tracks.min(axis=0) <= c[1:]) and np.all(c[1:] <= tracks.max(axis=0)), o.name
        dist = np.linalg.norm(tracks - c[1:], axis=1)
        blocked = np.flatnonzero(dist < o.radius_m + margin)
        blocking += len(blocked) > 0
        assert dist.min() >= 5.0, f"{o.name} sits head-on on a track"
        for i in blocked:
            blocked_by.setdefault(i, []).append((c[0], o.radius_m + margin - dist[i]))
    assert blocking >= 0.8 * len(swarm.obstacles)
    for i, hits in blocked_by.items():
        hits.sort()
        for (x0, sidestep), (x1, _) in zip(hits, hits[1:]):
            assert 2 * math.sqrt(sidestep * turn_radius) < x1 - x0, (i, x0, x1)


def shortened(tmp, **edits):
    """The swarm mission with its approach shortened by SKIP_M and TAIL_S after the field, with ``edits``
    (mission_variant's) on top; its path."""
    data = yaml.safe_load(SWARM.read_text())
    ref = data["leader"]["reference"]
    shift = lambda p: [p[0] + SKIP_M, *p[1:]]  # noqa: E731
    last = max(o["center_m"][0] for o in data["obstacles"])
    passed = (last + 20.0 - ref["start_m"][0] - SKIP_M) / ref["velocity_mps"][0]  # one spacing past it
    return mission_variant(tmp, "swarm-100.yaml", run={"duration_s": math.ceil(passed + TAIL_S)},
                           leader={"reference": {**ref, "start_m": shift(ref["start_m"])}},
                           vehicles=[{**v, "position_m": shift(v["position_m"])} for v in data["vehicles"]], **edits)


@pytest.fixture(scope="module")
def flown(tmp_path_factory):
    """`gcs run --avoidance cbf` of the shortened swarm; (results folder, metrics, mission)."""
    tmp = tmp_path_factory.mktemp("swarm")
    path = shortened(tmp)
    out = tmp / "run"
    assert cli.main(["run", "--avoidance", "cbf", str(path), "--out", str(out)]) == 0
    return out, json.loads((out / "metrics.json").read_text()), load_mission(path)


@pytest.mark.slow
def test_the_robust_filter_finds_an_input_on_every_step(tmp_path):
    """`gcs run` (the robust filter) of the shortened swarm: its QP is feasible on every step, no barrier is
    crossed at any plant substep, no collision and no sample below stall.  The velocity CBF acts early enough
    (alpha 0.9/s, about 44 m ahead at 20 m/s, past the 41 m turn radius) for aircraft that cannot brake."""
    path = shortened(tmp_path)
    out = tmp_path / "run"
    assert cli.main(["run", str(path), "--out", str(out)]) == 0
    s = json.loads((out / "metrics.json").read_text())["runs"]["robust_ido"]["summary"]
    assert s["relaxed_steps"] == 0 and s["min_barrier_m"] >= 0.0
    assert s["collisions"] == 0 and s["samples_below_stall"] == 0


def test_swarm_flies_the_field_without_collision(flown):
    _, doc, mission = flown
    run = doc["runs"]["cbf_ido"]
    s = run["summary"]
    assert run["complete"]
    assert s["collisions"] == 0
    assert s["min_clearance_m"] > 0.0
    assert s["min_separation_m"] >= mission.safety.min_separation_m
    assert run["qp"]["infeasible_steps"] == 0


def test_the_field_really_made_the_swarm_avoid(flown):
    """Not a field the tracks miss: most vehicles had a barrier row active and some came near the barrier."""
    _, doc, mission = flown
    run = doc["runs"]["cbf_ido"]
    active = [f["qp"]["active_samples"] > 0 for f in run["followers"].values()]
    assert sum(active) >= 50
    assert run["summary"]["min_clearance_m"] < 2 * mission.safety.margin_m
    last_obstacle = max(o.center_m[0] for o in mission.obstacles)
    ref = mission.leader.reference
    start, end = run["avoidance_window_s"]
    assert end >= (last_obstacle - ref.start_m[0]) / ref.velocity_mps[0]  # the window spans the whole field
    assert start < 5.0


def test_formation_reconverges_after_the_field(flown):
    _, doc, mission = flown
    s = doc["runs"]["cbf_ido"]["summary"]
    window_end = doc["runs"]["cbf_ido"]["avoidance_window_s"][1]
    assert s["formation_reconverged_s"] is not None
    assert s["formation_reconverged_s"] - window_end < 5.0
    assert s["final_slot_error_max_m"] < mission.metrics.convergence_tolerance_m


def test_results_stay_usable_at_100_vehicles(flown):
    out, doc, _ = flown
    figures = sorted(p.name for p in (out / "figures").glob("*.png"))
    assert {"fig07_3d_cbf.png", "fig14_swarm.png", "fig12_clearance.png"} <= set(figures)
    assert "fig14_swarm.png" in (out / "report.md").read_text()
    assert (out / "metrics.json").stat().st_size < 1_000_000
    assert all((out / "figures" / f).stat().st_size < 1_500_000 for f in figures)
    rows = sum(1 for _ in (out / "telemetry.csv").open()) - 1
    assert rows == doc["runs"]["cbf_ido"]["samples"] * 100
