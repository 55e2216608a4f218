"""CBF-QP safety filter (37)-(41) for the whole fleet, solved with OSQP.

For the safe virtual velocity s_c, eq. (41), with the class-K term of the
standard condition (3)/(4) (the printed ``h_dot >= 0`` forbids approaching
any obstacle at all)::

    min_s  sum_i |s_i - s'_d,i|^2
    s.t.   2 (l_i - c_o)^T s_i          >= -alpha h_io,  h_io = |l_i - c_o|^2 - D_o^2
           2 (l_i - l_j)^T (s_i - s_j)  >= -alpha h_ij,  h_ij = |l_i - l_j|^2 - D_s^2

One row per (vehicle, nearby obstacle), eq. (38)-(40), and one per nearby
vehicle pair, which the paper claims but never writes.  ``D_o`` is the
obstacle radius plus the safety margin and ``D_s`` the minimum separation
plus the margin.  Obstacles farther than ``activation_range_m`` beyond their
barrier, and pairs farther than ``pair_activation_range_m`` beyond theirs,
are culled (with k-d trees for large fleets) before they become rows.  The
QP's cost grows with its rows: at N = 100 on a grid 8 m apart, a 20 m pair
range gives 930 rows and 2.1 ms per solve, a 5 m range 79 rows and 0.3 ms.

The QP is one sparse problem for the fleet.  OSQP is warm-started from the
previous solution; when the set of rows is unchanged only the numbers are
updated.  A problem that OSQP reports infeasible, or a solver failure, is
re-solved with non-negative slacks on every row, penalised so that obstacle
rows give last; if that fails too the previous safe velocity (or the nominal
one) is kept.  The filter never returns a non-finite velocity.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import osqp
import scipy.sparse as sp
from scipy.spatial import cKDTree

OBSTACLE_SLACK_WEIGHT = 1e6
"""Penalty on an obstacle row's slack in the relaxed problem."""
PAIR_SLACK_WEIGHT = 1e4
"""Penalty on a vehicle-pair row's slack: pairs give way before obstacles."""
BRUTE_FORCE_PAIRS = 4096
"""Below this many candidate pairs, distances are computed directly; above, a k-d tree culls them."""


@dataclass(frozen=True)
class CBFConfig:
    """Parameters of the safety filter."""

    class_k_gain: float = 1.0
    """alpha of the linear class-K function alpha(h) = alpha h, 1/s."""
    margin_m: float = 1.0
    """Added to each obstacle radius and to the vehicle separation, m."""
    min_separation_m: float = 2.0
    """Vehicle-to-vehicle distance that counts as a collision, m."""
    activation_range_m: float = 20.0
    """Obstacle rows are built only within this distance of their barrier surface, m."""
    pair_activation_range_m: float = 5.0
    """Vehicle-pair rows likewise; a shorter range, since pairs are many and close, m."""
    tolerance: float = 1e-7
    """OSQP absolute and relative tolerance.  Polishing stays off: OSQP 1.x prints an unguarded
    message on every solve with an empty active set (osqp/osqp#785)."""


@dataclass
class SafetyResult:
    """Output of one filter step."""

    velocity: np.ndarray
    """Safe virtual velocity s_c, shape (N, 3)."""
    active: np.ndarray
    """Number of active rows touching each vehicle, shape (N,)."""
    rows: int
    """Rows in the QP (after culling)."""
    status: str
    """'inactive' (no rows), 'solved', 'relaxed' (slack was needed) or 'fallback'."""
    max_slack: float
    """Largest slack used, 0 unless relaxed."""
    solve_time_s: float
    """OSQP's own run time (setup or update, and solve) of this step's call(s), s."""


@dataclass
class Rows:
    """Constraint rows of one step: obstacle rows first, then pair rows, in CSC form."""

    n: int
    vehicles: np.ndarray
    """Vehicle of each obstacle row."""
    obstacles: np.ndarray
    """Obstacle of each obstacle row."""
    pairs: np.ndarray
    """(i, j) of each pair row, shape (K, 2)."""
    diff_obstacle: np.ndarray
    diff_pair: np.ndarray
    lower: np.ndarray
    """l of ``A s >= l``: ``-alpha h``."""
    data: np.ndarray
    indices: np.ndarray
    indptr: np.ndarray
    key: tuple
    """Identifies the sparsity pattern: equal keys, equal patterns."""

    @property
    def count(self) -> int:
        return len(self.lower)

    @property
    def is_obstacle(self) -> np.ndarray:
        return np.arange(self.count) < len(self.vehicles)

    def matrix(self) -> sp.csc_matrix:
        return sp.csc_matrix((self.data, self.indices, self.indptr), shape=(self.count, 3 * self.n))

    def values(self, velocity: np.ndarray) -> np.ndarray:
        """``A s`` for s of shape (N, 3), without forming A."""
        s = velocity.reshape(self.n, 3)
        obs = 2 * np.einsum("ij,ij->i", self.diff_obstacle, s[self.vehicles])
        rel = s[self.pairs[:, 0]] - s[self.pairs[:, 1]]
        return np.concatenate([obs, 2 * np.einsum("ij,ij->i", self.diff_pair, rel)])


def _csc_structure(n: int, veh: np.ndarray, pairs: np.ndarray):
    """CSC indices of the rows and the permutation from row-major data order to CSC order."""
    three = np.arange(3)
    k_obs, k_pair = len(veh), len(pairs)
    indices = np.concatenate([
        (3 * veh[:, None] + three).ravel(),
        np.hstack([3 * pairs[:, :1] + three, 3 * pairs[:, 1:] + three]).ravel(),
    ])
    indptr = np.concatenate([[0], 3 * np.arange(1, k_obs + 1), 3 * k_obs + 6 * np.arange(1, k_pair + 1)])
    order = sp.csr_matrix((np.arange(1, len(indices) + 1, dtype=float), indices, indptr),
                          shape=(k_obs + k_pair, 3 * n)).tocsc()
    return order.data.astype(int) - 1, order.indices, order.indptr


class CBFSafetyFilter:
    """Whole-fleet CBF-QP.

    Parameters
    ----------
    centers : array_like, shape (M, 3)
        Obstacle centres, m.
    radii : array_like, shape (M,)
        Obstacle radii, m.
    config : CBFConfig
    """

    def __init__(self, centers: np.ndarray, radii: np.ndarray, config: CBFConfig):
        self.config = config
        self.centers = np.asarray(centers, dtype=float).reshape(-1, 3)
        self.barrier_radii = np.asarray(radii, dtype=float).reshape(-1) + config.margin_m
        self.pair_distance = config.min_separation_m + config.margin_m
        self._tree = cKDTree(self.centers) if len(self.centers) else None
        self._reach = config.activation_range_m + (self.barrier_radii.max() if len(self.centers) else 0.0)
        self._solver = None
        self._solver_key = None
        self._structure_key = None
        self._triu = None
        self._last = None

    # -- constraint rows -------------------------------------------------
    def _obstacle_rows(self, position: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(vehicle, obstacle) index pairs within activation range, sorted by vehicle."""
        m = len(self.centers)
        if m == 0:
            return np.zeros(0, int), np.zeros(0, int)
        if len(position) * m <= BRUTE_FORCE_PAIRS:
            dist = np.linalg.norm(position[:, None, :] - self.centers[None, :, :], axis=2)
            veh, obs = np.nonzero(dist - self.barrier_radii <= self.config.activation_range_m)
            return veh, obs
        hits = self._tree.query_ball_point(position, self._reach)
        veh = np.repeat(np.arange(len(position)), [len(h) for h in hits])
        obs = np.fromiter((o for h in hits for o in sorted(h)), dtype=int, count=len(veh))
        gap = np.linalg.norm(position[veh] - self.centers[obs], axis=1) - self.barrier_radii[obs]
        keep = gap <= self.config.activation_range_m
        return veh[keep], obs[keep]

    def _pair_rows(self, position: np.ndarray) -> np.ndarray:
        """Vehicle pairs (i < j) within activation range, shape (K, 2), sorted."""
        n = len(position)
        reach = self.pair_distance + self.config.pair_activation_range_m
        if n < 2:
            return np.zeros((0, 2), int)
        if n * n <= BRUTE_FORCE_PAIRS:
            if self._triu is None or self._triu[0] != n:
                self._triu = (n, *np.triu_indices(n, 1))
            _, i, j = self._triu
            near = np.linalg.norm(position[i] - position[j], axis=1) <= reach
            return np.stack([i[near], j[near]], axis=1)
        pairs = cKDTree(position).query_pairs(reach, output_type="ndarray").reshape(-1, 2)
        return pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))]

    def constraints(self, position: np.ndarray) -> "Rows":
        """The QP's rows ``A s >= l`` at these positions."""
        n = len(position)
        veh, obs = self._obstacle_rows(position)
        pairs = self._pair_rows(position)
        diff_o = position[veh] - self.centers[obs]
        diff_p = position[pairs[:, 0]] - position[pairs[:, 1]]
        h = np.concatenate([np.einsum("ij,ij->i", diff_o, diff_o) - self.barrier_radii[obs] ** 2,
                            np.einsum("ij,ij->i", diff_p, diff_p) - self.pair_distance**2])
        key = (n, veh.tobytes(), obs.tobytes(), pairs.tobytes())
        if key != self._structure_key:
            self._structure = _csc_structure(n, veh, pairs)
            self._structure_key = key
        perm, indices, indptr = self._structure
        data = np.concatenate([(2 * diff_o).ravel(), np.hstack([2 * diff_p, -2 * diff_p]).ravel()])[perm]
        return Rows(n=n, vehicles=veh, obstacles=obs, pairs=pairs, diff_obstacle=diff_o, diff_pair=diff_p,
                    lower=-self.config.class_k_gain * h, data=data, indices=indices, indptr=indptr, key=key)

    # -- solving -----------------------------------------------------------
    def _settings(self) -> dict:
        tol = self.config.tolerance
        return dict(verbose=False, eps_abs=tol, eps_rel=tol, polishing=False, warm_starting=True,
                    max_iter=20000)

    def _solve_plain(self, rows: Rows, nominal: np.ndarray) -> tuple[np.ndarray | None, float]:
        """The QP as posed: (solution or None, OSQP's run time)."""
        if self._solver is not None and rows.key == self._solver_key:
            # the solver warm-starts from its own last solution and duals
            self._solver.update(q=-nominal, Ax=rows.data, l=rows.lower)
        else:
            self._solver = osqp.OSQP()
            self._solver.setup(sp.eye(3 * rows.n, format="csc"), -nominal, rows.matrix(), rows.lower,
                               np.full(rows.count, np.inf), **self._settings())
            self._solver_key = rows.key
            if self._last is not None:
                self._solver.warm_start(x=self._last)
        res = self._solver.solve(raise_error=False)
        ok = res.info.status_val in (1, 2) and np.all(np.isfinite(res.x))
        return (res.x if ok else None), res.info.run_time

    def _solve_relaxed(self, rows: Rows, nominal: np.ndarray) -> tuple[np.ndarray | None, float, float]:
        """The QP with a penalised slack per row: (solution or None, largest slack, OSQP's run time)."""
        n, k = 3 * rows.n, rows.count
        weights = np.where(rows.is_obstacle, OBSTACLE_SLACK_WEIGHT, PAIR_SLACK_WEIGHT)
        p = sp.block_diag([sp.eye(n), sp.diags(2 * weights)], format="csc")
        big = sp.bmat([[rows.matrix(), sp.eye(k)], [None, sp.eye(k)]], format="csc")
        lo = np.concatenate([rows.lower, np.zeros(k)])
        solver = osqp.OSQP()
        solver.setup(p, np.concatenate([-nominal, np.zeros(k)]), big, lo, np.full(2 * k, np.inf),
                     **self._settings())
        res = solver.solve(raise_error=False)
        if res.info.status_val not in (1, 2) or not np.all(np.isfinite(res.x)):
            return None, 0.0, res.info.run_time
        return res.x[:n], float(res.x[n:].max(initial=0.0)), res.info.run_time

    def filter(self, position: np.ndarray, nominal_velocity: np.ndarray) -> SafetyResult:
        """Safe virtual velocity s_c of (41) nearest to ``nominal_velocity``."""
        n = len(position)
        nominal = np.asarray(nominal_velocity, dtype=float).ravel()
        rows = self.constraints(position)
        active = np.zeros(n, int)
        if rows.count == 0:
            self._last = nominal.copy()
            return SafetyResult(nominal.reshape(n, 3), active, 0, "inactive", 0.0, 0.0)
        x, run_time = self._solve_plain(rows, nominal)
        status, slack = "solved", 0.0
        if x is None:
            x, slack, extra = self._solve_relaxed(rows, nominal)
            status, run_time = "relaxed", run_time + extra
        if x is None:
            x = self._last if self._last is not None and np.all(np.isfinite(self._last)) else nominal
            status = "fallback"
        self._last = x.copy()
        tight = rows.values(x) - rows.lower <= 1e-5 * np.maximum(1.0, np.abs(rows.lower))
        k_obs = len(rows.vehicles)
        np.add.at(active, rows.vehicles[tight[:k_obs]], 1)
        np.add.at(active, rows.pairs[tight[k_obs:]].ravel(), 1)
        return SafetyResult(x.reshape(n, 3), active, rows.count, status, slack, run_time)
