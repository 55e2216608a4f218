"""The naive safety filter: the baseline of the control-step benchmark.

What a first implementation does: for every vehicle, every step, set up and
solve a fresh OSQP problem with one CBF row per obstacle and one per other
vehicle (the others' velocities held at their nominal values), no spatial
culling and no warm start.  It is a baseline to measure against, not a way
to fly.
"""

from __future__ import annotations

import time

import numpy as np
import scipy.sparse as sp

from mission import Mission

from ..control.cbf import new_solver
from ..flight import assemble
from .fleet import scatter_state

BENCH_TIME_S = 20.0
"""The state the benchmarks take: this far into the mission, the formation is under way."""


def naive_safety(position: np.ndarray, nominal: np.ndarray, centers: np.ndarray, radii: np.ndarray, margin: float,
                 separation: float, alpha: float, vehicles=None) -> np.ndarray:
    """Safe velocities by one fresh OSQP problem per vehicle, every obstacle and every other vehicle a row.

    For vehicle i: minimise ``|s - s_i|^2 / 2`` subject to
    ``2 (p_i - o)^T s >= -alpha h_o`` with ``h_o = |p_i - o|^2 - (r + margin)^2``
    for every obstacle o, and ``2 (p_i - p_j)^T (s - s_j) >= -alpha h_ij``
    with ``h_ij = |p_i - p_j|^2 - separation^2`` for every other vehicle j.

    Parameters
    ----------
    vehicles : sequence of int, optional
        Solve only these vehicles (a sample, to time the baseline on a large
        fleet); the other rows of the result keep their nominal velocity.
    """
    n = len(position)
    out = nominal.copy()
    for i in range(n) if vehicles is None else vehicles:
        diff_o = position[i] - centers
        h_o = np.einsum("ij,ij->i", diff_o, diff_o) - (radii + margin) ** 2
        others = np.delete(np.arange(n), i)
        diff_p = position[i] - position[others]
        h_p = np.einsum("ij,ij->i", diff_p, diff_p) - separation**2
        a = sp.csc_matrix(np.vstack([2 * diff_o, 2 * diff_p]))
        lower = np.concatenate([-alpha * h_o, -alpha * h_p + 2 * np.einsum("ij,ij->i", diff_p, nominal[others])])
        prob = new_solver()  # as ours: no backend lookup per object
        prob.setup(sp.eye(3, format="csc"), -nominal[i], a, lower, np.full(len(lower), np.inf), verbose=False,
                   eps_abs=1e-7, eps_rel=1e-7, polishing=False)
        res = prob.solve(raise_error=False)
        out[i] = res.x if res.info.status_val in (1, 2) else nominal[i]
    return out


class NaiveStep:
    """The naive safety filter on the benchmark's state of a mission, ready to be timed.

    Parameters
    ----------
    sample : int, optional
        Solve only this many vehicles (evenly spread over the fleet) per call;
        :meth:`time_once` then scales the time by N / sample.
    """

    def __init__(self, mission: Mission, sample: int | None = None):
        ctrl = assemble.controller(mission, assemble.Configuration("cbf", "ido"))
        self.position, _ = scatter_state(mission, BENCH_TIME_S)
        ref = assemble.reference(mission)(BENCH_TIME_S)
        self.nominal = ctrl.law.virtual_velocity(self.position, ref.position, ref.velocity)
        self.centers = np.array([o.center_m for o in mission.obstacles]).reshape(-1, 3)
        self.radii = np.array([o.radius_m for o in mission.obstacles])
        s = mission.safety
        self.margin, self.separation = s.margin_m, s.min_separation_m + s.margin_m
        self.alpha = s.cbf.class_k_gain_per_s
        n = len(self.position)
        self.vehicles = None if sample is None or sample >= n else np.linspace(0, n - 1, sample).round().astype(int)
        self.scale = 1.0 if self.vehicles is None else n / len(self.vehicles)

    @property
    def solved(self) -> int:
        """Vehicles solved per call."""
        return len(self.position) if self.vehicles is None else len(self.vehicles)

    def time_once(self) -> float:
        """Seconds of one whole-fleet naive step (scaled by N / sample when sampling)."""
        start = time.perf_counter()
        naive_safety(self.position, self.nominal, self.centers, self.radii, self.margin, self.separation,
                     self.alpha, self.vehicles)
        return (time.perf_counter() - start) * self.scale
