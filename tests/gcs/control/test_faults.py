"""Tests of the control side under link faults: trust and moving obstacles, lost vehicles, restarts.

The rows of the moving-obstacle barrier are written out here from the
formula in gcs/control/cbf.py; the exosystem truth is integrated here
exactly (matrix exponential) under a bang-bang input, the worst the bound
allows.
"""

from pathlib import Path

import numpy as np
import pytest
import scipy.linalg as sla
from scipy.integrate import quad_vec

import gcs.flight.assemble
from gcs.control import controller as controller_module
from gcs.control.cbf import CBFConfig, CBFSafetyFilter, MovingObstacles
from gcs.control.faults import FaultPolicy, moving_obstacles, untrusted
from gcs.control.graph import TopologyError, build_graph, without
from gcs.control.ido import IntervalObserver, design_ido, input_integral_bound, propagate_state_bound
from mission import load_mission

MISSION = Path(__file__).parents[3] / "mission" / "paper.yaml"
A = np.array([[0, 1, 0], [-1, 0, 0], [0, -1, 0]], float)
B = np.array([[0], [2], [0]], float)
C = np.eye(3)
Q_VALID = np.array([[10, 3, 0], [1, 10, 0], [0, 1, 15]], float)
CONFIG = CBFConfig(class_k_gain=1.0, margin_m=1.0, min_separation_m=2.0, activation_range_m=50.0,
                   pair_activation_range_m=50.0)
D_S = 3.0  # min separation + margin


class TestTrust:
    def test_stale_and_lost_are_untrusted(self):
        age = np.array([0.0, 0.19, 0.21, 0.0])
        lost = np.array([False, False, False, True])
        np.testing.assert_array_equal(untrusted(age, lost, FaultPolicy(stale_after_s=0.2)), [0, 0, 1, 1])

    def test_grown_radius_from_age_and_speed_bound(self):
        """g = age (V + |v|) with V = max(|v|, cruise) or the stated bound; capped, and then it stops growing."""
        position = np.array([[0.0, 0, 0], [10.0, 0, 0], [0, 10.0, 0]])
        velocity = np.array([[3.0, 4.0, 0.0], [20.0, 0, 0], [0, 1.0, 0]])
        age = np.array([0.5, 0.2, 5.0])
        m = moving_obstacles(np.arange(3), position, velocity, age, FaultPolicy(cruise_speed_mps=15.0, grow_max_m=20))
        np.testing.assert_allclose(m.center, position + velocity * age[:, None])
        np.testing.assert_allclose(m.grow, [0.5 * (15 + 5), 0.2 * (20 + 20), 20.0])
        np.testing.assert_allclose(m.grow_rate, [20.0, 40.0, 0.0])
        stated = moving_obstacles(np.arange(1), position, velocity, age, FaultPolicy(speed_bound_mps=8.0))
        np.testing.assert_allclose(stated.grow, [0.5 * (8 + 5)])


def one_moving(center, velocity, grow=0.0, rate=0.0, index=1):
    return MovingObstacles(np.array([index]), np.array([center], float), np.array([velocity], float),
                           np.array([grow]), np.array([rate]))


class TestMovingObstacleRows:
    def test_rows_are_the_formula_and_no_pair_row_crosses_the_divide(self):
        """Three vehicles, vehicle 1 untrusted: pair (0, 2) stays joint, (0, 1) and (1, 2) become rows of 0 and 2."""
        position = np.array([[0.0, 0, 0], [4.0, 1.0, 0], [8.0, 0, 0]])
        moving = one_moving([4.5, 1.0, 0.5], [1.0, -2.0, 0.5], grow=0.7, rate=6.0)
        safety = CBFSafetyFilter(np.zeros((0, 3)), np.zeros(0), CONFIG)
        rows = safety.constraints(position, moving)
        assert rows.moving == 2 and rows.pairs.tolist() == [[0, 2]]
        a = rows.matrix().toarray()
        for r, i in enumerate(rows.vehicles):
            d = position[i] - moving.center[0]
            radius = D_S + 0.7
            expected = -CONFIG.class_k_gain * (d @ d - radius**2) + 2 * d @ moving.velocity[0] + 2 * radius * 6.0
            np.testing.assert_allclose(rows.lower[r], expected)
            row = np.zeros(9)
            row[3 * i:3 * i + 3] = 2 * d
            np.testing.assert_allclose(a[r], row)
        assert sorted(rows.vehicles.tolist()) == [0, 2]
        assert not rows.is_obstacle[:2].any()  # they give way with the pair weight

    @pytest.mark.parametrize("neighbour_speed", [-2.0, 0.0, 3.0])
    def test_neighbour_velocity_enters_the_closing_speed(self, neighbour_speed):
        """Head-on along x: the trusted vehicle may close at alpha h / (2 d) plus the neighbour's own speed away."""
        dist = 10.0
        position = np.array([[0.0, 0, 0], [dist, 0, 0]])
        moving = one_moving([dist, 0, 0], [neighbour_speed, 0, 0])
        res = CBFSafetyFilter(np.zeros((0, 3)), np.zeros(0), CONFIG).filter(
            position, np.array([[20.0, 1.0, 0.0], [0.0, 0, 0]]), moving)
        closing = CONFIG.class_k_gain * (dist**2 - D_S**2) / (2 * dist) + neighbour_speed
        np.testing.assert_allclose(res.velocity[0], [closing, 1.0, 0.0], atol=1e-5)
        np.testing.assert_allclose(res.velocity[1], [0.0, 0, 0], atol=1e-6)  # its own: no rows, the nominal

    def test_stale_vehicle_ahead_others_keep_clear(self):
        """A vehicle ahead is last heard flying on at 10 m/s, but has stopped.  The follower behind, told to
        fly through it at 12 m/s, stays outside the grown barrier around the predicted position, which
        always holds the true one, so it keeps the separation while the state ages (1.5 s)."""
        policy = FaultPolicy(stale_after_s=0.2, speed_bound_mps=10.0, grow_max_m=50.0)
        safety = CBFSafetyFilter(np.zeros((0, 3)), np.zeros(0), CONFIG)
        last = np.array([[0.0, 0, 0], [15.0, 0, 0]])
        heard_velocity = np.array([[10.0, 0, 0], [10.0, 0, 0]])
        truth = np.array([15.0, 0.0, 0.0])  # it stopped just after its last sample
        follower = np.array([0.0, 0.0, 0.0])
        closest, outside, dt = np.inf, np.inf, 0.01
        for k in range(150):
            age = np.array([0.0, 0.3 + k * dt])
            moving = moving_obstacles(np.array([1]), last, heard_velocity, age, policy)
            assert untrusted(age, np.zeros(2, bool), policy).tolist() == [False, True]
            assert np.linalg.norm(truth - moving.center[0]) <= moving.grow[0]  # the ring bounds the truth
            position = np.array([follower, moving.center[0]])
            res = safety.filter(position, np.array([[12.0, 0, 0], [10.0, 0, 0]]), moving)
            assert res.status == "solved"
            outside = min(outside, np.linalg.norm(follower - moving.center[0]) - D_S - moving.grow[0])
            follower = follower + dt * res.velocity[0]
            closest = min(closest, np.linalg.norm(follower - truth))
        assert outside >= -0.05, outside
        assert closest >= D_S, closest
        # with pair rows that trust the stale state, the follower would have flown into the stopped vehicle
        trusting, follower = CBFSafetyFilter(np.zeros((0, 3)), np.zeros(0), CONFIG), np.zeros(3)
        for k in range(150):
            believed = last[1] + heard_velocity[1] * (0.3 + k * dt)
            res = trusting.filter(np.array([follower, believed]), np.array([[12.0, 0, 0], [10.0, 0, 0]]))
            follower = follower + dt * res.velocity[0]
        assert np.linalg.norm(follower - truth) < D_S


class TestTopology:
    def test_losing_the_pinned_follower_repins_the_others(self):
        """The paper's ring 1-2-4-3-1 pinned at 1: without 1, followers 2, 3 and 4 are cut off and re-pinned."""
        g = build_graph(4, [(1, 0), (2, 0), (0, 1), (3, 1), (0, 2), (3, 2), (1, 3), (2, 3)], [0])
        cut, repinned = without(g, np.array([True, False, False, False]))
        assert repinned == [1, 2, 3] and cut.unreachable() == []
        assert cut.adjacency[:, 0].nnz == 0 and cut.adjacency[0].nnz == 0
        np.testing.assert_array_equal(cut.pinning, [1, 1, 1, 1])
        cut2, repinned2 = without(g, np.array([False, True, False, False]))
        assert repinned2 == [] and cut2.unreachable() == []  # 4 still hears 3
        cut2.factorized()  # L_r + S stays invertible

    def test_without_repinning_the_flight_cannot_continue(self):
        g = build_graph(3, [(0, 1), (1, 2)], [0])
        with pytest.raises(TopologyError, match="cannot continue safely: without B no path from the leader "
                                                "reaches C"):
            without(g, np.array([False, True, False]), repin=False, names=["A", "B", "C"])

    def test_controller_rebuilds_the_law_once_per_change_and_logs_it(self, monkeypatch):
        mission = load_mission(MISSION)
        ctl = gcs.flight.assemble.controller(mission, gcs.flight.assemble.Configuration("cbf", "ido"))
        built = []
        real = controller_module.FormationLaw
        monkeypatch.setattr(controller_module, "FormationLaw", lambda *a: built.append(1) or real(*a))
        offsets = np.array([v.offset_m for v in mission.vehicles], float)
        bound = mission.disturbance.initial_state_bound
        ctl.reset(0.0, np.zeros((4, 3)), (np.array(bound.lower), np.array(bound.upper)))
        lost = np.zeros(4, bool)
        for k in range(12):
            lost[0] = 3 <= k < 8
            out = ctl.step(0.02 * k, offsets, np.zeros((4, 3)), lost=lost.copy())
            assert np.all(np.isfinite(out.command.thrust))
            assert out.untrusted.tolist() == [bool(lost[0]), False, False, False]
        assert len(built) == 2  # lost at k = 3, back at k = 8
        text = [e for _, e in ctl.events]
        assert "UAV1 lost: taken out of the formation graph" in text
        assert "re-pinned to the leader (no other path from it): UAV2, UAV3, UAV4" in text
        assert "UAV1 back: rejoins the formation graph" in text
        assert any(e.startswith("UAV1: observers restarted from the exosystem bound") for e in text)
        np.testing.assert_array_equal(ctl.law.graph.pinning, [1, 0, 0, 0])  # the mission's pinning again


class TestRestart:
    def test_input_integral_bound_is_an_upper_bound_and_tight(self):
        for tau in (0.05, 1.0, 7.3):
            exact = quad_vec(lambda s: np.abs(sla.expm(A * s) @ B), 0.0, tau, epsabs=1e-10)[0]
            bound = input_integral_bound(A, B, tau)
            assert np.all(bound >= exact - 1e-12)
            np.testing.assert_allclose(bound, exact, rtol=5e-3, atol=1e-9)

    @pytest.mark.parametrize("seed", [0, 1, 2])
    def test_propagated_bound_encloses_the_exosystem(self, seed):
        """delta(0) anywhere in its box, w = +-w* switched at random: delta(tau) stays in the propagated box."""
        rng = np.random.default_rng(seed)
        design = design_ido(A, B, C, Q_VALID, [2.0])
        lo0, hi0 = np.array([-1.0, -0.5, 0.0]), np.array([1.0, 0.5, 2.0])
        h = 1e-3
        big = np.zeros((4, 4))
        big[:3, :3], big[:3, 3:] = A, B
        e = sla.expm(big * h)
        for _ in range(5):
            delta = rng.uniform(lo0, hi0)
            w = 2.0
            for k in range(1, 4001):
                if rng.random() < 0.01:
                    w = -w
                delta = e[:3, :3] @ delta + e[:3, 3] * w
                if k % 500 == 0:
                    lo, hi = propagate_state_bound(design, lo0, hi0, k * h)
                    assert np.all((lo <= delta + 1e-9) & (delta <= hi + 1e-9)), (k, lo, delta, hi)

    def test_hull_of_one_candidate_contains_the_exact_step(self):
        """With a single candidate input, the hull step's interval contains the exact first-order-hold step's."""
        rng = np.random.default_rng(4)
        design = design_ido(A, B, C, Q_VALID, [2.0])
        exact, hull = IntervalObserver(design), IntervalObserver(design)
        v0 = rng.normal(size=(5, 3))
        for obs in (exact, hull):
            obs.reset(v0, -np.ones(3), np.ones(3))
        for _ in range(20):
            v1 = v0 + rng.normal(scale=0.1, size=v0.shape)
            a0, a1 = rng.normal(size=(5, 3)), rng.normal(size=(5, 3))
            exact.update(0.02, (v0, v1), (a0, a1))
            hull.update_hull(np.arange(5), np.full(5, 0.02),
                             *hull.theta_hull((v0, v1), (a0[None], a1[None]), np.ones((1, 5), bool),
                                             np.full(5, 0.02), np.arange(5)))
            assert np.all(hull.psi_lo <= exact.psi_lo + 1e-9) and np.all(exact.psi_hi <= hull.psi_hi + 1e-9)
            v0 = v1
