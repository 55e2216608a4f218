"""The vehicle's side of the set-point contract: SET_ATTITUDE_TARGET -> (T, L, mu, chi, gamma).

The control maths works in a local ENU frame (x east, y north, z up): course
chi from +x towards +y, flight-path angle gamma positive up, bank mu positive
for a turn that increases chi (a LEFT turn).  MAVLink uses NED and body FRD.
The attitude of a set-point is the ZYX (yaw psi, pitch theta, roll phi) Euler
sequence of the FRD body in NED, with::

    phi = -mu,   theta = gamma,   psi = wrap_pi(pi/2 - chi)

The lift is carried in the body pitch-rate field, as the pitch rate that the
excess load factor would give in the vertical plane::

    body_pitch_rate = (g / V_f) (n - cos(gamma) cos(mu)),   n = L / (m g),   V_f = max(V, v_floor)

The vehicle decodes it once, on receipt, with its own current speed V.  The
thrust field is normalised: ``T = thrust * thrust_scale`` (N per 1.0), the field
clipped to [-1, 1] with reverse thrust and to [0, 1] without.  The ground
station's encoder is the exact inverse of this module.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

BODY_PITCH_RATE_IGNORE = 0x02
"""ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE: no lift in the packet, fly n = cos(gamma) cos(mu)."""
ATTITUDE_IGNORE = 0x80
"""ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE: a body-rate set-point, which this emulator does not fly."""


def wrap_pi(angle):
    """Angle(s) wrapped into [-pi, pi), rad."""
    return (np.asarray(angle, dtype=float) + np.pi) % (2.0 * np.pi) - np.pi


def euler_from_flight_path(course, flight_path, bank) -> np.ndarray:
    """FRD/NED Euler angles (roll phi, pitch theta, yaw psi) of ENU (chi, gamma, mu), rad, shape (..., 3)."""
    course, flight_path, bank = np.broadcast_arrays(*(np.asarray(x, dtype=float) for x in (course, flight_path, bank)))
    return np.stack([-bank, flight_path, wrap_pi(np.pi / 2 - course)], axis=-1)


def quaternion_from_flight_path(course, flight_path, bank) -> np.ndarray:
    """Attitude quaternion [w, x, y, z] (FRD body in NED) of ENU (chi, gamma, mu), shape (..., 4)."""
    roll, pitch, yaw = np.moveaxis(euler_from_flight_path(course, flight_path, bank), -1, 0)
    xyzw = Rotation.from_euler("ZYX", np.stack([yaw, pitch, roll], axis=-1).reshape(-1, 3)).as_quat()
    return np.roll(xyzw, 1, axis=-1).reshape(*np.shape(roll), 4)


def quaternion_zyx(yaw: float, pitch: float, roll: float) -> tuple[float, float, float, float]:
    """Scalar-last quaternion (x, y, z, w) of the intrinsic ZYX Euler angles, as ``Rotation.from_euler``.

    The same operations as scipy's: the product z * y * x of the elementary
    half-angle quaternions, not normalised; :func:`quaternion_from_flight_path`
    without numpy, for one attitude.
    """
    sz, cz = math.sin(yaw / 2.0), math.cos(yaw / 2.0)
    sy, cy = math.sin(pitch / 2.0), math.cos(pitch / 2.0)
    sx, cx = math.sin(roll / 2.0), math.cos(roll / 2.0)
    return compose_quaternions(compose_quaternions((0.0, 0.0, sz, cz), (0.0, sy, 0.0, cy)), (sx, 0.0, 0.0, cx))


def compose_quaternions(p, q) -> tuple[float, float, float, float]:
    """Product p * q of scalar-last quaternions, as scipy computes it (unnormalised)."""
    px, py, pz, pw = p
    qx, qy, qz, qw = q
    return (pw * qx + qw * px + (py * qz - pz * qy), pw * qy + qw * py + (pz * qx - px * qz),
            pw * qz + qw * pz + (px * qy - py * qx), pw * qw - px * qx - py * qy - pz * qz)


def relative_rotation_vector(p, q) -> tuple[float, float, float]:
    """Rotation vector of ``p.inv() * q`` for scalar-last quaternions, as scipy's ``as_rotvec`` gives it.

    scipy normalises a composition; the angle is taken in [0, pi].
    """
    x, y, z, w = compose_quaternions((-p[0], -p[1], -p[2], p[3]), q)
    norm = math.sqrt(x * x + y * y + z * z + w * w)
    x, y, z, w = x / norm, y / norm, z / norm, w / norm
    if w < 0:
        x, y, z, w = -x, -y, -z, -w
    angle = 2 * math.atan2(math.sqrt(x * x + y * y + z * z), w)
    if angle <= 1e-3:  # small-angle series
        angle2 = angle * angle
        scale = 2 + angle2 / 12 + 7 * angle2 * angle2 / 2880
    else:
        scale = angle / math.sin(angle / 2)
    return scale * x, scale * y, scale * z


def flight_path_from_quaternion(q) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """ENU (course chi, flight-path angle gamma, bank mu), rad, of quaternion(s) [w, x, y, z] (FRD in NED).

    The ZYX Euler angles (psi, theta, phi) of the quaternion, as
    ``Rotation.from_quat([x, y, z, w]).as_euler('ZYX')`` gives them, in closed
    form (a set-point is decoded on every receipt); then ``mu = -phi``,
    ``gamma = theta`` and ``chi = wrap_pi(pi/2 - psi)``.  The quaternion need
    not be normalised.
    """
    q = np.asarray(q, dtype=float)
    w, x, y, z = np.moveaxis(q / np.linalg.norm(q, axis=-1, keepdims=True), -1, 0)
    roll = np.arctan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2.0 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return wrap_pi(np.pi / 2 - yaw), pitch, -roll


def load_factor_from_pitch_rate(pitch_rate, speed, flight_path, bank, v_floor: float, g: float):
    """Load factor ``n = body_pitch_rate V_f / g + cos(gamma) cos(mu)``, with ``V_f = max(V, v_floor)``.

    Parameters
    ----------
    pitch_rate : array_like
        SET_ATTITUDE_TARGET.body_pitch_rate, rad/s.
    speed : array_like
        The vehicle's own true speed V at receipt, m/s.
    flight_path, bank : array_like
        gamma and mu of the set-point, rad.
    v_floor : float
        Speed floor, m/s.
    g : float
        Gravity, m/s^2.
    """
    speed_floored = np.maximum(np.asarray(speed, dtype=float), v_floor)
    return np.asarray(pitch_rate, dtype=float) * speed_floored / g + np.cos(flight_path) * np.cos(bank)


def thrust_from_normalised(thrust, scale, reverse_thrust):
    """Thrust in N of the normalised field: clipped to [-1, 1] (reverse) or [0, 1], times ``scale`` (N per 1.0)."""
    lower = np.where(reverse_thrust, -1.0, 0.0)
    return np.clip(np.asarray(thrust, dtype=float), lower, 1.0) * scale


@dataclass(frozen=True)
class Airframe:
    """What a vehicle needs to decode its set-points (SI units)."""

    mass_kg: float
    gravity_mps2: float
    v_floor_mps: float
    thrust_scale_n: float
    """Thrust (N) that the normalised thrust 1.0 stands for."""
    reverse_thrust: bool


@dataclass(frozen=True)
class SetPoint:
    """A decoded SET_ATTITUDE_TARGET, held until the next one (zero-order hold); SI units, radians, ENU."""

    thrust_n: float
    lift_n: float
    bank_rad: float
    course_rad: float
    flight_path_rad: float


def decode_set_point(q, body_pitch_rate: float, thrust: float, type_mask: int, speed: float,
                     airframe: Airframe) -> SetPoint | None:
    """Decode one SET_ATTITUDE_TARGET with the vehicle's current speed; None if it is not flyable.

    A set-point whose attitude is ignored (bit 0x80: body rates only) or with
    a non-finite field is not flyable.  Bit 0x02 (pitch rate ignored, as
    MAVSDK's ``offboard.set_attitude`` sends) means ``n = cos(gamma) cos(mu)``.

    ``speed`` may also be a callable returning it, called only when it is needed.

    This runs on every receipt, so it is the scalar form of
    :func:`flight_path_from_quaternion`, :func:`load_factor_from_pitch_rate` and
    :func:`thrust_from_normalised`, operation for operation: it gives the same
    floats.  The transcendental functions stay numpy's, whose SIMD loops can
    differ from :mod:`math` in the last bit.
    """
    if type_mask & ATTITUDE_IGNORE:
        return None
    w, x, y, z = (float(c) for c in q)
    pitch_rate, thrust = float(body_pitch_rate), float(thrust)
    isfinite = math.isfinite
    if not (isfinite(w) and isfinite(x) and isfinite(y) and isfinite(z) and isfinite(pitch_rate)
            and isfinite(thrust)) or not (w or x or y or z):
        return None
    norm = math.sqrt(w * w + x * x + y * y + z * z)  # np.linalg.norm sums in this order
    w, x, y, z = w / norm, x / norm, y / norm, z / norm
    roll = float(np.arctan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y)))
    flight_path = float(np.arcsin(min(max(2.0 * (w * y - z * x), -1.0), 1.0)))
    yaw = float(np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z)))
    course = (math.pi / 2 - yaw + math.pi) % (2.0 * math.pi) - math.pi  # wrap_pi: Python's % is numpy's
    bank = -roll
    if type_mask & BODY_PITCH_RATE_IGNORE:
        pitch_rate = 0.0
    a = airframe
    if callable(speed):
        speed = speed()
    speed_floored = max(float(speed), a.v_floor_mps)
    n = pitch_rate * speed_floored / a.gravity_mps2 + float(np.cos(flight_path)) * float(np.cos(bank))
    thrust_n = min(max(thrust, -1.0 if a.reverse_thrust else 0.0), 1.0) * a.thrust_scale_n
    return SetPoint(thrust_n=thrust_n, lift_n=n * a.mass_kg * a.gravity_mps2, bank_rad=bank, course_rad=course,
                    flight_path_rad=flight_path)
