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

Each group's QP is the one its flight would pose alone: the same rows in the same order, the same solver
state, so its answer is the one the flight would get alone, up to floating-point rounding (tested in
tests/test_campaign_batch.py).  Culling uses bounds taken over the whole batch; the rows it keeps are those
no bound certifies, which is the same set.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from .cbf import CBFSafetyFilter, MovingObstacles, Rows, SafetyResult, _csc_structure
from .graph import FormationGraph
from .model import project_input
from .reference import ReferenceSample
from .robust import RobustBarrierFilter, RobustResult


def block_graph(graphs: list[FormationGraph]) -> FormationGraph:
    """The block-diagonal graph of several flights' graphs: no edge between two flights, each pinned as alone."""
    return FormationGraph(adjacency=sp.block_diag([g.adjacency for g in graphs], format="csr"),
                          pinning=np.concatenate([g.pinning for g in graphs]))


def group_starts(counts) -> np.ndarray:
    """Index of each group's first member, and the total at the end: (B + 1,)."""
    return np.concatenate([[0], np.cumsum(np.asarray(counts, dtype=int))]).astype(int)


def groups_of(counts) -> np.ndarray:
    """The group of each member, from the groups' sizes."""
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
        super().__init__(np.concatenate([m.centers for m in members]),
                         np.concatenate([m.barrier_radii - config.margin_m for m in members]), config)
        self._tree = None
        self._cand_pairs = _intra_pairs(self.starts)
        self._cand_obstacles = _intra_obstacles(self.starts, self.obstacle_starts)

    def _obstacles_within(self, position: np.ndarray, gap: float) -> tuple[np.ndarray, np.ndarray]:
        veh, obs = self._cand_obstacles
        d = position[veh] - self.centers[obs]
        close = np.sqrt(np.einsum("ij,ij->i", d, d)) - self.barrier_radii[obs] <= gap
        return veh[close], obs[close]

    def _pair_rows(self, position: np.ndarray) -> np.ndarray:
        n = len(position)
        i, j = self._cand_pairs
        if not len(i):
            return np.zeros((0, 2), int)
        reach = self.pair_distance + self.config.pair_activation_range_m
        wide = reach + self.config.activation_hysteresis_m
        d = position[i] - position[j]
        dist = np.sqrt(np.einsum("ij,ij->i", d, d))
        within = dist <= wide
        i, j, dist = i[within], j[within], dist[within]
        keep = self._hysteresis("pair", i * n + j, dist, reach)
        return np.stack([i[keep], j[keep]], axis=1)

    def filter(self, position: np.ndarray, nominal_velocity: np.ndarray,
               moving: MovingObstacles | None = None) -> GroupedSafetyResult:
        """Each flight's safe velocity s_c, as its own filter would give it (:meth:`CBFSafetyFilter.filter`).

        Moving obstacles (untrusted vehicles) are not batched: a batch has none.
        """
        if moving is not None and len(moving.index):
            raise ValueError("a batched CBF-QP takes no moving obstacles (flights with link faults fly alone)")
        n = len(position)
        position = np.asarray(position, dtype=float)
        nominal = np.asarray(nominal_velocity, dtype=float).reshape(n, 3)
        bad = ~(np.isfinite(position).all(axis=1) & np.isfinite(nominal).all(axis=1))
        if bad.any():  # rare: each flight by itself
            return self._each(position, nominal)
        rows = self.constraints(position)
        k_obs = len(rows.vehicles)
        v_cut = np.searchsorted(rows.vehicles, self.starts)
        p_cut = np.searchsorted(rows.pairs[:, 0], self.starts) if len(rows.pairs) else np.zeros_like(self.starts)
        velocity = np.empty((n, 3))
        active = np.zeros(n, int)
        results = []
        for b, member in enumerate(self.members):
            a, e = self.starts[b], self.starts[b + 1]
            oa = self.obstacle_starts[b]
            v0, v1, p0, p1 = v_cut[b], v_cut[b + 1], p_cut[b], p_cut[b + 1]
            veh, obs, pairs = rows.vehicles[v0:v1] - a, rows.obstacles[v0:v1] - oa, rows.pairs[p0:p1] - a
            diff_o, diff_p = rows.diff_obstacle[v0:v1], rows.diff_pair[p0:p1]
            lower = np.concatenate([rows.lower[v0:v1], rows.lower[k_obs + p0:k_obs + p1]])
            nb = e - a
            key = (nb, veh.tobytes(), obs.tobytes(), pairs.tobytes())
            if key != member._structure_key:
                member._structure = _csc_structure(nb, veh, pairs)
                member._structure_key = key
            perm, indices, indptr = member._structure
            data = np.concatenate([(2 * diff_o).ravel(), np.hstack([2 * diff_p, -2 * diff_p]).ravel()])[perm]
            sub = Rows(n=nb, vehicles=veh, obstacles=obs, pairs=pairs, diff_obstacle=diff_o, diff_pair=diff_p,
                       lower=lower, data=data, indices=indices, indptr=indptr, key=key)
            res = member.solve_rows(sub, nominal[a:e].ravel(), np.zeros(nb, bool))
            velocity[a:e], active[a:e] = res.velocity, res.active
            results.append(res)
        return self._combined(velocity, active, results)

    def _each(self, position, nominal) -> GroupedSafetyResult:
        results = [m.filter(position[a:e], nominal[a:e]) for m, a, e in
                   zip(self.members, self.starts[:-1], self.starts[1:])]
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
        self._cand_pairs = _intra_pairs(self.starts)
        self._cand_obstacles = _intra_obstacles(self.starts, self.obstacle_starts)

    @property
    def previous(self):
        return self._previous

    @previous.setter
    def previous(self, value):
        self._previous = value
        if value is None:
            for m in getattr(self, "members", []):
                m.previous = None

    def _candidates(self, position, velocity, a_bound, horizon):
        n = len(position)
        speed = np.linalg.norm(velocity, axis=1)
        v_top, a_top = speed.max(initial=0.0), a_bound.max(initial=0.0)
        veh = obs = np.zeros(0, int)
        if len(self.centers):
            reach = self._reach(a_top, v_top, self.radii.max(), horizon)
            cv, co = self._cand_obstacles
            close = np.linalg.norm(position[cv] - self.centers[co], axis=1) <= reach
            veh, obs = cv[close], co[close]
            keep = ~self._certified(position[veh] - self.centers[obs], velocity[veh], self.radii[obs],
                                    a_bound[veh], horizon)
            veh, obs = veh[keep], obs[keep]
        pairs = np.zeros((0, 2), int)
        i, j = self._cand_pairs
        if n > 1 and len(i):
            spread = np.linalg.norm(velocity - velocity.mean(axis=0), axis=1).max()
            reach = self._reach(2 * a_top, 2 * spread, self.pair_distance, horizon)
            close = np.linalg.norm(position[i] - position[j], axis=1) <= reach
            i, j = i[close], j[close]
            keep = ~self._certified(position[i] - position[j], velocity[i] - velocity[j],
                                    np.full(len(i), self.pair_distance), a_bound[i] + a_bound[j], horizon)
            pairs = np.stack([i[keep], j[keep]], axis=1)
        return veh, obs, pairs

    def _group_rows(self, rows: dict, order: np.ndarray, cut: np.ndarray, eps_order, eps_cut, b: int) -> dict:
        """The rows of group b, in the order its own filter builds them, with its own indices."""
        a, e, oa = self.starts[b], self.starts[b + 1], self.obstacle_starts[b]
        sel = order[cut[b]:cut[b + 1]]
        kind = rows["kind"][sel]
        second = rows["second"][sel]
        second = np.where(kind == 0, second - oa, np.where(kind == 1, second - a, second))
        return dict(n=e - a, coef=rows["coef"][a:e], lo=rows["lo"][a:e], hi=rows["hi"][a:e], down=rows["down"][a:e],
                    kind=kind, first=rows["first"][sel] - a, second=second, c_i=rows["c_i"][sel],
                    c_j=rows["c_j"][sel], lower=rows["lower"][sel], speed_coef=rows["speed_coef"][a:e],
                    speed_lower=rows["speed_lower"][a:e], eps=rows["eps"][eps_order[eps_cut[b]:eps_cut[b + 1]]],
                    eps_first=rows["eps_first"][eps_order[eps_cut[b]:eps_cut[b + 1]]] - a)

    def filter(self, position, velocity, nominal, rot, drift, box, rate_bound, horizon: float,
               moving: MovingObstacles | None = None, skip: int = 0) -> GroupedRobustResult:
        """Each flight's filtered input, as its own filter would give it (:meth:`RobustBarrierFilter.filter`)."""
        if moving is not None and len(moving.index):
            raise ValueError("a batched robust filter takes no moving obstacles (flights with link faults fly alone)")
        n = len(position)
        nominal = np.asarray(nominal, dtype=float).reshape(n, 3)
        bad = ~(np.isfinite(position).all(1) & np.isfinite(velocity).all(1) & np.isfinite(nominal).all(1))
        lo, hi = box
        if not bad.any():
            ev = np.sqrt(3.0) * self.config.velocity_noise_mps
            if ev:  # as RobustBarrierFilter.filter
                speed = np.linalg.norm(velocity, axis=1)
                turn = np.minimum(2.0, 2 * ev / np.maximum(speed - ev, self.v_floor))
                extra = (self.g * self._u_max(nominal) * turn)[:, None]
                lo, hi = lo - extra, hi + extra
            d_abs = np.linalg.norm(np.maximum(np.abs(lo), np.abs(hi)), axis=1)
            centre = project_input(nominal, self.mass, self.limits, self.g)
            self._window = False
            rows = self._rows(position, velocity, nominal, centre, rot, drift, (lo, hi), d_abs, rate_bound, horizon,
                              self.config.nominal_box_g, None)
            group = np.searchsorted(self.starts, rows["first"], side="right") - 1
            order = np.argsort(group, kind="stable")
            cut = np.searchsorted(group[order], np.arange(len(self.members) + 1))
            eps_group = np.searchsorted(self.starts, rows["eps_first"], side="right") - 1
            eps_order = np.argsort(eps_group, kind="stable")
            eps_cut = np.searchsorted(eps_group[eps_order], np.arange(len(self.members) + 1))
        u = np.empty((n, 3))
        results = []
        for b, member in enumerate(self.members):
            a, e = self.starts[b], self.starts[b + 1]
            res = None
            if not bad[a:e].any():
                qp = member._assemble(self._group_rows(rows, order, cut, eps_order, eps_cut, b))
                x, t = member._solve(qp, nominal[a:e])
                if x is not None:
                    ub = x.reshape(e - a, 3)
                    member.previous = ub.copy()
                    res = RobustResult(ub, "solved", qp["barrier_count"], solve_time_s=t, tightening=qp["eps"],
                                       barrier_margin=member._margins(qp, x))
                else:
                    res = member.filter(position[a:e], velocity[a:e], nominal[a:e], rot[a:e], drift[a:e],
                                        (box[0][a:e], box[1][a:e]), rate_bound[a:e], horizon, None, skip=1)
                    res = RobustResult(res.input, res.status, res.rows, res.causes, res.max_slack,
                                       res.solve_time_s + t, res.tightening, res.barrier_margin)
            else:
                res = member.filter(position[a:e], velocity[a:e], nominal[a:e], rot[a:e], drift[a:e],
                                    (box[0][a:e], box[1][a:e]), rate_bound[a:e], horizon, None)
            u[a:e] = res.input
            results.append(res)
        self._previous = u.copy()
        return GroupedRobustResult(u, _worst([r.status for r in results]), sum(r.rows for r in results),
                                   sorted({c for r in results for c in r.causes}),
                                   max(r.max_slack for r in results), sum(r.solve_time_s for r in results),
                                   groups=results)
