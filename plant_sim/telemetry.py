"""Telemetry of one emulated vehicle: its state in ENU, the MAVLink messages PX4 streams, and their schedule.

Positions are relative to the mission's local ENU origin, which is home.
Every message converts to MAVLink's frames here: NED for positions and
velocities, FRD body in NED for attitude, and a flat-earth offset from home
(R = 6378137 m) for latitude and longitude::

    lat = lat0 + north / R,   lon = lon0 + east / (R cos lat0)

DEBUG_VECT "DIST" carries the true disturbance ``d = C delta`` (NED, m/s^2).
It exists for evaluation only: it lets a test or a log compare an observer's
estimate with the truth, and a real aircraft has no such message.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from .attitude import (
    euler_of,
    quaternion_zyx,
    quaternion_zyx_rows,
    relative_rotation_vector,
    relative_rotation_vector_rows,
)

EARTH_RADIUS_M = 6378137.0

DEFAULT_RATES_HZ = {
    "HEARTBEAT": 1.0,
    "LOCAL_POSITION_NED": 50.0,
    "DEBUG_VECT": 50.0,
    "GLOBAL_POSITION_INT": 10.0,
    "ATTITUDE": 10.0,
    "ATTITUDE_QUATERNION": 10.0,
    "VFR_HUD": 4.0,
    "SYS_STATUS": 1.0,
    "EXTENDED_SYS_STATE": 1.0,
    "HOME_POSITION": 0.5,
}
"""Streamed messages and their default rates, Hz."""

STREAM_IDS = {name: getattr(mavlink, f"MAVLINK_MSG_ID_{name}") for name in DEFAULT_RATES_HZ}
"""MAVLink message id of each streamed message."""
STREAM_CLASSES = {name: mavlink.mavlink_map[msg_id] for name, msg_id in STREAM_IDS.items() if name != "HEARTBEAT"}
"""The pymavlink class of each streamed message that TelemetryEncoder builds (the endpoint sends HEARTBEAT)."""


@dataclass(frozen=True)
class Home:
    """Geodetic origin of the local ENU frame: degrees and metres above mean sea level."""

    latitude_deg: float
    longitude_deg: float
    altitude_m: float


@dataclass(frozen=True)
class VehicleState:
    """What one vehicle's telemetry reports at one instant (ENU, SI units, radians).

    The vectors are any three floats (the emulator gives tuples; arrays do too).
    """

    time_us: int
    position: Sequence[float]
    velocity: Sequence[float]
    speed: float
    course: float
    flight_path: float
    bank: float
    """The bank actually held (after saturation)."""
    throttle: float
    """Held thrust as a fraction of the thrust scale."""
    disturbance: Sequence[float]
    """True ``d = C delta``, ENU, m/s^2."""
    armed: bool
    body: tuple[float, float, float] | None = None
    """The body's FRD/NED Euler (roll, pitch, yaw), rad, where it is not the wind frame's (the px4 profile's
    aircraft flies at an angle of attack); None: the attitude of (course, flight path, bank)."""


def geodetic(home: Home, position) -> tuple[float, float, float]:
    """Latitude and longitude (deg) and altitude above mean sea level (m) of an ENU position."""
    east, north, up = (float(x) for x in position)
    lat0 = math.radians(home.latitude_deg)
    lat = home.latitude_deg + math.degrees(north / EARTH_RADIUS_M)
    lon = home.longitude_deg + math.degrees(east / (EARTH_RADIUS_M * math.cos(lat0)))
    return lat, lon, home.altitude_m + up


def heading_deg(course: float) -> float:
    """Compass heading in [0, 360] deg of an ENU course chi (rad); 360.0 where a tiny negative angle rounds up."""
    return math.degrees(math.pi / 2 - course) % 360.0


def _clamped(x: float, lo: int, hi: int) -> int:
    """The nearest integer in [lo, hi]; 0 for NaN.  A vehicle that flew off the map must not stop the emulator."""
    if x != x:
        return 0
    return lo if x <= lo else hi if x >= hi else round(x)


def _int16(x: float) -> int:
    return _clamped(x, -32768, 32767)


def _int32(x: float) -> int:
    return _clamped(x, -2**31, 2**31 - 1)


STREAMS = tuple(DEFAULT_RATES_HZ)
"""The streams in their fixed order: the columns of :class:`FleetSchedule` and the order messages due together go."""


class StreamSchedule:
    """Due times of one vehicle's streamed messages on the integer-microsecond clock.

    A stream is due at 0 and then every interval.  A stream that fell behind
    (an advance longer than its interval) sends once and skips the missed
    slots, keeping its phase, as an autopilot's scheduler does.  The state is
    two int64 rows in :data:`STREAMS` order (interval 0: disabled): a row of
    a :class:`FleetSchedule`, which takes what is due for the whole fleet.
    """

    def __init__(self, rates_hz: dict[str, float] | None, next_us: np.ndarray, interval_us: np.ndarray):
        rates = dict(DEFAULT_RATES_HZ)
        unknown = set(rates_hz or {}) - set(rates)
        if unknown:
            raise ValueError(f"unknown telemetry stream(s) {sorted(unknown)}; known: {sorted(rates)}")
        rates.update(rates_hz or {})
        self._next, self._interval = next_us, interval_us
        self._next[:] = 0
        self._interval[:] = [self.interval_of(rates[name]) or 0 for name in STREAMS]

    @property
    def interval_us(self) -> dict[str, int | None]:
        """Interval per stream, us; None for a disabled stream."""
        return {name: int(us) or None for name, us in zip(STREAMS, self._interval)}

    @staticmethod
    def interval_of(rate_hz: float) -> int | None:
        """Interval (us) of a rate (Hz); None (disabled) for a rate <= 0."""
        if not math.isfinite(rate_hz):
            raise ValueError(f"telemetry rate must be finite, got {rate_hz}")
        return max(1, round(1e6 / rate_hz)) if rate_hz > 0 else None

    def set_interval(self, name: str, interval_us: int | None, now_us: int) -> None:
        """Change a stream's interval (None disables it).

        It is next due at the first multiple of the interval from now, so
        streams of equal interval sample at the same instants (a ground
        station pairs the DIST truth with the state it belongs to).
        """
        k = STREAMS.index(name)
        self._interval[k] = interval_us or 0
        self._next[k] = -(-now_us // interval_us) * interval_us if interval_us else now_us


class FleetSchedule:
    """The stream schedules of N vehicles as (N, S) int64 arrays, S = len(STREAMS); row i is :attr:`rows` [i].

    The emulator asks the whole fleet at once what is due, so a step with
    nothing due costs the same for 1 vehicle as for 1000.
    """

    def __init__(self, n: int, rates_hz: dict[str, float] | None = None):
        self.next_us = np.zeros((n, len(STREAMS)), dtype=np.int64)
        self.interval_us = np.zeros((n, len(STREAMS)), dtype=np.int64)
        """Per vehicle and stream, us; 0 for a disabled stream."""
        self.rows = [StreamSchedule(rates_hz, self.next_us[i], self.interval_us[i]) for i in range(n)]

    def next_due_us(self) -> int | None:
        """When the next stream of any vehicle is due, us; None if every stream is disabled."""
        on = self.interval_us > 0
        return int(self.next_us[on].min()) if on.any() else None

    def take_due(self, now_us: int) -> np.ndarray | None:
        """(N, S) mask of what is due at ``now_us``, rescheduled to its first slot after it (missed slots
        skipped); None if nothing is."""
        due = (self.next_us <= now_us) & (self.interval_us > 0)
        if not due.any():
            return None
        interval = self.interval_us[due]
        self.next_us[due] += ((now_us - self.next_us[due]) // interval + 1) * interval
        return due


class TelemetryEncoder:
    """Builds one vehicle's telemetry messages from its :class:`VehicleState`.

    Body rates are the finite difference of the attitude between emissions
    (0 at the first one).  The messages stream at up to 50 Hz per vehicle,
    so the conversions are scalar float maths.  :meth:`fields` gives a
    message's constructor arguments (for the emulator to pack many vehicles'
    at once), :meth:`message` the pymavlink message.
    """

    def __init__(self, mav: mavlink.MAVLink, home: Home):
        self.mav = mav
        self.home = home
        self._last_attitude: tuple[int, tuple[float, float, float, float]] | None = None
        """Uptime and quaternion (x, y, z, w) of the last attitude the rates were taken from."""
        self._rates = (0.0, 0.0, 0.0)
        self._attitude_of: tuple[VehicleState, tuple] | None = None
        """The last state's Euler angles, quaternion and rates (ATTITUDE and ATTITUDE_QUATERNION share them)."""
        self._encoders = {name: getattr(self, f"_{name.lower()}") for name in STREAM_CLASSES}

    def message(self, name: str, s: VehicleState) -> mavlink.MAVLink_message:
        """The streamed message ``name`` (a key of :data:`DEFAULT_RATES_HZ` but HEARTBEAT) for state ``s``."""
        return STREAM_CLASSES[name](*self._encoders[name](s))

    def fields(self, name: str, s: VehicleState) -> tuple:
        """The constructor arguments of :meth:`message`."""
        return self._encoders[name](s)

    def _local_position_ned(self, s):
        east, north, up = s.position
        ve, vn, vu = s.velocity
        return s.time_us // 1000, north, east, -up, vn, ve, -vu

    def _global_position_int(self, s):
        lat, lon, alt = geodetic(self.home, s.position)
        up = float(s.position[2])
        ve, vn, vu = s.velocity
        vn, ve, vd = vn * 100.0, ve * 100.0, -vu * 100.0
        hdg = _clamped(heading_deg(s.course) * 100.0, 0, 2**16 - 1) % 36000
        return (s.time_us // 1000, _int32(lat * 1e7), _int32(lon * 1e7),
                _int32(alt * 1000.0), _int32(up * 1000.0), _int16(vn), _int16(ve), _int16(vd), hdg)

    def _euler_and_rates(self, s):
        """Euler angles (roll, pitch, yaw), quaternion (x, y, z, w) and body rates of the state's attitude."""
        if self._attitude_of is not None and self._attitude_of[0] is s:
            return self._attitude_of[1]
        euler = euler_of(s.course, s.flight_path, s.bank) if s.body is None else s.body
        quat = quaternion_zyx(euler[2], euler[1], euler[0])
        last = self._last_attitude
        if last is None or s.time_us > last[0]:
            if last is not None:
                dt = (s.time_us - last[0]) * 1e-6
                self._rates = tuple(x / dt for x in relative_rotation_vector(last[1], quat))  # body FRD rates
            self._last_attitude = (s.time_us, quat)
        self._attitude_of = s, (euler, quat, self._rates)
        return euler, quat, self._rates

    def _attitude(self, s):
        (roll, pitch, yaw), _, (p, q, r) = self._euler_and_rates(s)
        return s.time_us // 1000, roll, pitch, yaw, p, q, r

    def _attitude_quaternion(self, s):
        _, (x, y, z, w), (p, q, r) = self._euler_and_rates(s)
        return s.time_us // 1000, w, x, y, z, p, q, r

    def _vfr_hud(self, s):
        throttle = _clamped(abs(s.throttle) * 100.0, 0, 100)
        up = float(s.position[2])
        # % 360: heading_deg of a course a hair past pi/2 is 360.0; NaN (no course yet) is 0
        heading = math.floor(heading_deg(s.course)) % 360 if s.course == s.course else 0
        return s.speed, s.speed, heading, throttle, self.home.altitude_m + up, float(s.velocity[2])

    def _sys_status(self, s):
        sensors = (mavlink.MAV_SYS_STATUS_SENSOR_3D_GYRO | mavlink.MAV_SYS_STATUS_SENSOR_3D_ACCEL
                   | mavlink.MAV_SYS_STATUS_SENSOR_GPS | mavlink.MAV_SYS_STATUS_SENSOR_BATTERY)
        # A healthy 3S pack at 80 %: constant, the emulator has no battery model.
        return sensors, sensors, sensors, 200, 12100, 500, 80, 0, 0, 0, 0, 0, 0

    def _extended_sys_state(self, s):
        landed = mavlink.MAV_LANDED_STATE_IN_AIR if s.armed else mavlink.MAV_LANDED_STATE_ON_GROUND
        return mavlink.MAV_VTOL_STATE_UNDEFINED, landed

    def _home_position(self, s):
        h = self.home
        return (round(h.latitude_deg * 1e7), round(h.longitude_deg * 1e7), round(h.altitude_m * 1000.0),
                0.0, 0.0, 0.0, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, s.time_us)

    def _debug_vect(self, s):
        east, north, up = s.disturbance
        return b"DIST", s.time_us, north, east, -up


# -- many vehicles at once ------------------------------------------------------------------------------
FLEET_STREAMS = ("GLOBAL_POSITION_INT", "ATTITUDE", "ATTITUDE_QUATERNION", "VFR_HUD")
"""The streams :class:`FleetEncoder` builds for many vehicles at once (the rest is TelemetryEncoder's alone)."""


def _clamped_rows(x: np.ndarray, lo: int, hi: int) -> np.ndarray:
    """:func:`_clamped` elementwise, as int64: the nearest integer in [lo, hi] (halves to even, as ``round``), 0 for NaN."""
    with np.errstate(invalid="ignore"):
        return np.where(x != x, 0.0, np.where(x <= lo, lo, np.where(x >= hi, hi, np.rint(x)))).astype(np.int64)


class FleetEncoder:
    """:meth:`TelemetryEncoder.fields` of one stream for many vehicles at once, from the fleet's arrays.

    The same operations as each vehicle's encoder, elementwise in numpy, so
    the same values bit for bit (tests/plant_sim/test_telemetry_bytes.py);
    the attitude rates are read from, and written back to, each vehicle's
    encoder, which may go on alone afterwards.

    Parameters
    ----------
    home : Home
    time_us : int
        The instant of every state.
    position, velocity : (N, 3) arrays
        ENU, as telemetry carries them.
    speed, course, flight_path, bank, throttle : (N,) arrays
        As in :class:`VehicleState`.
    body : (N, 3) array or None
        The body's Euler (roll, pitch, yaw) where it is not the wind frame's (:attr:`VehicleState.body`).
    """

    def __init__(self, home: Home, time_us: int, position, velocity, speed, course, flight_path, bank, throttle,
                 body=None):
        self.home, self.time_us = home, time_us
        self.position, self.velocity = position, velocity
        self.speed, self.course, self.flight_path, self.bank, self.throttle = speed, course, flight_path, bank, throttle
        self.body = body
        self._attitude: tuple | None = None
        """The rows whose attitude was last taken, and it (both attitude streams of a vehicle share it)."""

    def fields(self, name: str, rows: np.ndarray, encoders: Sequence[TelemetryEncoder]) -> tuple:
        """The constructor arguments of stream ``name`` (one of :data:`FLEET_STREAMS`) for the vehicles ``rows``
        (whose encoders are ``encoders``), each an array over the rows or a constant."""
        ms = self.time_us // 1000
        if name == "GLOBAL_POSITION_INT":
            return self._global_position_int(rows, ms)
        if name == "VFR_HUD":
            return self._vfr_hud(rows)
        euler, quat, rates = self.attitude(rows, encoders)
        if name == "ATTITUDE":
            return (ms, *euler, *rates)
        x, y, z, w = quat
        return (ms, w, x, y, z, *rates)

    def _global_position_int(self, rows, ms):
        h = self.home
        east, north, up = self.position[rows].T
        lat0 = math.radians(h.latitude_deg)
        lat = h.latitude_deg + np.degrees(north / EARTH_RADIUS_M)
        lon = h.longitude_deg + np.degrees(east / (EARTH_RADIUS_M * math.cos(lat0)))
        alt = h.altitude_m + up
        ve, vn, vu = self.velocity[rows].T
        vn, ve, vd = vn * 100.0, ve * 100.0, -vu * 100.0
        heading = np.degrees(math.pi / 2 - self.course[rows]) % 360.0
        hdg = _clamped_rows(heading * 100.0, 0, 2**16 - 1) % 36000
        int32, int16 = (-2**31, 2**31 - 1), (-32768, 32767)
        return (ms, _clamped_rows(lat * 1e7, *int32), _clamped_rows(lon * 1e7, *int32),
                _clamped_rows(alt * 1000.0, *int32), _clamped_rows(up * 1000.0, *int32), _clamped_rows(vn, *int16),
                _clamped_rows(ve, *int16), _clamped_rows(vd, *int16), hdg)

    def _vfr_hud(self, rows):
        speed, course = self.speed[rows], self.course[rows]
        throttle = _clamped_rows(np.abs(self.throttle[rows]) * 100.0, 0, 100)
        up = self.position[rows, 2]
        with np.errstate(invalid="ignore"):
            heading = np.where(course == course, np.floor(np.degrees(math.pi / 2 - course) % 360.0) % 360, 0.0)
        return speed, speed, heading.astype(np.int64), throttle, self.home.altitude_m + up, self.velocity[rows, 2]

    def attitude(self, rows: np.ndarray, encoders: Sequence[TelemetryEncoder]) -> tuple:
        """Euler angles, quaternion (x, y, z, w) and body rates of the vehicles ``rows``, as arrays: what
        ``TelemetryEncoder._euler_and_rates`` gives each, its rate state brought up to date as it does."""
        if self._attitude is not None and np.array_equal(self._attitude[0], rows):
            return self._attitude[1]
        if self.body is None:
            euler = euler_of(self.course[rows], self.flight_path[rows], self.bank[rows])
        else:
            euler = tuple(self.body[rows].T)
        quat = quaternion_zyx_rows(euler[2], euler[1], euler[0])
        quat = tuple(np.broadcast_to(c, rows.shape) for c in quat)
        lasts = [e._last_attitude for e in encoders]
        t = self.time_us
        seen = np.array([last is not None for last in lasts])
        last_us = np.array([last[0] if last is not None else t for last in lasts], dtype=np.int64)
        last_quat = np.array([last[1] if last is not None else (0.0, 0.0, 0.0, 1.0) for last in lasts]).reshape(-1, 4)
        rates = np.array([e._rates for e in encoders], dtype=float).reshape(-1, 3)
        newer = t > last_us
        moved = seen & newer
        if moved.any():
            dt = (t - last_us[moved]) * 1e-6
            turn = relative_rotation_vector_rows(tuple(last_quat[moved].T), tuple(c[moved] for c in quat))
            rates[moved] = np.column_stack([c / dt for c in turn])
        quat_rows, rate_rows = np.column_stack(quat).tolist(), rates.tolist()
        for e, q, r, first, later in zip(encoders, quat_rows, rate_rows, (~seen).tolist(), newer.tolist()):
            if first or later:
                e._last_attitude = (t, tuple(q))
                if later:
                    e._rates = tuple(r)
                e._attitude_of = None
        out = euler, quat, tuple(rates.T)
        self._attitude = rows, out  # taken again for other rows, it is the same: their rate state is now up to date
        return out
