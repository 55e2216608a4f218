"""What the controller does when the link is imperfect: stale states, lost vehicles, uncertain inputs.

Trust.  A vehicle whose freshest state is older than ``stale_after_s`` at the
control instant, or that the link reports lost, is *untrusted*: the safety
filter does not share pair barriers with it (``gcs.control.cbf``) but keeps
the others clear of where it may be.  Its last state ``(l_j, v_j)``, sampled
``age_j`` ago, predicts ``p_j = l_j + v_j age_j``.  If its speed stays below a
bound ``V_j``, ``|v(t) - v_j| <= V_j + |v_j|`` and so::

    |l_j(now) - p_j| <= g_j = age_j (V_j + |v_j|),    dg_j/dt = V_j + |v_j|

``V_j`` is ``speed_bound_mps`` if the mission states one, else ``max(|v_j|,
cruise speed)``: a vehicle that keeps its speed, or that fell back to its
HOLD loiter, which flies the cruise speed.  The growth is capped at
``grow_max_m`` (after that the ring no longer grows, and no longer bounds a
long-lost vehicle: it keeps the fleet from fleeing an ever larger ball).

Lost vehicles leave the formation graph (``gcs.control.graph.without``);
when they come back their observers restart (``gcs.control.ido``,
re-initialising after a gap).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .cbf import MovingObstacles


@dataclass(frozen=True)
class FaultPolicy:
    """The mission's answers to an imperfect link."""

    stale_after_s: float = 0.2
    """A state older than this is not trusted by the safety filter, s."""
    speed_bound_mps: float | None = None
    """Bound V on an untrusted vehicle's speed; None: max(its last speed, cruise_speed_mps)."""
    cruise_speed_mps: float = 15.0
    """The speed of the vehicles' HOLD loiter, m/s."""
    grow_max_m: float = 20.0
    """Cap on the growth of an untrusted vehicle's barrier radius, m."""
    repin_lost: bool = True
    """Re-pin followers cut off from the leader by a lost vehicle; False: stop the flight instead."""
    predict_commands: bool = True
    """On a lossy link, act on the states carried to when the command takes effect (``gcs.control.prediction``)."""
    input_hold_s: float | None = None
    """How long a set-point can stay in effect after its latest arrival (lost, reordered set-points); None:
    every set-point arrives in its delay window and the exact IDO step applies (no lossy link)."""


def untrusted(age: np.ndarray, lost: np.ndarray, policy: FaultPolicy) -> np.ndarray:
    """Which vehicles the safety filter does not trust: states too old, or vehicles lost, docs/link-faults.md (F1).

    Parameters
    ----------
    age : ndarray, shape (N,)
        Age of each vehicle's freshest state at the control instant, s.
    lost : ndarray of bool, shape (N,)
        Vehicles the link reports lost.
    policy : FaultPolicy
        Gives ``stale_after_s``.

    Returns
    -------
    ndarray of bool, shape (N,)
        ``lost | (age > stale_after_s)``.
    """
    return lost | (age > policy.stale_after_s)


def moving_obstacles(index: np.ndarray, position: np.ndarray, velocity: np.ndarray, age: np.ndarray,
                     policy: FaultPolicy) -> MovingObstacles:
    """The untrusted vehicles ``index`` as moving obstacles, from their last sampled states.

    Centre ``p_j = l_j + v_j age_j``, velocity v_j, radius growth
    ``g_j = min(age_j (V_j + |v_j|), grow_max_m)`` and its rate ``V_j + |v_j|``
    (0 once capped), with V_j the speed bound of the module docstring: docs/link-faults.md
    (F2), for the rows (F3).  Negative ages count as zero.

    Parameters
    ----------
    index : array_like of int, shape (U,)
        Rows of the untrusted vehicles.
    position : ndarray, shape (N, 3)
        Last sampled positions of all vehicles, m.
    velocity : ndarray, shape (N, 3)
        Last sampled velocities, m/s.
    age : ndarray, shape (N,)
        Age of each state, s.
    policy : FaultPolicy

    Returns
    -------
    MovingObstacles
        Centres (U, 3) m, velocities (U, 3) m/s, growth (U,) m and growth rate (U,) m/s.
    """
    index = np.asarray(index, dtype=int)
    v, a = velocity[index], np.maximum(age[index], 0.0)
    speed = np.linalg.norm(v, axis=1)
    bound = np.maximum(speed, policy.cruise_speed_mps) if policy.speed_bound_mps is None else policy.speed_bound_mps
    rate = bound + speed
    grow = a * rate
    capped = grow >= policy.grow_max_m
    return MovingObstacles(index=index, center=position[index] + v * a[:, None], velocity=v,
                           grow=np.where(capped, policy.grow_max_m, grow), grow_rate=np.where(capped, 0.0, rate))
