"""The px4 set-point profile on the vehicle's side: a point mass whose lift comes from its attitude, as PX4 flies it.

PX4's fixed-wing attitude controller flies the roll and pitch of a
SET_ATTITUDE_TARGET quaternion, ignores its yaw in the air (the yaw loop
coordinates the turn) and passes the thrust through as a throttle in [0, 1]
(docs/setpoint-contract.md, "What PX4 does with SET_ATTITUDE_TARGET").  :class:`Px4Fleet` is that aircraft:

* roll phi and pitch theta follow their set-points (clipped to FW_R_LIM,
  FW_P_LIM_MIN..FW_P_LIM_MAX) through a first-order response with the time
  constants FW_R_TC and FW_P_TC, their rates limited to FW_R_RMAX and
  FW_P_RMAX_POS / FW_P_RMAX_NEG::

      phi'   = clip((phi_sp - phi) / tau_R, -p_max, p_max)
      theta' = clip((theta_sp - theta) / tau_P, -q_max_down, q_max_up)

* the turn is coordinated: the yaw is the one that puts the air-relative
  velocity in the body's symmetric (x-z) plane, so there is no sideslip;
* the angle of attack alpha is the angle from body x to that velocity, and
  the lift ``L = 0.5 rho V^2 S C_L(alpha)``, ``C_L = C_L0 + C_L_alpha alpha``
  limited to ``[-C_L_max, C_L_max]`` (the stall), acts perpendicular to the
  velocity in the symmetric plane, towards body -z;
* the throttle delta_t reaches the motor through a first-order lag
  ``delta_t' = (delta_sp - delta_t) / tau_m``, and the thrust
  ``T = delta_t T_static max(0, 1 - V / V_prop)`` acts along the velocity
  (stability axes: the thrust line's small angle to the velocity is neglected);
* the drag ``D = 0.5 rho V^2 S (C_D0 + k C_L^2)`` acts against the velocity.

Gravity and the disturbance C delta enter as in :class:`plant_sim.dynamics.FixedWingFleet`,
and the air is still (the airspeed is the ground speed).  Everything is
vectorised over the N vehicles; NED/FRD appears only inside this module.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .dynamics import FixedWingFleet


@dataclass(frozen=True)
class AircraftModel:
    """The aircraft models of N vehicles as arrays of shape (N,) (SI, radians); see ``mission.schema.Aircraft``."""

    wing_area_m2: np.ndarray
    lift_coefficient_zero: np.ndarray
    lift_curve_slope_per_rad: np.ndarray
    lift_coefficient_max: np.ndarray
    drag_coefficient_zero: np.ndarray
    induced_drag_factor: np.ndarray
    static_thrust_n: np.ndarray
    propeller_speed_mps: np.ndarray
    motor_time_constant_s: np.ndarray
    air_density_kgpm3: np.ndarray
    roll_time_constant_s: np.ndarray
    pitch_time_constant_s: np.ndarray
    roll_limit_rad: np.ndarray
    pitch_limit_max_rad: np.ndarray
    pitch_limit_min_rad: np.ndarray
    roll_rate_max_radps: np.ndarray
    pitch_rate_max_up_radps: np.ndarray
    pitch_rate_max_down_radps: np.ndarray

    @classmethod
    def of(cls, models: list[dict]) -> AircraftModel:
        """From the ``Aircraft.si()`` dicts of the vehicles, in order."""
        return cls(**{k: np.array([m[k] for m in models], dtype=float) for k in models[0]})

    def dynamic_pressure_area(self, speed) -> np.ndarray:
        """0.5 rho V^2 S, N per unit of lift coefficient."""
        return 0.5 * self.air_density_kgpm3 * np.asarray(speed, dtype=float) ** 2 * self.wing_area_m2

    def lift_coefficient(self, alpha) -> np.ndarray:
        """C_L(alpha) = C_L0 + C_L_alpha alpha, limited to [-C_L_max, C_L_max]."""
        c = self.lift_coefficient_zero + self.lift_curve_slope_per_rad * np.asarray(alpha, dtype=float)
        return np.clip(c, -self.lift_coefficient_max, self.lift_coefficient_max)

    def max_thrust(self, speed) -> np.ndarray:
        """T_max(V) = T_static max(0, 1 - V / V_prop), N."""
        return self.static_thrust_n * np.maximum(0.0, 1.0 - np.asarray(speed, dtype=float) / self.propeller_speed_mps)


def _rotation(roll, pitch, yaw) -> np.ndarray:
    """(N, 3, 3) FRD-body-to-NED rotation of ZYX Euler angles."""
    cr, sr, cp, spi, cy, sy = np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch), np.cos(yaw), np.sin(yaw)
    return np.stack([np.stack([cy * cp, cy * spi * sr - sy * cr, cy * spi * cr + sy * sr], -1),
                     np.stack([sy * cp, sy * spi * sr + cy * cr, sy * spi * cr - cy * sr], -1),
                     np.stack([-spi, cp * sr, cp * cr], -1)], -2)


def coordinated_attitude(velocity_enu: np.ndarray, roll, pitch):
    """The no-sideslip yaw, the angle of attack and the lift direction of roll/pitch flown at a velocity.

    Parameters
    ----------
    velocity_enu : (N, 3) air-relative velocity, ENU, m/s (not zero).
    roll, pitch : (N,) FRD/NED Euler roll phi and pitch theta, rad.

    Returns
    -------
    yaw : (N,) the heading psi that puts the velocity in the body x-z plane, rad.
    alpha : (N,) angle of attack, rad.
    lift_direction : (N, 3) ENU unit vector perpendicular to the velocity, towards body -z.

    Notes
    -----
    With ``beta' = chi_n - psi`` (chi_n the NED course) the body y component
    of the velocity is ``cos(phi) V_h sin(beta') + sin(phi) sin(theta) V_h cos(beta')
    + sin(phi) cos(theta) V_d``; it vanishes for the root beta' nearest 0.
    """
    vn, ve, vd = velocity_enu[:, 1], velocity_enu[:, 0], -velocity_enu[:, 2]
    vh = np.hypot(vn, ve)
    cr, sr, cp, spi = np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch)
    a, b, c = cr * vh, sr * spi * vh, -sr * cp * vd
    radius = np.hypot(a, b)
    beta = np.arcsin(np.clip(c / np.where(radius > 0, radius, 1.0), -1.0, 1.0)) - np.arctan2(b, a)
    yaw = np.arctan2(ve, vn) - beta
    rot = _rotation(roll, pitch, yaw)
    v_ned = np.stack([vn, ve, vd], -1)
    v_body = np.einsum("nji,nj->ni", rot, v_ned)
    alpha = np.arctan2(v_body[:, 2], v_body[:, 0])
    lift_body = np.stack([np.sin(alpha), np.zeros_like(alpha), -np.cos(alpha)], -1)
    lift_ned = np.einsum("nij,nj->ni", rot, lift_body)
    return yaw, alpha, np.stack([lift_ned[:, 1], lift_ned[:, 0], -lift_ned[:, 2]], -1)


def wind_bank(lift_direction: np.ndarray, velocity_enu: np.ndarray) -> np.ndarray:
    """Bank mu (ENU, positive for a left turn) of a lift direction about the velocity: atan2(l . e_chi, l . e_gamma)."""
    vx, vy, vz = velocity_enu.T
    vh = np.hypot(vx, vy)
    speed = np.hypot(vh, vz)
    level = vh > 1e-12
    cc, sc = np.where(level, vx / np.where(level, vh, 1.0), 1.0), np.where(level, vy / np.where(level, vh, 1.0), 0.0)
    cg, sg = vh / speed, vz / speed
    lx, ly, lz = lift_direction.T
    return np.arctan2(-sc * lx + cc * ly, -sg * (cc * lx + sc * ly) + cg * lz)


def attitude_for(model: AircraftModel, mass, g: float, thrust, lift, bank, course, flight_path, speed,
                 drag_per_m=0.0):
    """Roll, pitch and throttle set-points that fly (T, L, mu) at (V, chi, gamma): the encoding of the px4 profile.

    The body attitude is ``R_wind(chi, gamma, mu) R_y(alpha)`` with alpha from
    ``C_L(alpha) = L / (0.5 rho V^2 S)`` (capped at C_L_max's angle); the throttle
    gives T plus the polar's drag less the point-mass model's ``m k V^2``, through T_max(V).
    Returns (roll, pitch, yaw, throttle), FRD/NED radians and [0, 1].
    """
    speed = np.maximum(np.asarray(speed, dtype=float), 1e-3)
    qs = model.dynamic_pressure_area(speed)
    c_l = np.clip(np.asarray(lift, dtype=float) / qs, -model.lift_coefficient_max, model.lift_coefficient_max)
    alpha = (c_l - model.lift_coefficient_zero) / model.lift_curve_slope_per_rad
    wind = _rotation(-np.asarray(bank, dtype=float), np.asarray(flight_path, dtype=float),
                     np.pi / 2 - np.asarray(course, dtype=float))
    ca, sa, zero = np.cos(alpha), np.sin(alpha), np.zeros_like(alpha)
    pitch_by_alpha = np.stack([np.stack([ca, zero, sa], -1), np.stack([zero, zero + 1, zero], -1),
                               np.stack([-sa, zero, ca], -1)], -2)
    body = wind @ pitch_by_alpha
    pitch = np.arcsin(np.clip(-body[:, 2, 0], -1.0, 1.0))
    roll = np.arctan2(body[:, 2, 1], body[:, 2, 2])
    yaw = np.arctan2(body[:, 1, 0], body[:, 0, 0])
    drag = qs * (model.drag_coefficient_zero + model.induced_drag_factor * c_l ** 2)
    wanted = np.asarray(thrust, dtype=float) + drag - np.asarray(mass, dtype=float) * drag_per_m * speed ** 2
    t_max = model.max_thrust(speed)
    throttle = np.clip(wanted / np.where(t_max > 0, t_max, 1.0), 0.0, 1.0)
    return roll, pitch, yaw, throttle


class AttitudeSetPoints:
    """The input side of a plant that flies PX4 attitude set-points: the held (roll, pitch, throttle), clipped to
    the aircraft model's limits, and the vehicle's own encoding of (T, L, mu) for its HOLD guidance.

    The plant provides ``model`` (:class:`AircraftModel`), ``size``, ``mass``, ``g``, ``drag``, ``flight_path()``
    and the held ``roll_set``, ``pitch_set`` and ``throttle_set``; :meth:`_hold` takes a new set-point on.
    """

    def set_attitude_setpoint(self, roll, pitch, throttle) -> np.ndarray:
        """Hold this attitude set-point from now on; NaN rows keep theirs.  Returns whether each was clipped."""
        roll, pitch, throttle = (np.broadcast_to(np.asarray(x, dtype=float), (self.size,)) for x in
                                 (roll, pitch, throttle))
        ok = np.isfinite(roll) & np.isfinite(pitch) & np.isfinite(throttle)
        m = self.model
        r = np.clip(np.where(ok, roll, 0.0), -m.roll_limit_rad, m.roll_limit_rad)
        p = np.clip(np.where(ok, pitch, 0.0), m.pitch_limit_min_rad, m.pitch_limit_max_rad)
        t = np.clip(np.where(ok, throttle, 0.0), 0.0, 1.0)
        clipped = ok & ((np.abs(r - roll) > 1e-6) | (np.abs(p - pitch) > 1e-6) | (np.abs(t - throttle) > 1e-6))
        self.roll_set = np.where(ok, r, self.roll_set)
        self.pitch_set = np.where(ok, p, self.pitch_set)
        self.throttle_set = np.where(ok, t, self.throttle_set)
        self._hold()
        self.saturated = clipped
        return clipped

    def _hold(self) -> None:
        """Take the held set-point on (the point mass reads it at each step)."""

    def attitude_of(self, thrust, lift, bank):
        """(roll, pitch, throttle) that fly (T, L, mu) at the current velocity by the aircraft model: the
        vehicle's own encoding."""
        speed, course, flight_path = self.flight_path()
        roll, pitch, _, throttle = attitude_for(self.model, self.mass, self.g, thrust, lift, bank, course,
                                                flight_path, speed, self.drag)
        return roll, pitch, throttle

    def set_command(self, thrust, lift, bank, chi=None, gamma=None) -> np.ndarray:
        """(T, L, mu) through the vehicle's own encoding at its current velocity (as its HOLD guidance does)."""
        return self.set_attitude_setpoint(*self.attitude_of(thrust, lift, bank))


class Px4Fleet(AttitudeSetPoints, FixedWingFleet):
    """N point-mass aircraft flown by PX4's fixed-wing attitude loop (module docstring).

    The held command is an attitude set-point: roll, pitch (FRD/NED, rad) and
    throttle, per vehicle, set by :meth:`set_attitude_setpoint`.  :meth:`set_command`
    takes (T, L, mu) as the vehicle's own guidance does (its HOLD loiter) and
    turns it into that set-point at the current velocity.  ``thrust`` and
    ``bank`` are the thrust and wind-axis bank actually flown, after each step.

    Parameters
    ----------
    model : AircraftModel
    roll, pitch : array_like, shape (N,), optional
        Initial attitude; omitted: the trimmed attitude of the initial velocity.
    Other parameters are those of :class:`~plant_sim.dynamics.FixedWingFleet`; ``drag_per_m`` is the
    ground station's drag model, which the vehicle's own guidance compensates like the ground station does.
    """

    def __init__(self, model: AircraftModel, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.model = model
        n = self.size
        speed, course, gamma = self.flight_path()
        roll, pitch, _, throttle = attitude_for(model, self.mass, self.g, self.mass * self.g * np.sin(gamma)
                                                + self.mass * self.drag * speed ** 2, self.mass * self.g
                                                * np.cos(gamma), np.zeros(n), course, gamma, speed, self.drag)
        self.roll, self.pitch, self.throttle = roll, pitch, throttle
        """The attitude and throttle reached (the motor's state), per vehicle."""
        self.roll_set, self.pitch_set, self.throttle_set = roll.copy(), pitch.copy(), throttle.copy()
        """The held set-point, after PX4's attitude limits."""
        self._forces(self.velocity, self.roll, self.pitch, self.throttle)

    def body_euler(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """FRD/NED Euler (roll, pitch, yaw) of each body now; the yaw is the coordinated turn's (no sideslip)."""
        speed = np.linalg.norm(self.velocity, axis=1)
        moving = speed >= self.v_floor
        _, course, gamma = self.flight_path()
        direction = np.column_stack([np.cos(gamma) * np.cos(course), np.cos(gamma) * np.sin(course), np.sin(gamma)])
        yaw, _, _ = coordinated_attitude(np.where(moving[:, None], self.velocity, direction), self.roll, self.pitch)
        return self.roll, self.pitch, (yaw + np.pi) % (2 * np.pi) - np.pi

    def _forces(self, velocity, roll, pitch, throttle) -> np.ndarray:
        """Acceleration (N, 3) of thrust, lift and drag (no gravity, no disturbance); sets thrust and bank."""
        m = self.model
        speed = np.linalg.norm(velocity, axis=1)
        moving = speed >= self.v_floor
        safe = np.where(moving[:, None], velocity, [[1.0, 0.0, 0.0]])
        _, alpha, lift_dir = coordinated_attitude(safe, roll, pitch)
        qs = m.dynamic_pressure_area(speed)
        c_l = m.lift_coefficient(alpha)
        lift = np.where(moving, qs * c_l, 0.0)
        drag = qs * (m.drag_coefficient_zero + m.induced_drag_factor * c_l ** 2)
        thrust = throttle * m.max_thrust(speed)
        along = np.where(moving, (thrust - drag) / (self.mass * np.where(moving, speed, 1.0)), 0.0)
        self.thrust, self.lift, self.bank = thrust, lift, np.where(moving, wind_bank(lift_dir, safe), 0.0)
        return along[:, None] * velocity + (lift / self.mass)[:, None] * lift_dir

    def _attitude_rates(self, roll, pitch, throttle):
        m = self.model
        p = np.clip((self.roll_set - roll) / m.roll_time_constant_s, -m.roll_rate_max_radps, m.roll_rate_max_radps)
        q = np.clip((self.pitch_set - pitch) / m.pitch_time_constant_s, -m.pitch_rate_max_down_radps,
                    m.pitch_rate_max_up_radps)
        return p, q, (self.throttle_set - throttle) / m.motor_time_constant_s

    def _rates(self, t, v, delta, roll, pitch, throttle):
        accel = self._forces(v, roll, pitch, throttle) + delta @ self.C.T
        accel[:, 2] -= self.g
        return accel, delta @ self.A.T + self.w(t) @ self.B.T, *self._attitude_rates(roll, pitch, throttle)

    def _rk4(self, h: float) -> None:
        t, p0 = self.time, self.position
        y0 = (self.velocity, self.delta, self.roll, self.pitch, self.throttle)
        k1 = self._rates(t, *y0)
        y2 = tuple(y + 0.5 * h * k for y, k in zip(y0, k1))
        k2 = self._rates(t + 0.5 * h, *y2)
        y3 = tuple(y + 0.5 * h * k for y, k in zip(y0, k2))
        k3 = self._rates(t + 0.5 * h, *y3)
        y4 = tuple(y + h * k for y, k in zip(y0, k3))
        k4 = self._rates(t + h, *y4)
        self.position = p0 + h / 6.0 * (y0[0] + 2 * y2[0] + 2 * y3[0] + y4[0])
        out = tuple(y + h / 6.0 * (a + 2 * b + 2 * c + d) for y, a, b, c, d in zip(y0, k1, k2, k3, k4))
        self.velocity, self.delta, self.roll, self.pitch, self.throttle = out
        self.time = t + h
        self._forces(self.velocity, self.roll, self.pitch, self.throttle)
        if self.trace is not None:
            self.trace.append((self.time, self.position.copy()))
