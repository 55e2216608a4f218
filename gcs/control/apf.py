"""Artificial potential field (APF) baseline for the safety layer.

The attractive pull towards each follower's slot is the formation law's
virtual velocity s'_d (33) itself.  Each obstacle inside the influence
distance ``rho0`` of its safety surface adds the negative gradient of the
classic repulsive potential ``U = k/2 (1/rho - 1/rho0)^2``::

    s_rep = k (1/rho - 1/rho0) / rho^2 * n_hat,     rho < rho0

where rho is the distance to the obstacle's safety surface (radius plus the
margin, the same surface the CBF keeps) and n_hat points away from the
obstacle.  Other vehicles repel in the same way about the separation
distance.  Near a goal that lies inside an obstacle's influence region the
pull and the push balance short of the goal: the goal non-reachability the
paper attributes to APF.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

RHO_MIN_M = 0.05
"""Distances to a surface are floored here so the push stays finite, m."""


@dataclass(frozen=True)
class APFConfig:
    """Parameters of the potential field."""

    obstacle_gain: float = 50.0
    """k for obstacles, m^3/s."""
    influence_m: float = 10.0
    """rho0: surfaces farther than this do not push, m."""
    vehicle_gain: float = 5.0
    """k for other vehicles, m^3/s (0 turns vehicle repulsion off)."""
    margin_m: float = 1.0
    """Added to each obstacle radius and the vehicle separation, as for the CBF, m."""
    min_separation_m: float = 2.0
    """Vehicle separation about which vehicles repel, m."""
    max_push_mps: float = 30.0
    """Cap on the magnitude of the total push on one vehicle, m/s."""


def _push(gain: float, rho: np.ndarray, rho0: float) -> np.ndarray:
    rho = np.maximum(rho, RHO_MIN_M)
    return np.where(rho < rho0, gain * (1.0 / rho - 1.0 / rho0) / rho**2, 0.0)


class PotentialFieldFilter:
    """Adds repulsive velocities to the formation law's attractive one."""

    def __init__(self, centers: np.ndarray, radii: np.ndarray, config: APFConfig):
        self.config = config
        self.centers = np.asarray(centers, dtype=float).reshape(-1, 3)
        self.surface = np.asarray(radii, dtype=float).reshape(-1) + config.margin_m
        self.pair_distance = config.min_separation_m + config.margin_m

    def repulsion(self, position: np.ndarray) -> np.ndarray:
        """Total repulsive velocity on each vehicle from the obstacles and the other vehicles.

        Per obstacle, the negative gradient of ``U = k/2 (1/rho - 1/rho0)^2``,
        ``k (1/rho - 1/rho0) / rho^2`` along the direction away from its centre, for
        rho (the distance to the safety surface, floored at ``RHO_MIN_M``) below
        ``rho0 = influence_m``; per vehicle pair the same about the separation
        distance, equal and opposite on the two.  The paper gives the APF baseline
        no equation: this is docs/scheme.md (S10).  The sum on one vehicle is capped
        at ``max_push_mps``.

        Parameters
        ----------
        position : ndarray, shape (N, 3)
            Vehicle positions, m.

        Returns
        -------
        ndarray, shape (N, 3)
            Repulsive velocity per vehicle, m/s.
        """
        cfg = self.config
        push = np.zeros_like(position)
        if len(self.centers):
            diff = position[:, None, :] - self.centers[None, :, :]
            dist = np.linalg.norm(diff, axis=-1)
            mag = _push(cfg.obstacle_gain, dist - self.surface, cfg.influence_m)
            push += np.einsum("no,noj->nj", mag / np.maximum(dist, 1e-9), diff)
        if cfg.vehicle_gain > 0 and len(position) > 1:
            pairs = cKDTree(position).query_pairs(self.pair_distance + cfg.influence_m, output_type="ndarray")
            if len(pairs):
                diff = position[pairs[:, 0]] - position[pairs[:, 1]]
                dist = np.linalg.norm(diff, axis=1)
                f = (_push(cfg.vehicle_gain, dist - self.pair_distance, cfg.influence_m)
                     / np.maximum(dist, 1e-9))[:, None] * diff
                np.add.at(push, pairs[:, 0], f)
                np.add.at(push, pairs[:, 1], -f)
        norm = np.linalg.norm(push, axis=1, keepdims=True)
        return push * np.minimum(1.0, cfg.max_push_mps / np.maximum(norm, 1e-12))

    def filter(self, position: np.ndarray, nominal_velocity: np.ndarray) -> np.ndarray:
        """Commanded velocity of the APF baseline: the attractive s'_d of (33) plus the repulsion.

        Parameters
        ----------
        position : ndarray, shape (N, 3)
            Vehicle positions, m.
        nominal_velocity : ndarray, shape (N, 3)
            The formation law's virtual velocity s'_d, m/s.

        Returns
        -------
        ndarray, shape (N, 3)
            ``nominal_velocity + repulsion(position)``, m/s.
        """
        return nominal_velocity + self.repulsion(position)
