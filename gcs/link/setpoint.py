"""Encoding (T, L, mu) as SET_ATTITUDE_TARGET: the ground station's half of the set-point contract.

Two profiles, chosen by the mission (``vehicle_defaults.setpoint_profile``):
``px4`` (:class:`Px4Scales`, :func:`encode_px4`), which a PX4 fixed-wing
flies, and ``ideal``, below, for the paper's idealised point mass only.

The ideal profile.  Each vehicle gets, at the control rate, addressed to its own system id and
component 1 (docs/setpoint-contract.md, "The ideal profile"):

* the attitude quaternion of (mu, chi, gamma), see :mod:`.frames`;
* the lift as a body pitch-rate feed-forward
  ``q = (g / V_f) (n - cos(gamma) cos(mu))`` with load factor
  ``n = L / (m g)`` and ``V_f = max(V, v_floor)``, so the mapping stays
  invertible from rest.  The vehicle decodes it with its own speed, once on
  receipt, and holds the load factor until the next set-point;
* the thrust normalised by the vehicle's thrust scale, in [0, 1], or in
  [-1, 1] for a vehicle that declares reverse thrust;
* ``type_mask`` marking roll rate and yaw rate as ignored.

pymavlink 2.4.50's ``common`` dialect has no ``thrust_body`` field, so it is
not used.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

import mavwire
from mission import Mission

from ..control.lag import AttitudeLag, LagModel
from ..control.model import Allocation, Reach, acceleration, deallocate, drift
from . import frames
from .frames import clip

TYPE_MASK = (mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE
             | mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE)
"""Roll and yaw rate ignored; the pitch rate carries the lift."""


@dataclass(frozen=True)
class SetpointScales:
    """Per-vehicle constants of the encoding, arrays of shape (N,)."""

    mass: np.ndarray
    thrust_scale: np.ndarray
    """N per unit of MAVLink's normalised thrust."""
    reverse_thrust: np.ndarray
    v_floor: float
    g: float

    @classmethod
    def of(cls, mission: Mission) -> SetpointScales:
        vs = mission.vehicles
        return cls(mass=np.array([mission.mass(v) for v in vs]),
                   thrust_scale=np.array([mission.thrust_scale(v) for v in vs]),
                   reverse_thrust=np.array([mission.limits_si(v)["reverse_thrust"] for v in vs]),
                   v_floor=mission.vehicle_defaults.v_floor_mps, g=mission.gravity_mps2)


@dataclass
class Setpoints:
    """The wire fields of N SET_ATTITUDE_TARGET messages, float32 as MAVLink carries them."""

    quaternion: np.ndarray
    """(N, 4) [w, x, y, z]."""
    body_pitch_rate: np.ndarray
    """(N,) rad/s."""
    thrust: np.ndarray
    """(N,) normalised."""
    type_mask: int = TYPE_MASK
    """Which fields the vehicle ignores: the ideal profile's, or :data:`PX4_TYPE_MASK`."""


def encode(command: Allocation, course, flight_path_angle, speed, scales: SetpointScales | Px4Scales) -> Setpoints:
    """The set-point fields of (T, L, mu) flown in the direction (chi, gamma) at speed V, for N vehicles."""
    if isinstance(scales, Px4Scales):
        return encode_px4(command, course, flight_path_angle, speed, scales)
    gamma = np.asarray(flight_path_angle, dtype=float)
    mu = np.asarray(command.bank, dtype=float)
    load = np.asarray(command.lift, dtype=float) / (scales.mass * scales.g)
    v_f = np.maximum(np.asarray(speed, dtype=float), scales.v_floor)
    rate = scales.g / v_f * (load - np.cos(gamma) * np.cos(mu))
    low = np.where(scales.reverse_thrust, -1.0, 0.0)
    thrust = clip(np.asarray(command.thrust, dtype=float) / scales.thrust_scale, low, 1.0)
    f32 = np.float32
    return Setpoints(quaternion=frames.quaternion_from_wind(mu, course, gamma).astype(f32),
                     body_pitch_rate=rate.astype(f32), thrust=thrust.astype(f32))


def held(sp: Setpoints, speed, scales: SetpointScales | Px4Scales, course=None, flight_path_angle=None) -> Allocation:
    """What the vehicles will hold after decoding ``sp`` at speed V: the wire's rounding and thrust range included.

    The px4 profile also needs the direction (chi, gamma) it was encoded for (:func:`held_px4`).
    """
    if isinstance(scales, Px4Scales):
        return held_px4(sp, course, flight_path_angle, speed, scales)
    mu, _, gamma = frames.wind_from_quaternion(sp.quaternion)
    v_f = np.maximum(np.asarray(speed, dtype=float), scales.v_floor)
    load = sp.body_pitch_rate.astype(float) * v_f / scales.g + np.cos(gamma) * np.cos(mu)
    return Allocation(thrust=sp.thrust.astype(float) * scales.thrust_scale,
                      lift=load * scales.mass * scales.g, bank=mu)


SET_ATTITUDE_TARGET = mavlink.MAVLink_set_attitude_target_message
PACKER = mavwire.RowPacker(SET_ATTITUDE_TARGET)
"""Packs the fleet's SET_ATTITUDE_TARGETs at once (:func:`columns`)."""


def _arguments(sp: Setpoints, target_system, time_boot_ms: int, q, body_pitch_rate, thrust) -> list:
    """SET_ATTITUDE_TARGET's constructor arguments: addressed to component 1, roll and yaw rates 0."""
    return [time_boot_ms & 0xFFFFFFFF, target_system, 1, sp.type_mask, q, 0.0, body_pitch_rate, 0.0, thrust]


def message(sp: Setpoints, i: int, target_system: int,
            time_boot_ms: int) -> mavlink.MAVLink_set_attitude_target_message:
    """The SET_ATTITUDE_TARGET of vehicle ``i`` addressed to ``target_system``, component 1."""
    return SET_ATTITUDE_TARGET(*_arguments(sp, target_system, time_boot_ms, sp.quaternion[i].tolist(),
                                           float(sp.body_pitch_rate[i]), float(sp.thrust[i])))


def columns(sp: Setpoints, target_systems, time_boot_ms: int) -> list:
    """The payload columns (wire order) of :func:`message` for every vehicle i, addressed to ``target_systems[i]``:
    what :data:`PACKER` packs, the same bytes."""
    return mavwire.wire_values(SET_ATTITUDE_TARGET, _arguments(sp, np.asarray(target_systems), time_boot_ms,
                                                               sp.quaternion.T, sp.body_pitch_rate, sp.thrust))


# -- the px4 profile ----------------------------------------------------------------------------------
PX4_TYPE_MASK = (mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE
                 | mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE
                 | mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE)
"""All three body rates ignored: PX4 drops them beside an attitude, so nothing is carried there."""


@dataclass(frozen=True)
class Px4Scales:
    """Per-vehicle constants of the px4 profile, arrays of shape (N,): mass, the aircraft models, the drag model.

    ``drag_per_m`` is the ground station's quadratic drag k; the throttle pays
    the aircraft's polar drag less ``m k V^2``, so that the net force along
    the track is the one the point-mass model expects.
    """

    mass: np.ndarray
    aircraft: dict
    """``mission.schema.Aircraft.si()`` keys -> (N,) arrays."""
    drag_per_m: float
    v_floor: float
    g: float

    @classmethod
    def of(cls, mission: Mission) -> Px4Scales:
        models = [mission.aircraft(v).si() for v in mission.vehicles]
        return cls(mass=np.array([mission.mass(v) for v in mission.vehicles]),
                   aircraft={k: np.array([m[k] for m in models], dtype=float) for k in models[0]},
                   drag_per_m=mission.vehicle_defaults.drag_per_m, v_floor=mission.vehicle_defaults.v_floor_mps,
                   g=mission.gravity_mps2)

    def dynamic_pressure_area(self, speed) -> np.ndarray:
        """0.5 rho V^2 S, N per unit lift coefficient, at V floored at v_floor."""
        a = self.aircraft
        return 0.5 * a["air_density_kgpm3"] * np.maximum(speed, self.v_floor) ** 2 * a["wing_area_m2"]

    def max_thrust(self, speed) -> np.ndarray:
        """T_max(V) = T_static max(0, 1 - V / V_prop), N."""
        a = self.aircraft
        return a["static_thrust_n"] * np.maximum(0.0, 1.0 - np.asarray(speed, dtype=float) / a["propeller_speed_mps"])

    def polar_drag_less_model(self, speed, lift_coefficient) -> np.ndarray:
        """D_polar - m k V^2: what the throttle adds to the commanded thrust, N."""
        a, v = self.aircraft, np.asarray(speed, dtype=float)
        polar = self.dynamic_pressure_area(v) * (a["drag_coefficient_zero"]
                                                 + a["induced_drag_factor"] * lift_coefficient ** 2)
        return polar - self.mass * self.drag_per_m * v ** 2


def setpoint_scales(mission: Mission) -> SetpointScales | Px4Scales:
    """The encoding constants of the mission's set-point profile."""
    return Px4Scales.of(mission) if mission.px4_profile else SetpointScales.of(mission)


def rotation_zyx(roll, pitch, yaw) -> np.ndarray:
    """(N, 3, 3) rotation FRD body -> NED of ZYX Euler angles, ``R_z(yaw) R_y(pitch) R_x(roll)``."""
    cr, sr, cp, spi, cy, sy = (f(x) for x in (roll, pitch, yaw) for f in (np.cos, np.sin))
    out = np.empty(np.broadcast(cr, cp, cy).shape + (3, 3), dtype=np.result_type(cr, cp, cy))
    out[..., 0, 0], out[..., 0, 1], out[..., 0, 2] = cy * cp, cy * spi * sr - sy * cr, cy * spi * cr + sy * sr
    out[..., 1, 0], out[..., 1, 1], out[..., 1, 2] = sy * cp, sy * spi * sr + cy * cr, sy * spi * cr - cy * sr
    out[..., 2, 0], out[..., 2, 1], out[..., 2, 2] = -spi, cp * sr, cp * cr
    return out


def euler_zyx(rotation: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(roll, pitch, yaw) of (N, 3, 3) rotations, as PX4's ``matrix::Eulerf`` takes them (pitch in [-pi/2, pi/2])."""
    pitch = np.arcsin(clip(-rotation[:, 2, 0], -1.0, 1.0))
    return (np.arctan2(rotation[:, 2, 1], rotation[:, 2, 2]), pitch,
            np.arctan2(rotation[:, 1, 0], rotation[:, 0, 0]))


def body_attitude(course, flight_path_angle, bank, alpha) -> np.ndarray:
    """``R_wind(chi, gamma, mu) R_y(alpha)``: the FRD body in NED of a wind frame pitched up by alpha, (N, 3, 3)."""
    roll, pitch, yaw = frames.euler_from_wind(bank, course, flight_path_angle)
    wind = rotation_zyx(roll, pitch, yaw)
    return wind @ rotation_zyx(np.zeros_like(alpha), alpha, np.zeros_like(alpha))


def encode_px4(command: Allocation, course, flight_path_angle, speed, scales: Px4Scales) -> Setpoints:
    """The px4 profile's set-points of (T, L, mu) flown in the direction (chi, gamma) at airspeed V, N vehicles.

    alpha solves ``C_L0 + C_L_alpha alpha = L / (0.5 rho V^2 S)``, capped at the
    angles of +-C_L_max; the quaternion is the body attitude ``R_wind(chi, gamma, mu)
    R_y(alpha)`` (its Euler roll carries the bank, its pitch the lift, its yaw the
    course); the thrust field is the throttle ``(T + D_polar - m k V^2) / T_max(V)``
    in [0, 1].  ``body_pitch_rate`` is 0: every rate is ignored (:data:`PX4_TYPE_MASK`).
    """
    a = scales.aircraft
    course, gamma, mu = (np.asarray(x, dtype=float) for x in (course, flight_path_angle, command.bank))
    speed = np.asarray(speed, dtype=float)
    c_max = a["lift_coefficient_max"]
    c_l = clip(np.asarray(command.lift, dtype=float) / scales.dynamic_pressure_area(speed), -c_max, c_max)
    alpha = (c_l - a["lift_coefficient_zero"]) / a["lift_curve_slope_per_rad"]
    roll, pitch, yaw = euler_zyx(body_attitude(course, gamma, mu, alpha))
    t_max = scales.max_thrust(speed)
    wanted = np.asarray(command.thrust, dtype=float) + scales.polar_drag_less_model(speed, c_l)
    throttle = clip(wanted / np.where(t_max > 0, t_max, 1.0), 0.0, 1.0)
    f32 = np.float32
    return Setpoints(quaternion=frames.quaternion_zyx(roll, pitch, yaw).astype(f32),
                     body_pitch_rate=np.zeros(len(throttle), dtype=f32), thrust=throttle.astype(f32),
                     type_mask=PX4_TYPE_MASK)


def roll_pitch(q) -> tuple[np.ndarray, np.ndarray]:
    """Euler roll and pitch of ``[w, x, y, z]`` quaternions (N, 4): all that PX4's fixed-wing flies of them."""
    return frames.euler_of_quaternion(q)[:2]


def coordinated(roll, pitch, course, flight_path_angle) -> tuple[np.ndarray, np.ndarray]:
    """(alpha, mu): angle of attack and wind bank of roll/pitch flown along (chi, gamma) with no sideslip.

    The yaw is the one that puts the velocity in the body x-z plane (PX4's
    coordinated turn); alpha is body x's angle to the velocity in that plane,
    mu the lift direction's angle about the velocity from the vertical plane.
    """
    roll, pitch, course, gamma = (np.asarray(x, dtype=float) for x in (roll, pitch, course, flight_path_angle))
    if not roll.shape == pitch.shape == course.shape == gamma.shape:
        roll, pitch, course, gamma = np.broadcast_arrays(roll, pitch, course, gamma)
    chi_ned = np.pi / 2 - course
    cr, sr, cp, spi = np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch)
    vh, vd = np.cos(gamma), -np.sin(gamma)  # a unit velocity
    a, b, c = cr * vh, sr * spi * vh, -sr * cp * vd
    beta = np.arcsin(clip(c / np.maximum(np.hypot(a, b), 1e-12), -1.0, 1.0)) - np.arctan2(b, a)
    body = rotation_zyx(roll, pitch, chi_ned - beta)
    v_ned = np.empty(vh.shape + (3,))
    v_ned[..., 0], v_ned[..., 1], v_ned[..., 2] = vh * np.cos(chi_ned), vh * np.sin(chi_ned), vd
    v_body = np.einsum("nji,nj->ni", body, v_ned)
    alpha = np.arctan2(v_body[:, 2], v_body[:, 0])
    wind = np.einsum("nij,njk->nik", body, rotation_zyx(np.zeros_like(alpha), -alpha, np.zeros_like(alpha)))
    mu, _, _ = frames.wind_from_quaternion(frames.quaternion_zyx(*euler_zyx(wind)))
    return alpha, mu


def held_px4(sp: Setpoints, course, flight_path_angle, speed, scales: Px4Scales) -> Allocation:
    """What PX4 will fly of ``sp`` once its attitude has settled, at (chi, gamma, V): the px4 :func:`held`.

    The wire's roll and pitch (its yaw is not flown), clipped to FW_R_LIM and
    FW_P_LIM_MIN..MAX, with no sideslip give alpha and mu; the lift is
    ``0.5 rho V^2 S C_L(alpha)``, C_L limited to +-C_L_max; the thrust is the
    throttle through T_max(V), less the polar's drag beyond the point-mass
    model's.  :class:`Px4Encoder` adds the lag until it has settled.
    """
    roll, pitch = roll_pitch(sp.quaternion)
    return flown(roll, pitch, sp.thrust.astype(float), course, flight_path_angle, speed, scales)


def flown(roll, pitch, throttle, course, flight_path_angle, speed, scales: Px4Scales) -> Allocation:
    """(T, L, mu) of an attitude and throttle reached, flown along (chi, gamma) at V (:func:`held_px4`)."""
    a = scales.aircraft
    roll = clip(roll, -a["roll_limit_rad"], a["roll_limit_rad"])
    pitch = clip(pitch, a["pitch_limit_min_rad"], a["pitch_limit_max_rad"])
    alpha, mu = coordinated(roll, pitch, course, flight_path_angle)
    c_max = a["lift_coefficient_max"]
    c_l = clip(a["lift_coefficient_zero"] + a["lift_curve_slope_per_rad"] * alpha, -c_max, c_max)
    speed = np.asarray(speed, dtype=float)
    thrust = clip(throttle, 0.0, 1.0) * scales.max_thrust(speed)
    return Allocation(thrust=thrust - scales.polar_drag_less_model(speed, c_l),
                      lift=c_l * scales.dynamic_pressure_area(speed), bank=mu)


def _mean(a: Allocation, b: Allocation) -> Allocation:
    """The (T, L, mu) halfway between two inputs, each field's mean."""
    return Allocation((a.thrust + b.thrust) / 2, (a.lift + b.lift) / 2, (a.bank + b.bank) / 2)


REACH_MIN_WIDTH = 1e-9
"""A reach narrower than this on an axis (rad, or throttle) is flat: :meth:`Px4Encoder._reach` takes no slope."""
REACH_MIN_DET = 1e-9
"""Below this |det| the attitude -> u secant counts as singular (no lift to bank), and the reach is the box."""


class Px4Encoder:
    """The px4 profile with the autopilot's lag: lead set-points, and the input the vehicles will apply.

    Each control period: the steady-state attitude and throttle of (T, L, mu)
    (:func:`encode_px4`) are the values wanted by the end of the period; the
    set-point sent leads them through PX4's first-order response
    (:mod:`gcs.control.lag`, within the rate and attitude limits), and the
    input returned is the one the response starts the period from, ramping
    to the one it reaches at its end (``Allocation.ramp_to``).  The predicted state starts at the trim of
    the first velocity (1 g, thrust for the modelled drag), the attitude the
    emulated vehicles start from.
    """

    def __init__(self, scales: Px4Scales, period_s: float, autopilot_lag: bool = False):
        self.scales = scales
        self.lag = AttitudeLag(LagModel.of(scales.aircraft), period_s)
        self.autopilot_lag = autopilot_lag
        """``safety.robust.autopilot_lag``: each lead aims at the command on the path the period ends on, and
        the input returned carries its :class:`Reach` for the robust filter."""
        self._corner_scales: Px4Scales | None = None

    def _trim(self, course, flight_path_angle, speed) -> np.ndarray:
        s, gamma = self.scales, np.asarray(flight_path_angle, dtype=float)
        mg = s.mass * s.g
        trim = Allocation(thrust=mg * np.sin(gamma) + s.mass * s.drag_per_m * np.asarray(speed) ** 2,
                          lift=mg * np.cos(gamma), bank=np.zeros_like(gamma))
        sp = encode_px4(trim, course, gamma, speed, s)
        return np.column_stack([*roll_pitch(sp.quaternion), sp.thrust.astype(float)])

    def send(self, command: Allocation, course, flight_path_angle, speed,
             disturbance: np.ndarray | None = None) -> tuple[Setpoints, Allocation]:
        """The set-points to send now and the (T, L, mu) the vehicles will apply over the coming period.

        ``disturbance`` (N, 3), ENU m/s^2: the estimate of d that the path's prediction adds to F + G u (the
        disturbance turns the path, and so the angle of attack of a held pitch); None: none."""
        if self.lag.state is None:
            self.lag.reset(self._trim(course, flight_path_angle, speed))
        first = flown(*self.lag.state.T, course, flight_path_angle, speed, self.scales)
        along = (course, flight_path_angle, speed)
        if self.autopilot_lag:  # the attitude that flies the command on the path the period ends on (a held
            # pitch's angle of attack follows the path's turn), predicted under the mean of first and command
            along = self._predicted_path(_mean(first, command), course, flight_path_angle, speed, disturbance)
        wanted = encode_px4(command, *along, self.scales)
        w, x, y, z = wanted.quaternion.astype(float).T
        yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
        lead = self.lag.lead(np.column_stack([*roll_pitch(wanted.quaternion), wanted.thrust.astype(float)]))
        f32 = np.float32
        sp = Setpoints(quaternion=frames.quaternion_zyx(lead[:, 0], lead[:, 1], yaw).astype(f32),
                       body_pitch_rate=np.zeros(len(lead), dtype=f32), thrust=lead[:, 2].astype(f32),
                       type_mask=PX4_TYPE_MASK)
        wire = np.column_stack([*roll_pitch(sp.quaternion), sp.thrust.astype(float)])  # as the vehicle reads it
        end = self.lag.advance(wire)
        last = flown(*end.T, *self._predicted_path(first, course, flight_path_angle, speed, disturbance),
                     self.scales)
        path = self._predicted_path(_mean(first, last), course, flight_path_angle, speed, disturbance)
        last = flown(*end.T, *path, self.scales)
        return sp, Allocation(first.thrust, first.lift, first.bank, ramp_to=last,
                              reach=self._reach(path) if self.autopilot_lag else None)

    def _reach(self, path) -> Reach:
        """``Allocation.reach``: what u the vehicles can reach by the end of the next period, from the state
        the lag predicts at its start, along the path predicted for then: the corners of
        :meth:`AttitudeLag.reach` and its start flown (the box), and the secant of u across the reach in each
        axis of the attitude, from the corners (the rows)."""
        lower, upper = self.lag.reach()
        x0, n = self.lag.state, len(lower)
        high = np.array([[k >> a & 1 for a in range(3)] for k in range(8)], bool)  # corner k: axis a at its top
        points = [np.where(h, upper, lower) for h in high] + [x0]  # 9 of (N, 3)
        count = len(points)
        if self._corner_scales is None or len(self._corner_scales.mass) != count * n:  # one flown() for them all
            s = self.scales
            self._corner_scales = dataclasses.replace(s, mass=np.tile(s.mass, count),
                                                      aircraft={k: np.tile(v, count) for k, v in s.aircraft.items()})
        s = self._corner_scales
        along = [np.tile(np.asarray(x, dtype=float), count) for x in path]
        flies = flown(*np.concatenate(points).T, *along, s)
        u = deallocate(flies, s.mass, s.g).reshape(count, n, 3)
        box_lo, box_hi = u.min(axis=0), u.max(axis=0)
        width = np.where(upper - lower > REACH_MIN_WIDTH, upper - lower, np.inf)  # a flat axis: no slope
        jac = np.stack([(u[:8][high[:, k]].mean(axis=0) - u[:8][~high[:, k]].mean(axis=0)) / width[:, k:k + 1]
                        for k in range(3)], axis=2)  # (N, u, x)
        det = np.linalg.det(jac)
        ok = np.abs(det) > REACH_MIN_DET
        rows = np.broadcast_to(np.eye(3), (n, 3, 3)).copy()
        rows_lo, rows_hi = box_lo.copy(), box_hi.copy()
        if ok.any():
            inv = np.linalg.inv(jac[ok])
            rows[ok] = inv
            centre = np.einsum("nij,nj->ni", inv, u[8][ok])
            rows_lo[ok], rows_hi[ok] = centre + (lower - x0)[ok], centre + (upper - x0)[ok]
            # the box holds the rows' corners too (the linearised corners), so every answer lies in it
            linear = u[8][ok] + np.einsum("nij,knj->kni", jac[ok], np.stack(points[:8])[:, ok] - x0[ok])
            box_lo[ok] = np.minimum(box_lo[ok], linear.min(axis=0))
            box_hi[ok] = np.maximum(box_hi[ok], linear.max(axis=0))
        tau = self.lag.model.time_constant_s  # roll, pitch, throttle -> u_x the throttle's, u_y and u_z both
        apart = np.column_stack([(tau[:, 2] != tau[:, 0]) | (tau[:, 2] != tau[:, 1]),
                                 tau[:, 0] != tau[:, 1], tau[:, 0] != tau[:, 1]])
        return Reach(box_lo, box_hi, rows, rows_lo, rows_hi, apart)

    def _predicted_path(self, applied: Allocation, course, flight_path_angle, speed, disturbance=None):
        """(chi, gamma, V) at the period's end under ``applied`` and the estimated disturbance: the held pitch's
        angle of attack follows the path's turn, and the lift the speed.  :meth:`send` predicts it twice, first under the
        input at the period's start, then under the mean of that and the end's input so predicted."""
        s = self.scales
        gamma = np.asarray(flight_path_angle, dtype=float)
        v = np.asarray(speed, dtype=float)[:, None] * np.column_stack(
            [np.cos(gamma) * np.cos(course), np.cos(gamma) * np.sin(course), np.sin(gamma)])
        u = deallocate(applied, s.mass, s.g)
        a = acceleration(u, course, gamma, s.g, drift(v, s.g, s.drag_per_m))
        v1 = v + self.lag.period * (a if disturbance is None else a + disturbance)
        horizontal = np.hypot(v1[:, 0], v1[:, 1])
        return np.arctan2(v1[:, 1], v1[:, 0]), np.arctan2(v1[:, 2], horizontal), frames.norm(v1)
