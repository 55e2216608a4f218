"""Linear extended state observer (ESO), the baseline the IDO is compared against.

Per follower and per axis, the ESO treats the disturbance as an extra state
of ``dv/dt = a + d`` (with ``a = F + G u`` the known acceleration) and
places both observer poles at ``-omega`` (the bandwidth)::

    dv_hat/dt = a + d_hat + 2 omega (v - v_hat)
    dd_hat/dt = omega^2 (v - v_hat)

Unlike the IDO it knows nothing of the exosystem matrix A, so it lags a
time-varying disturbance by about ``2 / omega`` rad at low frequency, and it
gives no bound before it has converged.  It is discretised exactly for
inputs held at their mid-period values.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla

from .steps import StepCache


class ExtendedStateObserver:
    """Second-order linear ESO with bandwidth ``omega`` (rad/s), vectorised over (N, 3)."""

    def __init__(self, bandwidth_radps: float):
        if not bandwidth_radps > 0:
            raise ValueError("the ESO bandwidth must be positive")
        self.bandwidth = float(bandwidth_radps)
        w = self.bandwidth
        self._a = np.array([[-2 * w, 1.0], [-w * w, 0.0]])
        self._b = np.array([[2 * w, 1.0], [w * w, 0.0]])  # inputs (v, a)
        self._step = StepCache(self._discretised)
        self.velocity = self.disturbance = None

    def reset(self, velocity: np.ndarray) -> None:
        """Start at the measured velocity with a zero disturbance estimate, docs/scheme.md (S5).

        Parameters
        ----------
        velocity : array_like, shape (N, 3)
            Measured velocity, m/s.
        """
        self.velocity = np.array(velocity, dtype=float)
        self.disturbance = np.zeros_like(self.velocity)

    def _discretised(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """The zero-order-hold matrices (A_d, B_d) of a period dt."""
        aug = np.zeros((4, 4))
        aug[:2, :2], aug[:2, 2:] = self._a, self._b
        big = sla.expm(aug * dt)
        return big[:2, :2], big[:2, 2:]

    @staticmethod
    def _advance(ad, bd, v_hat, d_hat, velocity, control_accel):
        """(v_hat, d_hat) one period on, with the inputs' means over it."""
        v_in = 0.5 * (velocity[0] + velocity[1])
        a_in = 0.5 * (control_accel[0] + control_accel[1])
        return (ad[0, 0] * v_hat + ad[0, 1] * d_hat + bd[0, 0] * v_in + bd[0, 1] * a_in,
                ad[1, 0] * v_hat + ad[1, 1] * d_hat + bd[1, 0] * v_in + bd[1, 1] * a_in)

    def update(self, dt: float, velocity: tuple[np.ndarray, np.ndarray],
               control_accel: tuple[np.ndarray, np.ndarray]) -> None:
        """Advance every vehicle one period, with the same arguments as the IDO's update.

        The observer docs/scheme.md (S3) is discretised exactly with its inputs
        (v, a) held at the mean of their values at the two ends of the period,
        docs/scheme.md (S4).

        Parameters
        ----------
        dt : float
            Length of the period, s.
        velocity : tuple of ndarray, each shape (N, 3)
            Measured velocity at the start and at the end of the period, m/s.
        control_accel : tuple of ndarray, each shape (N, 3)
            Known acceleration ``F + G u`` of the applied input at the start and at the end, m/s^2.
        """
        self.velocity, self.disturbance = self._advance(*self._step(dt), self.velocity, self.disturbance,
                                                        velocity, control_accel)

    def update_vehicles(self, index: np.ndarray, dt: np.ndarray, velocity: tuple[np.ndarray, np.ndarray],
                        control_accel: tuple[np.ndarray, np.ndarray]) -> None:
        """Advance some vehicles, each over its own period, by docs/scheme.md (S4).

        Parameters
        ----------
        index : array_like of int, shape (M,)
            Rows of the vehicles to advance.
        dt : array_like, shape (M,)
            Each vehicle's period, s.
        velocity : tuple of ndarray, each shape (M, 3)
            Measured velocity at the start and at the end of each period, m/s.
        control_accel : tuple of ndarray, each shape (M, 3)
            ``F + G u`` at the start and at the end of each period, m/s^2.
        """
        for sel, (ad, bd) in self._step.groups(dt):
            rows = np.asarray(index)[sel]
            self.velocity[rows], self.disturbance[rows] = self._advance(
                ad, bd, self.velocity[rows], self.disturbance[rows],
                (velocity[0][sel], velocity[1][sel]), (control_accel[0][sel], control_accel[1][sel]))

    def restart_vehicles(self, index, velocity: np.ndarray) -> None:
        """After a gap: the velocity estimate jumps to the measured one; the disturbance estimate is kept.

        docs/scheme.md (S5).

        Parameters
        ----------
        index : array_like of int, shape (M,)
            Rows of the vehicles that restart.
        velocity : ndarray, shape (M, 3)
            Their measured velocity, m/s.
        """
        self.velocity[index] = velocity

    def estimate(self, velocity: np.ndarray | None = None) -> np.ndarray:
        """Disturbance estimate d_hat of docs/scheme.md (S3), the d_hat that (43) subtracts.

        Parameters
        ----------
        velocity : ndarray, optional
            Not used; accepted so that the call matches the IDO's ``estimate``.

        Returns
        -------
        ndarray, shape (N, 3)
            The estimate, m/s^2: a copy, which later updates of some vehicles (``update_vehicles``, in place)
            leave as it was.
        """
        return self.disturbance.copy()
