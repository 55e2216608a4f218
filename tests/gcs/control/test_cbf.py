"""Tests of gcs.control.cbf: the fleet CBF-QP (41) with the class-K term and pair barriers.

The reference solution comes from an exact active-set enumeration of the KKT
conditions of ``min |s - s_d|^2 s.t. A s >= l``, with the rows built here
from the formulas in the module docstring.
"""

import itertools

import numpy as np
import pytest

from gcs.control import cbf
from gcs.control.cbf import CBFConfig, CBFSafetyFilter


def build_rows(position, centers, radii, config, culled=False):
    """Rows (A, l) of the QP, one per (vehicle, obstacle) and one per vehicle pair.

    With ``culled`` only rows near their barrier are kept: within ``activation_range_m`` of an
    obstacle's barrier surface, within ``pair_activation_range_m`` of the pair barrier.
    """
    n = len(position)
    rows, lower = [], []
    d_o = radii + config.margin_m
    d_s = config.min_separation_m + config.margin_m
    alpha = config.class_k_gain
    for i in range(n):
        for o in range(len(centers)):
            diff = position[i] - centers[o]
            if culled and np.linalg.norm(diff) - d_o[o] > config.activation_range_m:
                continue
            row = np.zeros(3 * n)
            row[3 * i:3 * i + 3] = 2 * diff
            rows.append(row)
            lower.append(-alpha * (diff @ diff - d_o[o] ** 2))
    for i in range(n):
        for j in range(i + 1, n):
            diff = position[i] - position[j]
            if culled and np.linalg.norm(diff) > d_s + config.pair_activation_range_m:
                continue
            row = np.zeros(3 * n)
            row[3 * i:3 * i + 3] = 2 * diff
            row[3 * j:3 * j + 3] = -2 * diff
            rows.append(row)
            lower.append(-alpha * (diff @ diff - d_s**2))
    return np.array(rows).reshape(-1, 3 * n), np.array(lower)


def exact_qp(a, lower, nominal):
    """Exact solution of min |s - s_d|^2 s.t. a s >= lower by enumerating active sets.

    Returns (s, active set).  The QP is strictly convex, so the first KKT point found is the solution.
    """
    s_d = nominal.ravel()
    k, dim = a.shape
    for size in range(0, min(k, dim) + 1):
        for active in itertools.combinations(range(k), size):
            idx = list(active)
            s = s_d.copy()
            lam = np.zeros(0)
            if idx:
                a_s = a[idx]
                gram = a_s @ a_s.T
                if np.linalg.matrix_rank(gram) < size:
                    continue
                lam = np.linalg.solve(gram, lower[idx] - a_s @ s_d)
                s = s_d + a_s.T @ lam
            if np.all(lam >= -1e-10) and np.all(a @ s >= lower - 1e-9 * np.maximum(1.0, np.abs(lower))):
                return s.reshape(-1, 3), set(idx)
    raise AssertionError("no KKT point found")


def random_scene(rng, n, m):
    """Vehicles outside every barrier with nominal velocities aimed at obstacles and at each other."""
    centers = rng.uniform(-15, 15, (m, 3))
    radii = rng.uniform(1.0, 4.0, m)
    config = CBFConfig(class_k_gain=float(rng.uniform(0.5, 3.0)), margin_m=1.0, min_separation_m=2.0,
                       activation_range_m=1e4, pair_activation_range_m=1e4)
    position = []
    while len(position) < n:
        p = rng.uniform(-22, 22, 3)
        gap_o = np.linalg.norm(p - centers, axis=1) - radii - config.margin_m
        gap_v = [np.linalg.norm(p - q) - 3.0 for q in position]
        if gap_o.min() > 0.3 and (not gap_v or min(gap_v) > 0.3) and gap_o.min() < 6.0:
            position.append(p)
    position = np.array(position)
    nominal = np.empty((n, 3))
    for i in range(n):
        target = centers[rng.integers(m)] if rng.random() < 0.7 else position[(i + 1) % n]
        direction = target - position[i]
        nominal[i] = rng.uniform(5.0, 30.0) * direction / np.linalg.norm(direction) + rng.normal(size=3)
    return centers, radii, config, position, nominal


class TestExactSolution:
    def test_random_small_scenes_match_kkt_enumeration(self):
        """2-3 vehicles, 2-3 obstacles, every row present: the filter equals the exact QP solution."""
        rng = np.random.default_rng(41)
        active_total = 0
        for _ in range(30):
            n, m = int(rng.integers(2, 4)), int(rng.integers(2, 4))
            centers, radii, config, position, nominal = random_scene(rng, n, m)
            a, lower = build_rows(position, centers, radii, config)
            expected, active = exact_qp(a, lower, nominal)
            active_total += len(active)
            res = CBFSafetyFilter(centers, radii, config).filter(position, nominal)
            assert res.status == "solved"
            assert res.rows == n * m + n * (n - 1) // 2
            scale = max(1.0, np.abs(nominal).max())
            np.testing.assert_allclose(res.velocity, expected, atol=1e-4 * scale)
            touching = np.zeros(n, int)
            for r in active:
                touching[np.flatnonzero(a[r].reshape(n, 3).any(axis=1))] += 1
            np.testing.assert_array_equal(res.active, touching)
        assert active_total >= 20  # the scenes really exercise the constraints

    def test_nominal_already_safe_is_unchanged(self):
        """A nominal velocity that satisfies every row comes back unchanged, with no active rows."""
        centers, radii = np.array([[0.0, 0.0, 0.0]]), np.array([3.0])
        config = CBFConfig(activation_range_m=50.0, pair_activation_range_m=50.0)
        position = np.array([[10.0, 0.0, 0.0], [-10.0, 0.0, 0.0]])
        nominal = np.array([[1.0, 0.0, 0.0], [-1.0, 0.5, 0.0]])  # flying away
        res = CBFSafetyFilter(centers, radii, config).filter(position, nominal)
        assert res.status == "solved"
        np.testing.assert_allclose(res.velocity, nominal, atol=1e-5)
        np.testing.assert_array_equal(res.active, [0, 0])

    @pytest.mark.parametrize("alpha", [0.5, 2.0])
    def test_approach_allowed_at_class_k_rate(self, alpha):
        """Head-on at an obstacle, the closing speed becomes alpha h / (2 d), not zero as the printed (41) gives."""
        config = CBFConfig(class_k_gain=alpha, margin_m=1.0, activation_range_m=50.0)
        dist, d_o = 12.0, 5.0
        position = np.array([[dist, 0.0, 0.0]])
        nominal = np.array([[-20.0, 3.0, -1.0]])
        res = CBFSafetyFilter(np.zeros((1, 3)), np.array([4.0]), config).filter(position, nominal)
        closing = alpha * (dist**2 - d_o**2) / (2 * dist)
        np.testing.assert_allclose(res.velocity, [[-closing, 3.0, -1.0]], atol=1e-5)
        assert closing > 1.0

    def test_head_on_pair_is_slowed_symmetrically(self):
        """Two vehicles flying head-on share the pair barrier: each closing speed becomes alpha h / (4 d)."""
        config = CBFConfig(class_k_gain=2.0, margin_m=1.0, min_separation_m=2.0, activation_range_m=100.0,
                           pair_activation_range_m=100.0)
        position = np.array([[-5.0, 0.0, 0.0], [5.0, 0.0, 0.0]])
        nominal = np.array([[10.0, 0.0, 0.0], [-10.0, 0.0, 0.0]])
        res = CBFSafetyFilter(np.zeros((0, 3)), np.zeros(0), config).filter(position, nominal)
        dist, d_s = 10.0, 3.0
        # Row: 2 (l_0 - l_1) . (s_0 - s_1) >= -alpha (d^2 - D^2) with s_0 = -s_1 = (c, 0, 0).
        closing = config.class_k_gain * (dist**2 - d_s**2) / (4 * dist)
        np.testing.assert_allclose(res.velocity, [[closing, 0, 0], [-closing, 0, 0]], atol=1e-5)
        np.testing.assert_array_equal(res.active, [1, 1])


class TestCulling:
    def test_far_obstacles_are_left_out(self):
        """Only obstacles within activation_range of their barrier make rows; the result uses only those."""
        rng = np.random.default_rng(5)
        centers = np.array([[0.0, 0, 0], [1000.0, 0, 0], [0, 5000.0, 0], [12.0, 3.0, 0.0]])
        radii = np.array([3.0, 50.0, 4.0, 2.0])
        config = CBFConfig(class_k_gain=1.0, activation_range_m=20.0, pair_activation_range_m=20.0)
        position = np.array([[8.0, -6.0, 1.0], [-9.0, 4.0, 2.0], [0.0, -30.0, 0.0]])
        nominal = rng.normal(scale=15.0, size=(3, 3))
        res = CBFSafetyFilter(centers, radii, config).filter(position, nominal)
        a, lower = build_rows(position, centers, radii, config, culled=True)
        assert res.rows == len(lower) < len(build_rows(position, centers, radii, config)[1])
        np.testing.assert_allclose(res.velocity, exact_qp(a, lower, nominal)[0], atol=1e-4 * 15)

    @pytest.mark.parametrize("gap, rows", [(19.9, 1), (20.1, 0)])
    def test_activation_boundary(self, gap, rows):
        """A row exists exactly when the vehicle is within activation_range of the barrier surface."""
        config = CBFConfig(activation_range_m=20.0, margin_m=1.0)
        position = np.array([[5.0 + 1.0 + gap, 0.0, 0.0]])
        res = CBFSafetyFilter(np.zeros((1, 3)), np.array([5.0]), config).filter(position, np.array([[-1.0, 0, 0]]))
        assert res.rows == rows
        assert res.status == ("inactive" if rows == 0 else "solved")

    @pytest.mark.parametrize("gap, rows", [(4.9, 1), (5.1, 0)])
    def test_pair_activation_boundary(self, gap, rows):
        """A pair row exists exactly when the pair is within pair_activation_range of its barrier."""
        config = CBFConfig(activation_range_m=20.0, pair_activation_range_m=5.0, margin_m=1.0, min_separation_m=2.0)
        position = np.array([[0.0, 0.0, 0.0], [3.0 + gap, 0.0, 0.0]])
        res = CBFSafetyFilter(np.zeros((0, 3)), np.zeros(0), config).filter(position, np.zeros((2, 3)))
        assert res.rows == rows

    def test_no_rows_returns_nominal(self):
        """Nothing near: status 'inactive' and the nominal velocity unchanged."""
        nominal = np.array([[3.0, -1.0, 2.0], [0.0, 4.0, 0.0]])
        res = CBFSafetyFilter(np.array([[500.0, 0, 0]]), np.array([1.0]), CBFConfig()).filter(
            np.array([[0.0, 0, 0], [0, 100.0, 0]]), nominal)
        assert res.status == "inactive" and res.rows == 0
        np.testing.assert_array_equal(res.velocity, nominal)


class TestRobustness:
    def test_contradictory_obstacles_relax_without_nan(self):
        """A vehicle inside two opposite barriers cannot satisfy both rows: relaxed, finite."""
        centers = np.array([[-3.0, 0, 0], [3.0, 0, 0]])
        radii = np.array([4.0, 4.0])
        res = CBFSafetyFilter(centers, radii, CBFConfig()).filter(np.zeros((1, 3)), np.array([[1.0, 2.0, 0.0]]))
        assert res.status in ("relaxed", "fallback")
        assert np.all(np.isfinite(res.velocity))
        if res.status == "relaxed":
            assert res.max_slack > 1.0

    def test_coincident_vehicles_do_not_give_nan(self):
        """Two vehicles at the same point give a row 0 >= alpha D^2: relaxed or fallback, never NaN."""
        position = np.array([[1.0, 2.0, 3.0], [1.0, 2.0, 3.0]])
        res = CBFSafetyFilter(np.zeros((0, 3)), np.zeros(0), CBFConfig()).filter(position, np.ones((2, 3)))
        assert res.status in ("relaxed", "fallback")
        assert np.all(np.isfinite(res.velocity))

    def test_injected_solver_failure_uses_relaxed_problem(self, monkeypatch):
        """If the plain solve fails, the relaxed problem still returns a finite velocity near the exact one."""
        rng = np.random.default_rng(77)
        centers, radii, config, position, nominal = random_scene(rng, 3, 3)
        safety = CBFSafetyFilter(centers, radii, config)
        monkeypatch.setattr(safety, "_solve_plain", lambda rows, nominal: (None, 0.0))
        res = safety.filter(position, nominal)
        assert res.status == "relaxed"
        assert np.all(np.isfinite(res.velocity))
        a, lower = build_rows(position, centers, radii, config)
        np.testing.assert_allclose(res.velocity, exact_qp(a, lower, nominal)[0], atol=1e-2 * np.abs(nominal).max())

    def test_total_solver_failure_keeps_last_safe_velocity(self, monkeypatch):
        """If both solves fail, the previous safe velocity is kept (or the nominal one on the first call)."""
        rng = np.random.default_rng(78)
        centers, radii, config, position, nominal = random_scene(rng, 2, 2)
        safety = CBFSafetyFilter(centers, radii, config)
        first = safety.filter(position, nominal)
        assert first.status == "solved"
        monkeypatch.setattr(safety, "_solve_plain", lambda rows, nominal: (None, 0.0))
        monkeypatch.setattr(safety, "_solve_relaxed", lambda rows, nominal: (None, 0.0, 0.0))
        again = safety.filter(position + 0.1, nominal + 1.0)
        assert again.status == "fallback"
        np.testing.assert_array_equal(again.velocity, first.velocity)
        fresh = CBFSafetyFilter(centers, radii, config)
        monkeypatch.setattr(fresh, "_solve_plain", lambda rows, nominal: (None, 0.0))
        monkeypatch.setattr(fresh, "_solve_relaxed", lambda rows, nominal: (None, 0.0, 0.0))
        res = fresh.filter(position, nominal)
        assert res.status == "fallback"
        np.testing.assert_array_equal(res.velocity, nominal)

    def test_warm_started_sequence_matches_exact(self):
        """Repeated calls with the same row pattern (solver update path) stay exact."""
        rng = np.random.default_rng(79)
        centers, radii, config, position, nominal = random_scene(rng, 3, 2)
        safety = CBFSafetyFilter(centers, radii, config)
        for _ in range(5):
            position = position + rng.normal(scale=0.05, size=position.shape)
            nominal = nominal + rng.normal(scale=0.5, size=nominal.shape)
            res = safety.filter(position, nominal)
            a, lower = build_rows(position, centers, radii, config)
            np.testing.assert_allclose(res.velocity, exact_qp(a, lower, nominal)[0],
                                       atol=1e-4 * np.abs(nominal).max())


class TestLargeFleet:
    def test_kd_tree_equals_brute_force(self, monkeypatch):
        """N = 200, M = 50: k-d tree culling gives the same rows and the same safe velocity as brute force."""
        rng = np.random.default_rng(2026)
        n, m = 200, 50
        centers = rng.uniform(0, 120, (m, 3))
        radii = rng.uniform(2.0, 8.0, m)
        position = rng.uniform(0, 120, (n, 3))
        nominal = rng.normal(scale=10.0, size=(n, 3))
        config = CBFConfig(activation_range_m=15.0, pair_activation_range_m=8.0)
        results, row_sets = {}, {}
        for label, threshold in (("tree", 0), ("brute", 10**12)):
            monkeypatch.setattr(cbf, "BRUTE_FORCE_PAIRS", threshold)
            safety = CBFSafetyFilter(centers, radii, config)
            rows = safety.constraints(position)
            row_sets[label] = (set(zip(rows.vehicles.tolist(), rows.obstacles.tolist())),
                               set(map(tuple, rows.pairs.tolist())))
            results[label] = safety.filter(position, nominal)
        # Rows computed here by brute force.
        gap = np.linalg.norm(position[:, None] - centers[None], axis=2) - radii - config.margin_m
        expected_obs = set(zip(*[x.tolist() for x in np.nonzero(gap <= config.activation_range_m)]))
        i, j = np.triu_indices(n, 1)
        near = np.linalg.norm(position[i] - position[j], axis=1) <= 3.0 + config.pair_activation_range_m
        expected_pairs = set(zip(i[near].tolist(), j[near].tolist()))
        assert len(expected_obs) > 50 and len(expected_pairs) > 50
        for label in ("tree", "brute"):
            assert row_sets[label] == (expected_obs, expected_pairs), label
        assert results["tree"].rows == results["brute"].rows == len(expected_obs) + len(expected_pairs)
        assert results["tree"].status == results["brute"].status
        np.testing.assert_allclose(results["tree"].velocity, results["brute"].velocity, atol=1e-6)
        # And the solution satisfies every row computed here.
        a, lower = build_rows(position, centers, radii, config, culled=True)
        if results["brute"].status == "solved":
            assert np.all(a @ results["brute"].velocity.ravel() >= lower - 1e-4 * np.maximum(1, np.abs(lower)))


def test_a_pair_hovering_at_its_activation_range_keeps_its_row_and_the_solver():
    """Hysteresis: a row, once in, stays until its gap passes the range by activation_hysteresis_m; so a pair
    that jitters about the range does not change the QP's sparsity, and OSQP is set up once, then updated."""
    cfg = CBFConfig()
    f = CBFSafetyFilter(np.zeros((0, 3)), np.zeros(0), cfg)
    reach = cfg.min_separation_m + cfg.margin_m + cfg.pair_activation_range_m
    nominal = np.array([[1.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    setups = []
    for k, d in enumerate([reach - 0.1, reach + 0.1, reach - 0.05, reach + 0.5, reach + 0.9]):
        res = f.filter(np.array([[0.0, 0.0, 0.0], [d, 0.0, 0.0]]), nominal)
        assert res.rows == 1, (k, d)
        setups.append(id(f._solver))
    assert len(set(setups)) == 1
    assert f.filter(np.array([[0.0, 0.0, 0.0], [reach + 1.1, 0.0, 0.0]]), nominal).rows == 0
    assert f.filter(np.array([[0.0, 0.0, 0.0], [reach + 0.5, 0.0, 0.0]]), nominal).rows == 0  # not back in


class TestNeighbourLists:
    """The candidate lists kept between steps give exactly the rows that culling everything gives."""

    @pytest.mark.parametrize("n, m", [(8, 5), (100, 20), (300, 30)])  # all pairs / k-d trees
    def test_rows_equal_those_of_a_list_built_afresh_every_step(self, n, m):
        rng = np.random.default_rng(n + m)
        side = 8.0 * np.sqrt(n)
        centers = np.column_stack([rng.uniform(0, 3 * side, m), rng.uniform(0, side, m), np.zeros(m)])
        radii = rng.uniform(1.0, 4.0, m)
        config = CBFConfig(activation_range_m=10.0, pair_activation_range_m=3.0)
        kept, fresh = CBFSafetyFilter(centers, radii, config), CBFSafetyFilter(centers, radii, config)
        grid = np.column_stack([np.arange(n) % int(np.sqrt(n)) * 5.0, np.arange(n) // int(np.sqrt(n)) * 5.0,
                                np.zeros(n)])
        position = grid.copy()
        kinds = ("obstacle", "pair") if n * n > cbf.BRUTE_FORCE_PAIRS else ("obstacle",)
        rebuilt = dict.fromkeys(kinds, 0)
        for step in range(150):
            # a formation flying along x at 20 m/s (0.4 m a step), its members wandering, one a step jolted
            position = position + [0.4, 0.0, 0.0] + rng.normal(0.0, 0.05, (n, 3))
            position[step % n] += rng.normal(0.0, 0.3, 3)
            lists = dict(kept._lists)
            fresh._lists.clear()
            a, b = kept.constraints(position), fresh.constraints(position)
            for kind in kinds:
                rebuilt[kind] += kept._lists[kind] is not lists.get(kind)
            np.testing.assert_array_equal(a.vehicles, b.vehicles)
            np.testing.assert_array_equal(a.obstacles, b.obstacles)
            np.testing.assert_array_equal(a.pairs, b.pairs)
            np.testing.assert_array_equal(a.lower, b.lower)
        for kind in kinds:  # each list was both kept and rebuilt, or the test shows nothing
            assert 1 < rebuilt[kind] < 100, rebuilt

    def test_a_common_translation_keeps_the_pair_list_but_not_the_obstacle_list(self):
        p = np.random.default_rng(0).uniform(0, 50, (20, 3))
        pairs = cbf.NeighbourList(p.copy(), 2.0, True, np.zeros(0, int), np.zeros(0, int))
        obstacles = cbf.NeighbourList(p.copy(), 4.0, False, np.zeros(0, int), np.zeros(0, int))
        moved = p + [100.0, -30.0, 5.0]
        assert pairs.holds(moved) and not obstacles.holds(moved)
        assert obstacles.holds(p + [3.9, 0.0, 0.0]) and not obstacles.holds(p + [4.1, 0.0, 0.0])
        one = p.copy()
        one[3] += [1.2, 0.0, 0.0]  # relative to the mean: about 1.14 m, beyond half the skin
        assert not pairs.holds(one)
        one[3] -= [0.3, 0.0, 0.0]
        assert pairs.holds(one)
        nan = p.copy()
        nan[0, 0] = np.nan
        assert not pairs.holds(nan) and not obstacles.holds(nan) and not pairs.holds(p[:10])


class TestForwardSpeedRows:
    """A vehicle that cannot fly slower than V_min (a stall speed) keeps ``v_hat^T s >= V_min`` wherever it has a
    barrier row, so the QP turns it away instead of slowing it below what it can fly."""

    @staticmethod
    def head_on(min_speed):
        config = CBFConfig(class_k_gain=0.5, margin_m=1.0, activation_range_m=80.0)
        centers, radii = np.array([[60.0, 0.0, 0.0]]), np.array([10.0])
        position = np.array([[20.0, -3.0, 0.0]])  # 3 m off the obstacle's axis, 29 m from its barrier
        velocity = np.array([[18.0, 0.0, 0.0]])
        safety = CBFSafetyFilter(centers, radii, config, min_speed=min_speed)
        return safety.filter(position, velocity.copy(), velocity=velocity), position, centers, radii, config

    def test_without_the_row_the_answer_slows_below_what_the_aircraft_flies(self):
        res, *_ = self.head_on(None)
        assert res.status == "solved" and res.velocity[0, 0] < 12.0

    def test_with_it_the_answer_turns_away_at_full_speed_and_keeps_the_barrier_row(self):
        res, position, centers, radii, config = self.head_on(np.array([12.0]))
        s = res.velocity[0]
        assert res.status == "solved" and s[0] >= 12.0 - 1e-6
        assert s[1] < -1.0  # away from the obstacle, on the side the vehicle is already on
        diff = position[0] - centers[0]
        h = diff @ diff - (radii[0] + config.margin_m) ** 2
        assert 2 * diff @ s >= -config.class_k_gain * h - 1e-6

    def test_a_vehicle_without_barrier_rows_keeps_its_nominal(self):
        safety = CBFSafetyFilter(np.array([[500.0, 0.0, 0.0]]), np.array([5.0]), CBFConfig(),
                                 min_speed=np.array([12.0]))
        nominal = np.array([[8.0, 0.0, 0.0]])  # slower than V_min, but no barrier near
        res = safety.filter(np.zeros((1, 3)), nominal, velocity=np.array([[15.0, 0.0, 0.0]]))
        assert res.rows == 0 and np.array_equal(res.velocity, nominal)

    def test_the_speed_row_gives_way_before_the_obstacle_row(self):
        # dead ahead and close: no velocity both keeps 12 m/s forward and satisfies the barrier row
        config = CBFConfig(class_k_gain=0.5, margin_m=1.0, activation_range_m=80.0)
        centers, radii = np.array([[20.0, 0.0, 0.0]]), np.array([10.0])
        position, velocity = np.zeros((1, 3)), np.array([[18.0, 0.0, 0.0]])
        res = CBFSafetyFilter(centers, radii, config, min_speed=np.array([12.0])).filter(
            position, velocity.copy(), velocity=velocity)
        s, diff = res.velocity[0], position[0] - centers[0]
        h = diff @ diff - (radii[0] + config.margin_m) ** 2
        assert res.status == "relaxed"
        assert 2 * diff @ s >= -config.class_k_gain * h - 1e-3 * abs(h)  # the barrier row held
        assert s[0] < 12.0  # the speed row gave way

    def test_a_batch_gives_each_flight_its_answer_alone(self):
        from gcs.control.batch import GroupedCBF
        config = CBFConfig(class_k_gain=0.5, margin_m=1.0, activation_range_m=80.0, pair_activation_range_m=10.0)
        rng = np.random.default_rng(3)
        flights = []
        for _ in range(3):
            centers = rng.uniform(-40, 40, (4, 3))
            position = rng.uniform(-60, 60, (5, 3))
            velocity = rng.normal(0, 10, (5, 3))
            floors = np.array([12.0, 0.0, 12.0, 12.0, 11.0])
            flights.append((centers, rng.uniform(3, 8, 4), position, velocity, floors))
        alone = [CBFSafetyFilter(c, r, config, min_speed=f).filter(p, v.copy(), velocity=v)
                 for c, r, p, v, f in flights]
        assert sum(len(a.velocity) for a in alone) == 15
        grouped = GroupedCBF([CBFSafetyFilter(c, r, config, min_speed=f) for c, r, _, _, f in flights], [5, 5, 5])
        position = np.concatenate([f[2] for f in flights])
        velocity = np.concatenate([f[3] for f in flights])
        res = grouped.filter(position, velocity.copy(), velocity=velocity)
        np.testing.assert_array_equal(res.velocity, np.concatenate([a.velocity for a in alone]))
        assert [g.rows for g in res.groups] == [a.rows for a in alone]
        assert len(grouped.constraints(position, structure=False, velocity=velocity).speed_vehicles) >= 3
