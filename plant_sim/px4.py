"""One PX4-flavoured MAVLink endpoint (component 1) per emulated vehicle: modes, commands, set-points.

The endpoint speaks what MAVSDK, MAVProxy and QGroundControl expect of a
PX4 fixed-wing (docs/real-vehicles.md, "What plant-sim does on the wire"): a HEARTBEAT with ``MAV_AUTOPILOT_PX4`` and
PX4's ``custom_mode = main << 16 | sub << 24``, COMMAND_ACK for every
COMMAND_LONG addressed to it, PING answers, and SET_ATTITUDE_TARGET
set-points, decoded on receipt (:mod:`plant_sim.attitude`).  It flies only
two modes: OFFBOARD (the set-point) and HOLD (AUTO.LOITER, the failsafe).
OFFBOARD needs a set-point younger than 1 s, and falls back to HOLD when the
set-points stop for the offboard-loss timeout (PX4's ``COM_OF_LOSS_T``).

The endpoint knows nothing of the dynamics.  It is given the vehicle's
state when it needs it and is transport-agnostic: bytes in, packets out.
Encoding and parsing are pymavlink's (framed by :mod:`mavwire`, byte for
byte the same, with fewer Python steps); malformed input is skipped.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable, Sequence

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

import mavwire
from mission.signing import SignedLink, count_refused

from .attitude import (
    ATTITUDE_IGNORE,
    BODY_PITCH_RATE_IGNORE,
    REFUSED_BAD,
    Airframe,
    AttitudeSetPoint,
    SetPoint,
    decode_px4_set_point,
    decode_set_point,
    decode_set_points,
    set_point_of,
    set_points_of,
)
from .telemetry import DEFAULT_RATES_HZ, STREAM_IDS, Home, StreamSchedule, TelemetryEncoder, VehicleState

COMPONENT_ID = 1

MAIN_MANUAL, MAIN_ALTCTL, MAIN_POSCTL, MAIN_AUTO, MAIN_ACRO, MAIN_OFFBOARD, MAIN_STABILIZED = range(1, 8)
AUTO_READY, AUTO_TAKEOFF, AUTO_LOITER, AUTO_MISSION, AUTO_RTL, AUTO_LAND = range(1, 7)

OFFBOARD = (MAIN_OFFBOARD, 0)
HOLD = (MAIN_AUTO, AUTO_LOITER)

MODE_NAMES = {
    (MAIN_MANUAL, 0): "MANUAL", (MAIN_ALTCTL, 0): "ALTCTL", (MAIN_POSCTL, 0): "POSCTL",
    (MAIN_AUTO, AUTO_READY): "READY", (MAIN_AUTO, AUTO_TAKEOFF): "TAKEOFF", HOLD: "HOLD",
    (MAIN_AUTO, AUTO_MISSION): "MISSION", (MAIN_AUTO, AUTO_RTL): "RETURN_TO_LAUNCH",
    (MAIN_AUTO, AUTO_LAND): "LAND", (MAIN_ACRO, 0): "ACRO", OFFBOARD: "OFFBOARD", (MAIN_STABILIZED, 0): "STABILIZED",
}
"""PX4 (main, sub) mode -> the name MAVSDK gives it."""

OFFBOARD_SET_POINT_MAX_AGE_US = 1_000_000
"""OFFBOARD is accepted only with a set-point received this recently."""

OFFBOARD_LOST_TEXT = b"Offboard lost: failsafe, switching to HOLD"

FLIGHT_SW_VERSION = (1 << 24) | (15 << 16) | (0 << 8) | 255
"""Reported as PX4 v1.15.0, official release (FIRMWARE_VERSION_TYPE_OFFICIAL = 255)."""

MIN_STREAM_INTERVAL_US = 1000
"""SET_MESSAGE_INTERVAL asking for more than 1 kHz is accepted and clamped to it.  PX4 also accepts any rate
and is bounded by its MAVLink loop, which runs at least 1500 us apart (MAVLINK_MIN_INTERVAL)."""
MAX_STREAM_INTERVAL_US = 2 ** 31 - 1
"""Longer intervals are refused: MESSAGE_INTERVAL.interval_us, which reports them, is an int32."""
SET_POINT_NORM_TOLERANCE = 1e-3
"""A set-point quaternion whose norm is further than this from 1 is refused (float32 rounding gives ~1e-7)."""
MAX_BODY_PITCH_RATE_RADPS = 1000.0
"""A set-point with a pitch-rate feed-forward beyond this is refused: finite, but no aircraft means it (the lift
of load factor n at the 1 m/s speed floor is g (n - 1) rad/s, under 100 rad/s for |n| <= 9).  The bound is on
the wire field, not on the decoded load factor, which in real time scales with the vehicle's own speed."""
STATUSTEXT_LEN = 50
REJECTION_REPORT_INTERVAL_US = 1_000_000
"""At most one STATUSTEXT about rejected packets per this interval."""
_REJECTION_WORDS = {"bad_signature": "badsig", "bad_setpoint": "setpoint", "unknown_message": "unknown",
                    "bad_command": "command", "rate_only": "rates", "no_thrust": "nothrust"}

_STREAM_BY_ID = {msg_id: name for name, msg_id in STREAM_IDS.items()}


def custom_mode(main: int, sub: int = 0) -> int:
    """PX4's HEARTBEAT.custom_mode of a (main, sub) mode."""
    return (main << 16) | (sub << 24)


def mode_of(custom: int) -> tuple[int, int]:
    """(main, sub) of a PX4 custom_mode."""
    return (custom >> 16) & 0xFF, (custom >> 24) & 0xFF


class Px4Vehicle:
    """The MAVLink side of one emulated PX4 fixed-wing.

    Parameters
    ----------
    sysid : int
        MAVLink system id, 1..255.
    airframe : Airframe
        Decodes the set-points.
    home : Home
        Origin of the local ENU frame.
    offboard_loss_timeout_s : float
        Set-points missing this long in OFFBOARD send the vehicle to HOLD.
    schedule : StreamSchedule
        Its streams' due times: a row of the emulator's fleet-wide schedule, which decides when it emits.
    signing_key : bytes, optional
        A 32-byte MAVLink 2 signing key: sign every packet sent, and reject
        every packet that is unsigned, signed with another key or replayed.

    Rejected packets and set-points are counted by reason in :attr:`rejected`
    and reported in a STATUSTEXT at most once per second; the vehicle flies
    on with its last valid set-point until the offboard-loss failsafe.
    """

    def __init__(self, sysid: int, airframe: Airframe, home: Home, offboard_loss_timeout_s: float,
                 schedule: StreamSchedule, signing_key: bytes | None = None):
        self.sysid = sysid
        self.airframe = airframe
        a = airframe
        self.decoding = (a.mass_kg, a.gravity_mps2, a.v_floor_mps, a.thrust_scale_n, a.reverse_thrust)
        """The airframe's arguments of :func:`plant_sim.attitude.decode_set_points`."""
        self.home = home
        self.mav = mavlink.MAVLink(file=None, srcSystem=sysid, srcComponent=COMPONENT_ID)
        self.mav.robust_parsing = True  # bad CRCs become BAD_DATA messages, not exceptions
        self._parser = mavwire.Parser(self.mav)  # pymavlink's parse_buffer, with whole valid frames decoded faster
        self.armed = False
        self.main_mode, self.sub_mode = HOLD
        self._set_point: SetPoint | AttitudeSetPoint | list[float] | None = None
        """:attr:`set_point`, or the five values of a SetPoint that :func:`receive_all` stored (made on first use)."""
        self.set_point_us: int | None = None
        """Uptime at which it arrived."""
        self.loss_timeout_us = round(offboard_loss_timeout_s * 1e6)
        self.schedule = schedule
        """Its streams' due times (a row of the emulator's fleet-wide schedule)."""
        self.encoder = TelemetryEncoder(self.mav, home)
        self._outbox: list[bytes] = []
        self.rejected: Counter = Counter()
        """Packets and set-points refused, by reason: unsigned, bad_signature, replay, bad_crc, malformed,
        unknown_message, bad_setpoint, bad_command (a parameter that is not a whole number where one belongs);
        with the px4 profile also rate_only (a body-rate set-point) and no_thrust (the throttle ignored)."""
        self.signing = SignedLink(self.mav, signing_key, 0, self.rejected) if signing_key is not None else None
        self._reported: Counter = Counter()
        self._next_report_us = 0
        self._handlers = {"SET_ATTITUDE_TARGET": self._on_set_attitude_target, "PING": self._on_ping,
                          "COMMAND_INT": self._on_command_int, "COMMAND_LONG": self._on_command_long}
        self._commands = {
            mavlink.MAV_CMD_COMPONENT_ARM_DISARM: self._arm_disarm,
            mavlink.MAV_CMD_DO_SET_MODE: self._set_mode,
            mavlink.MAV_CMD_REQUEST_MESSAGE: self._request_message,
            mavlink.MAV_CMD_SET_MESSAGE_INTERVAL: self._set_message_interval,
        }

    # -- state ---------------------------------------------------------------------------
    @property
    def set_point(self) -> SetPoint | AttitudeSetPoint | None:
        """The last flyable set-point, decoded on receipt."""
        sp = self._set_point
        if type(sp) is list:  # stored by the fleet path as its values
            sp = self._set_point = set_point_of(sp)
        return sp

    @set_point.setter
    def set_point(self, value: SetPoint | AttitudeSetPoint | None) -> None:
        self._set_point = value

    @property
    def mode(self) -> str:
        """Name of the flight mode, e.g. ``"OFFBOARD"`` or ``"HOLD"``."""
        return MODE_NAMES.get((self.main_mode, self.sub_mode), f"PX4 {self.main_mode}.{self.sub_mode}")

    @property
    def offboard(self) -> bool:
        return (self.main_mode, self.sub_mode) == OFFBOARD

    @property
    def hold(self) -> bool:
        return (self.main_mode, self.sub_mode) == HOLD

    def take_outgoing(self) -> list[bytes]:
        """Packets sent since the last call, in order."""
        out, self._outbox = self._outbox, []
        return out

    def has_outgoing(self) -> bool:
        """Whether packets were sent since the last :meth:`take_outgoing`."""
        return bool(self._outbox)

    def send(self, msg: mavlink.MAVLink_message) -> None:
        if self.signing is not None:
            self.signing.before_send()
        self.emit_packed(mavwire.pack(self.mav, msg))

    # -- input ----------------------------------------------------------------------------
    def receive(self, data: bytes, now_us: int, state: Callable[[], VehicleState],
                speed: Callable[[], float] | None = None) -> bool:
        """Handle bytes from a ground station now; ``state()`` gives the vehicle's current state.

        ``speed()``, if given, is ``state().speed`` without the rest of the
        state: a set-point needs only that.  Either is called only when needed.
        ``data`` is one datagram of whole packets: a packet cut off at its end
        is dropped, so that garbage never swallows the next datagram.
        Returns whether it held a packet of a known message that passed every
        check (its sender may be answered; with a key, it had the signature).
        """
        try:
            messages = self._parser.parse(data)
        except Exception:  # noqa: BLE001 - malformed input must never stop the vehicle
            messages = []
            self.rejected["malformed"] += 1
        self._reset_parser()
        if speed is None:
            speed = lambda: state().speed  # noqa: E731
        accepted = False
        for msg in messages:
            accepted |= self._take(msg, now_us, state, speed)
        self._finish(now_us)
        return accepted

    def _parse_rest(self, data: bytes) -> list | None:
        """pymavlink's parse of what the fleet parse leaves of a datagram; None if it choked (counted malformed),
        as :meth:`receive` drops such a datagram.  The parser is reset after: the next datagram starts afresh."""
        try:
            return self.mav.parse_buffer(data) or []
        except Exception:  # noqa: BLE001 - malformed input must never stop the vehicle
            self.rejected["malformed"] += 1
            return None
        finally:
            self._reset_parser()

    def _take(self, msg, now_us: int, state, speed) -> bool:
        """Handle one parsed message; whether it passed every check."""
        if count_refused(msg, self.rejected, self.signing) is not None:
            return False  # bad, or an unknown id whose CRC and signature were not checked: never act on it
        handler = self._handlers.get(msg.get_type())
        if handler is not None:
            handler(msg, now_us, state, speed)
        return True

    def _finish(self, now_us: int) -> None:
        """After each datagram: report what was rejected (at most once per REJECTION_REPORT_INTERVAL_US)."""
        if (self.rejected or self._reported) and self.rejected != self._reported:
            self._report_rejections(now_us)

    def _report_rejections(self, now_us: int) -> None:
        """A STATUSTEXT with what was rejected since the last one, at most once per REJECTION_REPORT_INTERVAL_US."""
        if now_us < self._next_report_us:
            return
        new = self.rejected - self._reported
        self._reported = Counter(self.rejected)
        self._next_report_us = now_us + REJECTION_REPORT_INTERVAL_US
        parts = ", ".join(f"{n} {_REJECTION_WORDS.get(k, k)}" for k, n in new.most_common())
        text = f"Rejected {sum(new.values())}: {parts}"[:STATUSTEXT_LEN]
        self.send(self.mav.statustext_encode(mavlink.MAV_SEVERITY_WARNING, text.encode()))

    def _reset_parser(self) -> None:
        self.mav.buf, self.mav.buf_index = bytearray(), 0
        self.mav.expected_length = mavlink.HEADER_LEN_V1 + 2

    def _on_set_attitude_target(self, msg, now_us, state, speed) -> None:
        self._set_attitude_target(msg.target_system, msg.q, msg.body_pitch_rate, msg.thrust, msg.type_mask, now_us,
                                  speed)

    def _set_attitude_target(self, target_system: int, q, body_pitch_rate: float, thrust: float, type_mask: int,
                             now_us: int, speed, decoded=None, flyable: bool | None = None) -> None:
        """SET_ATTITUDE_TARGET's fields (a message's, or a row of the fleet parse's columns).

        ``decoded`` and ``flyable``, where given, are what :func:`decode_set_point` and :func:`flyable` make of
        them, computed for the fleet at once (:func:`receive_all`)."""
        if target_system != self.sysid:
            return  # MAVSDK sends every packet to every vehicle on a connection
        px4 = self.airframe.px4_profile
        if px4:
            sp, why = decode_px4_set_point(q, thrust, type_mask)
            if sp is None or not (self._flyable(q, 0.0) if flyable is None else flyable):
                self.rejected[why or REFUSED_BAD] += 1  # not an offboard signal: the last valid set-point stays
                return
            self.set_point, self.set_point_us = sp, now_us
            return
        sp = decoded if decoded is not None else decode_set_point(q, body_pitch_rate, thrust, type_mask, speed,
                                                                  self.airframe)
        if not sp or not (self._flyable(q, body_pitch_rate) if flyable is None else flyable):
            self.rejected["bad_setpoint"] += 1  # the last valid set-point stays in force
            return
        self.set_point, self.set_point_us = sp, now_us

    @staticmethod
    def _flyable(q, body_pitch_rate: float) -> bool:
        """A unit quaternion and a pitch rate an aircraft could mean (the decoder checked finiteness);
        :func:`flyable_set_points` for many."""
        norm = math.sqrt(sum(c * c for c in q))
        return abs(norm - 1.0) <= SET_POINT_NORM_TOLERANCE and abs(body_pitch_rate) <= MAX_BODY_PITCH_RATE_RADPS

    def _on_ping(self, msg, now_us, state, speed) -> None:
        if msg.target_system == 0 and msg.target_component == 0:  # a request; otherwise an answer to us
            self.send(self.mav.ping_encode(msg.time_usec, msg.seq, msg.get_srcSystem(), msg.get_srcComponent()))

    def _on_command_int(self, msg, now_us, state, speed) -> None:
        if msg.target_system in (0, self.sysid):  # answered, so that a peer does not wait for its retries
            self._ack(msg, mavlink.MAV_RESULT_UNSUPPORTED)

    def _on_command_long(self, msg, now_us, state, speed) -> None:
        if msg.target_system not in (0, self.sysid):
            return
        handler = self._commands.get(msg.command)
        if handler is None:
            self._ack(msg, mavlink.MAV_RESULT_UNSUPPORTED)
            return
        try:
            result, then = handler(msg, now_us)
        except (ValueError, OverflowError):  # a NaN, inf or huge parameter where a whole number belongs
            self.rejected["bad_command"] += 1
            result, then = mavlink.MAV_RESULT_DENIED, None
        self._ack(msg, result)
        if then is not None:  # a requested message follows its ACK, as on PX4
            self.send(then(state()))

    def _ack(self, msg, result: int) -> None:
        self.send(self.mav.command_ack_encode(msg.command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()))

    # -- commands: each returns (MAV_RESULT, message to send after the ACK or None) ---------------
    def _arm_disarm(self, msg, now_us):
        if msg.param1 not in (0.0, 1.0):
            return mavlink.MAV_RESULT_DENIED, None
        self.armed = msg.param1 == 1.0
        return mavlink.MAV_RESULT_ACCEPTED, None

    def _set_mode(self, msg, now_us):
        if not int(msg.param1) & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return mavlink.MAV_RESULT_UNSUPPORTED, None
        wanted = (int(msg.param2), int(msg.param3))
        if wanted[0] == MAIN_OFFBOARD:
            if not self.has_fresh_set_point(now_us, OFFBOARD_SET_POINT_MAX_AGE_US):
                return mavlink.MAV_RESULT_DENIED, None
            self.main_mode, self.sub_mode = OFFBOARD
        elif wanted == HOLD:
            self.main_mode, self.sub_mode = HOLD
        else:
            return mavlink.MAV_RESULT_UNSUPPORTED, None
        return mavlink.MAV_RESULT_ACCEPTED, None

    def _request_message(self, msg, now_us):
        msg_id = int(msg.param1)
        if msg_id == mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            return mavlink.MAV_RESULT_ACCEPTED, lambda s: self.autopilot_version()
        if msg_id == mavlink.MAVLINK_MSG_ID_HEARTBEAT:
            return mavlink.MAV_RESULT_ACCEPTED, lambda s: self.heartbeat()
        name = _STREAM_BY_ID.get(msg_id)
        if name is None:
            return mavlink.MAV_RESULT_DENIED, None
        return mavlink.MAV_RESULT_ACCEPTED, lambda s: self.encoder.message(name, s)

    def _set_message_interval(self, msg, now_us):
        name = _STREAM_BY_ID.get(int(msg.param1))
        interval = msg.param2
        if name is None or not math.isfinite(interval) or (interval < 0 and interval != -1) \
                or interval > MAX_STREAM_INTERVAL_US:
            return mavlink.MAV_RESULT_DENIED, None
        if interval == 0:
            us = StreamSchedule.interval_of(DEFAULT_RATES_HZ[name])
        else:
            us = None if interval == -1 else max(MIN_STREAM_INTERVAL_US, round(interval))
        self.schedule.set_interval(name, us, now_us)
        return mavlink.MAV_RESULT_ACCEPTED, None

    # -- time ----------------------------------------------------------------------------
    def has_fresh_set_point(self, now_us: int, max_age_us: int) -> bool:
        return self.set_point_us is not None and now_us - self.set_point_us <= max_age_us

    def check_offboard_loss(self, now_us: int) -> bool:
        """In OFFBOARD without a set-point for the timeout: switch to HOLD and warn; whether it did."""
        if not self.offboard or self.has_fresh_set_point(now_us, self.loss_timeout_us):
            return False
        self.main_mode, self.sub_mode = HOLD
        self.send(self.mav.statustext_encode(mavlink.MAV_SEVERITY_WARNING, OFFBOARD_LOST_TEXT))
        return True

    def emit(self, name: str, s: VehicleState | None) -> None:
        """Send the streamed message ``name`` for state ``s`` (None for HEARTBEAT); the emulator's schedule says
        when."""
        self.send(self.heartbeat() if name == "HEARTBEAT" else self.encoder.message(name, s))

    @staticmethod
    def emit_all(vehicles: Sequence[Px4Vehicle], packets: Sequence[bytes]) -> None:
        """:meth:`emit_packed` of ``packets[k]`` by ``vehicles[k]``, for each k."""
        for vehicle, packet in zip(vehicles, packets):
            vehicle._outbox.append(packet)
            mav = vehicle.mav
            mav.seq = (mav.seq + 1) % 256

    def emit_packed(self, packet: bytes) -> None:
        """Send a packet packed elsewhere (the emulator's fleet-wide telemetry) with this vehicle's ``mav.seq``."""
        self._outbox.append(packet)
        self.mav.seq = (self.mav.seq + 1) % 256

    # -- messages ----------------------------------------------------------------------------
    def heartbeat(self) -> mavlink.MAVLink_message:
        base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (mavlink.MAV_MODE_FLAG_SAFETY_ARMED if self.armed else 0)
        status = mavlink.MAV_STATE_ACTIVE if self.armed else mavlink.MAV_STATE_STANDBY
        return self.mav.heartbeat_encode(mavlink.MAV_TYPE_FIXED_WING, mavlink.MAV_AUTOPILOT_PX4, base,
                                         custom_mode(self.main_mode, self.sub_mode), status)

    def autopilot_version(self) -> mavlink.MAVLink_message:
        capabilities = mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | mavlink.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
        return self.mav.autopilot_version_encode(capabilities, FLIGHT_SW_VERSION, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8,
                                                 0, 0, self.sysid)


_SET_ATTITUDE_TARGET = mavlink.MAVLINK_MSG_ID_SET_ATTITUDE_TARGET
_NEEDS_SPEED = ATTITUDE_IGNORE | BODY_PITCH_RATE_IGNORE


def flyable_set_points(q, body_pitch_rate) -> np.ndarray:
    """Unit quaternions (N, 4) and pitch rates an aircraft could mean (the decoder checks finiteness), (N,):
    ``Px4Vehicle._flyable`` of each, the same operations."""
    w, x, y, z = np.asarray(q, dtype=float).T
    with np.errstate(invalid="ignore"):
        norm = np.sqrt(w * w + x * x + y * y + z * z)
        return (np.abs(norm - 1.0) <= SET_POINT_NORM_TOLERANCE) & (np.abs(body_pitch_rate) <= MAX_BODY_PITCH_RATE_RADPS)


class FleetConstants:
    """What the fleet path needs of many vehicles' airframes, as arrays (row i: vehicle i of ``vehicles``)."""

    def __init__(self, vehicles: Sequence[Px4Vehicle]):
        self.sysid = np.array([v.sysid for v in vehicles])
        self.px4 = np.array([v.airframe.px4_profile for v in vehicles], dtype=bool)
        self.decoding = np.array([v.decoding for v in vehicles], dtype=float).reshape(len(vehicles), 5)
        """The arguments of :func:`plant_sim.attitude.decode_set_points` after the speed, one row each."""

    def rows(self, indices) -> FleetConstants:
        """The constants of the vehicles ``indices`` (rows of these), in that order."""
        sub = object.__new__(FleetConstants)
        sub.sysid, sub.px4, sub.decoding = self.sysid[indices], self.px4[indices], self.decoding[indices]
        return sub


def _decode_rows(rows: mavwire.Rows, px4: np.ndarray, decoding: np.ndarray, chunks: Sequence[int],
                 speeds: Callable[[list[int]], list[float]]) -> tuple:
    """What :func:`decode_set_points` and :func:`flyable_set_points` make of SET_ATTITUDE_TARGET rows, row r
    decoded with the airframe ``px4[r]``, ``decoding[r]`` and the speed of datagram ``chunks[r]`` (asked only where
    the pitch rate is read): (flyable, ok, thrust N, lift N, bank, course, flight path), (rows,) each."""
    f = rows.fields
    q, rate, thrust = (f[name].astype(float) for name in ("q", "body_pitch_rate", "thrust"))
    mask = f["type_mask"]
    flyable = flyable_set_points(q, np.where(px4, 0.0, rate))
    speed = np.zeros(len(rows))
    needs = np.flatnonzero((mask & _NEEDS_SPEED) == 0)  # the speed is read only where the pitch rate is
    if len(needs):
        speed[needs] = speeds([chunks[r] for r in needs.tolist()])
    return (flyable, *decode_set_points(q, rate, thrust, mask, speed, *decoding.T))


def _set_point_rows(rows: mavwire.Rows, vehicles: list[Px4Vehicle], speeds: Callable[[list[int]], list[float]],
                    constants: FleetConstants | None = None) -> list:
    """SET_ATTITUDE_TARGET rows as the arguments of ``Px4Vehicle._set_attitude_target`` (row r is vehicle r's): the
    fields as plain Python values, and, from :data:`mavwire.NUMPY_ROWS` rows on, what the set-point decoders make
    of them, decoded for all rows at once (fewer are decoded one by one: numpy's set-up costs more).
    ``constants``, where given, are ``vehicles``' (:class:`FleetConstants`)."""
    f = rows.fields
    if len(rows) < mavwire.NUMPY_ROWS:
        return list(zip(f["target_system"].tolist(), f["q"].tolist(), f["body_pitch_rate"].tolist(),
                        f["thrust"].tolist(), f["type_mask"].tolist(), [None] * len(rows), [None] * len(rows)))
    constants = constants or FleetConstants(vehicles)
    flyable, ok, *decoded = _decode_rows(rows, constants.px4, constants.decoding, rows.chunks, speeds)
    set_points = set_points_of(zip(*(x.tolist() for x in decoded)), ok & ~constants.px4)
    return list(zip(f["target_system"].tolist(), f["q"].tolist(), f["body_pitch_rate"].tolist(), f["thrust"].tolist(),
                    f["type_mask"].tolist(), set_points, flyable.tolist()))


def _only_set_points(batch: mavwire.Batch, count: int) -> bool:
    """Whether the batch of ``count`` datagrams is one decoded SET_ATTITUDE_TARGET in each, and nothing else."""
    rows = batch.rows.get(_SET_ATTITUDE_TARGET)
    return (rows is not None and len(batch.rows) == 1 and len(rows) == len(batch.events) == count
            and rows.chunks == list(range(count)))


def _store_set_points(items: Sequence[tuple[Px4Vehicle, bytes]], rows: mavwire.Rows, now_us: int,
                      speeds: Callable[[list[int]], list[float]], constants: FleetConstants,
                      stored: Callable[[np.ndarray, np.ndarray], None]) -> list[bool]:
    """:func:`receive_all` of datagrams that are one SET_ATTITUDE_TARGET each, for different vehicles (of
    ``constants``, in order).  The set-points that the ideal profile flies as they are (addressed to the
    vehicle, decodable, flyable) are stored for all at once and handed to ``stored(datagrams, values)``:
    their indices and (rows, 5) thrust, lift, bank, course, flight path; every other row goes through
    ``Px4Vehicle._set_attitude_target`` as in :func:`receive_all`."""
    f = rows.fields
    n = len(items)
    flyable, ok, *decoded = _decode_rows(rows, constants.px4, constants.decoding, rows.chunks, speeds)
    good = flyable & ok & ~constants.px4 & (f["target_system"] == constants.sysid)
    taken = np.flatnonzero(good)
    values = np.column_stack(decoded)[taken]
    for c, sp in zip(taken.tolist(), values.tolist()):  # each a SetPoint's values, made into one when it is read
        vehicle = items[c][0]
        vehicle._set_point, vehicle.set_point_us = sp, now_us
    if len(taken) < n:
        others = np.flatnonzero(~good).tolist()
        args = zip(f["target_system"][others].tolist(), f["q"][others].tolist(),
                   f["body_pitch_rate"][others].tolist(), f["thrust"][others].tolist(),
                   f["type_mask"][others].tolist(), flyable[others].tolist())
        decoded_rows = set_points_of(zip(*(x[others].tolist() for x in decoded)), ok[others] & ~constants.px4[others])
        for c, (target, q, rate, thrust, mask, fly), sp in zip(others, args, decoded_rows):
            items[c][0]._set_attitude_target(target, q, rate, thrust, mask, now_us, lambda c=c: speeds([c])[0], sp, fly)
    for vehicle, _ in items:
        if vehicle.rejected or vehicle._reported:  # what _finish tests first: nothing to report otherwise
            vehicle._finish(now_us)
    stored(taken, values)
    return [True] * n


def receive_all(items: Sequence[tuple[Px4Vehicle, bytes]], now_us: int, state: Callable[[int], VehicleState],
                speeds: Callable[[list[int]], list[float]], after: Callable[[int], None] | None = None,
                constants: FleetConstants | None = None,
                stored: Callable[[np.ndarray, np.ndarray], None] | None = None) -> list[bool]:
    """:meth:`Px4Vehicle.receive` of every (vehicle, datagram) in order, parsed together: the same messages
    handled in the same order by the same handlers (tests/plant_sim/test_emulator.py compares the two).

    The datagrams are parsed fleet-wide (:func:`mavwire.parse_fleet`): the
    set-points' fields come from one numpy decode of all of them; the rest
    (commands, pings, whatever pymavlink refuses or a signed link checks)
    from pymavlink's messages, as one vehicle's receive handles them.
    ``state(c)`` is the state of datagram c's vehicle, ``speeds(cs)`` the
    speeds of the vehicles of datagrams ``cs``, asked only when needed;
    ``after(c)`` runs after each datagram that held a message other than a
    set-point (one that may change the vehicle's modes).
    ``constants``, optional, are the datagrams' vehicles' :class:`FleetConstants`.
    With ``stored``: when the datagrams are the usual tick's, a set-point
    each for different vehicles, the flyable ones are stored for all at once
    and ``stored(datagrams, values)`` is told which and what
    (:func:`_store_set_points`); their vehicles' ``set_point`` is set as ever.
    Returns, per datagram, whether it held a packet that passed every check.
    """
    batch = mavwire.parse_fleet([(v._parser, data) for v, data in items], lambda c, data: items[c][0]._parse_rest(data))
    if (stored is not None and len(items) >= mavwire.NUMPY_ROWS and _only_set_points(batch, len(items))
            and len({id(v) for v, _ in items}) == len(items)):
        constants = constants or FleetConstants([v for v, _ in items])
        return _store_set_points(items, batch.rows[_SET_ATTITUDE_TARGET], now_us, speeds, constants, stored)
    events, e, out = batch.events, 0, []
    set_points = None
    for c, (vehicle, _) in enumerate(items):
        accepted = other = False
        while e < len(events) and events[e][0] == c:
            _, kind, x = events[e]
            e += 1
            if kind == _SET_ATTITUDE_TARGET:
                if set_points is None:
                    rows = batch.rows[kind]
                    chunks = rows.chunks
                    set_points = _set_point_rows(rows, [items[c][0] for c in chunks], speeds,
                                                 None if constants is None else constants.rows(chunks))
                row = set_points[x]
                vehicle._set_attitude_target(*row[:5], now_us, lambda c=c: speeds([c])[0], *row[5:])
                accepted = True
            else:
                msg = batch.rows[kind].message(x) if kind >= 0 else x
                accepted |= vehicle._take(msg, now_us, lambda c=c: state(c), lambda c=c: speeds([c])[0])
                other = True
        vehicle._finish(now_us)
        if other and after is not None:
            after(c)
        out.append(accepted)
    return out
