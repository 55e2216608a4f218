"""The virtual leader's reference l_d(t) and its first two derivatives.

The leader is virtual (the paper's reference passes 3.6 m from the centre of
obstacle 5, whose radius is 5: docs/scheme.md, "The corrections at a glance"), so it is a pure function of time.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class ReferenceSample:
    """Leader position, velocity and acceleration at one instant, each shape (3,)."""

    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray


class PolynomialReference:
    """``l_d(t) = sum_k c_k t^k`` per axis; the paper uses ``0.1 t^2`` on every axis.

    Parameters
    ----------
    coefficients : array_like, shape (3, K)
        Row a holds c_0..c_{K-1} of axis a (x east, y north, z up).
    """

    def __init__(self, coefficients):
        c = np.atleast_2d(np.asarray(coefficients, dtype=float))
        k = np.arange(c.shape[1], dtype=float)
        self._c = c
        self._dc = c[:, 1:] * k[1:]  # coefficients of the velocity, powers 0..K-2
        self._ddc = self._dc[:, 1:] * k[1:-1] if c.shape[1] > 2 else np.zeros((3, 1))
        self._k = c.shape[1]

    def __call__(self, t: float) -> ReferenceSample:
        powers = t ** np.arange(self._k, dtype=float)
        return ReferenceSample(
            self._c @ powers,
            self._dc @ powers[: self._dc.shape[1]] if self._dc.size else np.zeros(3),
            self._ddc @ powers[: self._ddc.shape[1]],
        )


class StraightReference:
    """Straight cruise at constant velocity: ``l_d(t) = start + velocity t``."""

    def __init__(self, start, velocity):
        self.start = np.asarray(start, dtype=float)
        self.velocity = np.asarray(velocity, dtype=float)

    def __call__(self, t: float) -> ReferenceSample:
        return ReferenceSample(self.start + self.velocity * t, self.velocity.copy(), np.zeros(3))


class MinimumJerkReference:
    """Rest-to-rest minimum-jerk move from ``start`` to ``goal`` over ``duration_s``, then hold."""

    def __init__(self, start, goal, duration_s: float):
        self.start = np.asarray(start, dtype=float)
        self.goal = np.asarray(goal, dtype=float)
        self.duration = float(duration_s)

    def __call__(self, t: float) -> ReferenceSample:
        tau = min(max(t / self.duration, 0.0), 1.0)
        delta = self.goal - self.start
        s = 10 * tau**3 - 15 * tau**4 + 6 * tau**5
        ds = (30 * tau**2 - 60 * tau**3 + 30 * tau**4) / self.duration
        dds = (60 * tau - 180 * tau**2 + 120 * tau**3) / self.duration**2
        return ReferenceSample(self.start + s * delta, ds * delta, dds * delta)
