"""MAVLink 2 signing on the emulated vehicle, and the vehicle's refusal of bad set-points and rates.

A vehicle with a key signs what it sends and acts only on packets signed with
the key: an unsigned client, a client with another key and a replayed packet
are refused and counted, and reported by a rate-bounded STATUSTEXT.
"""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from mission.signing import SignedLink
from plant_sim.emulator import Emulator
from plant_sim.px4 import MIN_STREAM_INTERVAL_US

from .support import GroundStation, of_type, paper

KEY = bytes(range(100, 132))
OTHER_KEY = bytes(range(1, 33))
ARM = mavlink.MAV_CMD_COMPONENT_ARM_DISARM
ACCEPTED = mavlink.MAV_RESULT_ACCEPTED


def signed(emulator, key: bytes) -> GroundStation:
    gs = GroundStation(emulator)
    gs.signing = SignedLink(gs.mav, key)
    return gs


@pytest.fixture
def vehicle():
    emulator = Emulator(paper(), signing_key=KEY)
    emulator.advance(0.0)
    emulator.outgoing(0)
    return emulator


def texts(messages) -> list[str]:
    return [m.text for m in of_type(messages, "STATUSTEXT")]


@pytest.mark.parametrize("key, reason", [(None, "unsigned"), (OTHER_KEY, "bad_signature")])
def test_a_client_without_the_key_cannot_arm_or_fly_the_vehicle(vehicle, key, reason):
    """Pins signing: a vehicle with a key acts on no unsigned or wrongly signed packet."""
    gs = GroundStation(vehicle) if key is None else signed(vehicle, key)
    replies = gs.command(0, ARM, 1)
    assert of_type(replies, "COMMAND_ACK") == [] and not vehicle.armed(0)
    assert texts(replies) == [f"Rejected 1: 1 {'badsig' if key else 'unsigned'}"]
    gs.set_point(0)
    gs.command(0, mavlink.MAV_CMD_DO_SET_MODE, 129, 6, 0)
    assert vehicle.vehicles[0].set_point is None and vehicle.mode(0) == "HOLD"
    assert vehicle.vehicles[0].rejected == {reason: 3}


def test_the_signed_ground_station_commands_and_the_vehicle_signs(vehicle):
    """Pins signing's other side: the key holder is obeyed and every packet the vehicle sends is signed."""
    gs = signed(vehicle, KEY)
    gs.offboard(0)
    assert vehicle.armed(0) and vehicle.mode(0) == "OFFBOARD"
    vehicle.advance(0.02)
    packets = vehicle.outgoing(0)
    assert packets and all(p[0] == 0xFD and p[2] & 0x01 for p in packets)  # MAVLink 2, signed
    checker = mavlink.MAVLink(None)
    checker.robust_parsing = True
    SignedLink(checker, KEY)
    parsed = [m for p in packets for m in checker.parse_buffer(p)]
    assert [m.get_type() for m in parsed if m.get_type() == "BAD_DATA"] == []
    assert checker.signing.goodsig_count == len(packets)
    assert vehicle.vehicles[0].rejected == {}


def test_a_replayed_packet_is_refused_and_counted(vehicle):
    """Pins signing's replay protection: a captured signed packet sent again is refused."""
    gs = signed(vehicle, KEY)
    arm = mavlink.MAVLink_command_long_message(1, 1, ARM, 0, 1, 0, 0, 0, 0, 0, 0).pack(gs.mav)  # captured
    gs.mav.seq += 1
    vehicle.receive(0, arm)
    assert vehicle.armed(0) and of_type(gs.read(0), "COMMAND_ACK")[0].result == ACCEPTED
    assert gs.ack(0, ARM, 0) == ACCEPTED and not vehicle.armed(0)
    vehicle.receive(0, arm)  # the attacker sends the captured packet again
    assert not vehicle.armed(0) and vehicle.vehicles[0].rejected == {"replay": 1}


def test_a_forged_future_timestamp_does_not_lock_the_ground_station_out(vehicle):
    """pymavlink 2.4.50 records a stream's timestamp before it checks the signature; SignedLink undoes that.

    Pins signing against lock-out: a forged future timestamp does not make the key holder's packets stale.
    """
    gs = signed(vehicle, KEY)
    forger = mavlink.MAVLink(None, srcSystem=gs.mav.srcSystem, srcComponent=gs.mav.srcComponent)
    SignedLink(forger, OTHER_KEY)
    forger.signing.timestamp = 2 ** 47  # far in the future, on the ground station's own stream
    vehicle.receive(0, mavlink.MAVLink_command_long_message(1, 1, ARM, 0, 1, 0, 0, 0, 0, 0, 0).pack(forger))
    assert not vehicle.armed(0) and vehicle.vehicles[0].rejected == {"bad_signature": 1}
    gs.arm(0)  # the genuine ground station still gets through
    assert vehicle.armed(0)


def test_pymavlink_alone_would_lock_the_ground_station_out():
    """The flaw SignedLink corrects, shown on a bare pymavlink parser (fails once pymavlink fixes it).

    Pins the lock-out protection's negative control: without SignedLink the forged timestamp locks the key holder
    out.
    """
    honest, forger = mavlink.MAVLink(None, 255, 190), mavlink.MAVLink(None, 255, 190)
    for mav, key, timestamp in ((honest, KEY, 1000), (forger, OTHER_KEY, 2 ** 47)):
        mav.signing.secret_key, mav.signing.sign_outgoing, mav.signing.timestamp = key, True, timestamp
    receiver = mavlink.MAVLink(None)
    receiver.robust_parsing = True
    receiver.signing.secret_key = KEY
    heartbeat = mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3)
    receiver.parse_buffer(heartbeat.pack(forger))
    assert [m.get_type() for m in receiver.parse_buffer(heartbeat.pack(honest))] == ["BAD_DATA"]


def test_rejection_reports_are_at_most_one_per_second_and_carry_the_counts(vehicle):
    """Pins signing's reporting: refused packets are counted and reported at most once a second."""
    gs = GroundStation(vehicle)  # unsigned: every packet is refused
    reports = []
    for _ in range(350):  # 3.5 s at 100 packets/s
        gs.set_point(0)
        reports += [(vehicle.time_us, t) for t in texts(gs.read(0))]
        vehicle.advance(0.01)
        vehicle.outgoing(0)
    times = [t for t, _ in reports]
    assert len(reports) == 4 and times[0] == 0
    assert all(b - a >= 1_000_000 for a, b in zip(times, times[1:]))
    counts = [int(re.match(r"Rejected (\d+): \1 unsigned$", text).group(1)) for _, text in reports]
    assert counts[0] == 1 and sum(counts) == 301  # the rest are reported with the next one after 3 s + 1 s
    assert vehicle.vehicles[0].rejected == {"unsigned": 350}


def test_the_vehicle_flies_its_last_valid_set_point_until_the_failsafe(vehicle):
    """Pins signing with the offboard failsafe: forged set-points neither steer the vehicle nor hold the failsafe
    off."""
    gs, attacker = signed(vehicle, KEY), GroundStation(vehicle)
    gs.offboard(0, roll=0.3)
    held = vehicle.vehicles[0].set_point
    for _ in range(50):  # 0.5 s of unsigned set-points asking for another bank
        attacker.set_point(0, roll=-0.8)
        vehicle.advance(0.01)
    assert vehicle.vehicles[0].set_point is held and vehicle.mode(0) == "OFFBOARD"
    assert vehicle.vehicles[0].rejected["unsigned"] == 50
    for _ in range(60):  # no valid set-point for 1.1 s in all: offboard loss
        attacker.set_point(0, roll=-0.8)
        vehicle.advance(0.01)
    assert vehicle.mode(0) == "HOLD"


def _set_point(gs, q, thrust=0.5, pitch_rate=0.0, type_mask=0x05):
    gs.send(0, gs.mav.set_attitude_target_encode(0, 1, 1, type_mask, q, 0.0, pitch_rate, 0.0, thrust))


@pytest.mark.parametrize("q, thrust, pitch_rate", [
    ([math.nan, 0, 0, 0], 0.5, 0.0),
    ([1, math.inf, 0, 0], 0.5, 0.0),
    ([1, 0, 0, 0], math.nan, 0.0),
    ([1, 0, 0, 0], -math.inf, 0.0),
    ([1, 0, 0, 0], 0.5, math.nan),
    ([2, 0, 0, 0], 0.5, 0.0),
    ([0.9, 0, 0, 0], 0.5, 0.0),
    ([0, 0, 0, 0], 0.5, 0.0),
    ([1, 0, 0, 0], 0.5, 1e30),
], ids=["nan q", "inf q", "nan thrust", "-inf thrust", "nan pitch rate", "|q| = 2", "|q| = 0.9", "zero q",
        "1e30 pitch rate"])
def test_a_bad_set_point_is_refused_and_the_previous_one_stays(q, thrust, pitch_rate):
    """Pins set-point validation: a non-finite or out-of-range set-point is refused and the last valid one flies."""
    emulator = Emulator(paper())
    gs = GroundStation(emulator)
    gs.offboard(0, roll=0.2, thrust=0.7)
    held = emulator.vehicles[0].set_point
    _set_point(gs, q, thrust, pitch_rate)
    assert emulator.vehicles[0].set_point is held
    assert emulator.vehicles[0].rejected == {"bad_setpoint": 1}
    emulator.advance(0.5)
    assert np.isfinite(emulator.fleet.position).all() and np.isfinite(emulator.fleet.velocity).all()
    _set_point(gs, [1.0, 0.0, 0.0, 1e-6])  # nearly unit: float32 rounding is fine
    assert emulator.vehicles[0].set_point is not held


@pytest.mark.parametrize("interval, result, expected", [
    (1.0, ACCEPTED, MIN_STREAM_INTERVAL_US),
    (0.001, ACCEPTED, MIN_STREAM_INTERVAL_US),
    (2000.0, ACCEPTED, 2000),
    (0.0, ACCEPTED, 20_000),  # the default rate, 50 Hz
    (-1.0, ACCEPTED, None),
    (-2.0, mavlink.MAV_RESULT_DENIED, 20_000),
    (math.nan, mavlink.MAV_RESULT_DENIED, 20_000),
    (math.inf, mavlink.MAV_RESULT_DENIED, 20_000),
    (3e9, mavlink.MAV_RESULT_DENIED, 20_000),
])
def test_message_intervals_are_clamped_to_1_khz_or_refused(interval, result, expected):
    """Pins the telemetry rate limit: no stream faster than 1 kHz, nonsense intervals refused."""
    emulator = Emulator(paper())
    gs = GroundStation(emulator)
    assert gs.ack(0, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
                  interval) == result
    assert emulator.vehicles[0].schedule.interval_us["LOCAL_POSITION_NED"] == expected


@pytest.mark.parametrize("command, params", [
    (mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, [math.inf, 1000.0]),
    (mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, [math.nan, 1000.0]),
    (mavlink.MAV_CMD_REQUEST_MESSAGE, [math.nan]),
    (mavlink.MAV_CMD_DO_SET_MODE, [math.inf, 6.0]),
    (mavlink.MAV_CMD_DO_SET_MODE, [129.0, math.nan]),
])
def test_a_command_with_a_non_number_where_a_whole_number_belongs_is_denied(command, params):
    """Pins command validation: a non-number where a whole number belongs is denied, not truncated."""
    emulator = Emulator(paper())
    gs = GroundStation(emulator)
    assert gs.ack(0, command, *params) == mavlink.MAV_RESULT_DENIED
    assert emulator.vehicles[0].rejected == {"bad_command": 1}
