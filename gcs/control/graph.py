"""Directed communication graph of the formation, eq. (1), with leader pinning.

Convention: an edge ``(j, i)`` means information flows from vehicle j to
vehicle i, so follower i uses j's state and ``a_ij = 1``.  Row i of the
adjacency matrix lists whom i listens to, which is how (28) sums over
``a_ij``.  (The paper's sentence "a_ij = 1 if node j receives information
from node i" has the roles the other way round; its own A_r is symmetric, so
the scenario is unaffected.)

Followers are indexed 0..N-1 here.  The leader is not a node of A_r; it
reaches follower i through the pinning weight ``s_i``.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla


class GraphError(ValueError):
    """The graph does not satisfy Assumption 2 or is malformed."""


@dataclass(frozen=True)
class FormationGraph:
    """Adjacency A_r, degree D_r, Laplacian L_r and pinning S of N followers."""

    adjacency: sp.csr_matrix
    """A_r, shape (N, N): ``a_ij`` is the weight of the edge j -> i."""
    pinning: np.ndarray
    """Diagonal of S, shape (N,): ``s_i > 0`` if follower i hears the leader."""

    @property
    def size(self) -> int:
        """Number of followers N: ``L_r + S`` of (28) is N x N.

        Returns
        -------
        int
        """
        return self.adjacency.shape[0]

    @property
    def degree(self) -> np.ndarray:
        """Diagonal of the degree matrix D_r of (1): ``d_i = sum_j a_ij`` (in-degree).

        Returns
        -------
        ndarray, shape (N,)
        """
        return np.asarray(self.adjacency.sum(axis=1)).ravel()

    @property
    def laplacian(self) -> sp.csr_matrix:
        """Laplacian ``L_r = D_r - A_r`` of the follower graph (1).

        Returns
        -------
        scipy.sparse.csr_matrix, shape (N, N)
        """
        return (sp.diags(self.degree) - self.adjacency).tocsr()

    @property
    def pinned_laplacian(self) -> sp.csc_matrix:
        """``L_r + S``, the matrix behind ``L_l = (L_r + S) kron I_3`` of (30).

        Returns
        -------
        scipy.sparse.csc_matrix, shape (N, N)
        """
        return (self.laplacian + sp.diags(self.pinning)).tocsc()

    def unreachable(self) -> list[int]:
        """Followers with no directed path from the leader (Assumption 2).

        A breadth-first search from the pinned followers (``s_i > 0``) along the
        edges j -> i: the reachable set of docs/scheme.md (S6).

        Returns
        -------
        list of int
            Indices of the followers the leader cannot reach, increasing.
        """
        n = self.size
        listeners = self.adjacency.T.tocsr()  # row j: who listens to j
        seen = np.zeros(n, dtype=bool)
        queue = deque(int(i) for i in np.flatnonzero(self.pinning > 0))
        seen[list(queue)] = True
        while queue:
            j = queue.popleft()
            for i in listeners.indices[listeners.indptr[j] : listeners.indptr[j + 1]]:
                if not seen[i]:
                    seen[i] = True
                    queue.append(int(i))
        return [int(i) for i in np.flatnonzero(~seen)]

    def check_spanning_tree(self, names: list[str] | None = None) -> None:
        """Raise :class:`GraphError` naming the followers the leader cannot reach (Assumption 2).

        Assumption 2 holds when the reachable set of docs/scheme.md (S6) holds every follower.

        Parameters
        ----------
        names : list of str, optional
            Follower names for the message; indices without them.

        Raises
        ------
        GraphError
            If some follower has no directed path from the leader.
        """
        missing = self.unreachable()
        if missing:
            label = [names[i] if names else str(i) for i in missing]
            raise GraphError(
                "no directed spanning tree from the leader: no path reaches " + ", ".join(label)
            )

    def factorized(self) -> PinnedSolver:
        """A sparse LU factorisation of ``L_r + S``, computed once per topology.

        Returns
        -------
        PinnedSolver
            Applies ``L_l`` and ``L_l^-1`` of (30).
        """
        return PinnedSolver(self.pinned_laplacian)


class PinnedSolver:
    """Applies ``L_l`` and ``L_l^-1`` axis by axis through a sparse LU of ``L_r + S``."""

    def __init__(self, matrix: sp.csc_matrix):
        self.matrix = matrix.tocsr()
        self._lu = spla.splu(matrix.tocsc())

    def apply(self, x: np.ndarray) -> np.ndarray:
        """``L_l x`` of (30), the same matrix ``L_r + S`` on each axis.

        Parameters
        ----------
        x : ndarray, shape (N, 3)

        Returns
        -------
        ndarray, shape (N, 3)
            In the unit of ``x``.
        """
        return self.matrix @ x

    def solve(self, x: np.ndarray) -> np.ndarray:
        """``L_l^-1 x`` of (33), through the LU of ``L_r + S`` on each axis.

        Parameters
        ----------
        x : array_like, shape (N, 3)

        Returns
        -------
        ndarray, shape (N, 3)
            In the unit of ``x``.
        """
        return self._lu.solve(np.ascontiguousarray(x, dtype=float))


class TopologyError(RuntimeError):
    """The formation cannot go on safely without the vehicles it lost."""


def without(graph: FormationGraph, lost: np.ndarray, repin: bool = True, pin_weight: float = 1.0,
            names: list[str] | None = None) -> tuple[FormationGraph, list[int]]:
    """The graph with the lost followers taken out, and who had to be re-pinned to the leader.

    A lost follower keeps its index, so the state arrays keep their shape,
    but loses every edge in and out and is pinned to the leader on its own:
    ``L_r + S`` stays invertible, its row is decoupled, and for the others the
    graph is the one without it.  The spanning-tree check (Assumption 2) then
    runs again: every remaining follower that no longer has a path from the
    leader is pinned with ``pin_weight``, or, without ``repin``,
    :class:`TopologyError` names them.  docs/link-faults.md (F4), with the
    reachable set docs/scheme.md (S6).

    Parameters
    ----------
    graph : FormationGraph
        The graph with every follower.
    lost : array_like of bool, shape (N,)
        The followers lost.
    repin : bool
        Re-pin the followers cut off from the leader; False: raise instead.
    pin_weight : float
        Pinning weight s_i given to a re-pinned follower.
    names : list of str, optional
        Follower names for the error message.

    Returns
    -------
    graph : FormationGraph
    repinned : list of int
        Followers pinned here that ``graph`` did not pin.

    Raises
    ------
    TopologyError
        Without ``repin``, if a remaining follower has no path from the leader.
    """
    lost = np.asarray(lost, dtype=bool)
    a = graph.adjacency.tocoo()
    keep = ~(lost[a.row] | lost[a.col])
    adjacency = sp.csr_matrix((a.data[keep], (a.row[keep], a.col[keep])), shape=a.shape)
    pinning = np.where(lost, np.maximum(graph.pinning, 1.0), graph.pinning)
    cut = FormationGraph(adjacency=adjacency, pinning=pinning)
    missing = cut.unreachable()
    if missing and not repin:
        def label(indices):
            return ", ".join(names[i] if names else str(i) for i in indices)
        raise TopologyError(f"the formation cannot continue safely: without {label(np.flatnonzero(lost))} no path "
                            f"from the leader reaches {label(missing)} (formation.repin_lost is false)")
    pinning = pinning.copy()
    pinning[missing] = pin_weight
    return FormationGraph(adjacency=adjacency, pinning=pinning), missing


def build_graph(n: int, edges: list[tuple[int, int]], pinned: list[int], weights: list[float] | None = None,
                pin_weights: list[float] | None = None) -> FormationGraph:
    """Build the graph (1) with its pinning S from an edge list.

    Parameters
    ----------
    n : int
        Number of followers.
    edges : list of (j, i)
        Information flows from j to i (0-based follower indices), so ``a_ij`` is set.
    pinned : list of int
        Followers that receive the leader's state.
    weights, pin_weights : list of float, optional
        Edge and pinning weights (default 1).

    Returns
    -------
    FormationGraph

    Raises
    ------
    GraphError
        No followers, an index out of range, a self-loop, or an edge listed twice.
    """
    if n <= 0:
        raise GraphError("the formation has no followers")
    weights = [1.0] * len(edges) if weights is None else list(weights)
    pin_weights = [1.0] * len(pinned) if pin_weights is None else list(pin_weights)
    rows, cols = [], []
    for j, i in edges:
        if not (0 <= i < n and 0 <= j < n):
            raise GraphError(f"edge ({j}, {i}) names a follower outside 0..{n - 1}")
        if i == j:
            raise GraphError(f"edge ({j}, {i}) is a self-loop, which (1) excludes")
        rows.append(i)
        cols.append(j)
    if len(set(zip(rows, cols))) != len(rows):
        raise GraphError("an edge is listed twice")
    adjacency = sp.csr_matrix((np.asarray(weights, float), (rows, cols)), shape=(n, n))
    pinning = np.zeros(n)
    for i, w in zip(pinned, pin_weights):
        if not 0 <= i < n:
            raise GraphError(f"pinned follower {i} is outside 0..{n - 1}")
        pinning[i] = w
    return FormationGraph(adjacency=adjacency, pinning=pinning)
