"""Telemetry tracking: a constant-acceleration Kalman filter per vehicle and axis.

Under link latency a vehicle's freshest state was sampled at ``sample_time``,
some time before the control instant t.  The tracker smooths the sampled
positions and velocities and predicts each vehicle to t, so that the
formation law and the safety filter act on where the vehicles are now, not
where they were.  The IDO does not use it: its interval guarantee needs the
measured velocity at the time it was sampled (``gcs.control.ido``).

Model, per vehicle and per axis, state ``x = [p, v, a]`` (position, velocity,
acceleration), with white jerk of spectral density q::

    x(t + dt) = F(dt) x(t) + w,   F = [[1, dt, dt^2/2], [0, 1, dt], [0, 0, 1]]
    Q(dt)     = q [[dt^5/20, dt^4/8, dt^3/6], [dt^4/8, dt^3/3, dt^2/2], [dt^3/6, dt^2/2, dt]]
    z = [p, v] + e,  R = diag(sigma_p^2, sigma_v^2)

(filterpy's ``Q_continuous_white_noise``, which scales with dt, so one q serves
every sample interval).  Prediction to the control instant is ``F(t -
sample_time) x``.

Batched, not one ``filterpy.kalman.KalmanFilter`` per vehicle.  The three
axes of a vehicle share F, Q, H and R, so they share one covariance; the
vehicles differ only in their sample times.  The same predict/update
equations as filterpy's KalmanFilter (Joseph-form covariance update) run
over all vehicles at once with einsum, and the tests check them against one
KalmanFilter per vehicle and axis.  One KalmanFilter object per vehicle costs
Python calls per vehicle per step (measured in the tests' module docstring);
batching costs a handful of numpy calls whatever N.  The discretisation is
cached by sample interval: in lockstep the intervals are multiples of the
control period, so there are few.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .steps import StepCache

_OBSERVED = 2  # position and velocity are measured; acceleration is not


@dataclass(frozen=True)
class TrackingConfig:
    """Noise parameters of the tracker."""

    jerk_noise_density: float = 20.0
    """Spectral density q of the white jerk, m^2/s^5."""
    position_noise_m: float = 0.05
    """Standard deviation of a position sample, m."""
    velocity_noise_mps: float = 0.05
    """Standard deviation of a velocity sample, m/s."""
    initial_acceleration_std_mps2: float = 10.0
    """Prior standard deviation of the acceleration of a vehicle first heard, m/s^2."""


def transition(dt: float) -> np.ndarray:
    """Transition matrix F(dt) of the constant-acceleration model, docs/link-faults.md (F5).

    Parameters
    ----------
    dt : float
        Step length, s.

    Returns
    -------
    ndarray, shape (3, 3)
        ``[[1, dt, dt^2/2], [0, 1, dt], [0, 0, 1]]`` acting on ``[p, v, a]``.
    """
    return np.array([[1.0, dt, 0.5 * dt * dt], [0.0, 1.0, dt], [0.0, 0.0, 1.0]])


def _solve2(s: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``S^-1 B`` for a stack of 2 x 2 matrices S, in closed form (np.linalg.solve costs more per call)."""
    det = s[:, 0, 0] * s[:, 1, 1] - s[:, 0, 1] * s[:, 1, 0]
    inv = np.stack([np.stack([s[:, 1, 1], -s[:, 0, 1]], axis=1), np.stack([-s[:, 1, 0], s[:, 0, 0]], axis=1)], axis=1)
    return inv @ b / det[:, None, None]


class StateTracker:
    """Constant-acceleration Kalman filters of N vehicles, vectorised.

    Parameters
    ----------
    n : int
        Number of vehicles.
    config : TrackingConfig
    """

    def __init__(self, n: int, config: TrackingConfig = TrackingConfig()):
        self.config = config
        self.n = n
        self.noise = np.diag([config.position_noise_m**2, config.velocity_noise_mps**2])
        self._prior = np.diag([config.position_noise_m**2, config.velocity_noise_mps**2,
                               config.initial_acceleration_std_mps2**2])
        self.state = np.zeros((n, 3, 3))
        """x per vehicle: rows position, velocity, acceleration; columns the ENU axes."""
        self.covariance = np.zeros((n, 3, 3))
        """P per vehicle, shared by its three axes."""
        self.time = np.full(n, np.nan)
        """Sample time of the last fused state, s (NaN: not yet heard)."""
        self._step = StepCache(self._matrices)
        """F and Q of a step length."""

    def forget(self, index) -> None:
        """Start the given vehicles afresh at their next sample (after a gap in their link).

        There they restart from ``x = [z, 0]`` and the prior covariance, docs/link-faults.md (F6).

        Parameters
        ----------
        index : int, array_like of int or bool, or slice
            The vehicles to forget.
        """
        self.time[index] = np.nan

    def _matrices(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """F(dt) and Q(dt) of one step length."""
        from filterpy.common import Q_continuous_white_noise  # imports scipy.stats (0.5 s): only when tracking is on
        return transition(dt), Q_continuous_white_noise(3, dt, self.config.jerk_noise_density)

    def _discrete(self, dt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """F(dt) and Q(dt) per vehicle, (M, 3, 3) each, from a cache keyed by dt in nanoseconds."""
        f, q = np.empty((len(dt), 3, 3)), np.empty((len(dt), 3, 3))
        for sel, (f_k, q_k) in self._step.groups(dt):
            f[sel], q[sel] = f_k, q_k
        return f, q

    def update(self, sample_time: np.ndarray, position: np.ndarray, velocity: np.ndarray) -> None:
        """Fuse every vehicle's sample that is newer than the last one fused.

        A vehicle not yet heard starts at its sample with zero acceleration and the
        prior covariance.  Samples no newer than the last (a state repeated while
        the link is quiet, a duplicate, a reordered old packet) are ignored.  The
        others go through one Kalman predict and update (Joseph form), docs/link-faults.md
        (F5)-(F6).

        Parameters
        ----------
        sample_time : float or array_like, shape (N,)
            When each state was sampled, s.
        position : ndarray, shape (N, 3)
            Sampled ENU positions, m.
        velocity : ndarray, shape (N, 3)
            Sampled ENU velocities, m/s.
        """
        sample_time = np.broadcast_to(np.asarray(sample_time, dtype=float), (self.n,))
        fresh = np.isnan(self.time)
        if fresh.any():
            self.state[fresh] = np.stack([position[fresh], velocity[fresh], np.zeros_like(position[fresh])], axis=1)
            self.covariance[fresh] = self._prior
            self.time[fresh] = sample_time[fresh]
        new = ~fresh & (sample_time > self.time)
        if not new.any():
            return
        idx = np.flatnonzero(new)
        f, q = self._discrete(sample_time[idx] - self.time[idx])
        x = f @ self.state[idx]
        p = f @ self.covariance[idx] @ f.transpose(0, 2, 1) + q
        s = p[:, :_OBSERVED, :_OBSERVED] + self.noise  # innovation covariance H P H^T + R
        gain = _solve2(s, p[:, :_OBSERVED, :]).transpose(0, 2, 1)  # K = P H^T S^-1 (S and P symmetric)
        measured = np.stack([position[idx], velocity[idx]], axis=1)
        x = x + gain @ (measured - x[:, :_OBSERVED])
        keep = np.eye(3) - np.concatenate([gain, np.zeros((len(idx), 3, 1))], axis=2)  # I - K H
        p = keep @ p @ keep.transpose(0, 2, 1) + gain @ self.noise @ gain.transpose(0, 2, 1)  # Joseph form
        self.state[idx], self.covariance[idx], self.time[idx] = x, p, sample_time[idx]

    def predict(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Position and velocity of every vehicle predicted to time t.

        ``p + v tau + a tau^2 / 2`` and ``v + a tau`` with ``tau = t - sample time``,
        docs/link-faults.md (F7).

        Parameters
        ----------
        t : float
            Time to predict to, s.

        Returns
        -------
        position : ndarray, shape (N, 3)
            m (NaN for a vehicle not yet heard).
        velocity : ndarray, shape (N, 3)
            m/s (NaN for a vehicle not yet heard).
        """
        tau = (t - self.time)[:, None]
        p, v, a = self.state[:, 0], self.state[:, 1], self.state[:, 2]
        return p + tau * (v + 0.5 * tau * a), v + tau * a
