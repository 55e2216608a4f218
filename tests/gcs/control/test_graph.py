"""Tests of gcs.control.graph: adjacency, Laplacian and pinning of (1), Assumption 2."""

import numpy as np
import pytest

from gcs.control.graph import GraphError, build_graph

# Simulation section of the paper, printed matrices.
A_R = np.array([[0, 1, 1, 0], [1, 0, 0, 1], [1, 0, 0, 1], [0, 1, 1, 0]], float)
D_R = np.diag([2.0, 2.0, 2.0, 2.0])
L_R = np.array([[2, -1, -1, 0], [-1, 2, 0, -1], [-1, 0, 2, -1], [0, -1, -1, 2]], float)
S = np.diag([1.0, 0.0, 0.0, 0.0])


def edges_of(adjacency):
    """Edge list (j, i) for every a_ij != 0: follower i listens to j."""
    return [(int(j), int(i)) for i, j in np.argwhere(adjacency != 0)]


def reachable_from_leader(adjacency, pinning):
    """Brute-force reachability by repeated squaring of the boolean reach matrix."""
    n = len(adjacency)
    reach = (adjacency.T != 0) | np.eye(n, dtype=bool)  # reach[j, i]: j -> i in <= 1 step
    for _ in range(int(np.ceil(np.log2(max(n, 2)))) + 1):
        reach = (reach.astype(int) @ reach.astype(int)) > 0
    return reach[pinning > 0].any(axis=0)


class TestPaperGraph:
    def test_matrices_match_paper(self):
        """The paper's A_r with S = diag(1,0,0,0) gives its printed D_r, L_r and S."""
        graph = build_graph(4, edges_of(A_R), pinned=[0])
        np.testing.assert_array_equal(graph.adjacency.toarray(), A_R)
        np.testing.assert_array_equal(np.diag(graph.degree), D_R)
        np.testing.assert_array_equal(graph.laplacian.toarray(), L_R)
        np.testing.assert_array_equal(np.diag(graph.pinning), S)
        np.testing.assert_array_equal(graph.pinned_laplacian.toarray(), L_R + S)
        assert graph.size == 4
        graph.check_spanning_tree()

    def test_pinned_laplacian_is_positive_definite(self):
        """L_r + S of the paper is invertible (eigenvalues all positive), as (30) needs."""
        graph = build_graph(4, edges_of(A_R), pinned=[0])
        eig = np.linalg.eigvalsh(graph.pinned_laplacian.toarray())
        assert eig.min() > 0.1


class TestDirection:
    def test_edge_j_to_i_means_i_listens_to_j(self):
        """Edge (j, i) sets a_ij = 1: row i lists whom i listens to, and i's degree counts it."""
        graph = build_graph(3, [(0, 1), (1, 2)], pinned=[0])
        expected = np.zeros((3, 3))
        expected[1, 0] = expected[2, 1] = 1.0
        np.testing.assert_array_equal(graph.adjacency.toarray(), expected)
        np.testing.assert_array_equal(graph.degree, [0.0, 1.0, 1.0])
        np.testing.assert_array_equal(graph.laplacian.toarray(), np.diag([0.0, 1, 1]) - expected)

    def test_weights(self):
        """Edge and pinning weights enter A_r, D_r and S."""
        graph = build_graph(3, [(0, 1), (2, 1), (1, 2)], pinned=[0, 2], weights=[0.5, 2.0, 3.0],
                            pin_weights=[1.5, 0.25])
        a = np.zeros((3, 3))
        a[1, 0], a[1, 2], a[2, 1] = 0.5, 2.0, 3.0
        np.testing.assert_array_equal(graph.adjacency.toarray(), a)
        np.testing.assert_array_equal(graph.degree, a.sum(axis=1))
        np.testing.assert_array_equal(graph.pinning, [1.5, 0.0, 0.25])
        np.testing.assert_allclose(graph.pinned_laplacian.toarray(), np.diag(a.sum(1)) - a + np.diag([1.5, 0, 0.25]))


class TestSpanningTree:
    def test_chain_from_leader_passes(self):
        """0 -> 1 -> 2 -> 3 with 0 pinned is a spanning tree."""
        graph = build_graph(4, [(0, 1), (1, 2), (2, 3)], pinned=[0])
        assert graph.unreachable() == []
        graph.check_spanning_tree()

    def test_reversed_edge_is_unreachable(self):
        """Information flows j -> i only: if 0 listens to 1, the leader does not reach 1 through 0."""
        graph = build_graph(2, [(1, 0)], pinned=[0])
        assert graph.unreachable() == [1]

    def test_error_names_unreachable_followers(self):
        """The error lists the followers the leader cannot reach, by name."""
        graph = build_graph(5, [(0, 1), (1, 2), (3, 4)], pinned=[0])
        assert graph.unreachable() == [3, 4]
        with pytest.raises(GraphError, match=r"no path reaches UAV4, UAV5$"):
            graph.check_spanning_tree(["UAV1", "UAV2", "UAV3", "UAV4", "UAV5"])
        with pytest.raises(GraphError, match=r"no path reaches 3, 4$"):
            graph.check_spanning_tree()

    def test_no_pinned_follower(self):
        """Without any pinned follower, nobody is reachable."""
        graph = build_graph(3, edges_of(np.ones((3, 3)) - np.eye(3)), pinned=[])
        assert graph.unreachable() == [0, 1, 2]

    def test_random_graphs_against_brute_force(self):
        """unreachable() agrees with brute-force reachability on random directed graphs."""
        rng = np.random.default_rng(7)
        for _ in range(200):
            n = int(rng.integers(1, 12))
            adj = (rng.random((n, n)) < rng.uniform(0.05, 0.4)).astype(float)
            np.fill_diagonal(adj, 0.0)
            pins = np.flatnonzero(rng.random(n) < 0.2)
            graph = build_graph(n, edges_of(adj), pinned=list(pins))
            pinning = np.zeros(n)
            pinning[pins] = 1.0
            expected = list(np.flatnonzero(~reachable_from_leader(adj, pinning)))
            assert graph.unreachable() == expected


class TestValidation:
    def test_self_loop_rejected(self):
        with pytest.raises(GraphError, match=r"edge \(1, 1\) is a self-loop"):
            build_graph(3, [(0, 1), (1, 1)], pinned=[0])

    @pytest.mark.parametrize("edge", [(0, 3), (3, 0), (-1, 0), (0, -1)])
    def test_edge_out_of_range_rejected(self, edge):
        with pytest.raises(GraphError, match=r"outside 0\.\.2"):
            build_graph(3, [edge], pinned=[0])

    @pytest.mark.parametrize("pin", [3, -1])
    def test_pinned_out_of_range_rejected(self, pin):
        with pytest.raises(GraphError, match=rf"pinned follower {pin} is outside 0\.\.2"):
            build_graph(3, [(0, 1)], pinned=[pin])

    def test_duplicate_edge_rejected(self):
        with pytest.raises(GraphError, match="listed twice"):
            build_graph(3, [(0, 1), (0, 1)], pinned=[0])

    def test_empty_formation_rejected(self):
        with pytest.raises(GraphError, match="no followers"):
            build_graph(0, [], pinned=[])


class TestPinnedSolver:
    def test_apply_is_pinned_laplacian(self):
        """apply(x) is (L_r + S) x axis by axis, i.e. ((L_r + S) kron I_3) vec(x)."""
        rng = np.random.default_rng(1)
        solver = build_graph(4, edges_of(A_R), pinned=[0]).factorized()
        x = rng.normal(size=(4, 3))
        np.testing.assert_allclose(solver.apply(x), (L_R + S) @ x, atol=1e-14)
        np.testing.assert_allclose(solver.apply(x).ravel(), np.kron(L_R + S, np.eye(3)) @ x.ravel(), atol=1e-14)

    def test_solve_inverts_apply(self):
        """solve(apply(x)) == x and solve equals the dense inverse, on a random weighted spanning graph."""
        rng = np.random.default_rng(2)
        n = 30
        edges = [(int(rng.integers(0, i)), i) for i in range(1, n)]  # a random tree from follower 0
        extra = {(int(j), int(i)) for j, i in rng.integers(0, n, (60, 2)) if j != i} - set(edges)
        edges += sorted(extra)
        graph = build_graph(n, edges, pinned=[0, 5], weights=rng.uniform(0.2, 2.0, len(edges)),
                            pin_weights=[1.0, 0.7])
        graph.check_spanning_tree()
        solver = graph.factorized()
        x = rng.normal(size=(n, 3))
        np.testing.assert_allclose(solver.solve(solver.apply(x)), x, atol=1e-10)
        dense = graph.pinned_laplacian.toarray()
        np.testing.assert_allclose(solver.solve(x), np.linalg.solve(dense, x), atol=1e-10)
