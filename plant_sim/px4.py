"""One PX4-flavoured MAVLink endpoint (component 1) per emulated vehicle: modes, commands, set-points.

The endpoint speaks what MAVSDK, MAVProxy and QGroundControl expect of a
PX4 fixed-wing (INTEROP.md): a HEARTBEAT with ``MAV_AUTOPILOT_PX4`` and
PX4's ``custom_mode = main << 16 | sub << 24``, COMMAND_ACK for every
COMMAND_LONG addressed to it, PING answers, and SET_ATTITUDE_TARGET
set-points, decoded on receipt (:mod:`plant_sim.attitude`).  It flies only
two modes: OFFBOARD (the set-point) and HOLD (AUTO.LOITER, the failsafe).
OFFBOARD needs a set-point younger than 1 s, and falls back to HOLD when the
set-points stop for the offboard-loss timeout (PX4's ``COM_OF_LOSS_T``).

The endpoint knows nothing of the dynamics.  It is given the vehicle's
state when it needs it and is transport-agnostic: bytes in, packets out.
Encoding and parsing are pymavlink's; malformed input is skipped.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from pymavlink.dialects.v20 import common as mavlink

from .attitude import Airframe, SetPoint, decode_set_point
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
    rates_hz : dict, optional
        Telemetry rates by message name, over the defaults.
    """

    def __init__(self, sysid: int, airframe: Airframe, home: Home, offboard_loss_timeout_s: float = 1.0,
                 rates_hz: dict[str, float] | None = None):
        self.sysid = sysid
        self.airframe = airframe
        self.home = home
        self.mav = mavlink.MAVLink(file=None, srcSystem=sysid, srcComponent=COMPONENT_ID)
        self.mav.robust_parsing = True  # bad CRCs become BAD_DATA messages, not exceptions
        self.armed = False
        self.main_mode, self.sub_mode = HOLD
        self.set_point: SetPoint | None = None
        """The last flyable set-point, decoded on receipt."""
        self.set_point_us: int | None = None
        """Uptime at which it arrived."""
        self.loss_timeout_us = round(offboard_loss_timeout_s * 1e6)
        self.schedule = StreamSchedule(rates_hz)
        self.encoder = TelemetryEncoder(self.mav, home)
        self._outbox: list[bytes] = []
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

    def send(self, msg: mavlink.MAVLink_message) -> None:
        self._outbox.append(msg.pack(self.mav))
        self.mav.seq = (self.mav.seq + 1) % 256  # pack() alone does not count

    # -- input ----------------------------------------------------------------------------
    def receive(self, data: bytes, now_us: int, state: Callable[[], VehicleState],
                speed: Callable[[], float] | None = None) -> None:
        """Handle bytes from a ground station now; ``state()`` gives the vehicle's current state.

        ``speed()``, if given, is ``state().speed`` without the rest of the
        state: a set-point needs only that.  Either is called only when needed.
        ``data`` is one datagram of whole packets: a packet cut off at its end
        is dropped, so that garbage never swallows the next datagram.
        """
        try:
            messages = self.mav.parse_buffer(data) or []
        except Exception:  # noqa: BLE001 - malformed input must never stop the vehicle
            messages = []
        self._reset_parser()
        if not messages:
            return
        if speed is None:
            speed = lambda: state().speed  # noqa: E731
        for msg in messages:
            handler = self._handlers.get(msg.get_type())
            if handler is not None:
                handler(msg, now_us, state, speed)

    def _reset_parser(self) -> None:
        self.mav.buf, self.mav.buf_index = bytearray(), 0
        self.mav.expected_length = mavlink.HEADER_LEN_V1 + 2

    def _on_set_attitude_target(self, msg, now_us, state, speed) -> None:
        if msg.target_system != self.sysid:
            return  # MAVSDK sends every packet to every vehicle on a connection
        sp = decode_set_point(msg.q, msg.body_pitch_rate, msg.thrust, msg.type_mask, speed, self.airframe)
        if sp is not None:
            self.set_point, self.set_point_us = sp, now_us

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
        result, then = handler(msg, now_us)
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
        if name is None or not math.isfinite(interval) or (interval < 0 and interval != -1):
            return mavlink.MAV_RESULT_DENIED, None
        if interval == 0:
            us = StreamSchedule.interval_of(DEFAULT_RATES_HZ[name])
        else:
            us = None if interval == -1 else max(1, round(interval))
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

    def emit_due(self, now_us: int, state: Callable[[], VehicleState]) -> None:
        """Send the telemetry due at ``now_us``."""
        due = self.schedule.due(now_us)
        if not due:
            return
        s = state()
        for name in due:
            self.send(self.heartbeat() if name == "HEARTBEAT" else self.encoder.message(name, s))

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
