"""HOLD: the loiter a PX4 fixed-wing flies as its failsafe, as a simple vectorised guidance law.

A vehicle entering HOLD circles counter-clockwise seen from above (chi
increasing, mu > 0) at cruise speed, at the altitude where HOLD began, about
a centre one radius to the left of its course at entry.  Each call computes
the inputs (T, L, mu) of every vehicle from its state (ENU, SI, radians)::

    T = m (a_V + g sin(gamma) + k V^2),             a_V = clip(k_V (V_c - V), +-a_max)
    L sin(mu) = m V cos(gamma) chi_dot,              chi_dot = V / R + k_chi wrap(chi_d - chi)
    L cos(mu) = m (g cos(gamma) + V_f k_gamma (gamma_d - gamma))

with the desired course chi_d the circle's tangent turned towards the circle
by ``atan(k_r (r - R) / R)``, and the desired flight-path angle gamma_d the
one that climbs at ``k_h (h - z)`` (bounded).  The bank is clipped to the
vehicle's limit, or 45 deg where it has none; the dynamics apply the rest.
"""

from __future__ import annotations

import numpy as np

from .attitude import wrap_pi

SPEED_GAIN_PER_S = 2.0
ACCELERATION_MAX_G = 0.5
ALTITUDE_GAIN_PER_S = 0.5
CLIMB_RATE_MAX_MPS = 3.0
FLIGHT_PATH_MAX_RAD = 0.5
FLIGHT_PATH_GAIN_PER_S = 2.0
RADIAL_GAIN = 2.0
COURSE_GAIN_PER_S = 1.0
DEFAULT_BANK_MAX_RAD = np.radians(45.0)


class LoiterGuidance:
    """The HOLD loiter law for N vehicles; each row loiters about its own centre.

    Parameters
    ----------
    mass : array_like, shape (N,)
        kg.
    drag_per_m : array_like, shape (N,)
        Quadratic drag k, 1/m.
    bank_max_rad : array_like, shape (N,)
        Bank limits; ``inf`` becomes 45 deg.
    radius_m, speed_mps : float
        Loiter radius R and cruise speed V_c.
    g, v_floor : float
        Gravity (m/s^2) and the speed floor (m/s).
    """

    def __init__(self, mass, drag_per_m, bank_max_rad, radius_m: float, speed_mps: float, g: float, v_floor: float):
        self.mass = np.asarray(mass, dtype=float)
        n = len(self.mass)
        self.drag = np.broadcast_to(np.asarray(drag_per_m, dtype=float), (n,))
        bank_max = np.broadcast_to(np.asarray(bank_max_rad, dtype=float), (n,))
        self.bank_max = np.where(np.isfinite(bank_max), bank_max, DEFAULT_BANK_MAX_RAD)
        self.radius = float(radius_m)
        self.speed = float(speed_mps)
        self.g = float(g)
        self.v_floor = float(v_floor)
        self.centre = np.zeros((n, 2))
        """Centre of each vehicle's circle, ENU (x, y), m."""
        self.altitude = np.zeros(n)
        """Altitude (ENU z) each vehicle holds, m."""

    def enter(self, rows, position, course) -> None:
        """Start the loiter of ``rows`` (a boolean mask) from their position and course (rad)."""
        rows = np.asarray(rows, dtype=bool)
        left = np.asarray(course, dtype=float) + np.pi / 2
        centre = np.asarray(position, dtype=float)[:, :2] + self.radius * np.column_stack([np.cos(left), np.sin(left)])
        self.centre[rows] = centre[rows]
        self.altitude[rows] = np.asarray(position, dtype=float)[rows, 2]

    def command(self, position, speed, course, flight_path):
        """Inputs of every vehicle: thrust (N), lift (N), bank (rad), and the commanded course and flight path (rad).

        ``course``/``flight_path`` are the vehicle's (the commanded ones below v_floor).
        """
        speed, course, flight_path = (np.asarray(x, dtype=float) for x in (speed, course, flight_path))
        m, g = self.mass, self.g
        speed_floored = np.maximum(speed, self.v_floor)
        a_max = ACCELERATION_MAX_G * g
        accel = np.clip(SPEED_GAIN_PER_S * (self.speed - speed), -a_max, a_max)
        thrust = m * (accel + g * np.sin(flight_path) + self.drag * speed * speed)
        climb = np.clip(ALTITUDE_GAIN_PER_S * (self.altitude - position[:, 2]), -CLIMB_RATE_MAX_MPS, CLIMB_RATE_MAX_MPS)
        gamma_d = np.arcsin(np.clip(climb / speed_floored, -np.sin(FLIGHT_PATH_MAX_RAD), np.sin(FLIGHT_PATH_MAX_RAD)))
        chi_d = self._desired_course(position)
        turn_rate = speed / self.radius + COURSE_GAIN_PER_S * wrap_pi(chi_d - course)
        lateral = m * speed * np.cos(flight_path) * turn_rate
        # Altitude first: never ask for less than a tenth of 1 g up, which would roll the vehicle over.
        vertical = np.maximum(m * (g * np.cos(flight_path) + speed_floored * FLIGHT_PATH_GAIN_PER_S
                                   * (gamma_d - flight_path)), 0.1 * m * g)
        bank = np.clip(np.arctan2(lateral, vertical), -self.bank_max, self.bank_max)
        return thrust, vertical / np.cos(bank), bank, chi_d, gamma_d

    def _desired_course(self, position) -> np.ndarray:
        """Tangent of the counter-clockwise circle, turned towards it by ``atan(k_r (r - R) / R)``."""
        rel = position[:, :2] - self.centre
        r = np.hypot(rel[:, 0], rel[:, 1])
        theta = np.arctan2(rel[:, 1], rel[:, 0])
        return wrap_pi(theta + np.pi / 2 + np.arctan(RADIAL_GAIN * (r - self.radius) / self.radius))
