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
    """``c_m``: the middle of each set-point's arrival window, made non-decreasing, (K,)."""
    middle = 0.5 * (np.asarray(lower, float) + np.asarray(upper, float))
    middle = np.where(np.isneginf(lower), -np.inf, middle)
    return np.maximum.accumulate(middle)


def input_at(effect: np.ndarray, time) -> np.ndarray:
    """Index of the likeliest set-point in effect at each time (the last one whose c_m <= time), clipped to 0."""
    return np.maximum(np.searchsorted(effect, np.asarray(time, float), side="right") - 1, 0)


def predict(position: np.ndarray, velocity: np.ndarray, sample: np.ndarray, until: float, effect: np.ndarray,
            inputs: tuple[np.ndarray, np.ndarray, np.ndarray], disturbance: np.ndarray, g: float, drag: np.ndarray,
            v_floor: float, max_step_s: float = 0.01) -> tuple[np.ndarray, np.ndarray]:
    """Each vehicle's state carried from its sample time to ``until`` with the likeliest inputs, (M, 3) each.

    ``inputs``: (u, chi, gamma) of every set-point, (K, M, 3), (K, M), (K, M); ``effect``: their c_m (K,);
    ``disturbance``: d_hat, (M, 3), held.  A sample at or after ``until`` is kept.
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
