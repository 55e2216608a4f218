"""Tests of gcs.control.formation: the consensus errors (28)-(31) and the virtual velocity (33)."""

import numpy as np
import pytest

from gcs.control.formation import FormationLaw
from gcs.control.graph import build_graph

A_R = np.array([[0, 1, 1, 0], [1, 0, 0, 1], [1, 0, 0, 1], [0, 1, 1, 0]], float)
PIN = np.array([1.0, 0.0, 0.0, 0.0])
OFFSETS = np.array([[0, 3, 5], [0, -3, 5], [0, 3, -5], [0, -3, -5]], float)  # Table 1
LAMBDA_L = np.array([3.0, 3.0, 8.0])


def edges_of(adjacency):
    return [(int(j), int(i)) for i, j in np.argwhere(adjacency != 0)]


def random_weighted_graph(rng, n):
    """A random directed graph with a spanning tree from follower 0 and random weights."""
    adj = np.zeros((n, n))
    for i in range(1, n):
        adj[i, rng.integers(0, i)] = rng.uniform(0.3, 2.0)
    extra = rng.random((n, n)) < 0.2
    np.fill_diagonal(extra, False)
    adj[extra & (adj == 0)] = rng.uniform(0.3, 2.0, int((extra & (adj == 0)).sum()))
    pin = np.zeros(n)
    pin[0] = rng.uniform(0.5, 2.0)
    pin[rng.integers(1, n)] = rng.uniform(0.5, 2.0)
    edges = edges_of(adj)
    graph = build_graph(n, edges, pinned=list(np.flatnonzero(pin)), weights=[adj[i, j] for j, i in edges],
                        pin_weights=list(pin[pin > 0]))
    return graph, adj, pin


def eq28(adj, pin, position, offsets, leader):
    """z_l,i = sum_j a_ij (l_i - kappa_ij - l_j) + s_i (l_i - kappa_i - l_d), kappa_ij = kappa_i - kappa_j."""
    n = len(position)
    z = np.zeros((n, 3))
    for i in range(n):
        for j in range(n):
            kappa_ij = offsets[i] - offsets[j]
            z[i] += adj[i, j] * (position[i] - kappa_ij - position[j])
        z[i] += pin[i] * (position[i] - offsets[i] - leader)
    return z


def eq29(adj, pin, velocity, reference):
    """z_z,i = sum_j a_ij (v_i - v_j) + s_i (v_i - s_ref,i), with each follower's own reference."""
    n = len(velocity)
    z = np.zeros((n, 3))
    for i in range(n):
        for j in range(n):
            z[i] += adj[i, j] * ((velocity[i] - reference[i]) - (velocity[j] - reference[j]))
        z[i] += pin[i] * (velocity[i] - reference[i])
    return z


def dense_l_l(adj, pin):
    """L_l = (L_r + S) kron I_3 as a dense matrix."""
    lap = np.diag(adj.sum(axis=1)) - adj + np.diag(pin)
    return np.kron(lap, np.eye(3))


class TestErrors:
    def test_formation_error_is_eq28_on_paper_graph(self):
        """formation_error equals the explicit sum (28) for the paper's graph and offsets."""
        rng = np.random.default_rng(3)
        law = FormationLaw(build_graph(4, edges_of(A_R), [0]), OFFSETS, LAMBDA_L)
        for _ in range(20):
            position = rng.normal(scale=30.0, size=(4, 3))
            leader = rng.normal(scale=30.0, size=3)
            np.testing.assert_allclose(law.formation_error(position, leader),
                                       eq28(A_R, PIN, position, OFFSETS, leader), atol=1e-12)

    def test_formation_error_is_eq28_on_random_weighted_graphs(self):
        """(28) with weighted a_ij and s_i on random graphs."""
        rng = np.random.default_rng(4)
        for _ in range(20):
            n = int(rng.integers(2, 9))
            graph, adj, pin = random_weighted_graph(rng, n)
            offsets = rng.normal(scale=5.0, size=(n, 3))
            law = FormationLaw(graph, offsets, LAMBDA_L)
            position = rng.normal(scale=30.0, size=(n, 3))
            leader = rng.normal(scale=30.0, size=3)
            np.testing.assert_allclose(law.formation_error(position, leader),
                                       eq28(adj, pin, position, offsets, leader), atol=1e-11)

    def test_formation_error_zero_in_formation(self):
        """Every follower on its slot gives z_l = 0 although no follower is at the leader."""
        law = FormationLaw(build_graph(4, edges_of(A_R), [0]), OFFSETS, LAMBDA_L)
        leader = np.array([10.0, -4.0, 7.0])
        np.testing.assert_allclose(law.formation_error(OFFSETS + leader, leader), 0.0, atol=1e-13)
        np.testing.assert_allclose(law.slot_error(OFFSETS + leader + [1, 0, 0], leader), [[1, 0, 0]] * 4)

    def test_velocity_error_is_eq29(self):
        """velocity_error equals the explicit sum (29) about a per-follower reference."""
        rng = np.random.default_rng(5)
        graph, adj, pin = random_weighted_graph(rng, 6)
        law = FormationLaw(graph, np.zeros((6, 3)), LAMBDA_L)
        velocity = rng.normal(scale=10.0, size=(6, 3))
        reference = rng.normal(scale=10.0, size=(6, 3))
        np.testing.assert_allclose(law.velocity_error(velocity, reference), eq29(adj, pin, velocity, reference),
                                   atol=1e-12)


class TestVirtualVelocity:
    def test_uniform_gains_paper_graph(self):
        """Uniform gains: s'_d = dl_d - lambda (l - kappa - l_d) = -L_l^-1 lambda z_l + dl_d."""
        rng = np.random.default_rng(6)
        law = FormationLaw(build_graph(4, edges_of(A_R), [0]), OFFSETS, LAMBDA_L)
        assert law.uniform
        l_l = dense_l_l(A_R, PIN)
        lam = np.kron(np.eye(4), np.diag(LAMBDA_L))
        for _ in range(20):
            position = rng.normal(scale=30.0, size=(4, 3))
            leader, leader_velocity = rng.normal(scale=30.0, size=3), rng.normal(scale=10.0, size=3)
            got = law.virtual_velocity(position, leader, leader_velocity)
            per_vehicle = leader_velocity - LAMBDA_L * (position - OFFSETS - leader)
            z_l = eq28(A_R, PIN, position, OFFSETS, leader).ravel()
            general = -np.linalg.inv(l_l) @ lam @ z_l + np.tile(leader_velocity, 4)
            np.testing.assert_allclose(got, per_vehicle, atol=1e-11)
            np.testing.assert_allclose(got.ravel(), general, atol=1e-10)

    def test_uniform_gains_random_graph(self):
        """The per-vehicle form of (33) holds on any graph with a spanning tree when gains are uniform."""
        rng = np.random.default_rng(8)
        for _ in range(10):
            n = int(rng.integers(2, 10))
            graph, adj, pin = random_weighted_graph(rng, n)
            offsets = rng.normal(scale=5.0, size=(n, 3))
            gains = rng.uniform(0.5, 10.0, 3)
            law = FormationLaw(graph, offsets, gains)
            position = rng.normal(scale=30.0, size=(n, 3))
            leader, leader_velocity = rng.normal(size=3), rng.normal(size=3)
            z_l = eq28(adj, pin, position, offsets, leader).ravel()
            lam = np.kron(np.eye(n), np.diag(gains))
            general = -np.linalg.solve(dense_l_l(adj, pin), lam @ z_l) + np.tile(leader_velocity, n)
            np.testing.assert_allclose(law.virtual_velocity(position, leader, leader_velocity).ravel(), general,
                                       atol=1e-9)

    def test_per_follower_gains_match_the_dense_inverse(self):
        """Follower-specific gains: s'_d = -L_l^-1 lambda_l z_l + dl_d, lambda_l block diagonal (the law solves with
        the sparse LU of L_r + S; the reference here is the dense inverse)."""
        rng = np.random.default_rng(9)
        for n in (4, 7, 12):
            graph, adj, pin = random_weighted_graph(rng, n)
            offsets = rng.normal(scale=5.0, size=(n, 3))
            gains = rng.uniform(0.5, 10.0, (n, 3))
            law = FormationLaw(graph, offsets, gains)
            assert not law.uniform
            position = rng.normal(scale=30.0, size=(n, 3))
            leader, leader_velocity = rng.normal(scale=20.0, size=3), rng.normal(scale=5.0, size=3)
            z_l = eq28(adj, pin, position, offsets, leader).ravel()
            lam = np.diag(gains.ravel())
            general = -np.linalg.inv(dense_l_l(adj, pin)) @ lam @ z_l + np.tile(leader_velocity, n)
            got = law.virtual_velocity(position, leader, leader_velocity)
            np.testing.assert_allclose(got.ravel(), general, atol=1e-9)
            # With unequal gains the per-vehicle shortcut is genuinely different.
            shortcut = leader_velocity - gains * (position - offsets - leader)
            assert np.abs(got - shortcut).max() > 1e-3

    def test_closed_loop_eq34(self):
        """Flying s'_d exactly gives dz_l/dt = -lambda_l z_l (34): z_l decays as exp(-lambda t)."""
        rng = np.random.default_rng(10)
        graph, adj, pin = random_weighted_graph(rng, 5)
        offsets = rng.normal(size=(5, 3))
        gains = rng.uniform(1.0, 4.0, (5, 3))
        law = FormationLaw(graph, offsets, gains)
        position = rng.normal(scale=5.0, size=(5, 3))
        leader_velocity = np.array([1.0, -2.0, 0.5])
        z0 = eq28(adj, pin, position, offsets, np.zeros(3))
        h, t_end = 1e-3, 0.5
        for k in range(int(round(t_end / h))):
            t = k * h

            def f(p, t):
                return law.virtual_velocity(p, leader_velocity * t, leader_velocity)

            k1 = f(position, t)
            k2 = f(position + 0.5 * h * k1, t + 0.5 * h)
            k3 = f(position + 0.5 * h * k2, t + 0.5 * h)
            k4 = f(position + h * k3, t + h)
            position = position + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        z = eq28(adj, pin, position, offsets, leader_velocity * t_end)
        np.testing.assert_allclose(z, z0 * np.exp(-gains * t_end), atol=1e-9)


@pytest.mark.parametrize("shape", [(3,), (4, 3)])
def test_gain_shapes(shape):
    """position_gain may be per axis (3,) or per follower and axis (N, 3)."""
    law = FormationLaw(build_graph(4, edges_of(A_R), [0]), OFFSETS, np.full(shape, 2.0))
    assert law.uniform
    np.testing.assert_array_equal(law.position_gain, np.full((4, 3), 2.0))
