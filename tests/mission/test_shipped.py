"""The shipped missions pass `gcs check`, and paper.yaml holds the values the paper prints."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gcs.flight import assemble
from mission import Mission, load_mission

from .support import MISSION_DIR, PAPER, SHIPPED


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_mission_passes_gcs_check(gcs_check, name):
    path = MISSION_DIR / name
    result = gcs_check(path)
    assert result.code == 0, result.err
    assert all(": warning: " in line for line in result.err_lines), result.err  # slots inside barriers only
    assert f"{path}: ok" in result.out
    assert "Traceback" not in result.out


def test_check_of_all_shipped_missions_at_once_reports_each(gcs_check):
    paths = [MISSION_DIR / name for name in SHIPPED]
    result = gcs_check(*paths)
    assert result.code == 0, result.err
    lines = result.out.splitlines()
    assert len(lines) == len(paths)
    for path, line in zip(paths, lines):
        assert line.startswith(f"{path}: ok")


def test_ok_line_summarises_the_paper_mission(gcs_check):
    result = gcs_check(PAPER)
    # each follower's slot passes through an obstacle's barrier on the way (Table 2): one warning each, and
    # UAV2's through two
    assert result.out.strip() == f"{PAPER}: ok (4 followers, 5 obstacles, 31.6 s at 50 Hz); 5 warnings"


@pytest.fixture(scope="module")
def paper() -> Mission:
    return load_mission(PAPER)


def test_load_mission_returns_a_mission(paper):
    assert isinstance(paper, Mission)
    assert paper.name == "paper"


def test_paper_gains(paper):
    assert paper.formation.position_gain == [3, 3, 8]  # lambda_l
    assert paper.formation.velocity_gain == [5, 5, 7]  # lambda_zeta


def test_paper_obstacles_are_table_2(paper):
    table2 = [
        ("Obstacle1", [30, 50, 41], 7),
        ("Obstacle2", [45, 30, 35], 9),
        ("Obstacle3", [50, 60, 45], 8),
        ("Obstacle4", [70, 55, 75], 12),
        ("Obstacle5", [80, 83, 85], 5),
    ]
    assert [(o.name, o.center_m, o.radius_m) for o in paper.obstacles] == table2


def test_paper_offsets_are_table_1(paper):
    assert [v.id for v in paper.vehicles] == [1, 2, 3, 4]
    assert [v.label for v in paper.vehicles] == ["UAV1", "UAV2", "UAV3", "UAV4"]
    assert [v.offset_m for v in paper.vehicles] == [[0, 3, 5], [0, -3, 5], [0, 3, -5], [0, -3, -5]]


def test_paper_graph_is_the_printed_one(paper):
    # A_r: 1<->2, 1<->3, 2<->4, 3<->4; S = diag(1, 0, 0, 0)
    undirected = {frozenset(e) for e in paper.formation.edges}
    assert undirected == {frozenset(p) for p in [(1, 2), (1, 3), (2, 4), (3, 4)]}
    assert len(paper.formation.edges) == 8  # both directions of each
    assert paper.formation.pinned == [1]
    g = assemble.graph(paper)
    expected = np.array([[0, 1, 1, 0], [1, 0, 0, 1], [1, 0, 0, 1], [0, 1, 1, 0]], float)
    np.testing.assert_array_equal(g.adjacency.toarray(), expected)
    np.testing.assert_array_equal(g.pinning, [1, 0, 0, 0])


def test_paper_exosystem_is_the_printed_one(paper):
    d = paper.disturbance
    assert d.A == [[0, 1, 0], [-1, 0, 0], [0, -1, 0]]
    assert d.B == [[0], [2], [0]]
    assert d.C == [[1, 0, 0], [0, 1, 0], [0, 0, 1]]
    assert d.input_bound == [2.0]  # w* = 2
    # w = sin(0.5 pi t): amplitude 1 at 0.25 Hz
    assert d.input.kind == "sine"
    assert d.input.amplitude == [1.0]
    assert 2 * math.pi * d.input.frequency_hz == pytest.approx(0.5 * math.pi)


def test_paper_reference_is_0_1_t_squared(paper):
    ref = paper.leader.reference
    assert ref.kind == "polynomial"
    assert ref.coefficients == [[0, 0, 0.1]] * 3
    sample = assemble.reference(paper)(10.0)
    np.testing.assert_allclose(sample.position, [10.0, 10.0, 10.0])  # 0.1 * 10^2
    np.testing.assert_allclose(sample.velocity, [2.0, 2.0, 2.0])  # 0.2 t
    np.testing.assert_allclose(sample.acceleration, [0.2, 0.2, 0.2])


def test_paper_uses_the_idealised_model(paper):
    assert paper.vehicle_defaults.limits is None
    assert all(paper.limits(v) is None for v in paper.vehicles)
    assert all(paper.mass(v) == 1.0 for v in paper.vehicles)


def test_initial_heading_points_along_the_first_leg(mission_dir):
    """At-rest aircraft on both sides of the link point along the leader's first leg."""
    import math

    from mission import load_mission

    paper = load_mission(mission_dir / "paper.yaml").leader  # 0.1 t^2 on every axis: the (1, 1, 1) diagonal
    assert paper.initial_heading() == pytest.approx((math.pi / 4, math.atan2(1, math.sqrt(2))))
    trap = load_mission(mission_dir / "apf-trap.yaml").leader  # rest to rest along +x
    assert trap.initial_heading() == pytest.approx((0.0, 0.0))
    cruise = load_mission(mission_dir / "cruise.yaml").leader  # straight along (4, 4, 0.4)
    assert cruise.initial_heading() == pytest.approx((math.pi / 4, math.atan2(0.4, math.hypot(4, 4))), abs=1e-4)
