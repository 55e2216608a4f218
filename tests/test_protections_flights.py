"""Each flight-level protection in a scene where it binds, and the same scene failing without it.

A scene is a short mission (two or three vehicles, four or five seconds)
flown in lockstep through the embedded emulator over MAVLink
(``tests/scenes.py``), measured on the vehicles' true positions.  Every
scene is flown twice: with the protection, the safety claim holds; with it
switched off by a fixture of ``tests/protections.py``, the same flight
breaks the claim, which shows that the scene exercises that protection.
docs/protections.md lists them.

The first scenes fly the configuration ``cbf`` (the paper's chain alone).
The robust barrier filter on the input (configuration ``robust``, the default
of ``gcs run``) has scenes of its own, where the CBF's rows alone do not keep
the claim: with the robust filter's rows removed, and the CBF's left, the
same flight collides.
"""

from __future__ import annotations

import re

import numpy as np
import pytest

from gcs.results.metrics import run_metrics
from tests.protections import (
    without_obstacle_rows,
    without_pair_rows,
    without_robust_obstacle_rows,
    without_robust_pair_rows,
    without_robust_untrusted_rows,
    without_untrusted_rows,
)
from tests.scenes import fly_scene, scene

SPEED_MPS = 8.0
GAINS = {"formation": {"position_gain": [1, 1, 1]}}
"""lambda_l = 1/s: at the paper's 3-8/s, 12 m of slot error asks for 36-96 m/s, faster than any barrier
that acts on velocity can stop within its 5 m pair range."""
STILL = {"kind": "straight", "start_m": [0, 0, 0], "velocity_mps": [0, 0, 0]}
CRUISE = {"kind": "straight", "start_m": [0, 0, 0], "velocity_mps": [SPEED_MPS, 0, 0]}


def head_on():
    """Two vehicles each 12 m from its slot, on the other's side: they fly at each other, 0.6 m apart sideways."""
    return scene("head-on pair", 4.0, [
        {"id": 1, "offset_m": [6, 0, 0], "position_m": [-6, 0.3, 0]},
        {"id": 2, "offset_m": [-6, 0, 0], "position_m": [6, -0.3, 0]},
    ], STILL, **GAINS)


def swapping_sides():
    """Two followers abreast at 8 m/s, each with its slot on the other's side, and a third behind them."""
    moving = [SPEED_MPS, 0, 0]
    return scene("followers swapping sides", 4.0, [
        {"id": 1, "offset_m": [0, -6, 0], "position_m": [0.3, 6, 0], "velocity_mps": moving},
        {"id": 2, "offset_m": [0, 6, 0], "position_m": [-0.3, -6, 0], "velocity_mps": moving},
        {"id": 3, "offset_m": [-8, 0, 0], "position_m": [-8, 0, 0], "velocity_mps": moving},
    ], CRUISE, **GAINS)


def convoy():
    """Three vehicles in line 5 m apart at 8 m/s; the first is stopped by an obstacle on its path (its
    obstacle row), and the others, whose slots fly on, close up behind it."""
    moving = [SPEED_MPS, 0, 0]
    return scene("convoy behind a slowed leader", 4.0, [
        {"id": k + 1, "offset_m": [-5.0 * k, 0, 0], "position_m": [-5.0 * k, 0, 0], "velocity_mps": moving}
        for k in range(3)
    ], CRUISE, obstacles=[{"name": "block", "center_m": [22, 0, 0], "radius_m": 3.0}], **GAINS)


def obstacle_ahead():
    """One vehicle whose slot flies at 8 m/s through a 3 m obstacle, 0.5 m off its centre."""
    return scene("obstacle ahead", 4.0, [
        {"id": 1, "offset_m": [0, 0, 0], "position_m": [0, 0, 0], "velocity_mps": [SPEED_MPS, 0, 0]},
    ], CRUISE, obstacles=[{"name": "block", "center_m": [15, 0.5, 0], "radius_m": 3.0}], **GAINS)


PAPER_GAIN_X = 3.0
"""lambda_l along x in paper.yaml, 1/s."""
CUT_VEHICLE, NEIGHBOUR_GAP_M, LOITER_RADIUS_M, CUT_START_S = 1, 6.0, 10.0, 1.0


def cut_vehicle_loiters_across():
    """Two vehicles abreast at 10 m/s, the neighbour 6 m to the left; vehicle 1's link is cut both ways
    at 1 s.  One second later it is in HOLD, turning left on a 10 m circle across the neighbour's path,
    while the ground station still sees where it was cut.  The untrusted vehicle's barrier may grow to
    the schema's default 20 m (paper.yaml caps it at 3 m)."""
    speed = 10.0
    moving = [speed, 0, 0]
    return scene("cut vehicle loitering across a neighbour", 5.0, [
        {"id": 1, "offset_m": [0, 0, 0], "position_m": [0, 0, 0], "velocity_mps": moving},
        {"id": 2, "offset_m": [0, NEIGHBOUR_GAP_M, 0], "position_m": [0, NEIGHBOUR_GAP_M, 0], "velocity_mps": moving},
    ], {"kind": "straight", "start_m": [0, 0, 0], "velocity_mps": moving}, **GAINS,
        vehicle_defaults={"cruise_speed_mps": speed, "loiter_radius_m": LOITER_RADIUS_M},
        safety={"stale_grow_max_m": 20.0},
        link_faults={"outages": [{"vehicle": CUT_VEHICLE, "start_s": CUT_START_S, "duration_s": 10.0}]})


PAIR_SCENES = [head_on, swapping_sides, convoy]


def closest_pair(make) -> tuple[float, float]:
    flown = fly_scene(make())
    return float(flown.separation().min()), flown.mission.safety.min_separation_m


# -- vehicle-pair barriers -------------------------------------------------------------------------------
@pytest.mark.parametrize("make", PAIR_SCENES, ids=lambda f: f.__name__)
def test_pair_barriers_keep_every_pair_apart(make):
    closest, minimum = closest_pair(make)
    assert closest >= minimum


@pytest.mark.parametrize("make", PAIR_SCENES, ids=lambda f: f.__name__)
@pytest.mark.usefixtures(without_pair_rows.__name__)
def test_without_pair_barriers_the_same_flight_collides(make):
    closest, minimum = closest_pair(make)
    assert closest < minimum


# -- obstacle rows ----------------------------------------------------------------------------------------
def test_obstacle_rows_keep_the_vehicle_out_of_the_obstacle():
    flown = fly_scene(obstacle_ahead())
    assert flown.clearance().min() >= 0.0
    assert flown.position[-1, 0, 0] > 15.0  # it went round, not stopped short


@pytest.mark.usefixtures(without_obstacle_rows.__name__)
def test_without_obstacle_rows_the_vehicle_enters_the_obstacle():
    assert fly_scene(obstacle_ahead()).clearance().min() < 0.0


# -- rows for untrusted (stale or lost) vehicles ------------------------------------------------------------
def _cut_flight():
    flown = fly_scene(cut_vehicle_loiters_across())
    i = flown.mission.index_of(CUT_VEHICLE)
    hold = [t for t, modes in zip(flown.time, flown.modes) if modes[i] == "HOLD"]
    assert hold and hold[0] <= CUT_START_S + 1.5, "the cut vehicle never went to HOLD"
    # its loiter crosses the line the neighbour was flying on
    assert flown.position[:, i, 1].max() > NEIGHBOUR_GAP_M
    return flown


def test_the_others_keep_clear_of_a_cut_vehicle_loitering_across_their_path():
    flown = _cut_flight()
    assert flown.separation().min() >= flown.mission.safety.min_separation_m


@pytest.mark.usefixtures(without_untrusted_rows.__name__)
def test_trusting_the_cut_vehicle_the_same_flight_collides():
    flown = _cut_flight()
    assert flown.separation().min() < flown.mission.safety.min_separation_m


# -- the robust barrier filter on the input ------------------------------------------------------------------
def weak_leader_convoy():
    """Two vehicles in line 6 m apart, at rest; their slots accelerate at 4 m/s^2, which the first, with 2 N
    of thrust for its 1 kg, cannot follow.  The CBF's pair row asks each vehicle for half of the avoidance
    and the first cannot fly its half; the robust filter knows the thrust limit."""
    return scene("convoy behind a weak leader", 4.0, [
        {"id": 1, "offset_m": [0, 0, 0], "position_m": [0, 0, 0], "limits": {"thrust_max_n": 2.0}},
        {"id": 2, "offset_m": [-6, 0, 0], "position_m": [-6, 0, 0]},
    ], {"kind": "polynomial", "coefficients": [[0, 0, 2], [0, 0, 0], [0, 0, 0]]}, **GAINS)


def head_on_paper_gains():
    """The head-on pair, each 24 m from its slot, with the paper's formation gains (3/s across the track): the
    safe velocity the CBF asks for needs more than the robust filter's 10 g input bound of an idealised vehicle
    to fly."""
    return scene("head-on pair, the paper's gains", 4.0, [
        {"id": 1, "offset_m": [12, 0, 0], "position_m": [-12, 0.3, 0]},
        {"id": 2, "offset_m": [-12, 0, 0], "position_m": [12, -0.3, 0]},
    ], STILL)


def obstacle_ahead_without_brakes():
    """One vehicle at 8 m/s, 2 N of thrust and none reverse for its 1 kg, whose slot flies through a 3 m obstacle
    0.5 m off its centre, with the paper's gains: the CBF asks it to slow down, which it cannot; the robust
    filter turns it with the lift."""
    return scene("obstacle ahead, no brakes", 4.0, [
        {"id": 1, "offset_m": [0, 0, 0], "position_m": [0, 0, 0], "velocity_mps": [SPEED_MPS, 0, 0],
         "limits": {"thrust_max_n": 2.0}},
    ], CRUISE, obstacles=[{"name": "block", "center_m": [15, 0.5, 0], "radius_m": 3.0}])


ROBUST_PAIR_SCENES = [weak_leader_convoy, head_on_paper_gains]
GAVE_WAY = re.compile(r"robust filter (?:relaxed|fallback): infeasible, gave way on (.*)$")


def robust_flight(make):
    return fly_scene(make(), "robust")


def assert_kept_or_reported(flown, kind: str):
    """Where the QP was never relaxed, no barrier value below zero on the true positions; every relaxed step
    is counted in the report and named as an event that gave way on a row of this kind only."""
    summary = run_metrics(flown.record)["summary"]
    gave = [GAVE_WAY.search(e).group(1) for e in flown.record.events if GAVE_WAY.search(e)]
    assert len(gave) == summary["relaxed_steps"]
    if summary["relaxed_steps"] == 0:
        assert summary["min_barrier_m"] >= 0.0
    else:
        assert set(summary["relaxed_by_cause"]) == {kind}
        assert all(w.startswith(f"{kind} ") for w in gave), gave


@pytest.mark.parametrize("make", ROBUST_PAIR_SCENES, ids=lambda f: f.__name__)
def test_robust_pair_barriers_keep_every_pair_apart(make):
    flown = robust_flight(make)
    assert flown.separation().min() >= flown.mission.safety.min_separation_m
    assert_kept_or_reported(flown, "pair")


@pytest.mark.parametrize("make", ROBUST_PAIR_SCENES, ids=lambda f: f.__name__)
@pytest.mark.usefixtures(without_robust_pair_rows.__name__)
def test_without_robust_pair_barriers_the_same_flight_collides(make):
    flown = robust_flight(make)
    assert flown.separation().min() < flown.mission.safety.min_separation_m


def test_robust_obstacle_rows_keep_a_vehicle_without_brakes_out_of_the_obstacle():
    flown = robust_flight(obstacle_ahead_without_brakes)
    assert flown.clearance().min() >= 0.0
    assert flown.position[-1, 0, 0] > 15.0  # it went round
    assert_kept_or_reported(flown, "obstacle")


@pytest.mark.usefixtures(without_robust_obstacle_rows.__name__)
def test_without_robust_obstacle_rows_the_vehicle_without_brakes_enters_the_obstacle():
    assert robust_flight(obstacle_ahead_without_brakes).clearance().min() < 0.0


BACK_SPEED_MPS, BACK_START_M = 4.0, 50.0


def cut_vehicle_flies_back_at_a_stiff_neighbour(direction: str = "uplink"):
    """A neighbour at 8 m/s in its slot, with 2 N of thrust and none reverse for its 1 kg and a load factor
    between -1 and 3, and a vehicle 50 m ahead flying back at it at 4 m/s, 0.3 m off its line, whose link
    is cut from the start (``direction``); the paper's gains.  One second later the cut vehicle is in HOLD,
    on a 200 m loiter at 4 m/s, nearly straight on.  With the uplink cut its telemetry still arrives, so the
    ground station sees it fresh and, once its heartbeat says HOLD (at 2 s), untrusted, a moving obstacle.
    Cut both ways, it is untrusted from 0.22 s (its state too old) and lost at 3.02 s (no heartbeat for
    3 s): a moving obstacle from a state up to 3 s old, its ball growing with that age, while the
    neighbour's own window stays its own.  The CBF asks the neighbour to slow down,
    which it cannot; the robust filter turns it within its load factor.  The cut vehicle's slot is where its
    first command asks for no change of velocity (lambda_l (slot - p) = v - v_ref), so the set-point it holds
    until HOLD flies it straight."""
    slot = BACK_START_M - (SPEED_MPS + BACK_SPEED_MPS) / PAPER_GAIN_X
    return scene("cut vehicle flying back at a stiff neighbour", 5.0, [
        {"id": CUT_VEHICLE, "offset_m": [slot, 0.3, 0], "position_m": [BACK_START_M, 0.3, 0],
         "velocity_mps": [-BACK_SPEED_MPS, 0, 0]},
        {"id": 2, "offset_m": [0, 0, 0], "position_m": [0, 0, 0], "velocity_mps": [SPEED_MPS, 0, 0],
         "limits": {"thrust_max_n": 2.0, "load_factor_min": -1.0, "load_factor_max": 3.0}},
    ], CRUISE, vehicle_defaults={"cruise_speed_mps": BACK_SPEED_MPS, "loiter_radius_m": 200.0},
        link_faults={"outages": [{"vehicle": CUT_VEHICLE, "start_s": 0.0, "duration_s": 10.0,
                                  "direction": direction}]})


CUTS = ["uplink", "both"]


def _flown_back(direction):
    flown = fly_scene(cut_vehicle_flies_back_at_a_stiff_neighbour(direction), "robust")
    i = flown.mission.index_of(CUT_VEHICLE)
    hold = [t for t, modes in zip(flown.time, flown.modes) if modes[i] == "HOLD"]
    assert hold and hold[0] <= 1.5, "the cut vehicle never went to HOLD"
    untrusted = [e for e in flown.record.events if re.search(r"UAV1 untrusted by the safety filter", e)]
    assert untrusted, "the cut vehicle was never untrusted"
    became = float(re.match(r"t=([0-9.]+)s", untrusted[0]).group(1))
    d = np.linalg.norm(flown.position[:, i] - flown.position[:, 1 - i], axis=1)
    assert flown.time[np.argmin(d)] > became + 0.5  # the encounter is the untrusted rows', not the pair rows'
    return flown, float(d.min())


@pytest.mark.parametrize("direction", CUTS)
def test_robust_untrusted_rows_keep_a_stiff_neighbour_clear_of_a_cut_vehicle(direction):
    flown, closest = _flown_back(direction)
    assert closest >= flown.mission.safety.min_separation_m
    assert_kept_or_reported(flown, "untrusted")
    assert run_metrics(flown.record)["summary"]["relaxed_steps"] < len(flown.record.time) / 4


@pytest.mark.usefixtures(without_robust_untrusted_rows.__name__)
@pytest.mark.parametrize("direction", CUTS)
def test_without_robust_untrusted_rows_the_stiff_neighbour_hits_the_cut_vehicle(direction):
    flown, closest = _flown_back(direction)
    assert closest < flown.mission.safety.min_separation_m
