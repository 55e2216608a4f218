"""`gcs check` on missions that parse but cannot be flown: graph, IDO design, start positions, disturbance, ids."""

from __future__ import annotations

import pytest

from .support import (
    DELETE,
    PRINTED_Q,
    PRINTED_W,
    Expect,
    assert_problems,
    line_of,
    mutate,
    paper_data,
    paper_text,
    replace_once,
)

PAPER_EDGES = [[2, 1], [3, 1], [1, 2], [4, 2], [1, 3], [4, 3], [2, 4], [3, 4]]


def edges_without_into(*followers):
    return [e for e in PAPER_EDGES if e[1] not in followers]


# -- spanning tree (Assumption 2) ---------------------------------------------------------------
def test_follower_with_no_incoming_edge_is_named(write, gcs_check):
    path = write(mutate(paper_data(), {"formation.edges": edges_without_into(4)}))
    result = gcs_check(path)
    assert_problems(result, path, [Expect("formation.edges", ["spanning tree", "UAV4"])])
    for other in ("UAV1", "UAV2", "UAV3"):
        assert other not in result.err


def test_every_unreachable_follower_is_named(write, gcs_check):
    path = write(mutate(paper_data(), {"formation.edges": edges_without_into(3, 4)}))
    result = gcs_check(path)
    assert_problems(result, path, [Expect("formation.edges", ["spanning tree", "UAV3", "UAV4"])])
    assert "UAV1" not in result.err and "UAV2" not in result.err


def test_unreachable_follower_named_by_its_own_name(write, gcs_check):
    path = write(mutate(paper_data(), {"formation.edges": edges_without_into(2), "vehicles[1].name": "Bravo"}))
    assert_problems(gcs_check(path), path, [Expect("formation.edges", ["spanning tree", "Bravo"])])


def test_unnamed_unreachable_follower_is_called_uav_and_its_id(write, gcs_check):
    path = write(mutate(paper_data(), {"formation.edges": edges_without_into(4), "vehicles[3].name": DELETE}))
    assert_problems(gcs_check(path), path, [Expect("formation.edges", ["spanning tree", "UAV4"])])


def test_edges_are_from_then_to(write, gcs_check):
    """[from, to]: 'to' uses the state of 'from'.  A star out of the pinned UAV1 reaches everyone."""
    star = write(mutate(paper_data(), {"formation.edges": [[1, 2], [1, 3], [1, 4]]}), name="star.yaml")
    result = gcs_check(star)
    assert result.code == 0, result.err
    reversed_star = write(mutate(paper_data(), {"formation.edges": [[2, 1], [3, 1], [4, 1]]}), name="reversed.yaml")
    assert_problems(gcs_check(reversed_star), reversed_star,
                    [Expect("formation.edges", ["spanning tree", "UAV2", "UAV3", "UAV4"])])


def test_reachability_follows_the_pinned_follower(write, gcs_check):
    """Pinned UAV4 talks to UAV1 only; UAV2 and UAV3 talk but nobody talks to them."""
    path = write(mutate(paper_data(), {"formation.edges": [[2, 1], [3, 1], [4, 1]], "formation.pinned": [4]}))
    result = gcs_check(path)
    assert_problems(result, path, [Expect("formation.edges", ["spanning tree", "UAV2", "UAV3"])])
    assert "UAV1" not in result.err and "UAV4" not in result.err


# -- IDO design -----------------------------------------------------------------------------------
@pytest.mark.parametrize("q", list(PRINTED_Q))
def test_printed_ido_design_is_rejected(write, gcs_check, q):
    path = write(mutate(paper_data(), {"observer.ido": {"W": PRINTED_W, "Q": PRINTED_Q[q]}}))
    assert_problems(gcs_check(path), path, [Expect("observer.ido", ["not Metzler"])])


def test_singular_W_is_rejected(write, gcs_check):
    path = write(mutate(paper_data(), {"observer.ido.W": [[1, 0, 0], [0, 1, 0], [1, 0, 0]]}))
    assert_problems(gcs_check(path), path, [Expect("observer.ido", ["W must be an invertible"])])


def test_Q_with_complex_closed_loop_and_no_W_is_rejected(write, gcs_check):
    path = write(mutate(paper_data(), {"observer.ido.Q": PRINTED_Q["Q2"]}))
    assert_problems(gcs_check(path), path, [Expect("observer.ido", ["complex"])])


def test_graph_and_ido_problems_are_both_reported(write, gcs_check):
    path = write(mutate(paper_data(), {"formation.edges": edges_without_into(4),
                                       "observer.ido": {"W": PRINTED_W, "Q": PRINTED_Q["Q3"]}}))
    assert_problems(gcs_check(path), path, [Expect("formation.edges", ["UAV4"]), Expect("observer.ido", ["not Metzler"])])


# -- start inside an obstacle's safety radius ----------------------------------------------------------
# Obstacle1 of Table 2: centre (30, 50, 41), radius 7; paper.yaml's safety.margin_m is 1.
@pytest.mark.parametrize("position, distance", [([30, 50, 35], "6.00"), ([30, 50, 33.5], "7.50")],
                         ids=["inside-radius", "inside-margin"])
def test_vehicle_starting_inside_an_obstacle_safety_radius(write, gcs_check, position, distance):
    text = replace_once(paper_text(), "position_m: [-2.0, 4.0, 4.0]", f"position_m: {position}")
    path = write(text=text)
    assert_problems(gcs_check(path), path, [Expect(
        "vehicles[0].position_m", ["UAV1", "obstacles[0]", f"{distance} m", "8.00 m"], line_of(text, "UAV1"))])


def test_vehicle_starting_just_outside_the_safety_radius_is_accepted(write, gcs_check):
    path = write(mutate(paper_data(), {"vehicles[0].position_m": [30, 50, 32.5]}))  # 8.5 m > 7 + 1
    result = gcs_check(path)
    assert result.code == 0, result.err


def test_safety_margin_counts_in_the_start_check(write, gcs_check):
    path = write(mutate(paper_data(), {"vehicles[0].position_m": [30, 50, 33.5], "safety.margin_m": 0}))  # 7.5 > 7
    assert gcs_check(path).code == 0


def test_each_vehicle_inside_an_obstacle_is_reported(write, gcs_check):
    path = write(mutate(paper_data(), {"vehicles[1].position_m": [45, 30, 35], "vehicles[3].position_m": [80, 83, 81]}))
    assert_problems(gcs_check(path), path, [
        Expect("vehicles[1].position_m", ["UAV2", "obstacles[1]"]),
        Expect("vehicles[3].position_m", ["UAV4", "obstacles[4]"]),
    ])


# -- disturbance ----------------------------------------------------------------------------------------
@pytest.mark.parametrize("changes, key, fragments", [
    ({"disturbance.input.amplitude": [3.0]}, "disturbance.input.amplitude", ["3", "beyond input_bound 2"]),
    ({"disturbance.input": {"kind": "constant", "value": [-2.5]}}, "disturbance.input.value",
     ["-2.5", "beyond input_bound 2"]),
    ({"disturbance.initial_state": [5, 0, 0]}, "disturbance.initial_state", ["outside", "initial_state_bound"]),
    ({"vehicles[2].disturbance_initial_state": [0, 0, -1.5]}, "vehicles[2].disturbance_initial_state",
     ["outside", "initial_state_bound"]),
    ({"disturbance.initial_state_bound.lower": [-1, 2, -1]}, "disturbance.initial_state_bound.lower",
     ["entries [1] exceed"]),
    ({"disturbance.B": [[0], [2]]}, "disturbance.B", ["must have 3 rows", "got 2 rows"]),
    ({"disturbance.B": [[0], [2, 1], [0]]}, "disturbance.B", ["must have 3 rows", "of equal"]),
    ({"disturbance.A": [[0, 1], [-1, 0]]}, "disturbance.B", ["must have 2 rows"]),
    ({"disturbance.A": [[0, 1, 0], [-1, 0, 0]]}, "disturbance.A", ["must be a non-empty square"]),
    ({"disturbance.C": [[1, 0, 0], [0, 1, 0]]}, "disturbance.C", ["must be 3 rows of 3", "got 2 rows"]),
    ({"disturbance.input_bound": [2.0, 2.0]}, "disturbance.input_bound", ["must have 1 entries", "got 2"]),
    ({"disturbance.initial_state": [0.5, -0.5]}, "disturbance.initial_state", ["must have 3 entries", "got 2"]),
    ({"vehicles[0].disturbance_initial_state": [0.5]}, "vehicles[0].disturbance_initial_state", ["3 entries"]),
    ({"observer.ido.Q": [[10, 3], [1, 10], [0, 1]]}, "observer.ido.Q", ["3 rows of 3"]),
    ({"observer.ido.W": [[1, 0], [0, 1]]}, "observer.ido.W", ["3 x 3"]),
], ids=["amplitude", "constant", "delta0", "vehicle-delta0", "bound-order", "B-rows", "B-ragged", "A-2x2-B-3",
        "A-not-square", "C-shape", "input-bound-size", "delta0-size", "vehicle-delta0-size", "Q-shape", "W-shape"])
def test_disturbance_and_observer_problem(write, gcs_check, changes, key, fragments):
    path = write(mutate(paper_data(), changes))
    assert_problems(gcs_check(path), path, [Expect(key, fragments)])


def test_delta0_line_number(write, gcs_check):
    text = replace_once(paper_text(), "initial_state: [0.5, -0.5, 0.3]", "initial_state: [0.5, -0.5, 3.0]")
    path = write(text=text)
    assert_problems(gcs_check(path), path, [
        Expect("disturbance.initial_state", ["outside"], line_of(text, "initial_state: [0.5, -0.5, 3.0]"))])


# -- vehicle ids ----------------------------------------------------------------------------------------
@pytest.mark.parametrize("changes, key, fragments", [
    ({"formation.edges": PAPER_EDGES + [[9, 4]]}, "formation.edges[8]", ["from vehicle 9 is not in vehicles"]),
    ({"formation.edges": PAPER_EDGES + [[4, 9]]}, "formation.edges[8]", ["to vehicle 9 is not in vehicles"]),
    ({"formation.edges": PAPER_EDGES + [[2, 2]]}, "formation.edges[8]", ["self-loop on vehicle 2"]),
    ({"formation.pinned": [7]}, "formation.pinned[0]", ["vehicle 7 is not in vehicles"]),
    ({"metrics.trapped_vehicle": 9}, "metrics.trapped_vehicle", ["vehicle 9 is not in vehicles"]),
    ({"vehicles[3].id": 3}, "vehicles", ["unique", "[3]"]),
], ids=["edge-from", "edge-to", "self-loop", "pinned", "trapped", "duplicate-id"])
def test_vehicle_id_problem(write, gcs_check, changes, key, fragments):
    path = write(mutate(paper_data(), changes))
    assert_problems(gcs_check(path), path, [Expect(key, fragments)])


def test_edge_to_a_missing_vehicle_line_number(write, gcs_check):
    text = replace_once(paper_text(), "[2, 4], [3, 4]]", "[2, 4], [3, 5]]")
    path = write(text=text)
    assert_problems(gcs_check(path), path, [
        Expect("formation.edges[7]", ["to vehicle 5 is not in vehicles"], line_of(text, "  edges:"))])


def test_renumbered_vehicle_leaves_every_edge_to_it_reported(write, gcs_check):
    path = write(mutate(paper_data(), {"vehicles[3].id": 40}))
    # edges [4, 2], [4, 3], [2, 4], [3, 4] are items 3, 5, 6, 7
    assert_problems(gcs_check(path), path, [
        Expect("formation.edges[3]", ["from vehicle 4"]), Expect("formation.edges[5]", ["from vehicle 4"]),
        Expect("formation.edges[6]", ["to vehicle 4"]), Expect("formation.edges[7]", ["to vehicle 4"]),
    ])


# -- start on top of each other ---------------------------------------------------------------------------------
# paper.yaml: UAV1 starts at (-2, 4, 4); safety.min_separation_m is 2.
@pytest.mark.parametrize("offset, gap", [([0, 0, 0], "0.00"), ([0, 1.5, 0], "1.50")], ids=["same-point", "1.5-m"])
def test_vehicles_starting_closer_than_the_separation_are_rejected(write, gcs_check, offset, gap):
    start = [a + b for a, b in zip([-2.0, 4.0, 4.0], offset)]
    text = replace_once(paper_text(), "position_m: [-2.0, 2.0, -3.5]", f"position_m: {start}")
    path = write(text=text)
    assert_problems(gcs_check(path), path, [Expect(
        "vehicles[2].position_m", [f"UAV3 starts {gap} m from UAV1 (vehicles[0])", "safety.min_separation_m 2.00 m"],
        line_of(text, "UAV3"))])


def test_each_close_pair_is_reported_once_on_the_later_vehicle(write, gcs_check):
    path = write(mutate(paper_data(), {f"vehicles[{k}].position_m": [0, 0, 10] for k in range(3)}))
    assert_problems(gcs_check(path), path, [
        Expect("vehicles[1].position_m", ["UAV2 starts 0.00 m from UAV1"]),
        Expect("vehicles[2].position_m", ["UAV3 starts 0.00 m from UAV1"]),
        Expect("vehicles[2].position_m", ["UAV3 starts 0.00 m from UAV2"]),
    ])


def test_vehicles_starting_inside_their_pair_barrier_are_rejected(write, gcs_check):
    """Outside the separation (2 m) but inside the pair barrier (2 + 1 m margin): crossed before the first step."""
    path = write(mutate(paper_data(), {"vehicles[2].position_m": [-2.0, 6.5, 4.0]}))  # 2.5 m from UAV1
    assert_problems(gcs_check(path), path, [Expect(
        "vehicles[2].position_m", ["UAV3 starts 2.50 m from UAV1 (vehicles[0])", "inside their pair barrier 3.00 m"])])


def test_vehicles_just_outside_the_pair_barrier_are_accepted(write, gcs_check):
    path = write(mutate(paper_data(), {"vehicles[2].position_m": [-2.0, 7.5, 4.0]}))  # 3.5 m from UAV1
    result = gcs_check(path)
    assert result.code == 0, result.err
