"""CBF-QP safety filter (37)-(41) for the whole fleet, solved with OSQP.

For the safe virtual velocity s_c, eq. (41), with the class-K term of the
standard condition (3)/(4) (the printed ``h_dot >= 0`` forbids approaching
any obstacle at all)::

    min_s  sum_i |s_i - s'_d,i|^2
    s.t.   2 (l_i - c_o)^T s_i          >= -alpha h_io,  h_io = |l_i - c_o|^2 - D_o^2
           2 (l_i - l_j)^T (s_i - s_j)  >= -alpha h_ij,  h_ij = |l_i - l_j|^2 - D_s^2

One row per (vehicle, nearby obstacle), eq. (38)-(40), and one per nearby
vehicle pair, which the paper claims but never writes.  A vehicle that cannot
fly slower than V_min (a stall speed) and is in a barrier row also keeps its
forward speed along its flight direction, ``v_hat_i^T s_i >= V_min,i``
(docs/scheme.md (S7b)): the least change that meets an obstacle row is
otherwise a slower velocity, which an aircraft flying at the obstacle cannot
fly; with the row the QP turns it away.

Vehicles the filter cannot trust (a state older than ``safety.stale_after_s``,
or a vehicle the link lost) do not share pair rows: a joint row assumes both
vehicles fly their decision, and an untrusted one may not receive it.  Each
becomes a moving obstacle for the trusted vehicles near it: centred on its
predicted position ``p_j = l_j + v_j age_j`` (its last state extrapolated),
moving at its last velocity v_j, with the barrier radius grown by ``g_j =
min(age_j (V_j + |v_j|), grow_max_m)`` for a speed bound V_j on how fast it can
leave that straight line (``gcs.control.faults.moving_obstacles``).  With ``h_ij = |l_i - p_j|^2 - (D_s + g_j)^2``,
``h_dot = 2 (l_i - p_j)^T (s_i - v_j) - 2 (D_s + g_j) dg_j/dt >= -alpha h_ij``
is the row of s_i alone::

    2 (l_i - p_j)^T s_i >= -alpha h_ij + 2 (l_i - p_j)^T v_j + 2 (D_s + g_j) dg_j/dt

(a neighbour flying away lets i come closer; a growing radius pushes i out at
its growth rate).  The untrusted vehicle's own safe velocity is still
computed, from its obstacle rows and pair rows with other untrusted vehicles,
for when its link works; no trusted vehicle's decision depends on it.
Moving-obstacle rows give way with the pair weight: they are vehicle
separations, and the fixed obstacles are the certain ones.  ``D_o`` is the
obstacle radius plus the safety margin and ``D_s`` the minimum separation
plus the margin.  Obstacles farther than ``activation_range_m`` beyond their
barrier, and pairs farther than ``pair_activation_range_m`` beyond theirs,
are culled before they become rows: from neighbour lists (every row
within range plus a skin, kept while no vehicle has moved far enough to
leave it; :class:`NeighbourList`), built with k-d trees for large fleets.  The
QP's cost grows with its rows: at N = 100 on a grid 8 m apart, a 20 m pair
range gives 930 rows and 2.1 ms per solve, a 5 m range 79 rows and 0.3 ms.

The QP is one sparse problem for the fleet.  OSQP is warm-started from the
previous solution; when the set of rows is unchanged only the numbers are
updated.  A problem that OSQP reports infeasible, or a solver failure, is
re-solved with non-negative slacks on every row, penalised so that obstacle
rows give last; if that fails too the previous safe velocity (or the nominal
one) is kept.  The filter never returns a non-finite velocity and never
raises for a failing solver; vehicles with a non-finite state are
quarantined (no rows, last safe velocity) and the step counts as a fallback.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from itertools import chain

import numpy as np
import osqp
import scipy.sparse as sp
from scipy.spatial import cKDTree

OBSTACLE_SLACK_WEIGHT = 1e6
"""Penalty on an obstacle row's slack in the relaxed problem."""
PAIR_SLACK_WEIGHT = 1e4
"""Penalty on a vehicle-pair row's slack: pairs give way before obstacles."""
SPEED_SLACK_WEIGHT = 1e2
"""Penalty on a forward-speed row's slack: it gives way first, before any barrier."""
SPEED_ROW_MIN_MPS = 1.0
"""A forward-speed row is built only for a vehicle flying at least this fast: below it its direction is noise."""
BRUTE_FORCE_PAIRS = 4096
"""Below this many candidate pairs, distances are computed directly; above, a k-d tree culls them."""
OBSTACLE_SKIN_M = 4.0
"""Obstacle rows: the neighbour list holds every (vehicle, obstacle) within range plus this, and stands until
a vehicle has moved this far (10 control periods at 20 m/s and 50 Hz)."""
PAIR_SKIN_M = 2.0
"""Pair rows: likewise, until a vehicle has moved half this far relative to the fleet's mean motion (a common
translation moves no pair: a formation keeps its list for long)."""
OSQP_ALGEBRA = osqp.default_algebra()
"""OSQP's linear-algebra backend, chosen once: an OSQP object made without it tries to import every
backend (CUDA, MKL) on construction, and a failed import is not cached (0.39 ms of each 0.9 ms re-setup)."""


OSQP_INFTY = 1e30
"""OSQP's infinity: bounds beyond it are clipped to it, as ``osqp.OSQP.update`` does."""


def _ball_neighbours(tree: cKDTree, points: np.ndarray, reach: float) -> tuple[np.ndarray, np.ndarray]:
    """Every (point, member of ``tree``) within ``reach`` of each other, sorted by point, then member.

    Parameters
    ----------
    tree : scipy.spatial.cKDTree
        The members (obstacle centres).
    points : ndarray, shape (N, 3)
        The points (vehicle positions), m.
    reach : float
        The distance, m.

    Returns
    -------
    point, member : ndarray of int, shape (K,) each
        Indices into ``points`` and into the tree's data.
    """
    hits = tree.query_ball_point(points, reach, return_sorted=True)
    point = np.repeat(np.arange(len(points)), np.fromiter(map(len, hits), int, len(hits)))
    return point, np.fromiter(chain.from_iterable(hits), dtype=int, count=len(point))


def update(solver: osqp.OSQP, q=None, lower=None, upper=None, ax=None) -> None:
    """``solver.update(q=, l=, u=, Ax=)`` straight to the extension: the same data reaches OSQP, without the
    Python interface's bookkeeping for derivatives (a quarter of a small QP's update and solve).

    It updates the numbers of a QP already set up with the same sparsity: the CBF-QP of corrected (41)
    with the pair rows, docs/scheme.md (S7) (``q = -s'_d``, ``l = l_r``, the data of ``A``), and the robust
    filter's QP, docs/robust-filter.md (R4).  Bounds are clipped to ``+-OSQP_INFTY`` first, as
    ``osqp.OSQP.update`` clips them.  Whatever is None is left as it was.

    Parameters
    ----------
    solver : osqp.OSQP
        Set up already.
    q : ndarray, shape (n,), optional
        The linear cost.
    lower, upper : ndarray, shape (m,), optional
        The row bounds ``l <= A x <= u``.
    ax : ndarray, optional
        The nonzeros of ``A`` in the CSC order of the matrix it was set up with.
    """
    ext = solver._solver
    if lower is not None:
        lower = np.maximum(lower, -OSQP_INFTY)
    if upper is not None:
        upper = np.minimum(upper, OSQP_INFTY)
    if q is not None or lower is not None or upper is not None:
        ext.update_data_vec(q=q, l=lower, u=upper)
    if ax is not None:
        ext.update_data_mat(P_x=None, P_i=None, A_x=ax, A_i=None)


def solve(solver: osqp.OSQP) -> tuple[int, np.ndarray, float]:
    """``solver.solve()`` straight to the extension: (status value, solution x, OSQP's run time), without the
    Python interface's namespace of every info field.

    It solves the QP the solver holds: the CBF-QP of corrected (41) with the pair rows, docs/scheme.md
    (S7), or the robust filter's QP, docs/robust-filter.md (R4).

    Parameters
    ----------
    solver : osqp.OSQP
        Set up already.

    Returns
    -------
    status : int
        OSQP's status value (1 solved, 2 solved inaccurately; the callers take no other).
    x : ndarray, shape (n,)
        The solution, a new array on every call.
    run_time : float
        OSQP's own run time of the set-up or update and the solve, s.
    """
    ext = solver._solver
    ext.solve()
    info = ext.info
    return info.status_val, ext.solution.x, info.run_time


def new_solver() -> osqp.OSQP:
    """An OSQP object on the backend OSQP itself would pick, without looking it up again.

    It solves the QP of corrected (41) with the pair rows, docs/scheme.md (S7), and its
    relaxed form (S9).

    Returns
    -------
    osqp.OSQP
        Not yet set up.
    """
    return osqp.OSQP(algebra=OSQP_ALGEBRA)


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
    activation_hysteresis_m: float = 1.0
    """A row stays until its gap exceeds its range by this much, m: without it, a pair or obstacle that
    hovers at its range flips in and out, the QP's sparsity changes, and OSQP is set up again every step
    (it was, on every step of a 50-vehicle real-time flight).  A row that far out is never active."""
    tolerance: float = 1e-7
    """OSQP absolute and relative tolerance.  Polishing stays off: OSQP 1.x prints an unguarded
    message on every solve with an empty active set (osqp/osqp#785)."""


@dataclass(frozen=True)
class MovingObstacles:
    """Vehicles the QP does not decide for, as moving obstacles (module docstring)."""

    index: np.ndarray
    """(U,) the untrusted vehicles."""
    center: np.ndarray
    """(U, 3) predicted position p_j, m."""
    velocity: np.ndarray
    """(U, 3) velocity v_j, m/s."""
    grow: np.ndarray
    """(U,) growth g_j of the barrier radius, m."""
    grow_rate: np.ndarray
    """(U,) dg_j/dt, m/s."""

    @classmethod
    def none(cls) -> MovingObstacles:
        """No moving obstacles, so no rows of docs/link-faults.md (F3).

        Returns
        -------
        MovingObstacles
            Every array of length zero.
        """
        return cls(np.zeros(0, int), np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0), np.zeros(0))


@dataclass(frozen=True)
class NeighbourList:
    """Candidate rows (a Verlet list): every (first, second) within some range plus ``skin`` at ``position``.

    While :meth:`holds`, every row within that range now is among them, so culling the candidates
    by their distances now gives the rows that culling everything would.  Obstacles stand still: a
    vehicle that moved d changed its obstacle distances by at most d.  A pair's distance changes by
    at most twice the largest motion relative to any common translation (``relative``).
    """

    position: np.ndarray
    skin: float
    relative: bool
    first: np.ndarray
    second: np.ndarray

    def holds(self, position: np.ndarray) -> bool:
        """Whether the list still holds every row within its range at ``position``.

        It holds while no vehicle has moved more than ``skin`` since the list was
        built (for pairs, ``skin / 2`` relative to the fleet's mean motion),
        docs/scheme.md (S8).  False for a different number of vehicles or a
        non-finite position.

        Parameters
        ----------
        position : ndarray, shape (N, 3)
            Vehicle positions now, m.

        Returns
        -------
        bool
        """
        if position.shape != self.position.shape:
            return False
        moved = position - self.position
        if self.relative:
            moved = moved - moved.mean(axis=0)
        limit = 0.5 * self.skin if self.relative else self.skin
        return bool(np.einsum("ij,ij->i", moved, moved).max(initial=0.0) <= limit * limit)  # False for NaN


@dataclass
class SafetyResult:
    """Output of one filter step."""

    velocity: np.ndarray
    """Safe virtual velocity s_c, shape (N, 3)."""
    active: np.ndarray
    """Number of active barrier rows (obstacle, moving-obstacle and pair rows) touching each vehicle, shape (N,);
    the forward-speed rows are not counted."""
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
    moving: int = 0
    """The last ``moving`` single-vehicle rows are moving-obstacle rows (obstacle index -1 - U)."""
    speed_vehicles: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    """Vehicle of each forward-speed row (after the pair rows): ``v_hat_i^T s_i >= V_min,i``."""
    speed_direction: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    """The unit vector v_hat_i of each forward-speed row: the vehicle's flight direction."""

    @property
    def barrier_count(self) -> int:
        """Number of barrier rows: the obstacle, moving-obstacle and pair rows of docs/scheme.md (S7), which come
        before the forward-speed rows (S7b).

        Returns
        -------
        int
        """
        return len(self.vehicles) + len(self.pairs)

    @property
    def count(self) -> int:
        """Number of rows.

        Obstacle rows of corrected (41) and pair rows, docs/scheme.md (S7), and moving-obstacle
        rows, docs/link-faults.md (F3).

        Returns
        -------
        int
        """
        return len(self.lower)

    @property
    def is_obstacle(self) -> np.ndarray:
        """Rows of a fixed obstacle (not a vehicle pair, not a moving obstacle): the obstacle rows of corrected (41).

        Returns
        -------
        ndarray of bool, shape (count,)
        """
        return np.arange(self.count) < len(self.vehicles) - self.moving

    @property
    def slack_weight(self) -> np.ndarray:
        """Penalty w_r on each row's slack in the relaxed problem, docs/scheme.md (S9): fixed obstacles give last.

        Returns
        -------
        ndarray, shape (count,)
            ``OBSTACLE_SLACK_WEIGHT`` on fixed-obstacle rows, ``SPEED_SLACK_WEIGHT`` on forward-speed rows,
            ``PAIR_SLACK_WEIGHT`` on the others.
        """
        weight = np.where(self.is_obstacle, OBSTACLE_SLACK_WEIGHT, PAIR_SLACK_WEIGHT)
        weight[self.barrier_count:] = SPEED_SLACK_WEIGHT
        return weight

    def matrix(self) -> sp.csc_matrix:
        """The constraint matrix A of ``A s >= l``: the rows of docs/scheme.md (S7), corrected (41) with pairs.

        Returns
        -------
        scipy.sparse.csc_matrix, shape (count, 3 N)
            Coefficients on the stacked velocities s, m.
        """
        return sp.csc_matrix((self.data, self.indices, self.indptr), shape=(self.count, 3 * self.n))

    def values(self, velocity: np.ndarray) -> np.ndarray:
        """``A s`` without forming A: ``2 (l_i - c)^T s_i`` per single-vehicle row, ``2 (l_i - l_j)^T (s_i - s_j)`` per pair.

        The left-hand sides of docs/scheme.md (S7), corrected (41) with pairs; a moving obstacle's row
        is ``2 (l_i - p_j)^T s_i``, docs/link-faults.md (F3); a forward-speed row's ``v_hat_i^T s_i``,
        docs/scheme.md (S7b).

        Parameters
        ----------
        velocity : ndarray, shape (N, 3) or (3 N,)
            Velocities s, m/s.

        Returns
        -------
        ndarray, shape (count,)
            m^2/s.
        """
        s = velocity.reshape(self.n, 3)
        obs = 2 * np.einsum("ij,ij->i", self.diff_obstacle, s[self.vehicles])
        rel = s[self.pairs[:, 0]] - s[self.pairs[:, 1]]
        speed = np.einsum("ij,ij->i", self.speed_direction, s[self.speed_vehicles])
        return np.concatenate([obs, 2 * np.einsum("ij,ij->i", self.diff_pair, rel), speed])

    def row_data(self) -> np.ndarray:
        """A's nonzeros row by row (row-major): ``2 (l_i - c)`` of each single-vehicle row, ``2 (l_i - l_j)``
        and its negative of each pair row (docs/scheme.md (S7)), ``v_hat_i`` of each forward-speed row (S7b).

        Returns
        -------
        ndarray, shape (3 single-vehicle rows + 6 pair rows + 3 speed rows,)
            m for the barrier rows, unitless for the speed rows.
        """
        return np.concatenate([(2 * self.diff_obstacle).ravel(),
                               np.hstack([2 * self.diff_pair, -2 * self.diff_pair]).ravel(),
                               self.speed_direction.ravel()])


def _csc_structure(n: int, veh: np.ndarray, pairs: np.ndarray, speed: np.ndarray | None = None):
    """CSC indices of the rows (single-vehicle rows, pair rows, then forward-speed rows) and the permutation
    from row-major data order to CSC order."""
    three = np.arange(3)
    speed = np.zeros(0, int) if speed is None else speed
    k_obs, k_pair, k_speed = len(veh), len(pairs), len(speed)
    indices = np.concatenate([
        (3 * veh[:, None] + three).ravel(),
        np.hstack([3 * pairs[:, :1] + three, 3 * pairs[:, 1:] + three]).ravel(),
        (3 * speed[:, None] + three).ravel(),
    ])
    indptr = np.concatenate([[0], 3 * np.arange(1, k_obs + 1), 3 * k_obs + 6 * np.arange(1, k_pair + 1),
                             3 * k_obs + 6 * k_pair + 3 * np.arange(1, k_speed + 1)])
    order = sp.csr_matrix((np.arange(1, len(indices) + 1, dtype=float), indices, indptr),
                          shape=(k_obs + k_pair + k_speed, 3 * n)).tocsc()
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
    min_speed : array_like, shape (N,), optional
        Per vehicle, the forward speed V_min its safe velocity keeps along its flight direction where it has a
        barrier row (a vehicle that cannot fly slower: its stall speed plus margin), m/s; 0 or None: none.
    """

    def __init__(self, centers: np.ndarray, radii: np.ndarray, config: CBFConfig, min_speed=None):
        self.config = config
        self.min_speed = None if min_speed is None or not np.any(np.asarray(min_speed) > 0) else \
            np.asarray(min_speed, dtype=float).reshape(-1)
        self.centers = np.asarray(centers, dtype=float).reshape(-1, 3)
        self.barrier_radii = np.asarray(radii, dtype=float).reshape(-1) + config.margin_m
        self.pair_distance = config.min_separation_m + config.margin_m
        self._tree = cKDTree(self.centers) if len(self.centers) else None
        self._solver = None
        self._solver_key = None
        self._structure_key = None
        self._triu = None
        self._kept: dict[str, np.ndarray] = {}  # the rows of the last step, by kind, as codes
        self._lists: dict[str, NeighbourList] = {}  # candidate rows by kind, while they hold
        self._last = None

    # -- constraint rows -------------------------------------------------
    def _hysteresis(self, name: str, codes: np.ndarray, gap: np.ndarray, limit: float) -> np.ndarray:
        """Which candidate rows to keep: within ``limit``, or within it plus the hysteresis if kept last step."""
        keep = gap <= limit
        previous = self._kept.get(name)
        if previous is not None and len(previous) and len(codes):
            # codes and previous are increasing (rows come sorted): a binary search, not np.isin's sort
            at = np.minimum(np.searchsorted(previous, codes), len(previous) - 1)
            keep |= (gap <= limit + self.config.activation_hysteresis_m) & (previous[at] == codes)
        self._kept[name] = codes[keep]
        return keep

    def _obstacle_rows(self, position: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(vehicle, obstacle) index pairs within activation range (with hysteresis), sorted by vehicle."""
        m = len(self.centers)
        if m == 0:
            return np.zeros(0, int), np.zeros(0, int)
        wide = self.config.activation_range_m + self.config.activation_hysteresis_m
        near = self._lists.get("obstacle")
        if near is None or not near.holds(position):
            near = self._lists["obstacle"] = NeighbourList(position.copy(), OBSTACLE_SKIN_M, False,
                                                           *self._obstacles_within(position, wide + OBSTACLE_SKIN_M))
        veh, obs = near.first, near.second
        d = position[veh] - self.centers[obs]
        gap = np.sqrt(np.einsum("ij,ij->i", d, d)) - self.barrier_radii[obs]
        within = gap <= wide  # rows beyond can never be kept
        veh, obs, gap = veh[within], obs[within], gap[within]
        keep = self._hysteresis("obstacle", veh * m + obs, gap, self.config.activation_range_m)
        return veh[keep], obs[keep]

    def _obstacles_within(self, position: np.ndarray, gap: float) -> tuple[np.ndarray, np.ndarray]:
        """(vehicle, obstacle) with a barrier gap of at most ``gap``, sorted; all pairs or a k-d tree."""
        m = len(self.centers)
        if len(position) * m <= BRUTE_FORCE_PAIRS:
            d = position[:, None, :] - self.centers[None, :, :]
            return np.nonzero(np.sqrt(np.einsum("ijk,ijk->ij", d, d)) - self.barrier_radii <= gap)
        reach = gap + (self.barrier_radii.max() if m else 0.0)
        return _ball_neighbours(self._tree, position, reach)

    def _pair_rows(self, position: np.ndarray) -> np.ndarray:
        """Vehicle pairs (i < j) within activation range, shape (K, 2), sorted."""
        n = len(position)
        reach = self.pair_distance + self.config.pair_activation_range_m
        if n < 2:
            return np.zeros((0, 2), int)
        wide = reach + self.config.activation_hysteresis_m
        if n * n <= BRUTE_FORCE_PAIRS:  # every pair is a candidate
            if self._triu is None or self._triu[0] != n:
                self._triu = (n, *np.triu_indices(n, 1))
            _, i, j = self._triu
        else:
            near = self._lists.get("pair")
            if near is None or not near.holds(position):
                pairs = cKDTree(position).query_pairs(wide + PAIR_SKIN_M, output_type="ndarray").reshape(-1, 2)
                pairs = pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))]
                near = self._lists["pair"] = NeighbourList(position.copy(), PAIR_SKIN_M, True, pairs[:, 0], pairs[:, 1])
            i, j = near.first, near.second
        return self._active_pairs(position, i, j)

    def _active_pairs(self, position: np.ndarray, i: np.ndarray, j: np.ndarray) -> np.ndarray:
        """Of the candidate pairs (i, j), those within activation range (with the hysteresis), shape (K, 2)."""
        n = len(position)
        reach = self.pair_distance + self.config.pair_activation_range_m
        wide = reach + self.config.activation_hysteresis_m
        d = position[i] - position[j]
        dist = np.sqrt(np.einsum("ij,ij->i", d, d))
        within = dist <= wide
        i, j, dist = i[within], j[within], dist[within]
        keep = self._hysteresis("pair", i * n + j, dist, reach)
        return np.stack([i[keep], j[keep]], axis=1)

    def _moving_rows(self, position: np.ndarray, moving: MovingObstacles,
                     trusted: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(trusted vehicle, moving obstacle) pairs within activation range of the grown barrier."""
        candidates = np.flatnonzero(trusted)
        if len(moving.index) == 0 or len(candidates) == 0:
            return np.zeros(0, int), np.zeros(0, int)
        reach = self.pair_distance + moving.grow + self.config.pair_activation_range_m
        if len(candidates) * len(moving.index) <= BRUTE_FORCE_PAIRS:
            dist = np.linalg.norm(position[candidates, None, :] - moving.center[None], axis=2)
            veh, obs = np.nonzero(dist <= reach)
            return candidates[veh], obs
        hits = cKDTree(position[candidates]).query_ball_point(moving.center, reach)
        obs = np.repeat(np.arange(len(hits)), [len(h) for h in hits])
        veh = candidates[np.fromiter((i for h in hits for i in sorted(h)), dtype=int, count=len(obs))]
        return veh, obs

    def constraints(self, position: np.ndarray, moving: MovingObstacles | None = None,
                    structure: bool = True, velocity: np.ndarray | None = None) -> Rows:
        """The QP's rows ``A s >= l`` at these positions, with the untrusted vehicles as moving obstacles.

        Obstacle rows are (38)-(40) with the condition of corrected (41),
        ``2 (l_i - c_o)^T s_i >= -alpha h_io`` (docs/scheme.md, "The CBF-QP safety filter (37)-(41)": the
        printed ``h_dot >= 0`` has no class-K term and keeps vehicles from ever approaching an obstacle;
        one row per obstacle per vehicle, within range).  Pair rows
        ``2 (l_i - l_j)^T (s_i - s_j) >= -alpha h_ij`` are the vehicle-vehicle barriers
        the paper claims but does not write.  Moving-obstacle rows are those of the
        module docstring.  Rows are culled by distance, with hysteresis.

        Parameters
        ----------
        position : ndarray, shape (N, 3)
            Vehicle positions, m.
        moving : MovingObstacles, optional
            The untrusted vehicles; no pair row joins a trusted and an untrusted vehicle.
        structure : bool
            Whether to order A's nonzeros for OSQP (a batch orders each flight's own instead).
        velocity : ndarray, shape (N, 3), optional
            The vehicles' velocities, m/s: with ``min_speed``, each vehicle in a barrier row gets the
            forward-speed row ``v_hat_i^T s_i >= V_min,i`` (docs/scheme.md (S7b)); None: no such rows.

        Returns
        -------
        Rows
            Obstacle rows, then moving-obstacle rows, then pair rows (coefficients in m, lower bounds in
            m^2/s), then forward-speed rows (unit coefficients, lower bounds in m/s).
        """
        n = len(position)
        veh, obs = self._obstacle_rows(position)
        pairs = self._pair_rows(position)
        diff_o = position[veh] - self.centers[obs]
        h_o = np.einsum("ij,ij->i", diff_o, diff_o) - self.barrier_radii[obs] ** 2
        extra = np.zeros(len(veh))
        k_moving = 0
        if moving is not None and len(moving.index):
            trusted = np.ones(n, bool)
            trusted[moving.index] = False
            pairs = pairs[trusted[pairs[:, 0]] == trusted[pairs[:, 1]]]  # no joint rows across the divide
            mv, mo = self._moving_rows(position, moving, trusted)
            diff_m = position[mv] - moving.center[mo]
            radius = self.pair_distance + moving.grow[mo]
            veh, obs = np.concatenate([veh, mv]), np.concatenate([obs, -1 - mo])
            diff_o = np.concatenate([diff_o, diff_m])
            h_o = np.concatenate([h_o, np.einsum("ij,ij->i", diff_m, diff_m) - radius**2])
            extra = np.concatenate([extra, 2 * np.einsum("ij,ij->i", diff_m, moving.velocity[mo])
                                    + 2 * radius * moving.grow_rate[mo]])
            k_moving = len(mv)
        diff_p = position[pairs[:, 0]] - position[pairs[:, 1]]
        h = np.concatenate([h_o, np.einsum("ij,ij->i", diff_p, diff_p) - self.pair_distance**2])
        lower = -self.config.class_k_gain * h
        lower[:len(extra)] += extra
        speed_veh, direction, floor = self._speed_rows(n, veh, pairs, velocity)
        rows = Rows(n=n, vehicles=veh, obstacles=obs, pairs=pairs, diff_obstacle=diff_o, diff_pair=diff_p,
                    lower=np.concatenate([lower, floor]), data=None, indices=None, indptr=None, key=(),
                    moving=k_moving, speed_vehicles=speed_veh, speed_direction=direction)
        return self._with_structure(rows) if structure else rows

    def _speed_rows(self, n: int, veh: np.ndarray, pairs: np.ndarray, velocity: np.ndarray | None):
        """The forward-speed rows ``v_hat_i^T s_i >= V_min,i`` (docs/scheme.md (S7b)): (vehicles, v_hat, V_min).

        One per vehicle with a speed floor that is in a barrier row and flies at least SPEED_ROW_MIN_MPS.  A
        vehicle in no barrier row keeps its nominal, which no row then changes.
        """
        if self.min_speed is None or velocity is None or len(self.min_speed) != n:
            return np.zeros(0, int), np.zeros((0, 3)), np.zeros(0)
        barred = np.zeros(n, bool)
        barred[veh] = True
        barred[pairs.ravel()] = True
        speed = np.sqrt(np.einsum("ij,ij->i", velocity, velocity))
        which = np.flatnonzero(barred & (self.min_speed > 0) & (speed >= SPEED_ROW_MIN_MPS))
        return which, velocity[which] / speed[which, None], self.min_speed[which]

    def _with_structure(self, rows: Rows) -> Rows:
        """``rows`` with A's nonzeros in CSC order (the structure cached while the rows' pattern stands)."""
        key = (rows.n, rows.vehicles.tobytes(), rows.obstacles.tobytes(), rows.pairs.tobytes(),
               rows.speed_vehicles.tobytes())
        if key != self._structure_key:
            self._structure = _csc_structure(rows.n, rows.vehicles, rows.pairs, rows.speed_vehicles)
            self._structure_key = key
        perm, rows.indices, rows.indptr = self._structure
        rows.data = rows.row_data()[perm]
        rows.key = key
        return rows

    # -- solving -----------------------------------------------------------
    def _settings(self) -> dict:
        tol = self.config.tolerance
        return dict(verbose=False, eps_abs=tol, eps_rel=tol, polishing=False, warm_starting=True,
                    max_iter=20000)

    def _solve_plain(self, rows: Rows, nominal: np.ndarray) -> tuple[np.ndarray | None, float]:
        """The QP as posed: (solution or None, OSQP's run time)."""
        if self._solver is not None and rows.key == self._solver_key:
            # the solver warm-starts from its own last solution and duals
            update(self._solver, q=-nominal, lower=rows.lower, ax=rows.data)
        else:
            self._solver = new_solver()
            self._solver.setup(sp.eye(3 * rows.n, format="csc"), -nominal, rows.matrix(), rows.lower,
                               np.full(rows.count, np.inf), **self._settings())
            self._solver_key = rows.key
            if self._last is not None:
                self._solver.warm_start(x=self._last)
        status, x, run_time = solve(self._solver)
        ok = status in (1, 2) and bool(np.isfinite(x).all())
        return (x if ok else None), run_time

    def _solve_relaxed(self, rows: Rows, nominal: np.ndarray) -> tuple[np.ndarray | None, float, float]:
        """The QP with a penalised slack per row: (solution or None, largest slack, OSQP's run time)."""
        n, k = 3 * rows.n, rows.count
        weights = rows.slack_weight
        p = sp.block_diag([sp.eye(n), sp.diags(2 * weights)], format="csc")
        big = sp.bmat([[rows.matrix(), sp.eye(k)], [None, sp.eye(k)]], format="csc")
        lo = np.concatenate([rows.lower, np.zeros(k)])
        run_time = 0.0
        # The slack weights make P badly scaled; OSQP's Ruiz equilibration can then stall (a vehicle boxed in
        # by symmetric barriers runs out of iterations), and the problem unscaled converges: try both.
        for scaling in (10, 0):
            solver = new_solver()
            solver.setup(p, np.concatenate([-nominal, np.zeros(k)]), big, lo, np.full(2 * k, np.inf),
                         **{**self._settings(), "scaling": scaling})
            res = solver.solve(raise_error=False)
            run_time += res.info.run_time
            if res.info.status_val in (1, 2) and np.all(np.isfinite(res.x)):
                return res.x[:n], float(res.x[n:].max(initial=0.0)), run_time
        return None, 0.0, run_time

    def _quarantine(self, position: np.ndarray, nominal: np.ndarray, bad: np.ndarray):
        """Vehicles with a non-finite state or nominal velocity make no rows and keep a finite velocity.

        They are placed far apart and far beyond every activation range, and
        their nominal becomes their last safe velocity (zero if there is none).
        """
        position, nominal = position.copy(), nominal.copy()
        far = 1e9 * (1.0 + np.abs(self.centers).max(initial=0.0))
        position[bad] = far * np.outer(1.0 + np.arange(bad.sum()), [1.0, 0.0, 0.0])
        last = self._last.reshape(-1, 3) if self._last is not None and self._last.size == nominal.size else None
        keep = last[bad] if last is not None else np.zeros((bad.sum(), 3))
        nominal[bad] = np.where(np.isfinite(keep), keep, 0.0)
        return position, nominal

    @staticmethod
    def _usable(moving: MovingObstacles | None, bad: np.ndarray) -> MovingObstacles | None:
        if moving is None:
            return None
        ok = (np.isfinite(moving.center).all(axis=1) & np.isfinite(moving.velocity).all(axis=1)
              & np.isfinite(moving.grow) & np.isfinite(moving.grow_rate) & ~bad[moving.index])
        if ok.all():
            return moving
        return MovingObstacles(moving.index[ok], moving.center[ok], moving.velocity[ok], moving.grow[ok],
                               moving.grow_rate[ok])

    def _guarded(self, solve, rows: Rows, nominal: np.ndarray) -> tuple:
        """Run a solve; a solver that raises counts as a failed solve (the control loop must go on)."""
        try:
            return solve(rows, nominal)
        except Exception:  # noqa: BLE001 - OSQP raises ValueError, RuntimeError or its own types
            if solve == self._solve_plain:
                self._solver, self._solver_key = None, None
            return (None, 0.0) if solve == self._solve_plain else (None, 0.0, 0.0)

    def filter(self, position: np.ndarray, nominal_velocity: np.ndarray,
               moving: MovingObstacles | None = None, velocity: np.ndarray | None = None) -> SafetyResult:
        """Safe virtual velocity s_c of corrected (41) nearest to ``nominal_velocity``.

        ``min sum_i |s_i - s'_d,i|^2`` subject to the rows of :meth:`constraints`
        (corrected (41): ``h_dot >= -alpha h`` per obstacle and per pair, not the
        printed ``h_dot >= 0``).  Never raises for a failing solver and never returns
        a non-finite velocity: a vehicle whose position or nominal velocity is not
        finite keeps its last safe velocity (or zero), and the step counts as
        'fallback'.

        Parameters
        ----------
        position : ndarray, shape (N, 3)
            Vehicle positions, m.
        nominal_velocity : ndarray, shape (N, 3)
            The formation law's virtual velocity s'_d of (33), m/s.
        moving : MovingObstacles, optional
            The untrusted vehicles, which become moving obstacles for the others.
        velocity : ndarray, shape (N, 3), optional
            The vehicles' velocities, for the forward-speed rows of a filter with ``min_speed``
            (:meth:`constraints`), m/s.

        Returns
        -------
        SafetyResult
            s_c (N, 3) in m/s, the active rows per vehicle, the row count, the status
            ('inactive', 'solved', 'relaxed' or 'fallback'), the largest slack and
            OSQP's run time.
        """
        n = len(position)
        position = np.asarray(position, dtype=float)
        nominal = np.asarray(nominal_velocity, dtype=float).reshape(n, 3)
        bad = ~(np.isfinite(position).all(axis=1) & np.isfinite(nominal).all(axis=1))
        if bad.any():
            position, nominal = self._quarantine(position, nominal, bad)
        moving = self._usable(moving, bad)
        if velocity is not None:
            velocity = np.where(bad[:, None], 0.0, np.asarray(velocity, dtype=float))  # no row for them
            velocity = np.where(np.isfinite(velocity), velocity, 0.0)
        return self.solve_rows(self.constraints(position, moving, velocity=velocity), nominal.ravel(), bad)

    def solve_rows(self, rows: Rows, nominal: np.ndarray, bad: np.ndarray) -> SafetyResult:
        """The QP of :meth:`filter` on rows already built: s_c nearest to ``nominal`` (3 N,), with its status.

        ``bad`` (N,) marks the quarantined vehicles (the step then counts as a fallback).

        The CBF-QP of corrected (41) on the rows ``A_r s >= l_r`` of docs/scheme.md (S7), by :meth:`decide`
        (relaxed to (S9) where that fails).  A row is active where the answer holds it with equality
        to ``A_r s - l_r <= 1e-5 max(1, |l_r|)``; an obstacle row counts for its vehicle, a pair row for both.

        Parameters
        ----------
        rows : Rows
            The rows, as :meth:`constraints` makes them.
        nominal : ndarray, shape (3 N,)
            The nominal velocity s'_d of (33), stacked, m/s.
        bad : ndarray of bool, shape (N,)
            The quarantined vehicles.

        Returns
        -------
        SafetyResult
            s_c (N, 3) in m/s, the active rows per vehicle, the row count, the status, the largest slack and
            OSQP's run time, as :meth:`filter` returns them.
        """
        n = rows.n
        x, status, slack, run_time = self.decide(rows, nominal, bad)
        active = np.zeros(n, int)
        if rows.count == 0:
            return SafetyResult(x.reshape(n, 3), active, 0, status, 0.0, 0.0)
        tight = rows.values(x) - rows.lower <= 1e-5 * np.maximum(1.0, np.abs(rows.lower))
        k_obs = len(rows.vehicles)
        np.add.at(active, rows.vehicles[tight[:k_obs]], 1)
        np.add.at(active, rows.pairs[tight[k_obs:rows.barrier_count]].ravel(), 1)
        return SafetyResult(x.reshape(n, 3), active, rows.count, status, slack, run_time)

    def decide(self, rows: Rows, nominal: np.ndarray, bad: np.ndarray) -> tuple[np.ndarray, str, float, float]:
        """The answer of :meth:`solve_rows`: (s_c (3 N,), status, largest slack, OSQP's run time).

        The CBF-QP of corrected (41), ``min |s - s'_d|^2`` over the rows of docs/scheme.md (S7), on this
        filter's OSQP object (warm-started; only the numbers updated while the rows' pattern is the same).
        Where it fails it is solved again with a slack per row, (S9); where that fails too the last answer
        is kept if it is finite and of the same size, the nominal otherwise.  With no rows the answer is
        the nominal.  The answer becomes the last answer.

        Parameters
        ----------
        rows : Rows
            The rows, as :meth:`constraints` makes them.
        nominal : ndarray, shape (3 N,)
            The nominal velocity s'_d of (33), stacked, m/s.
        bad : ndarray of bool, shape (N,)
            The quarantined vehicles: any of them makes the status 'fallback'.

        Returns
        -------
        velocity : ndarray, shape (3 N,)
            s_c, stacked, m/s.
        status : str
            'inactive' (no rows), 'solved', 'relaxed' (solved with slack) or 'fallback' (neither solved, or a
            quarantined vehicle).
        max_slack : float
            The largest slack of (S9), 0 unless relaxed.
        run_time : float
            OSQP's own run time of this call's solves, s.
        """
        if rows.count == 0:
            self._last = nominal.copy()
            return self._last, "fallback" if bad.any() else "inactive", 0.0, 0.0
        x, run_time = self._guarded(self._solve_plain, rows, nominal)
        status, slack = "solved", 0.0
        if x is None:
            x, slack, extra = self._guarded(self._solve_relaxed, rows, nominal)
            status, run_time = "relaxed", run_time + extra
        if x is None:
            last_ok = self._last is not None and self._last.shape == nominal.shape and np.all(np.isfinite(self._last))
            x = self._last if last_ok else nominal
            status = "fallback"
        elif bad.any():
            status = "fallback"
        self._last = x.copy()
        return x, status, slack, run_time
