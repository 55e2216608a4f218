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
from dataclasses import fields as dataclass_fields

import numpy as np

BODY_PITCH_RATE_IGNORE = 0x02
"""ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE: no lift in the packet, fly n = cos(gamma) cos(mu)."""
ATTITUDE_IGNORE = 0x80
"""ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE: a body-rate set-point, which this emulator does not fly."""
THROTTLE_IGNORE = 0x40
"""ATTITUDE_TARGET_TYPEMASK_THROTTLE_IGNORE: no thrust in the packet."""


def wrap_pi(angle):
    """Angle(s) wrapped into [-pi, pi), rad."""
    return (np.asarray(angle, dtype=float) + np.pi) % (2.0 * np.pi) - np.pi


# One attitude at a time, in plain floats: these run on every packet.
def euler_of(course: float, flight_path: float, bank: float) -> tuple[float, float, float]:
    """FRD/NED Euler angles (roll phi, pitch theta, yaw psi) of ENU (chi, gamma, mu), rad."""
    return -bank, flight_path, (math.pi / 2 - course + math.pi) % (2.0 * math.pi) - math.pi


def quaternion_zyx(yaw: float, pitch: float, roll: float) -> tuple[float, float, float, float]:
    """Scalar-last quaternion (x, y, z, w) of the intrinsic ZYX Euler angles, as ``Rotation.from_euler``.

    The same operations as scipy's (the product z * y * x of the elementary
    half-angle quaternions, not normalised), so that the attitude rates, a
    difference of quaternions over as little as a microsecond, agree with it.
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


def quaternion_zyx_rows(yaw, pitch, roll) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """:func:`quaternion_zyx` of arrays of angles, the same operations elementwise: (x, y, z, w) arrays."""
    sz, cz = np.sin(yaw / 2.0), np.cos(yaw / 2.0)
    sy, cy = np.sin(pitch / 2.0), np.cos(pitch / 2.0)
    sx, cx = np.sin(roll / 2.0), np.cos(roll / 2.0)
    return compose_quaternions(compose_quaternions((0.0, 0.0, sz, cz), (0.0, sy, 0.0, cy)), (sx, 0.0, 0.0, cx))


def relative_rotation_vector_rows(p, q) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`relative_rotation_vector` of quaternions given as (x, y, z, w) arrays, the same operations
    elementwise (both branches computed, each row taking its own)."""
    x, y, z, w = compose_quaternions((-p[0], -p[1], -p[2], p[3]), q)
    with np.errstate(invalid="ignore", divide="ignore"):
        norm = np.sqrt(x * x + y * y + z * z + w * w)
        x, y, z, w = x / norm, y / norm, z / norm, w / norm
        flip = w < 0
        x, y, z, w = (np.where(flip, -c, c) for c in (x, y, z, w))
        angle = 2 * np.arctan2(np.sqrt(x * x + y * y + z * z), w)
        angle2 = angle * angle
        scale = np.where(angle <= 1e-3, 2 + angle2 / 12 + 7 * angle2 * angle2 / 2880, angle / np.sin(angle / 2))
    return scale * x, scale * y, scale * z


def flight_path_of(w: float, x: float, y: float, z: float) -> tuple[float, float, float]:
    """ENU (course chi, flight-path angle gamma, bank mu), rad, of a quaternion (w, x, y, z); any norm but 0."""
    norm = math.sqrt(w * w + x * x + y * y + z * z)
    w, x, y, z = w / norm, x / norm, y / norm, z / norm
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = math.asin(min(max(2.0 * (w * y - z * x), -1.0), 1.0))
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return (math.pi / 2 - yaw + math.pi) % (2.0 * math.pi) - math.pi, pitch, -roll


def load_factor(pitch_rate: float, speed: float, flight_path: float, bank: float, v_floor: float,
                g: float) -> float:
    """Load factor ``n = body_pitch_rate V_f / g + cos(gamma) cos(mu)``, with ``V_f = max(V, v_floor)``.

    ``speed`` is the vehicle's own true speed V at receipt, m/s.
    """
    return pitch_rate * max(speed, v_floor) / g + math.cos(flight_path) * math.cos(bank)


def thrust_newtons(thrust: float, scale: float, reverse_thrust: bool) -> float:
    """Thrust in N of the normalised field: clipped to [-1, 1] (reverse) or [0, 1], times ``scale`` (N per 1.0)."""
    return min(max(thrust, -1.0 if reverse_thrust else 0.0), 1.0) * scale


@dataclass(frozen=True)
class Airframe:
    """What a vehicle needs to decode its set-points (SI units)."""

    mass_kg: float
    gravity_mps2: float
    v_floor_mps: float
    thrust_scale_n: float
    """Thrust (N) that the normalised thrust 1.0 stands for."""
    reverse_thrust: bool
    px4_profile: bool = False
    """Decode as PX4 does (:func:`decode_px4_set_point`) instead of the ideal profile's contract."""


@dataclass(frozen=True)
class SetPoint:
    """A decoded SET_ATTITUDE_TARGET, held until the next one (zero-order hold); SI units, radians, ENU."""

    thrust_n: float
    lift_n: float
    bank_rad: float
    course_rad: float
    flight_path_rad: float


def decode_set_point(q, body_pitch_rate: float, thrust: float, type_mask: int, speed,
                     airframe: Airframe) -> SetPoint | None:
    """Decode one SET_ATTITUDE_TARGET with the vehicle's current speed; None if it is not flyable.

    A set-point whose attitude is ignored (bit 0x80: body rates only) or with
    a non-finite field is not flyable.  Bit 0x02 (pitch rate ignored, as
    MAVSDK's ``offboard.set_attitude`` sends) means ``n = cos(gamma) cos(mu)``.
    ``speed`` may also be a callable returning it, called only when it is needed.
    :func:`decode_set_points` does the same for many set-points at once.
    """
    if type_mask & ATTITUDE_IGNORE:
        return None
    fields = [float(c) for c in q] + [float(body_pitch_rate), float(thrust)]
    if not all(math.isfinite(f) for f in fields) or not any(fields[:4]):
        return None
    course, flight_path, bank = flight_path_of(*fields[:4])
    pitch_rate = 0.0 if type_mask & BODY_PITCH_RATE_IGNORE else fields[4]
    a = airframe
    n = load_factor(pitch_rate, float(speed() if callable(speed) else speed), flight_path, bank, a.v_floor_mps,
                    a.gravity_mps2)
    return SetPoint(thrust_n=thrust_newtons(fields[5], a.thrust_scale_n, a.reverse_thrust),
                    lift_n=n * a.mass_kg * a.gravity_mps2, bank_rad=bank, course_rad=course,
                    flight_path_rad=flight_path)


def decode_set_points(q, body_pitch_rate, thrust, type_mask, speed, mass, gravity, v_floor, thrust_scale,
                      reverse_thrust) -> tuple[np.ndarray, ...]:
    """Decode N SET_ATTITUDE_TARGETs at once, each with its vehicle's speed and airframe (arrays or scalars).

    ``q`` is (N, 4) [w, x, y, z].  Returns (flyable, thrust N, lift N, bank,
    course, flight path), (N,) each.  A set-point whose attitude is ignored
    (bit 0x80: body rates only) or with a non-finite field or a zero
    quaternion is not flyable (its other values are meaningless).  Bit 0x02
    (pitch rate ignored, as MAVSDK's ``offboard.set_attitude`` sends) means
    ``n = cos(gamma) cos(mu)``; the speed is then not used.  The operations
    are those of :func:`decode_set_point` (:func:`flight_path_of`,
    :func:`load_factor`, :func:`thrust_newtons`) in their order, so that the
    two give the same bits (tests/plant_sim/test_attitude.py).
    """
    q = np.asarray(q, dtype=float)
    rate, thrust = np.asarray(body_pitch_rate, dtype=float), np.asarray(thrust, dtype=float)
    mask = np.asarray(type_mask)
    finite = np.isfinite(q).all(axis=1) & np.isfinite(rate) & np.isfinite(thrust) & (q != 0).any(axis=1)
    flyable = finite & (mask & ATTITUDE_IGNORE == 0)
    with np.errstate(invalid="ignore", divide="ignore"):
        w, x, y, z = q.T
        norm = np.sqrt(w * w + x * x + y * y + z * z)
        w, x, y, z = w / norm, x / norm, y / norm, z / norm
        roll = np.arctan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
        pitch = np.arcsin(_min(_max(2.0 * (w * y - z * x), -1.0), 1.0))
        yaw = np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
        course, bank = (np.pi / 2 - yaw + np.pi) % (2.0 * np.pi) - np.pi, -roll
        pitch_rate = np.where(mask & BODY_PITCH_RATE_IGNORE, 0.0, rate)
        n = pitch_rate * _max(np.asarray(speed, dtype=float), v_floor) / gravity + np.cos(pitch) * np.cos(bank)
        low = np.where(reverse_thrust, -1.0, 0.0)
        thrust_n = _min(_max(thrust, low), 1.0) * thrust_scale
        return flyable, thrust_n, n * mass * gravity, bank, course, pitch


def _max(a, b):
    """Python's ``max(a, b)`` elementwise: ``a`` unless ``b > a`` (so ``max(-0.0, 0.0)`` is -0.0, as in
    :func:`thrust_newtons`; ``np.maximum`` gives 0.0)."""
    return np.where(b > a, b, a)


def _min(a, b):
    """Python's ``min(a, b)`` elementwise: ``a`` unless ``b < a``."""
    return np.where(b < a, b, a)


_SET_POINT_FIELDS = tuple(f.name for f in dataclass_fields(SetPoint))


def set_point_of(values) -> SetPoint:
    """``SetPoint(*values)``, its fields set directly (as :func:`set_points_of` does)."""
    sp = object.__new__(SetPoint)
    sp.__dict__.update(zip(_SET_POINT_FIELDS, values))
    return sp


def set_points_of(rows, ok) -> list[SetPoint | bool]:
    """``SetPoint(*row)`` of each row of floats where ``ok``, False elsewhere (:func:`decode_set_points`'s
    output, for many vehicles; the fields are set directly, without the frozen dataclass's slower ``__init__``)."""
    out = []
    for row, good in zip(rows, ok.tolist()):
        if good:
            sp = object.__new__(SetPoint)
            sp.__dict__.update(zip(_SET_POINT_FIELDS, row))
            out.append(sp)
        else:
            out.append(False)
    return out


@dataclass(frozen=True)
class AttitudeSetPoint:
    """A SET_ATTITUDE_TARGET as PX4's fixed-wing flies it: roll and pitch (FRD/NED Euler, rad) and the throttle."""

    roll_rad: float
    pitch_rad: float
    throttle: float


REFUSED_RATE_ONLY = "rate_only"
"""A body-rate set-point (attitude ignored), which a px4-profile vehicle refuses."""
REFUSED_NO_THRUST = "no_thrust"
"""A set-point with the throttle ignored: not an offboard signal for PX4, so not flown."""
REFUSED_BAD = "bad_setpoint"


def decode_px4_set_point(q, thrust: float, type_mask: int) -> tuple[AttitudeSetPoint | None, str | None]:
    """Decode one SET_ATTITUDE_TARGET as PX4's ``handle_message_set_attitude_target`` and fixed-wing controller do.

    With the attitude present (bit 0x80 clear) the quaternion's Euler roll and
    pitch are the set-point; every body rate is dropped (PX4 reads the roll and
    pitch rates only without an attitude) and the yaw is not flown (the
    fixed-wing yaw loop coordinates the turn).  The thrust passes through as the
    throttle.  Returns (set-point, None), or (None, why): ``rate_only`` (bit 0x80,
    body rates alone, which this emulator does not fly), ``no_thrust`` (bit 0x40:
    since PX4 PR #27627 an attitude without thrust is no offboard signal) or
    ``bad_setpoint`` (a non-finite field, a zero quaternion).
    """
    if type_mask & ATTITUDE_IGNORE:
        return None, REFUSED_RATE_ONLY
    fields = [float(c) for c in q]
    if not all(math.isfinite(f) for f in fields) or not any(fields):
        return None, REFUSED_BAD
    if type_mask & THROTTLE_IGNORE:
        return None, REFUSED_NO_THRUST
    if not math.isfinite(float(thrust)):
        return None, REFUSED_BAD
    w, x, y, z = fields
    norm = math.sqrt(w * w + x * x + y * y + z * z)
    w, x, y, z = w / norm, x / norm, y / norm, z / norm
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = math.asin(min(max(2.0 * (w * y - z * x), -1.0), 1.0))
    return AttitudeSetPoint(roll, pitch, float(thrust)), None
