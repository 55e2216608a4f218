"""Consensus leader-follower formation law, eqs. (28)-(33).

The errors are, stacked over N followers (arrays of shape (N, 3))::

    formation_error    z_l = L_l (l - kappa - l_d)        (28), (30)
    velocity_error     z_z = L_l (v - s_ref)              (29), (31)
    virtual velocity   s'_d = -L_l^-1 lambda_l z_l + dl_d/dt   (33)

with ``L_l = (L_r + S) kron I_3``.  ``s_ref`` is the velocity the vehicles are
asked to follow; in the full scheme it is the (command-filtered) safe
velocity of (41).

With gains that are the same for every follower, ``L_l^-1 lambda_l z_l``
equals ``lambda_l (l - kappa - l_d)`` exactly (docs/scheme.md, "The formation law (28)-(33)"), so the law is
per-vehicle, but every follower then needs the leader's state: the printed
law is centralised.  That is fine for a ground station, which has every
state.  With follower-specific gains the sparse LU of ``L_r + S`` is used.
"""

from __future__ import annotations

import numpy as np

from .graph import FormationGraph


class FormationLaw:
    """Evaluates (28)-(33) for a fixed graph, offsets and gains.

    Parameters
    ----------
    graph : FormationGraph
    offsets : array_like, shape (N, 3)
        Desired offsets kappa_i = l_i - l_d of each follower from the leader, m.
    position_gain : array_like, shape (3,) or (N, 3)
        Diagonal of lambda_l per axis (and per follower), 1/s.
    """

    def __init__(self, graph: FormationGraph, offsets: np.ndarray, position_gain: np.ndarray):
        self.graph = graph
        self.offsets = np.asarray(offsets, dtype=float)
        n = graph.size
        self.position_gain = np.broadcast_to(np.asarray(position_gain, float), (n, 3)).copy()
        self.uniform = bool(np.all(self.position_gain == self.position_gain[0]))
        self.pinned = graph.factorized()

    def slot_error(self, position: np.ndarray, leader_position: np.ndarray) -> np.ndarray:
        """Each follower's distance from its slot, ``l_i - kappa_i - l_d``.

        The pinning term's bracket in (28); stacked, ``z_l = L_l (l - kappa - l_d)`` of (30).

        Parameters
        ----------
        position : ndarray, shape (N, 3)
            Follower positions l_i, m.
        leader_position : ndarray, shape (3,)
            Leader position l_d, m.

        Returns
        -------
        ndarray, shape (N, 3)
            Slot error, m.
        """
        return position - self.offsets - leader_position

    def formation_error(self, position: np.ndarray, leader_position: np.ndarray) -> np.ndarray:
        """Consensus position error z_l of (28), stacked as (30): ``z_l = L_l (l - kappa - l_d)``.

        Parameters
        ----------
        position : ndarray, shape (N, 3)
            Follower positions l_i, m.
        leader_position : ndarray, shape (3,)
            Leader position l_d, m.

        Returns
        -------
        ndarray, shape (N, 3)
            z_l, m.
        """
        return self.pinned.apply(self.slot_error(position, leader_position))

    def velocity_error(self, velocity: np.ndarray, reference_velocity: np.ndarray) -> np.ndarray:
        """Consensus velocity error z_z of (29)/(31) about ``reference_velocity``: ``z_z = L_l (v - s_ref)``.

        Parameters
        ----------
        velocity : ndarray, shape (N, 3)
            Follower velocities, m/s.
        reference_velocity : ndarray, shape (N, 3) or (3,)
            The velocity s_ref the followers are asked to follow (in the full scheme the
            command-filtered safe velocity), m/s.

        Returns
        -------
        ndarray, shape (N, 3)
            z_z, m/s.
        """
        return self.pinned.apply(velocity - reference_velocity)

    def virtual_velocity(self, position: np.ndarray, leader_position: np.ndarray,
                         leader_velocity: np.ndarray) -> np.ndarray:
        """Virtual formation velocity s'_d of (33): ``s'_d = -L_l^-1 lambda_l z_l + dl_d/dt``.

        With gains that are the same for every follower, ``L_l^-1 lambda_l z_l`` is
        computed as ``lambda_l (l - kappa - l_d)``, which it equals exactly (docs/scheme.md,
        "The formation law (28)-(33)");
        otherwise through the sparse LU of ``L_r + S``.

        Parameters
        ----------
        position : ndarray, shape (N, 3)
            Follower positions, m.
        leader_position : ndarray, shape (3,)
            Leader position l_d, m.
        leader_velocity : ndarray, shape (3,)
            Leader velocity dl_d/dt, m/s.

        Returns
        -------
        ndarray, shape (N, 3)
            s'_d, m/s.
        """
        slot_error = self.slot_error(position, leader_position)
        if self.uniform:
            correction = self.position_gain * slot_error
        else:
            correction = self.pinned.solve(self.position_gain * self.pinned.apply(slot_error))
        return leader_velocity - correction
