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
plus the margin.  Pairs and obstacles farther than ``activation_range``
beyond their barrier are culled with a k-d tree before they become rows.

The QP is one sparse problem for the fleet.  OSQP is warm-started from the
previous solution; when the set of rows is unchanged only the numbers are
updated.  A problem that OSQP reports infeasible, or a solver failure, is
re-solved with non-negative slacks on every row, penalised so that obstacle
rows give last; if that fails too the previous safe velocity (or the nominal
one) is kept.  The filter never returns a non-finite velocity.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import osqp
import scipy.sparse as sp
from scipy.spatial import cKDTree

OBSTACLE_SLACK_WEIGHT = 1e6
"""Penalty on an obstacle row's slack in the relaxed problem."""
PAIR_SLACK_WEIGHT = 1e4
"""Penalty on a vehicle-pair row's slack: pairs give way before obstacles."""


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
    """Rows are built only within this distance of their barrier surface, m."""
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
    """Wall time of the OSQP call(s)."""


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
        self._pattern = None
        self._last = None

    # -- constraint rows -------------------------------------------------
    def _obstacle_rows(self, position: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(vehicle, obstacle) index pairs within activation range."""
        if self._tree is None:
            return np.zeros(0, int), np.zeros(0, int)
        hits = self._tree.query_ball_point(position, self._reach)
        veh = np.repeat(np.arange(len(position)), [len(h) for h in hits])
        obs = np.fromiter((o for h in hits for o in h), dtype=int, count=len(veh))
        gap = np.linalg.norm(position[veh] - self.centers[obs], axis=1) - self.barrier_radii[obs]
        keep = gap <= self.config.activation_range_m
        return veh[keep], obs[keep]

    def _pair_rows(self, position: np.ndarray) -> np.ndarray:
        """Vehicle pairs (i < j) within activation range, shape (K, 2)."""
        if len(position) < 2:
            return np.zeros((0, 2), int)
        pairs = cKDTree(position).query_pairs(self.pair_distance + self.config.activation_range_m,
                                              output_type="ndarray")
        return pairs.reshape(-1, 2)

    def constraints(self, position: np.ndarray):
        """Rows ``A s >= l`` as (matrix, lower bound, is_obstacle_row, vehicles per row)."""
        n = len(position)
        alpha = self.config.class_k_gain
        veh, obs = self._obstacle_rows(position)
        pairs = self._pair_rows(position)
        k_obs, k_pair = len(veh), len(pairs)
        diff_o = position[veh] - self.centers[obs]
        h_o = np.einsum("ij,ij->i", diff_o, diff_o) - self.barrier_radii[obs] ** 2
        diff_p = position[pairs[:, 0]] - position[pairs[:, 1]]
        h_p = np.einsum("ij,ij->i", diff_p, diff_p) - self.pair_distance**2
        rows = np.concatenate([np.repeat(np.arange(k_obs), 3),
                               np.repeat(np.arange(k_obs, k_obs + k_pair), 6)])
        cols = np.concatenate([
            (3 * veh[:, None] + np.arange(3)).ravel(),
            np.hstack([3 * pairs[:, :1] + np.arange(3), 3 * pairs[:, 1:] + np.arange(3)]).ravel(),
        ]).astype(int)
        vals = np.concatenate([(2 * diff_o).ravel(), np.hstack([2 * diff_p, -2 * diff_p]).ravel()])
        a = sp.csc_matrix((vals, (rows, cols)), shape=(k_obs + k_pair, 3 * n))
        lower = -alpha * np.concatenate([h_o, h_p])
        is_obstacle = np.concatenate([np.ones(k_obs, bool), np.zeros(k_pair, bool)])
        members = [veh, pairs]
        return a, lower, is_obstacle, members

    # -- solving -----------------------------------------------------------
    def _settings(self) -> dict:
        tol = self.config.tolerance
        return dict(verbose=False, eps_abs=tol, eps_rel=tol, polishing=False, warm_starting=True,
                    max_iter=20000)

    def _solve_plain(self, a, lower, nominal):
        n = a.shape[1]
        pattern = (a.shape, a.indices.tobytes(), a.indptr.tobytes())
        upper = np.full(len(lower), np.inf)
        if self._solver is not None and pattern == self._pattern:
            self._solver.update(q=-nominal, Ax=a.data, l=lower, u=upper)
        else:
            self._solver = osqp.OSQP()
            self._solver.setup(sp.eye(n, format="csc"), -nominal, a, lower, upper, **self._settings())
            self._pattern = pattern
        if self._last is not None:
            self._solver.warm_start(x=self._last)
        res = self._solver.solve()
        ok = res.info.status_val in (1, 2) and np.all(np.isfinite(res.x))
        return (res.x if ok else None), res.info.run_time

    def _solve_relaxed(self, a, lower, is_obstacle, nominal):
        n, k = a.shape[1], a.shape[0]
        weights = np.where(is_obstacle, OBSTACLE_SLACK_WEIGHT, PAIR_SLACK_WEIGHT)
        p = sp.block_diag([sp.eye(n), sp.diags(2 * weights)], format="csc")
        big = sp.bmat([[a, sp.eye(k)], [None, sp.eye(k)]], format="csc")
        lo = np.concatenate([lower, np.zeros(k)])
        solver = osqp.OSQP()
        solver.setup(p, np.concatenate([-nominal, np.zeros(k)]), big, lo, np.full(2 * k, np.inf),
                     **self._settings())
        res = solver.solve()
        self._pattern = None  # the plain solver's state no longer matches
        ok = res.info.status_val in (1, 2) and np.all(np.isfinite(res.x))
        if not ok:
            return None, 0.0, res.info.run_time
        return res.x[:n], float(res.x[n:].max(initial=0.0)), res.info.run_time

    def filter(self, position: np.ndarray, nominal_velocity: np.ndarray) -> SafetyResult:
        """Safe virtual velocity s_c of (41) nearest to ``nominal_velocity``."""
        n = len(position)
        nominal = np.asarray(nominal_velocity, dtype=float).ravel()
        a, lower, is_obstacle, (veh, pairs) = self.constraints(position)
        active = np.zeros(n, int)
        if a.shape[0] == 0:
            self._last = nominal.copy()
            return SafetyResult(nominal.reshape(n, 3), active, 0, "inactive", 0.0, 0.0)
        start = time.perf_counter()
        x, _ = self._solve_plain(a, lower, nominal)
        status, slack = "solved", 0.0
        if x is None:
            x, slack, _ = self._solve_relaxed(a, lower, is_obstacle, nominal)
            status = "relaxed"
        if x is None or not np.all(np.isfinite(x)):
            x = self._last if self._last is not None and np.all(np.isfinite(self._last)) else nominal
            status = "fallback"
        elapsed = time.perf_counter() - start
        self._last = x.copy()
        tight = a @ x - lower <= 1e-5 * np.maximum(1.0, np.abs(lower))
        np.add.at(active, veh[tight[: len(veh)]], 1)
        tight_pairs = pairs[tight[len(veh):]]
        np.add.at(active, tight_pairs.ravel(), 1)
        return SafetyResult(x.reshape(n, 3), active, a.shape[0], status, slack, elapsed)
