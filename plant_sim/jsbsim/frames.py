"""Frame conversions of the JSBSim plant, all in this one module.

Our frames: a local ENU frame at the home point (x east, y north, z up, m),
course chi from +x towards +y.  JSBSim's: geodetic latitude/longitude
(WGS84) and altitude, velocities in local NED, and the attitude of the FRD
body in NED as ZYX Euler angles (roll phi, pitch theta, yaw psi), which are
also the angles of a MAVLink attitude set-point.  A positive roll (right
wing down) turns the aircraft right: psi increases and the ENU course
chi = pi/2 - psi decreases.

Positions are a local tangent-plane offset from home with WGS84's radii of
curvature at the home point, at the home altitude::

    north = (lat - lat0) (R_meridian + h0),   east = (lon - lon0) (R_normal + h0) cos(lat0)

which is exact to first order; over 5 km its error is below 0.1 %.
JSBSim works in English units; the factors are here too.
"""

from __future__ import annotations

import math

import numpy as np

FT = 0.3048
"""Metres per foot."""
LBF = 4.4482216152605
"""Newtons per pound-force."""
SLUG_FT2 = 1.3558179483314
"""kg m^2 per slug ft^2."""

WGS84_A = 6378137.0
WGS84_E2 = 6.69437999014e-3


def radii_of_curvature(latitude: float) -> tuple[float, float]:
    """WGS84 meridian and normal radii of curvature (R_M, R_N), m, at a geodetic latitude (rad)."""
    w2 = 1.0 - WGS84_E2 * math.sin(latitude) ** 2
    return WGS84_A * (1.0 - WGS84_E2) / w2 ** 1.5, WGS84_A / math.sqrt(w2)


class LocalFrame:
    """The ENU tangent frame at a home point (geodetic degrees, metres above sea level)."""

    def __init__(self, latitude_deg: float, longitude_deg: float, altitude_m: float):
        self.latitude = math.radians(latitude_deg)
        self.longitude = math.radians(longitude_deg)
        self.altitude = float(altitude_m)
        meridian, normal = radii_of_curvature(self.latitude)
        self.metres_per_rad_north = meridian + self.altitude
        self.metres_per_rad_east = (normal + self.altitude) * math.cos(self.latitude)

    def geodetic_of(self, position_enu) -> tuple[float, float, float]:
        """(latitude rad, longitude rad, altitude m) of an ENU position (m)."""
        east, north, up = (float(v) for v in position_enu)
        return (self.latitude + north / self.metres_per_rad_north,
                self.longitude + east / self.metres_per_rad_east, self.altitude + up)

    def enu_of(self, latitude, longitude, altitude) -> np.ndarray:
        """ENU positions (..., 3), m, of geodetic coordinates (rad, rad, m); arrays broadcast."""
        return np.stack([(np.asarray(longitude) - self.longitude) * self.metres_per_rad_east,
                         (np.asarray(latitude) - self.latitude) * self.metres_per_rad_north,
                         np.asarray(altitude) - self.altitude], axis=-1)


def enu_of_ned(vector_ned) -> np.ndarray:
    """ENU components (..., 3) of NED vectors (..., 3): (e, n, u) = (n_e, n_n, -n_d)."""
    v = np.asarray(vector_ned, dtype=float)
    return np.stack([v[..., 1], v[..., 0], -v[..., 2]], axis=-1)


def ned_of_enu(vector_enu) -> np.ndarray:
    """NED components (..., 3) of ENU vectors (..., 3)."""
    v = np.asarray(vector_enu, dtype=float)
    return np.stack([v[..., 1], v[..., 0], -v[..., 2]], axis=-1)


def course_of_yaw(yaw):
    """ENU course chi (from east towards north) of a NED heading psi (from north towards east), in [-pi, pi)."""
    return (np.pi / 2 - np.asarray(yaw, dtype=float) + np.pi) % (2 * np.pi) - np.pi


def yaw_of_course(course):
    """NED heading psi of an ENU course chi, in [-pi, pi)."""
    return (np.pi / 2 - np.asarray(course, dtype=float) + np.pi) % (2 * np.pi) - np.pi
