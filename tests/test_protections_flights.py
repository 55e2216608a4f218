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
from pathlib import Path

import numpy as np
import pytest

from gcs.results.metrics import run_metrics
from tests import protections
from tests.protections import (
    without_obstacle_rows,
    without_pair_rows,
    without_robust_obstacle_rows,
    without_robust_pair_rows,
    without_robust_untrusted_rows,
    without_untrusted_rows,
)
from tests.scenes import Flown, fly_scene, scene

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
_FLOWN: dict[tuple, Flown] = {}


def flight(make, safety: str = "cbf", *args) -> Flown:
    """``fly_scene(make(*args), safety)``, flown once per scene, configuration and set of protections switched
    off (``protections.OFF``): lockstep flights are deterministic, so the figures of docs/protections.md
    (:func:`test_the_figures_of_docs_protections_are_the_flights`) reuse the flights the tests fly."""
    key = (make.__qualname__, args, safety, protections.OFF)
    if key not in _FLOWN:
        _FLOWN[key] = fly_scene(make(*args), safety)
    return _FLOWN[key]


def closest_pair(make) -> tuple[float, float]:
    flown = flight(make)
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
    flown = flight(obstacle_ahead)
    assert flown.clearance().min() >= 0.0
    assert flown.position[-1, 0, 0] > 15.0  # it went round, not stopped short


@pytest.mark.usefixtures(without_obstacle_rows.__name__)
def test_without_obstacle_rows_the_vehicle_enters_the_obstacle():
    assert flight(obstacle_ahead).clearance().min() < 0.0


# -- rows for untrusted (stale or lost) vehicles ------------------------------------------------------------
def _cut_flight():
    flown = flight(cut_vehicle_loiters_across)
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
    return flight(make, "robust")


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
    flown = flight(cut_vehicle_flies_back_at_a_stiff_neighbour, "robust", direction)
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


# -- the figures of docs/protections.md --------------------------------------------------------------------------
PAGE = Path(__file__).resolve().parent.parent / "docs" / "protections.md"


def cut_vehicle_loiters_across_with_the_paper_cap():
    """:func:`cut_vehicle_loiters_across` with paper.yaml's 3 m cap on the untrusted vehicle's barrier growth."""
    mission = cut_vehicle_loiters_across()
    return mission.model_copy(update={"safety": mission.safety.model_copy(update={"stale_grow_max_m": 3.0})})


def flown_without(make, safety="cbf", off=(), *args) -> Flown:
    """:func:`flight` with the protections of the fixtures ``off`` switched off while it flies."""
    with pytest.MonkeyPatch.context() as patch:
        protections.switch_off(patch, *off)
        return flight(make, safety, *args)


def _m(x: float) -> str:
    return f"{x:.2f}"


def _closest(flown) -> str:
    return _m(flown.separation().min())


def _clearance(flown) -> str:
    return _m(flown.clearance().min())


def _summary(flown) -> dict:
    return run_metrics(flown.record)["summary"]


def _barrier(flown) -> str:
    return _m(_summary(flown)["min_barrier_m"])


def _closest_at(flown) -> str:
    return f"{_closest(flown)} m at {flown.time[np.argmin(flown.separation())]:.2f} s"


def _relaxed_span(flown) -> str:
    times = [re.match(r"t=([0-9.]+)s", e).group(1) for e in flown.record.events if GAVE_WAY.search(e)]
    return f"{times[0]}-{times[-1]} s"


def _event_time(flown, pattern: str) -> str:
    return next(re.match(r"t=([0-9.]+)s", e).group(1) for e in flown.record.events if re.search(pattern, e))


def page_figures() -> list[str]:
    """Each measured figure of docs/protections.md in the words around it there, from the scenes' flights (those
    the tests above fly come from :func:`flight`'s cache)."""
    robust, pair, rpair = "robust", ["without_pair_rows"], ["without_robust_pair_rows"]
    out = [
        "(head-on {} m with them, {} m without; obstacle ahead clearance {} m with them, {} m without".format(
            _closest(flight(head_on, robust)), _closest(flown_without(head_on, robust, rpair)),
            _clearance(flight(obstacle_ahead, robust)),
            _clearance(flown_without(obstacle_ahead, robust, ["without_robust_obstacle_rows"]))),
        f"fly at each other to swap places; closest pair {_closest(flight(head_on))} m",
        f"`::test_without_pair_barriers_the_same_flight_collides[head_on]` with `without_pair_rows`: "
        f"{_closest(flown_without(head_on, 'cbf', pair))} m",
        f"a third behind; {_closest(flight(swapping_sides))} m",
        f"`::test_without_pair_barriers_the_same_flight_collides[swapping_sides]`: "
        f"{_closest(flown_without(swapping_sides, 'cbf', pair))} m",
        f"close up behind it; {_closest(flight(convoy))} m",
        f"`::test_without_pair_barriers_the_same_flight_collides[convoy]`: {_closest(flown_without(convoy, 'cbf', pair))} m",
        f"it goes round, clearance {_clearance(flight(obstacle_ahead))} m",
        f"with `without_obstacle_rows`: clearance "
        f"{_clearance(flown_without(obstacle_ahead, 'cbf', ['without_obstacle_rows']))} m (inside)",
        f"across its neighbour's path; closest pair {_closest(flight(cut_vehicle_loiters_across))} m",
        f"kept at its last reported state): "
        f"{_closest(flown_without(cut_vehicle_loiters_across, 'cbf', ['without_untrusted_rows']))} m",
    ]
    for make in ROBUST_PAIR_SCENES:
        flown = flight(make, robust)
        relaxed = _summary(flown)["relaxed_steps"]
        out += [f"closest pair {_closest(flown)} m, smallest barrier value {_barrier(flown)} m, "
                + ("no relaxed step" if relaxed == 0 else f"{relaxed} relaxed steps")
                + f". The `cbf` configuration on the same flight: {_closest(flight(make))} m",
                f"`::test_without_robust_pair_barriers_the_same_flight_collides[{make.__name__}]` with "
                f"`without_robust_pair_rows`: {_closest(flown_without(make, robust, rpair))} m (the `cbf` "
                f"configuration without its pair rows: {_closest(flown_without(make, 'cbf', pair))} m)"]
    asked = np.linalg.norm(flight(head_on_paper_gains).record.requested_input, axis=2).max()
    out.append(f"in the `cbf` configuration the CBF's safe velocity asks for up to {asked:.0f} g")
    brakeless = flight(obstacle_ahead_without_brakes, robust)
    causes = _summary(brakeless)["relaxed_by_cause"]
    out += [f"it goes round, clearance {_clearance(brakeless)} m; on {_summary(brakeless)['relaxed_steps']} steps the "
            f"QP is infeasible, each an event naming the obstacle (`obstacle: {causes.get('obstacle', 0)}`)",
            f"(smallest barrier value {_barrier(brakeless)} m, as the report says). The `cbf` configuration: clearance "
            f"{_clearance(flight(obstacle_ahead_without_brakes))} m",
            f"`without_robust_obstacle_rows`: clearance "
            f"{_clearance(flown_without(obstacle_ahead_without_brakes, robust, ['without_robust_obstacle_rows']))} m "
            f"(inside; the `cbf` configuration without its obstacle rows: "
            f"{_clearance(flown_without(obstacle_ahead_without_brakes, 'cbf', ['without_obstacle_rows']))} m)"]
    stiff = cut_vehicle_flies_back_at_a_stiff_neighbour
    up, both = flight(stiff, robust, "uplink"), flight(stiff, robust, "both")
    off_up = flown_without(stiff, robust, ["without_robust_untrusted_rows"], "uplink")
    off_both = flown_without(stiff, robust, ["without_robust_untrusted_rows"], "both")
    trusted = flown_without(stiff, robust, ["without_untrusted_rows"], "uplink")
    summary = _summary(trusted)
    out += [f"Closest pair {_closest_at(up)}, smallest barrier value {_barrier(up)} m on the true positions, "
            f"{_summary(up)['relaxed_steps']} of {len(up.record.time)} steps relaxed ({_relaxed_span(up)}), each an "
            f"event that gave way on the untrusted row (`untrusted: {_summary(up)['relaxed_by_cause'].get('untrusted', 0)}`). "
            f"The `cbf` configuration: {_closest(flight(stiff, 'cbf', 'uplink'))} m",
            f"the cut vehicle is untrusted from {_event_time(both, 'UAV1 untrusted')} s, its state ever older, and "
            f"lost at {_event_time(both, 'UAV1 lost')} s",
            f"closest pair {_closest_at(both)}, smallest barrier value {_barrier(both)} m, "
            f"{_summary(both)['relaxed_steps']} steps relaxed (`untrusted`)",
            f"(the CBF's rows for untrusted vehicles stay): {_closest_at(off_up)}; cut both ways {_closest_at(off_both)}",
            f"a vehicle that flies none of it): {_closest(trusted)} m, {summary['relaxed_steps']} relaxed steps (`pair`"
            + (f", and {failed} where even the relaxed problem failed)" if (failed := summary['relaxed_by_cause'].get(
                'solver', 0)) else ")"),
            f"the head-on pair comes to {_closest(flight(head_on_paper_gains))} m with the pair rows on "
            f"({_closest(flown_without(head_on_paper_gains, 'cbf', pair))} m without)",
            f"the vehicle behind comes to {_closest(flight(weak_leader_convoy))} m with the pair rows on "
            f"({_closest(flown_without(weak_leader_convoy, 'cbf', pair))} m without)",
            f"3 m cap the same flight comes to {_closest(flight(cut_vehicle_loiters_across_with_the_paper_cap))} m"]
    return out


def test_the_figures_of_docs_protections_are_the_flights():
    """Every distance, barrier value and count docs/protections.md gives for a flight scene is what the scene flies
    now: a change that moves a figure fails here until the page says the new one."""
    page = " ".join(PAGE.read_text(encoding="utf-8").split())
    stale = [figure for figure in page_figures() if figure not in page]
    assert stale == [], "docs/protections.md does not say (re-measured):\n" + "\n".join(stale)
