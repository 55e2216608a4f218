"""A lossy, late link: the state at the instant a command takes effect (a Smith predictor).

Under link faults the loop carries the downlink latency (the state is old),
the uplink latency (the command takes effect late) and the hold.  With the
paper's gains that is more delay than the velocity loop's margin (about
75 ms on z): the law must act on the state its command will meet.

The likeliest input.  Set-point m, committed at the control instant t_m with
an arrival window ``[t_m + lo_m, t_m + hi_m]``, is taken to be in effect from
the middle ``c_m = t_m + (lo_m + hi_m) / 2`` of its window until the next
one's (none lost; the ``c_m`` made non-decreasing, so reordering is
ignored).  The first one, in effect since before the flight, has
``c_m = -inf``.

The predicted state (:func:`predict`).  The ground station knows every
set-point it committed.  From each vehicle's sampled state at s_j,
``dp/dt = v``, ``dv/dt = F(v) + G(v) u(r) + d_hat`` is integrated with the
likeliest input u(r) to the instant t_e the command being computed takes
effect (the control instant plus the middle of the last delay window), in
substeps of at most ``max_step_s`` (explicit midpoint in velocity, the
position from the mean velocity).  The formation law, the safety filter and
(43) then act on the state at t_e, with the reference at t_e.  Not
guaranteed: the prediction is exact only if the likeliest inputs were the
applied ones and d_hat were d; its error grows with the horizon.  The IDO
never sees the prediction: it takes the states as sampled, so its
guarantee is untouched.
"""

from __future__ import annotations

import numpy as np

from . import model


def effect_times(lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """``c_m``: the middle of each set-point's arrival window, made non-decreasing, docs/link-faults.md (F8).

    Parameters
    ----------
    lower, upper : array_like, shape (K,)
        Earliest and latest time each set-point takes effect, s; a lower bound of
        ``-inf`` (the input in effect before the flight) gives ``c_m = -inf``.

    Returns
    -------
    ndarray, shape (K,)
        The likeliest effect times, s.
    """
    middle = 0.5 * (np.asarray(lower, float) + np.asarray(upper, float))
    middle = np.where(np.isneginf(lower), -np.inf, middle)
    return np.maximum.accumulate(middle)


def input_at(effect: np.ndarray, time) -> np.ndarray:
    """Index of the likeliest set-point in effect at each time: ``m(r)`` of docs/link-faults.md (F8).

    Parameters
    ----------
    effect : ndarray, shape (K,)
        Non-decreasing effect times c_m (:func:`effect_times`), s.
    time : float or array_like
        Times, s.

    Returns
    -------
    ndarray of int, same shape as ``time``
        The last m with ``c_m <= time``, clipped to 0.
    """
    return np.maximum(np.searchsorted(effect, np.asarray(time, float), side="right") - 1, 0)


def predict(position: np.ndarray, velocity: np.ndarray, sample: np.ndarray, until: float, effect: np.ndarray,
            inputs: tuple[np.ndarray, np.ndarray, np.ndarray], disturbance: np.ndarray, g: float, drag: np.ndarray,
            v_floor: float, max_step_s: float = 0.01) -> tuple[np.ndarray, np.ndarray]:
    """Each vehicle's state carried from its sample time to ``until`` with the likeliest inputs.

    Integrates ``dp/dt = v``, ``dv/dt = F(v) + G(v) u(r) + d_hat``, the corrected
    form of (6) (``G = g [e_V, e_chi, e_gamma]``, docs/scheme.md, "The model (5)-(7)"), in equal substeps of
    at most ``max_step_s`` per vehicle: explicit midpoint in velocity, position
    from the mean velocity.  The input of a substep is the one in effect at its
    middle (:func:`input_at`).  A sample at or after ``until`` is kept.

    Parameters
    ----------
    position : ndarray, shape (M, 3)
        Sampled positions, m.
    velocity : ndarray, shape (M, 3)
        Sampled velocities, m/s.
    sample : array_like, shape (M,)
        Sample time of each state, s.
    until : float
        Time to predict to, s.
    effect : ndarray, shape (K,)
        Effect times c_m of the set-points, s.
    inputs : tuple of ndarray
        (u, chi, gamma) of every set-point: equivalent input (K, M, 3) in g, and
        the course and flight-path angles of its wind axes (K, M) each, rad.
    disturbance : ndarray, shape (M, 3)
        Disturbance estimate d_hat, held, m/s^2.
    g : float
        Gravitational acceleration, m/s^2.
    drag : ndarray, shape (M,)
        Quadratic drag k of the drift F, 1/m.
    v_floor : float
        Speed below which the wind axes are the set-point's, m/s.
    max_step_s : float
        Longest substep, s.

    Returns
    -------
    position, velocity : ndarray, shape (M, 3) each
        The state at ``until``, m and m/s.
    """
    u, chi, gamma = inputs
    horizon = np.maximum(until - np.asarray(sample, float), 0.0)
    steps = int(np.ceil(horizon.max(initial=0.0) / max_step_s))
    if steps == 0:
        return position.copy(), velocity.copy()
    h = (horizon / steps)[:, None]
    cols = np.arange(len(position))
    p, v = position.astype(float), velocity.astype(float)

    def accel(vel, k):
        _, c, gm = model.flight_path(vel, chi[k, cols], gamma[k, cols], v_floor)
        return model.acceleration(u[k, cols], c, gm, g, model.drift(vel, g, drag)) + disturbance

    for i in range(steps):
        k = input_at(effect, sample + (i + 0.5) * h[:, 0])
        a = accel(v + 0.5 * h * accel(v, k), k)
        p, v = p + h * v + 0.5 * h * h * a, v + h * a
    return p, v
