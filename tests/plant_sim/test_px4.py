"""Tests of the PX4-flavoured endpoint, through Emulator.receive/outgoing with packets crafted by pymavlink."""

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from plant_sim.emulator import Emulator
from plant_sim.px4 import custom_mode, mode_of

from .support import GroundStation, of_type, paper

ACCEPTED, DENIED, UNSUPPORTED = mavlink.MAV_RESULT_ACCEPTED, mavlink.MAV_RESULT_DENIED, mavlink.MAV_RESULT_UNSUPPORTED
HOLD_MODE, OFFBOARD_MODE = 4 << 16 | 3 << 24, 6 << 16


@pytest.fixture
def emulator():
    return Emulator(paper())


@pytest.fixture
def gcs(emulator):
    return GroundStation(emulator)


def heartbeat(gcs, index=0):
    gcs.emulator.vehicles[index].schedule.set_interval("HEARTBEAT", 1_000_000, gcs.emulator.time_us)
    gcs.emulator.advance(0.0)
    beats = of_type(gcs.read(index), "HEARTBEAT")
    assert len(beats) == 1
    return beats[0]


def test_custom_mode_encoding():
    assert custom_mode(4, 3) == HOLD_MODE == 0x03040000
    assert custom_mode(6) == OFFBOARD_MODE == 0x00060000
    assert mode_of(HOLD_MODE) == (4, 3)


def test_boot_heartbeat_is_a_disarmed_px4_fixed_wing_in_hold(gcs):
    hb = heartbeat(gcs)
    assert hb.get_srcSystem() == 1 and hb.get_srcComponent() == 1
    assert (hb.type, hb.autopilot) == (mavlink.MAV_TYPE_FIXED_WING, mavlink.MAV_AUTOPILOT_PX4)
    assert hb.base_mode == mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert hb.custom_mode == HOLD_MODE
    assert hb.system_status == mavlink.MAV_STATE_STANDBY
    assert gcs.emulator.mode(0) == "HOLD" and not gcs.emulator.armed(0)


def test_each_vehicle_speaks_with_its_own_sysid(gcs):
    gcs.emulator.advance(0.0)
    assert [{m.get_srcSystem() for m in gcs.read(i)} for i in range(4)] == [{1}, {2}, {3}, {4}]


def test_armed_offboard_heartbeat(gcs):
    gcs.offboard(0)
    hb = heartbeat(gcs)
    assert hb.base_mode == mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    assert hb.custom_mode == OFFBOARD_MODE
    assert hb.system_status == mavlink.MAV_STATE_ACTIVE
    assert gcs.emulator.mode(0) == "OFFBOARD" and gcs.emulator.armed(0)


def test_arm_and_disarm(gcs):
    assert gcs.ack(0, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == ACCEPTED
    assert gcs.emulator.armed(0) and not gcs.emulator.armed(1)
    assert gcs.ack(0, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0) == ACCEPTED
    assert not gcs.emulator.armed(0)


def test_broadcast_command_is_handled(gcs):
    assert gcs.ack(2, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1, target=0) == ACCEPTED
    assert gcs.emulator.armed(2)


def test_command_for_another_system_is_ignored(gcs):
    assert gcs.command(0, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1, target=2) == []
    assert not gcs.emulator.armed(0)


def test_offboard_is_denied_without_a_recent_set_point(gcs):
    """Pins the offboard failsafe's entry rule: no OFFBOARD without a set-point less than 1 s old."""
    assert gcs.set_mode(0, 6) == DENIED
    assert gcs.emulator.mode(0) == "HOLD"
    gcs.set_point(0)
    gcs.emulator.advance(1.02)
    gcs.read(0)
    assert gcs.set_mode(0, 6) == DENIED  # the set-point is older than 1 s


def test_offboard_is_accepted_with_a_recent_set_point(gcs):
    """Pins the offboard failsafe's entry rule, its other side: a fresh set-point lets OFFBOARD in, and HOLD is
    always allowed."""
    gcs.set_point(0)
    gcs.emulator.advance(0.5)
    assert gcs.set_mode(0, 6) == ACCEPTED
    assert gcs.emulator.mode(0) == "OFFBOARD"
    assert gcs.set_mode(0, 4, 3) == ACCEPTED
    assert gcs.emulator.mode(0) == "HOLD"


@pytest.mark.parametrize("main, sub", [(4, 4), (4, 5), (1, 0), (3, 0), (7, 0), (4, 0)])
def test_other_modes_are_unsupported(gcs, main, sub):
    assert gcs.set_mode(0, main, sub) == UNSUPPORTED
    assert gcs.emulator.mode(0) == "HOLD"


def test_set_mode_needs_the_custom_mode_flag(gcs):
    assert gcs.ack(0, mavlink.MAV_CMD_DO_SET_MODE, 128, 4, 3) == UNSUPPORTED


def test_set_point_for_another_system_is_ignored(gcs):
    gcs.set_point(0, target=2)
    assert gcs.emulator.vehicles[0].set_point is None
    assert gcs.set_mode(0, 6) == DENIED


def test_unknown_command_is_unsupported(gcs):
    assert gcs.ack(0, mavlink.MAV_CMD_NAV_TAKEOFF) == UNSUPPORTED
    assert gcs.ack(0, 31999) == UNSUPPORTED


@pytest.mark.parametrize("msg_id, name", [(148, "AUTOPILOT_VERSION"), (242, "HOME_POSITION"),
                                          (30, "ATTITUDE"), (33, "GLOBAL_POSITION_INT"), (0, "HEARTBEAT")])
def test_request_message_sends_it_once_after_the_ack(gcs, msg_id, name):
    replies = gcs.command(0, mavlink.MAV_CMD_REQUEST_MESSAGE, msg_id)
    assert [m.get_type() for m in replies] == ["COMMAND_ACK", name]
    assert replies[0].result == ACCEPTED


def test_autopilot_version(gcs):
    _, version = gcs.command(0, mavlink.MAV_CMD_REQUEST_MESSAGE, 148)
    assert version.capabilities & mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    assert version.capabilities & mavlink.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
    assert version.uid == 1


def test_request_of_an_unknown_message_is_denied(gcs):
    assert gcs.ack(0, mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_RAW_IMU) == DENIED


def test_set_message_interval(gcs):
    assert gcs.ack(0, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 245, 200_000) == ACCEPTED
    assert gcs.emulator.vehicles[0].schedule.interval_us["EXTENDED_SYS_STATE"] == 200_000
    assert gcs.ack(0, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 245, -1) == ACCEPTED
    assert gcs.emulator.vehicles[0].schedule.interval_us["EXTENDED_SYS_STATE"] is None
    assert gcs.ack(0, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 245, 0) == ACCEPTED
    assert gcs.emulator.vehicles[0].schedule.interval_us["EXTENDED_SYS_STATE"] == 1_000_000


@pytest.mark.parametrize("params", [(mavlink.MAVLINK_MSG_ID_RAW_IMU, 1000), (245, -5)])
def test_bad_set_message_interval_is_denied(gcs, params):
    assert gcs.ack(0, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, *params) == DENIED


def test_ping_is_answered(gcs):
    gcs.send(0, gcs.mav.ping_encode(123456789, 42, 0, 0))
    (pong,) = gcs.read(0)
    assert (pong.get_type(), pong.time_usec, pong.seq) == ("PING", 123456789, 42)
    assert (pong.target_system, pong.target_component) == (255, 190)


def test_ping_answer_is_not_answered(gcs):
    gcs.send(0, gcs.mav.ping_encode(1, 1, 1, 1))
    assert gcs.read(0) == []


def test_set_point_is_flown_only_in_offboard_and_armed(gcs):
    """Pins that set-points fly only an armed vehicle in OFFBOARD."""
    e = gcs.emulator
    gcs.set_point(1, roll=0.3, pitch=0.1, yaw=0.5, pitch_rate=0.4, thrust=0.2)
    sp = e.vehicles[1].set_point
    for step in ("disarmed hold", "armed hold"):
        e.advance(0.02)
        assert e.fleet.bank[1] != pytest.approx(sp.bank_rad), step
        gcs.arm(1)
    assert gcs.set_mode(1, 6) == ACCEPTED
    e.advance(0.02)
    np.testing.assert_allclose([e.fleet.thrust[1], e.fleet.lift[1], e.fleet.bank[1]],
                               [sp.thrust_n, sp.lift_n, sp.bank_rad])
    np.testing.assert_allclose([e.fleet.command_chi[1], e.fleet.command_gamma[1]], [sp.course_rad, sp.flight_path_rad])
    # the decode at rest used v_floor = 1 m/s: n = 0.4 * 1 / g + cos(0.1) cos(0.3); thrust 0.2 of 10 m g
    assert sp.lift_n == pytest.approx(0.4 + np.cos(0.1) * np.cos(0.3) * 9.81, rel=1e-6)
    assert sp.thrust_n == pytest.approx(0.2 * 98.1, rel=1e-6)
    assert sp.bank_rad == pytest.approx(-0.3, abs=1e-6)


def test_offboard_loss_falls_back_to_hold_with_a_warning(gcs):
    """Pins the offboard failsafe: HOLD within one step of the 1 s timeout, with one warning."""
    e = gcs.emulator
    gcs.offboard(0)  # the set-point arrives at t = 0
    texts = []
    while e.mode(0) == "OFFBOARD" and e.time_us < 3_000_000:
        e.advance(0.02)
        texts += of_type(gcs.read(0), "STATUSTEXT")
    assert e.mode(0) == "HOLD"
    assert 1_000_000 < e.time_us <= 1_020_000  # within one step of the 1 s timeout
    (text,) = texts
    assert text.severity == mavlink.MAV_SEVERITY_WARNING
    assert "Offboard lost" in text.text and "HOLD" in text.text


def test_set_points_keep_offboard_alive(gcs):
    """Pins the offboard failsafe's negative control: a steady set-point stream never trips it."""
    e = gcs.emulator
    gcs.offboard(0)
    for k in range(150):
        if k % 10 == 0:
            gcs.set_point(0)
        e.advance(0.02)
    assert e.mode(0) == "OFFBOARD"


@pytest.mark.parametrize("data", [b"", b"\x00" * 50, bytes(range(256)) * 3, b"\xfd\x09\x00\x00\x00\xff\xbe",
                                  b"\xfe\x09garbage\xfe\xff" * 10])
def test_garbage_does_not_raise(gcs, data):
    gcs.emulator.receive(0, data)
    gcs.emulator.advance(0.02)
    assert gcs.ack(0, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == ACCEPTED


def test_corrupted_packet_is_skipped(gcs):
    packet = bytearray(gcs.mav.command_long_encode(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0).pack(gcs.mav))
    packet[-1] ^= 0xFF  # break the CRC
    gcs.emulator.receive(0, bytes(packet))
    replies = gcs.read(0)  # no ACK, only the report of what was rejected
    assert [(m.get_type(), m.text) for m in replies] == [("STATUSTEXT", "Rejected 1: 1 bad_crc")]
    assert not gcs.emulator.armed(0) and gcs.emulator.vehicles[0].rejected == {"bad_crc": 1}
    assert gcs.ack(0, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == ACCEPTED
