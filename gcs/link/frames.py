"""The ground station's one frame conversion: the ENU control frame to MAVLink's NED / body FRD.

The control maths works in a local ENU frame (x east, y north, z up), with
course chi from +x towards +y, flight-path angle gamma positive up and bank
mu positive for a turn that increases chi, i.e. a left turn.  MAVLink works
in NED (x north, y east, z down) with body axes FRD.  With zero angle of
attack and sideslip (Assumption 4) the body attitude is the wind attitude::

    roll  = -mu                 (FRD roll is positive right wing down: a right turn)
    pitch = gamma
    yaw   = pi/2 - chi          (NED yaw from north towards east)

and the attitude quaternion ``[w, x, y, z]`` is that of the ZYX
(yaw, pitch, roll) sequence, as PX4's ``Quatf(Eulerf(roll, pitch, yaw))``
(closed form; a test checks it against scipy's Rotation).  Angles are radians.
"""

from __future__ import annotations

import numpy as np

try:
    from numpy._core.umath import clip as clip  # np.clip's own ufunc, without its Python layers (numpy >= 2)
except ImportError:  # pragma: no cover
    clip = np.clip
_SWAP = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])  # its own inverse


def ned_from_enu(vec) -> np.ndarray:
    """(x east, y north, z up) -> (north, east, down), for any (..., 3) array."""
    return np.asarray(vec, dtype=float) @ _SWAP


def enu_from_ned(vec) -> np.ndarray:
    """(north, east, down) -> (x east, y north, z up), for any (..., 3) array."""
    return np.asarray(vec, dtype=float) @ _SWAP


def enu_of_ned(north: float, east: float, down: float) -> np.ndarray:
    """One telemetry vector's components -> its ENU array: a swap and a sign, not a matrix product."""
    return np.array((east, north, -down), dtype=float)


def norm(rows: np.ndarray, keepdims: bool = False) -> np.ndarray:
    """``np.linalg.norm(rows, axis=1)`` of a real (N, k) array, the same operations without its checks."""
    return np.sqrt(np.add.reduce(rows * rows, axis=1, keepdims=keepdims))


def wrap_pi(angle):
    """Angle wrapped into [-pi, pi)."""
    return (np.asarray(angle, dtype=float) + np.pi) % (2 * np.pi) - np.pi


def euler_from_wind(bank, course, flight_path_angle) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(mu, chi, gamma) of the ENU control frame -> (roll, pitch, yaw) in NED/FRD."""
    yaw = wrap_pi(np.pi / 2 - np.asarray(course, dtype=float))
    return -np.asarray(bank, dtype=float), np.asarray(flight_path_angle, dtype=float), yaw


def quaternion_zyx(roll, pitch, yaw) -> np.ndarray:
    """``[w, x, y, z]`` (N, 4) of ZYX Euler angles (FRD body in NED)."""
    cr, sr = np.cos(roll / 2), np.sin(roll / 2)
    cp, sp = np.cos(pitch / 2), np.sin(pitch / 2)
    cy, sy = np.cos(yaw / 2), np.sin(yaw / 2)
    return np.column_stack([cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
                            cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy])


def euler_of_quaternion(q) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Inverse of :func:`quaternion_zyx`: ``[w, x, y, z]`` (N, 4), normalised here -> (roll, pitch, yaw)."""
    q = np.atleast_2d(np.asarray(q, dtype=float))
    w, x, y, z = (q / norm(q, keepdims=True)).T
    return (np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y)),
            np.arcsin(clip(2 * (w * y - z * x), -1.0, 1.0)),
            np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)))


def quaternion_from_wind(bank, course, flight_path_angle) -> np.ndarray:
    """The attitude quaternion ``[w, x, y, z]`` (N, 4) of bank mu, course chi, flight-path angle gamma."""
    return quaternion_zyx(*euler_from_wind(np.atleast_1d(bank), np.atleast_1d(course),
                                           np.atleast_1d(flight_path_angle)))


def wind_from_quaternion(q) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Inverse of :func:`quaternion_from_wind`: ``[w, x, y, z]`` (N, 4) -> (mu, chi, gamma)."""
    roll, pitch, yaw = euler_of_quaternion(q)
    return -roll, wrap_pi(np.pi / 2 - yaw), pitch
