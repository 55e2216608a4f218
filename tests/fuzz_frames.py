"""Hypothesis strategies for hostile MAVLink input: random bytes, cut and corrupted frames, valid frames
with hostile content (NaN, inf, huge values, out-of-range enums, wrong or unexpected system ids, unknown
message ids).  Shared by the fuzz tests of the vehicle (tests/plant_sim/test_fuzz.py) and of the ground
station (tests/gcs/link/test_fuzz.py)."""

from __future__ import annotations

import math

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as mavlink

FUZZ = settings(max_examples=150, deadline=None, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.too_slow])
"""Every fuzz target: 150 examples, derandomised (the same cases every run, so CI stays reproducible)."""

SPECIAL = [math.nan, math.inf, -math.inf, 0.0, -0.0, 1e38, -1e38, 3.4e38, 1e-45, 0.5, 1.0, -1.0, 500.0]
hostile_float = st.one_of(st.sampled_from(SPECIAL), st.sampled_from(SPECIAL),
                          st.floats(allow_nan=True, allow_infinity=True, width=32))
"""Mostly the values that break arithmetic, then any float32."""
system_id = st.one_of(st.sampled_from([0, 1, 2, 255]), st.integers(0, 255))
target_id = st.sampled_from([1, 1, 1, 1, 0, 2, 255])
"""Mostly the vehicle under test (system 1), so that the hostile content reaches its handlers."""
uint8, uint16, uint32 = st.integers(0, 255), st.integers(0, 65535), st.integers(0, 2 ** 32 - 1)


@st.composite
def packer(draw) -> mavlink.MAVLink:
    """A sender with any system and component id."""
    return mavlink.MAVLink(None, srcSystem=draw(system_id), srcComponent=draw(uint8))


def _pack(draw, msg) -> bytes:
    return msg.pack(draw(packer()))


@st.composite
def to_vehicle(draw) -> bytes:
    """A valid frame a vehicle might get: set-points, commands, pings, heartbeats, all with hostile fields."""
    kind = draw(st.sampled_from(["setpoint"] * 3 + ["interval"] * 2 + ["command"] * 2 + ["ping", "command_int"]))
    target = draw(target_id)
    if kind == "setpoint":
        q = draw(st.lists(hostile_float, min_size=4, max_size=4) | st.just([1.0, 0.0, 0.0, 0.0]).flatmap(
            lambda unit: st.integers(0, 3).flatmap(lambda i: hostile_float.map(
                lambda x: unit[:i] + [x] + unit[i + 1:]))))  # one hostile component in a unit quaternion
        msg = mavlink.MAVLink_set_attitude_target_message(
            draw(uint32), target, 1, draw(st.sampled_from([0x05, 0x07, 0x00, 0x80]) | uint8), q,
            draw(hostile_float), draw(hostile_float), draw(hostile_float), draw(hostile_float))
    elif kind == "interval":
        stream = draw(st.sampled_from([32, 250, 30, 33, 0, 65535]) | hostile_float)
        interval = draw(hostile_float | st.floats(0.0, 5000.0))
        msg = mavlink.MAVLink_command_long_message(target, 1, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0, stream,
                                                   interval, *draw(st.lists(hostile_float, min_size=5, max_size=5)))
    elif kind == "command":
        command = draw(st.sampled_from([400, 176, 511, 512, 0, 65535]) | uint16)
        msg = mavlink.MAVLink_command_long_message(target, draw(uint8), command, draw(uint8),
                                                   *draw(st.lists(hostile_float, min_size=7, max_size=7)))
    elif kind == "command_int":
        msg = mavlink.MAVLink_command_int_message(target, draw(uint8), draw(uint8), draw(uint16), 0, 0,
                                                  draw(hostile_float), draw(hostile_float), draw(hostile_float),
                                                  draw(hostile_float), 0, 0, draw(hostile_float))
    else:
        msg = mavlink.MAVLink_ping_message(draw(st.integers(0, 2 ** 64 - 1)), draw(uint32), draw(system_id),
                                           draw(uint8))
    return _pack(draw, msg)


@st.composite
def to_ground_station(draw, sysids=(1, 2, 3, 4)) -> bytes:
    """A valid frame a ground station might get: telemetry with hostile fields, from known and unknown ids."""
    kind = draw(st.sampled_from(["position", "position", "dist", "attitude", "heartbeat", "ack", "text"]))
    f = [draw(hostile_float) for _ in range(6)]
    if kind == "position":
        msg = mavlink.MAVLink_local_position_ned_message(draw(uint32), *f)
    elif kind == "dist":
        msg = mavlink.MAVLink_debug_vect_message(draw(st.sampled_from([b"DIST", b"OTHER", b"", b"DISTANCE", b"DIST\x00\x01"])),
                                                 draw(st.integers(0, 2 ** 64 - 1)), f[0], f[1], f[2])
    elif kind == "attitude":
        msg = mavlink.MAVLink_attitude_message(draw(uint32), *f)
    elif kind == "heartbeat":
        msg = mavlink.MAVLink_heartbeat_message(draw(uint8), draw(uint8), draw(uint8), draw(uint32), draw(uint8),
                                                draw(uint8))
    elif kind == "ack":
        msg = mavlink.MAVLink_command_ack_message(draw(uint16), draw(uint8), draw(uint8),
                                                  draw(st.integers(-2 ** 31, 2 ** 31 - 1)), draw(uint8), draw(uint8))
    else:
        msg = mavlink.MAVLink_statustext_message(draw(uint8), draw(st.binary(max_size=50)))
    sender = mavlink.MAVLink(None, srcSystem=draw(st.one_of(st.sampled_from(list(sysids)), system_id)),
                             srcComponent=draw(st.sampled_from([1, 1, 0, 190, 255])))
    return msg.pack(sender)


def truncated(frames):
    """A valid frame cut short."""
    return frames.flatmap(lambda f: st.integers(0, len(f) - 1).map(lambda n: f[:n]))


def bad_crc(frames):
    """A valid frame with one byte after the magic flipped (usually a bad CRC, sometimes a bad length)."""
    return frames.flatmap(lambda f: st.tuples(st.integers(1, len(f) - 1), st.integers(1, 255)).map(
        lambda ix: f[:ix[0]] + bytes([f[ix[0]] ^ ix[1]]) + f[ix[0] + 1:]))


def unknown_id(frames):
    """A valid frame re-addressed to a message id the dialect lacks (with a matching-looking CRC)."""
    def rewrite(f, msgid):
        out = bytearray(f)
        out[7:10] = msgid.to_bytes(3, "little")
        return bytes(out)
    return frames.flatmap(lambda f: st.integers(0, 2 ** 24 - 1).filter(lambda i: i not in mavlink.mavlink_map)
                          .map(lambda i: rewrite(f, i)))


def hostile_datagram(frames):
    """One datagram: random bytes, a cut or corrupted frame, an unknown id, or a few valid hostile frames."""
    valid = st.lists(frames, min_size=1, max_size=6).map(b"".join)
    return st.one_of(valid, valid, valid, st.binary(max_size=300), truncated(frames), bad_crc(frames),
                     unknown_id(frames))


def examples(strategy) -> list:
    """The FUZZ examples of ``strategy`` as a list, for a target that must see them all at once
    (a real socket, sent in a row) rather than one hypothesis call each."""
    out = []

    @FUZZ
    @given(data=strategy)
    def collect(data):
        out.append(data)
    collect()
    return out
