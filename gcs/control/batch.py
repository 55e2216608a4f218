"""Several independent flights as one fleet: the groups of a batched controller.

A batch of B flights is flown by one :class:`gcs.control.controller.FormationController` over all their
vehicles, so that every per-vehicle step (observers, formation law, command filter, (43), allocation) runs
once, vectorised, for the batch.  Nothing couples two flights:

- each vehicle has a group (its flight), and so has each obstacle.  The safety filters here,
  :class:`GroupedCBF` and :class:`GroupedRobust`, build their rows only from candidates within a group:
  no pair row joins vehicles of two flights, and no obstacle row joins a vehicle to another flight's
  obstacle, whatever their positions (two flights may fly through the same space);
- each group's rows are one QP of their own, solved by that flight's own filter (its OSQP object, warm start,
  row hysteresis and fallbacks), so each flight's status, relaxed steps and causes are its own;
- the formation graph is block-diagonal (:func:`block_graph`) and each flight has its own leader reference
  (:class:`GroupReference`).

Each group's QP is the one its flight would pose alone: the same rows in the same order, solved by the same
solver with the same history, so its answer is the one the flight would get alone (tested, bit for bit, in
tests/test_campaign_batch.py).  The robust filter's culling takes its reach over the whole batch; the rows it
keeps are those no certificate covers, checked row by row, which is the same set as alone.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from .cbf import CBFSafetyFilter, MovingObstacles, Rows, SafetyResult, _csc_structure
from .graph import FormationGraph
from .reference import ReferenceSample
from .robust import BIG, INPUT_ROWS, SPEED_ROWS, RobustBarrierFilter, RobustResult


def block_graph(graphs: list[FormationGraph]) -> FormationGraph:
    """The block-diagonal graph of several flights' graphs: no edge between two flights, each pinned as alone.

    ``A_r`` and ``S`` of the batch are the flights' own on the diagonal, docs/campaigns.md (B2), so
    ``L_r + S`` of (28) is block-diagonal too and each flight's formation law reads only its own vehicles.

    Parameters
    ----------
    graphs : list of FormationGraph
        Each flight's graph, in flight order.

    Returns
    -------
    FormationGraph
        Adjacency ``diag(A_r^0, ..., A_r^(B-1))`` (CSR) and the flights' pinning weights one after another.
    """
    return FormationGraph(adjacency=sp.block_diag([g.adjacency for g in graphs], format="csr"),
                          pinning=np.concatenate([g.pinning for g in graphs]))


def group_starts(counts) -> np.ndarray:
    """Index of each group's first member, and the total at the end: (B + 1,).

    ``start_b`` of docs/campaigns.md (B1): ``start_0 = 0``, ``start_(b+1) = start_b + n_b``.

    Parameters
    ----------
    counts : array_like of int, shape (B,)
        Members per group ``n_b`` (vehicles or obstacles per flight), in order.

    Returns
    -------
    ndarray of int, shape (B + 1,)
        Group b's members are ``start_b`` to ``start_(b+1) - 1``; the last entry is the total.
    """
    return np.concatenate([[0], np.cumsum(np.asarray(counts, dtype=int))]).astype(int)


def groups_of(counts) -> np.ndarray:
    """The group of each member, from the groups' sizes.

    ``group(i)`` of docs/campaigns.md (B1): ``b`` for ``start_b <= i < start_(b+1)``.

    Parameters
    ----------
    counts : array_like of int, shape (B,)
        Members per group ``n_b``, in order.

    Returns
    -------
    ndarray of int, shape (sum of counts,)
        The group ``b`` of each member, non-decreasing.
    """
    return np.repeat(np.arange(len(counts)), np.asarray(counts, dtype=int))


class GroupReference:
    """The leader references of a batch, per vehicle: ``reference(t)`` has positions (N, 3).

    ``references`` are the distinct references; ``index`` (N,) names each vehicle's.
    """

    def __init__(self, references: list, index):
        self.references = list(references)
        self.index = np.asarray(index, dtype=int)

    def __call__(self, t: float) -> ReferenceSample:
        samples = [ref(t) for ref in self.references]
        if len(samples) == 1:
            s = samples[0]
            n = len(self.index)
            return ReferenceSample(np.broadcast_to(s.position, (n, 3)), np.broadcast_to(s.velocity, (n, 3)),
                                   np.broadcast_to(s.acceleration, (n, 3)))
        stack = [np.stack([getattr(s, name) for s in samples])[self.index] for name in
                 ("position", "velocity", "acceleration")]
        return ReferenceSample(*stack)


def _intra_pairs(starts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Every (i, j), i < j, within a group, sorted."""
    i, j = [], []
    for a, e in zip(starts[:-1], starts[1:]):
        ii, jj = np.triu_indices(e - a, 1)
        i.append(ii + a), j.append(jj + a)
    return (np.concatenate(i).astype(int), np.concatenate(j).astype(int)) if i else (np.zeros(0, int),) * 2


def _intra_obstacles(starts: np.ndarray, obstacle_starts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Every (vehicle, obstacle) within a group, sorted by vehicle, then obstacle."""
    veh, obs = [], []
    for a, e, oa, oe in zip(starts[:-1], starts[1:], obstacle_starts[:-1], obstacle_starts[1:]):
        vv, oo = np.meshgrid(np.arange(a, e), np.arange(oa, oe), indexing="ij")
        veh.append(vv.ravel()), obs.append(oo.ravel())
    return (np.concatenate(veh).astype(int), np.concatenate(obs).astype(int)) if veh else (np.zeros(0, int),) * 2


@dataclass
class GroupedSafetyResult(SafetyResult):
    """A batch's CBF-QP step: the fleet's velocity and active rows, and each flight's own result."""

    groups: list[SafetyResult] = field(default_factory=list)


@dataclass
class GroupedRobustResult(RobustResult):
    """A batch's robust filter step: the fleet's input, and each flight's own result."""

    groups: list[RobustResult] = field(default_factory=list)


_ORDER = {"inactive": 0, "solved": 1, "widened": 2, "relaxed": 3, "fallback": 4}


def _worst(statuses: list[str]) -> str:
    return max(statuses, key=lambda s: _ORDER.get(s, 0)) if statuses else "inactive"


class GroupedCBF(CBFSafetyFilter):
    """The CBF-QP (41) of a batch of flights: rows within a group only, one QP per group (module docstring).

    Parameters
    ----------
    members : list of CBFSafetyFilter
        Each flight's filter, with its own obstacles; it solves its group's QP.
    counts : list of int
        Vehicles per flight, in order.
    """

    def __init__(self, members: list[CBFSafetyFilter], counts):
        config = members[0].config
        self.members = members
        self.starts = group_starts(counts)
        self.obstacle_starts = group_starts([len(m.centers) for m in members])
        floors = [np.zeros(c) if m.min_speed is None else m.min_speed for m, c in zip(members, counts)]
        super().__init__(np.concatenate([m.centers for m in members]),
                         np.concatenate([m.barrier_radii - config.margin_m for m in members]), config,
                         np.concatenate(floors))
        self._tree = None
        self.group = groups_of(counts)
        self._cand_pairs = _intra_pairs(self.starts)
        self._cand_obstacles = _intra_obstacles(self.starts, self.obstacle_starts)

    def _obstacles_within(self, position: np.ndarray, gap: float) -> tuple[np.ndarray, np.ndarray]:
        veh, obs = self._cand_obstacles
        d = position[veh] - self.centers[obs]
        close = np.sqrt(np.einsum("ij,ij->i", d, d)) - self.barrier_radii[obs] <= gap
        return veh[close], obs[close]

    def _pair_rows(self, position: np.ndarray) -> np.ndarray:
        i, j = self._cand_pairs
        if not len(i):
            return np.zeros((0, 2), int)
        return self._active_pairs(position, i, j)

    def filter(self, position: np.ndarray, nominal_velocity: np.ndarray,
               moving: MovingObstacles | None = None, velocity: np.ndarray | None = None) -> GroupedSafetyResult:
        """Each flight's safe velocity s_c, as its own filter would give it (:meth:`CBFSafetyFilter.filter`).

        The CBF-QP of corrected (41) with the pair rows, docs/scheme.md (S7), its rows built for the batch at
        once and only within a flight, docs/campaigns.md (B3).  Each flight's rows, renumbered to its own
        vehicles and obstacles and in the order its own :meth:`CBFSafetyFilter.constraints` makes them, are
        one QP solved by that flight's :meth:`CBFSafetyFilter.decide` (its OSQP object, warm start and the
        relaxed form, docs/scheme.md (S9)).  A row counts as active where ``A_r s - l_r <= 1e-5 max(1, |l_r|)``,
        as :meth:`CBFSafetyFilter.solve_rows` counts it.  Where any vehicle's position or nominal velocity is
        not finite, each flight is filtered alone by its own :meth:`CBFSafetyFilter.filter`.

        Moving obstacles (untrusted vehicles) are not batched: a batch has none.

        Parameters
        ----------
        position : ndarray, shape (N, 3)
            The batch's vehicle positions, flight after flight, m.
        nominal_velocity : ndarray, shape (N, 3)
            The formation law's virtual velocity s'_d of (33), m/s.
        moving : MovingObstacles, optional
            Must be None or empty: a ``ValueError`` otherwise (flights with link faults fly alone).
        velocity : ndarray, shape (N, 3), optional
            The vehicles' velocities, for the forward-speed rows of flights with a speed floor, m/s.

        Returns
        -------
        GroupedSafetyResult
            The batch's s_c (N, 3) in m/s and active rows per vehicle; the row count, solve time summed over
            the flights, the worst status and the largest slack; and each flight's own
            :class:`SafetyResult` in ``groups``.
        """
        if moving is not None and len(moving.index):
            raise ValueError("a batched CBF-QP takes no moving obstacles (flights with link faults fly alone)")
        n = len(position)
        position = np.asarray(position, dtype=float)
        nominal = np.asarray(nominal_velocity, dtype=float).reshape(n, 3)
        bad = ~(np.isfinite(position).all(axis=1) & np.isfinite(nominal).all(axis=1))
        if bad.any():  # rare: each flight by itself
            return self._each(position, nominal, velocity)
        # each flight's QP gets its own structure
        rows = self.constraints(position, structure=False, velocity=velocity)
        k_obs, k_bar = len(rows.vehicles), rows.barrier_count
        v_cut = np.searchsorted(rows.vehicles, self.starts)
        p_cut = np.searchsorted(rows.pairs[:, 0], self.starts) if len(rows.pairs) else np.zeros_like(self.starts)
        s_cut = np.searchsorted(rows.speed_vehicles, self.starts)
        # each row in its flight's own indices, row by row
        veh = rows.vehicles - self.starts[self.group[rows.vehicles]]
        obs = rows.obstacles - self.obstacle_starts[self.group[rows.vehicles]]
        pairs = rows.pairs - self.starts[self.group[rows.pairs[:, 0]]][:, None]
        speed = rows.speed_vehicles - self.starts[self.group[rows.speed_vehicles]]
        lower_o, lower_p, lower_s = rows.lower[:k_obs], rows.lower[k_obs:k_bar], rows.lower[k_bar:]
        safe = np.empty((n, 3))
        results = []
        clean = np.zeros(0, bool)
        for b, member in enumerate(self.members):
            a, e = self.starts[b], self.starts[b + 1]
            o, p, q = slice(v_cut[b], v_cut[b + 1]), slice(p_cut[b], p_cut[b + 1]), slice(s_cut[b], s_cut[b + 1])
            nb = e - a
            sub = Rows(n=nb, vehicles=veh[o], obstacles=obs[o], pairs=pairs[p], diff_obstacle=rows.diff_obstacle[o],
                       diff_pair=rows.diff_pair[p], lower=np.concatenate([lower_o[o], lower_p[p], lower_s[q]]),
                       data=None, indices=None, indptr=None, key=(), speed_vehicles=speed[q],
                       speed_direction=rows.speed_direction[q])
            x, status, slack, run_time = member.decide(member._with_structure(sub), nominal[a:e].ravel(), clean)
            safe[a:e] = x.reshape(nb, 3)
            results.append(SafetyResult(safe[a:e], None, sub.count, status, slack, run_time))
        active = np.zeros(n, int)
        if rows.count:  # the rows each answer holds with equality, as CBFSafetyFilter.solve_rows counts them
            tight = rows.values(safe) - rows.lower <= 1e-5 * np.maximum(1.0, np.abs(rows.lower))
            np.add.at(active, rows.vehicles[tight[:k_obs]], 1)
            np.add.at(active, rows.pairs[tight[k_obs:k_bar]].ravel(), 1)
        for b, res in enumerate(results):
            res.active = active[self.starts[b]:self.starts[b + 1]]
            res.velocity = res.velocity.copy()
        return self._combined(safe, active, results)

    def _each(self, position, nominal, velocity=None) -> GroupedSafetyResult:
        results = [m.filter(position[a:e], nominal[a:e], velocity=None if velocity is None else velocity[a:e])
                   for m, a, e in zip(self.members, self.starts[:-1], self.starts[1:])]
        return self._combined(np.concatenate([r.velocity for r in results]),
                              np.concatenate([r.active for r in results]), results)

    @staticmethod
    def _combined(velocity, active, results) -> GroupedSafetyResult:
        return GroupedSafetyResult(velocity, active, sum(r.rows for r in results),
                                   _worst([r.status for r in results]), max(r.max_slack for r in results),
                                   sum(r.solve_time_s for r in results), groups=results)


class GroupedRobust(RobustBarrierFilter):
    """The robust barrier filter of a batch of flights: rows within a group, one QP per group (module docstring).

    The first try (the input box around the nominal) is built for the whole batch at once and each group's QP
    solved by that flight's own filter; a flight whose first try fails goes on alone from its second
    (:meth:`RobustBarrierFilter.filter` with ``skip=1``), as it would have.

    Parameters
    ----------
    members : list of RobustBarrierFilter
        Each flight's filter, with its own obstacles, names and solver.
    counts : list of int
        Vehicles per flight, in order.
    """

    def __init__(self, members: list[RobustBarrierFilter], counts):
        from .model import FleetLimits
        first = members[0]
        self.members = members
        self.starts = group_starts(counts)
        self.obstacle_starts = group_starts([len(m.centers) for m in members])
        cat = lambda name: np.concatenate([getattr(m.limits, name) for m in members])  # noqa: E731
        limits = FleetLimits(*(cat(name) for name in ("thrust_min", "thrust_max", "bank_max", "load_factor_min",
                                                      "load_factor_max")))
        stall = np.concatenate([np.where(m.v_min > 0, m.v_min - m.config.stall_margin_mps, 0.0) for m in members])
        super().__init__(np.concatenate([m.centers for m in members]),
                         np.concatenate([m.radii - first.config.margin_m for m in members]), first.config, limits,
                         np.concatenate([m.mass for m in members]), stall, first.g, first.v_floor,
                         np.concatenate([m.drag for m in members]), sum((m.names for m in members), []),
                         sum((m.obstacle_names for m in members), []))
        self.v_min = np.concatenate([m.v_min for m in members])  # exactly the members' own
        self.group = groups_of(counts)
        self._vehicle_rows: dict[int, np.ndarray] = {}
        self._cand_pairs = _intra_pairs(self.starts)
        self._cand_obstacles = _intra_obstacles(self.starts, self.obstacle_starts)

    @property
    def previous(self):
        """The batch's last filtered input, the centre of the widened boxes of docs/robust-filter.md (R4).

        Set by every step (each flight's own filter keeps its own part); setting it to None clears every
        flight's filter's too, so that no flight widens around, or warm-starts from, an input of before.

        Returns
        -------
        ndarray, shape (N, 3) or None
            u in g, flight after flight; None before the first step.
        """
        return self._previous

    @previous.setter
    def previous(self, value):
        self._previous = value
        if value is None:
            for m in getattr(self, "members", []):
                m.previous = None

    def _near_obstacles(self, position, reach: float) -> tuple[np.ndarray, np.ndarray]:
        """(vehicle, obstacle) of one flight within ``reach`` of the obstacle's centre."""
        cv, co = self._cand_obstacles
        close = np.linalg.norm(position[cv] - self.centers[co], axis=1) <= reach
        return cv[close], co[close]

    def _near_pairs(self, position, reach: float) -> np.ndarray:
        """Vehicle pairs (i < j) of one flight within ``reach`` of each other, (K, 2)."""
        i, j = self._cand_pairs
        close = np.linalg.norm(position[i] - position[j], axis=1) <= reach
        return np.stack([i[close], j[close]], axis=1)

    def filter(self, position, velocity, nominal, rot, drift, box, rate_bound, horizon: float,
               moving: MovingObstacles | None = None, skip: int = 0, at_sample=False,
               lag=None) -> GroupedRobustResult:
        """Each flight's filtered input, as its own filter would give it (:meth:`RobustBarrierFilter.filter`).

        The first try's rows are built for the batch at once; each group's QP is assembled as its filter's
        :meth:`RobustBarrierFilter._assemble` would (the same rows in the same order) and solved by that
        filter's solver; the answers are checked against their rows (:meth:`RobustBarrierFilter._feasible`)
        and their margins taken for the whole batch at once.

        The first try is the high-order barrier rows docs/robust-filter.md (R4), the input and speed rows and
        the box of ``nominal_box_g`` around the flyable input nearest the nominal, with the rows no certificate
        (R6) covers, all within a flight, docs/campaigns.md (B3).  A flight whose first try fails goes on
        alone from its second try (:meth:`RobustBarrierFilter.filter` with ``skip=1``), its first try's solve
        time added to its result's.  Where any vehicle's position, velocity or nominal is not finite, each
        flight is filtered alone from its first try.

        Parameters
        ----------
        position : ndarray, shape (N, 3)
            The batch's vehicle positions, flight after flight, m.
        velocity : ndarray, shape (N, 3)
            Vehicle velocities, m/s.
        nominal : array_like, shape (N, 3)
            The nominal equivalent input u of (43), in g.
        rot : ndarray, shape (N, 3, 3)
            Wind axes the input is applied in (``G = g rot``, the corrected (7)).
        drift : ndarray, shape (N, 3)
            F at the velocity, m/s^2.
        box : tuple of ndarray, each shape (N, 3)
            The disturbance's (lower, upper) at the sample, m/s^2.
        rate_bound : ndarray, shape (N,)
            Bound on |d'|, m/s^3.
        horizon : float or ndarray, shape (N,)
            Each vehicle's window, s, as :meth:`RobustBarrierFilter.filter` takes it; each flight's own
            filter gets its slice.
        moving : MovingObstacles, optional
            Must be None or empty: a ``ValueError`` otherwise (flights with link faults fly alone).
        skip : int
            Not used: the batch always makes the first try itself (the argument keeps the signature of
            :meth:`RobustBarrierFilter.filter`).
        at_sample : bool or ndarray of bool, shape (N,)
            Whether each vehicle's command takes effect at the state given, as :meth:`RobustBarrierFilter.filter`
            takes it.
        lag : tuple of (Reach, ndarray), optional
            An autopilot's lag, as :meth:`RobustBarrierFilter.filter` takes it: each flight then flies its own
            filter with its slice of it.

        Returns
        -------
        GroupedRobustResult
            The batch's u (N, 3) in g; the worst status, the row count and solve time summed over the
            flights, the causes of all of them, the largest slack; and each flight's own
            :class:`RobustResult` in ``groups``.
        """
        if moving is not None and len(moving.index):
            raise ValueError("a batched robust filter takes no moving obstacles (flights with link faults fly alone)")
        n, count = len(position), len(self.members)
        horizon = np.broadcast_to(np.asarray(horizon, dtype=float), (n,))
        at_sample = np.broadcast_to(np.asarray(at_sample, dtype=bool), (n,))
        nominal = np.asarray(nominal, dtype=float).reshape(n, 3)
        bad = ~(np.isfinite(position).all(1) & np.isfinite(velocity).all(1) & np.isfinite(nominal).all(1))
        if bad.any() or lag is not None:  # rare, or an autopilot's lag: each flight by itself
            return self._combined([m.filter(position[a:e], velocity[a:e], nominal[a:e], rot[a:e], drift[a:e],
                                            (box[0][a:e], box[1][a:e]), rate_bound[a:e], horizon[a:e], None,
                                            at_sample=at_sample[a:e],
                                            lag=None if lag is None else (lag[0].of(slice(a, e)), lag[1][a:e]))
                                   for m, a, e in zip(self.members, self.starts[:-1], self.starts[1:])])
        lo, hi = box
        ev = np.sqrt(3.0) * self.config.velocity_noise_mps
        if ev:  # as RobustBarrierFilter.filter
            speed = np.linalg.norm(velocity, axis=1)
            turn = np.minimum(2.0, 2 * ev / np.maximum(speed - ev, self.v_floor))
            extra = (self.g * self._u_max(nominal) * turn)[:, None]
            lo, hi = lo - extra, hi + extra
        d_abs = np.linalg.norm(np.maximum(np.abs(lo), np.abs(hi)), axis=1)
        centre = self._flyable(nominal)
        self._window, self._at_sample = False, at_sample
        rows = self._rows(position, velocity, nominal, centre, rot, drift, (lo, hi), d_abs, rate_bound, horizon,
                          self.config.nominal_box_g, None)
        # the vehicle rows (input and speed) of every vehicle, as _assemble makes them
        vcoef = rows["coef"].copy()
        vcoef[:, SPEED_ROWS:, :] = 0.0
        vcoef[:, SPEED_ROWS:, 0] = rows["speed_coef"]
        vlo, vhi = rows["lo"].copy(), rows["hi"].copy()
        vlo[:, SPEED_ROWS:], vhi[:, SPEED_ROWS:] = rows["speed_lower"], BIG
        speed_rows = np.bincount(self.group, (rows["speed_lower"] > -BIG / 2).sum(axis=1), count).astype(int)
        # barrier rows by flight: single-vehicle rows, then pair rows, each in the order _rows made them
        kind, first, second = rows["kind"], rows["first"], rows["second"]
        c_i, c_j, lower = rows["c_i"], rows["c_j"], rows["lower"]
        single = kind != 1
        s_idx, p_idx = np.flatnonzero(single), np.flatnonzero(~single)
        s_idx = s_idx[np.argsort(self.group[first[s_idx]], kind="stable")]
        p_idx = p_idx[np.argsort(self.group[first[p_idx]], kind="stable")]
        s_cut = np.searchsorted(self.group[first[s_idx]], np.arange(count + 1))
        p_cut = np.searchsorted(self.group[first[p_idx]], np.arange(count + 1))
        s_data, s_lower = c_i[s_idx], lower[s_idx]
        s_local = first[s_idx] - self.starts[self.group[first[s_idx]]]
        p_data, p_lower = np.hstack([c_i[p_idx], c_j[p_idx]]), lower[p_idx]
        p_local = np.stack([first[p_idx], second[p_idx]], axis=1) - self.starts[self.group[first[p_idx]]][:, None]
        e_group = self.group[rows["eps_first"]]
        e_idx = np.argsort(e_group, kind="stable")
        e_cut = np.searchsorted(e_group[e_idx], np.arange(count + 1))
        big = np.full(len(kind), BIG)
        u = np.zeros((n, 3))
        answers, times = [], []
        for b, member in enumerate(self.members):
            a, e = self.starts[b], self.starts[b + 1]
            nb = e - a
            s0, s1, p0, p1 = s_cut[b], s_cut[b + 1], p_cut[b], p_cut[b + 1]
            vehicle_rows = self._vehicle_rows.get(nb)
            if vehicle_rows is None:
                vehicle_rows = self._vehicle_rows[nb] = np.repeat(np.arange(nb), INPUT_ROWS)
            veh_rows = np.concatenate([vehicle_rows, s_local[s0:s1]])
            pair_rows = p_local[p0:p1]
            key = (nb, veh_rows.tobytes(), pair_rows.tobytes())
            if key != member._structure_key:
                member._structure = _csc_structure(nb, veh_rows, pair_rows)
                member._structure_key = key
            perm, indices, indptr = member._structure
            data = np.concatenate([vcoef[a:e].reshape(-1), s_data[s0:s1].ravel(), p_data[p0:p1].ravel()])[perm]
            low = np.concatenate([vlo[a:e].ravel(), s_lower[s0:s1], p_lower[p0:p1]])
            up = np.concatenate([vhi[a:e].ravel(), big[: s1 - s0 + p1 - p0]])
            qp = dict(n=nb, data=data, indices=indices, indptr=indptr, lower=low, upper=up, key=key, rows=len(low))
            x, t = member._solve(qp, nominal[a:e], check=False)
            answers.append(x)
            times.append(t)
            if x is not None:
                u[a:e] = x.reshape(nb, 3)
        # every answer against its rows at once (RobustBarrierFilter._feasible), and its margins (_margins)
        ax = np.einsum("nrk,nk->nr", vcoef, u)
        tol = 1e-5 * np.maximum(1.0, np.abs(vlo).clip(max=1e6))
        vehicle_ok = ((ax >= vlo - tol) & (ax <= vhi + tol)).all(axis=1)
        other = np.where(kind == 1, second, first)
        gap = np.einsum("ij,ij->i", c_i, u[first]) + np.where(kind == 1, np.einsum("ij,ij->i", c_j, u[other]), 0.0)
        gap = gap - lower
        barrier_ok = gap >= -1e-5 * np.maximum(1.0, np.abs(lower).clip(max=1e6))
        failing = np.bincount(self.group, ~vehicle_ok, count) + np.bincount(self.group[first], ~barrier_ok, count)
        margin = np.full(n, np.inf)
        np.minimum.at(margin, first, gap)
        np.minimum.at(margin, second[kind == 1], gap[kind == 1])
        results = []
        for b, member in enumerate(self.members):
            a, e = self.starts[b], self.starts[b + 1]
            if answers[b] is not None and failing[b] == 0:
                member.previous = u[a:e].copy()
                res = RobustResult(u[a:e].copy(), "solved", int(s_cut[b + 1] - s_cut[b] + p_cut[b + 1] - p_cut[b]
                                                                 + speed_rows[b]),
                                   solve_time_s=times[b], tightening=rows["eps"][e_idx[e_cut[b]:e_cut[b + 1]]],
                                   barrier_margin=margin[a:e].copy())
            else:  # its first try failed: it goes on alone from the second, as it would have
                res = member.filter(position[a:e], velocity[a:e], nominal[a:e], rot[a:e], drift[a:e],
                                    (box[0][a:e], box[1][a:e]), rate_bound[a:e], horizon[a:e], None, skip=1,
                                    at_sample=at_sample[a:e])
                res = RobustResult(res.input, res.status, res.rows, res.causes, res.max_slack,
                                   res.solve_time_s + times[b], res.tightening, res.barrier_margin)
            results.append(res)
        return self._combined(results)

    def _combined(self, results: list[RobustResult]) -> GroupedRobustResult:
        u = np.concatenate([r.input for r in results])
        self._previous = u.copy()
        return GroupedRobustResult(u, _worst([r.status for r in results]), sum(r.rows for r in results),
                                   sorted({c for r in results for c in r.causes}),
                                   max(r.max_slack for r in results), sum(r.solve_time_s for r in results),
                                   groups=results)
