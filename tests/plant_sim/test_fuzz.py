"""Fuzzing the vehicle's receive path: hostile bytes never crash it or leave a non-finite state.

Each case feeds datagrams to a vehicle that flies OFFBOARD (the cases run in
its receive path: parser, set-points, commands, rates), then flies on for
0.2 s and checks that every position, velocity and held set-point is finite,
that every stream interval is at least MIN_STREAM_INTERVAL_US, and that a
valid command is still answered.  Counts per target are printed with ``-s``.
"""

from __future__ import annotations

import dataclasses
import math
import socket
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as mavlink

import mission as mission_package
from mission import load_mission
from mission.signing import SignedLink
from plant_sim import px4
from plant_sim.emulator import Emulator
from tests.fuzz_frames import FUZZ, examples, hostile_datagram, to_vehicle
from tests.interop.conftest import free_udp_ports, plant_sim_thread

from .support import GroundStation, paper

MISSION = paper()
KEY = bytes(range(200, 232))
MIN_STREAM_INTERVAL_US = 1000
"""No stream faster than 1 kHz, whatever SET_MESSAGE_INTERVAL asks (plant_sim.px4.MIN_STREAM_INTERVAL_US)."""
EXAMPLES: dict[str, int] = {}


def flying(signing_key: bytes | None = None) -> tuple[Emulator, GroundStation]:
    emulator = Emulator(MISSION, signing_key=signing_key)
    gs = GroundStation(emulator)
    if signing_key is not None:
        SignedLink(gs.mav, signing_key)
    for i in range(len(emulator.sysids)):
        gs.offboard(i, roll=0.1, thrust=0.6)
    return emulator, gs


def assert_sane(emulator: Emulator) -> None:
    f = emulator.fleet
    assert np.isfinite(f.position).all() and np.isfinite(f.velocity).all()
    for v in emulator.vehicles:
        assert v.set_point is not None and all(math.isfinite(x) for x in dataclasses.astuple(v.set_point))
        assert all(us is None or us >= MIN_STREAM_INTERVAL_US for us in v.schedule.interval_us.values())


def still_answers(emulator: Emulator, gs: GroundStation) -> None:
    gs.read(0)
    assert gs.ack(0, mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_HEARTBEAT) == mavlink.MAV_RESULT_ACCEPTED


@FUZZ
@given(datagrams=st.lists(hostile_datagram(to_vehicle()), min_size=1, max_size=5))
def test_fuzz_emulator_receive(datagrams):
    EXAMPLES["Emulator.receive"] = EXAMPLES.get("Emulator.receive", 0) + 1
    emulator, gs = flying()
    for data in datagrams:
        emulator.receive(0, data)
        emulator.advance(0.01)
    emulator.advance(0.2)
    assert_sane(emulator)
    still_answers(emulator, gs)


@FUZZ
@given(data=hostile_datagram(to_vehicle()))
def test_fuzz_px4_vehicle_receive_with_a_key_acts_on_nothing(data):
    """A signed vehicle given anything unsigned: nothing changes but the rejection counts."""
    EXAMPLES["Px4Vehicle.receive (signed)"] = EXAMPLES.get("Px4Vehicle.receive (signed)", 0) + 1
    emulator, gs = flying(KEY)
    vehicle = emulator.vehicles[0]
    before = (vehicle.armed, vehicle.mode, vehicle.set_point, vehicle.set_point_us, dict(vehicle.schedule.interval_us))
    vehicle.receive(data, emulator.time_us + 1, lambda: pytest.fail("state asked for"), lambda: 10.0)
    assert (vehicle.armed, vehicle.mode, vehicle.set_point, vehicle.set_point_us,
            dict(vehicle.schedule.interval_us)) == before
    emulator.advance(0.2)
    assert_sane(emulator)


def test_fuzz_udp_port_of_a_server_thread():
    """The same hostile datagrams at the real UDP port of a UdpVehicles server: it serves on, state finite."""
    base = free_udp_ports(4)
    cases = examples(hostile_datagram(to_vehicle()))
    with plant_sim_thread(base) as server:
        attacker = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            for data in cases:
                attacker.sendto(data or b"\x00", ("127.0.0.1", server.ports(0)[0]))
                time.sleep(0.001)
            time.sleep(0.3)
            listener = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            listener.bind(("127.0.0.1", 0))
            listener.settimeout(0.5)
            mav = mavlink.MAVLink(None, 255, 190)
            listener.sendto(mav.command_long_encode(1, 1, mavlink.MAV_CMD_REQUEST_MESSAGE, 0, 0, 0, 0, 0, 0, 0, 0)
                            .pack(mav), ("127.0.0.1", server.ports(0)[0]))
            parser = mavlink.MAVLink(None)
            acks = []
            deadline = time.monotonic() + 3.0
            while not acks and time.monotonic() < deadline:
                try:
                    msgs = parser.parse_buffer(listener.recv(4096)) or []
                except TimeoutError:
                    continue
                acks = [m for m in msgs if m.get_type() == "COMMAND_ACK"]
            listener.close()
        finally:
            attacker.close()
        f = server.emulator.fleet
        assert acks and np.isfinite(f.position).all() and np.isfinite(f.velocity).all()
        assert all(us is None or us >= MIN_STREAM_INTERVAL_US
                   for v in server.emulator.vehicles for us in v.schedule.interval_us.values())
    EXAMPLES["UdpVehicles UDP port"] = len(cases)


def test_zz_print_fuzz_counts(capsys):
    """Prints the examples run per target by this test run (the counts docs/reliability.md quotes)."""
    with capsys.disabled():
        print("\nfuzz examples:", ", ".join(f"{k}: {n}" for k, n in EXAMPLES.items()))


def _endpoint_state(emulator: Emulator) -> list:
    """Everything the emulator's receive path may change, and what the vehicles sent since the last call (a
    signed packet without its signature: each emulator's clock stamps its own)."""
    out = [repr(emulator._set_point.tolist()), emulator._set_point_us.tolist(), emulator._armed.tolist(),
           emulator._offboard.tolist(), emulator._hold.tolist(), emulator._loitering.tolist()]
    for i, v in enumerate(emulator.vehicles):
        out.append((v.armed, v.mode, repr(v.set_point), v.set_point_us, dict(v.rejected), dict(v.schedule.interval_us),
                    [p[:-mavlink.MAVLINK_SIGNATURE_BLOCK_LEN] if p[2] & mavlink.MAVLINK_IFLAG_SIGNED else p
                     for p in emulator.outgoing(i)]))
    return out


@FUZZ
@given(items=st.lists(st.tuples(st.integers(0, 3), hostile_datagram(to_vehicle())), min_size=1, max_size=12),
       steady=st.lists(st.tuples(st.integers(0, 3), st.floats(-0.5, 0.5), st.floats(0.0, 1.0)), min_size=0,
                       max_size=40),
       signed=st.booleans())
def test_fuzz_receive_all_is_receive_of_each_datagram_in_turn(items, steady, signed):
    """The fleet path (one parse and one set-point decode for all datagrams, numpy from 32 set-points on) and
    datagram by datagram: the same set-points, modes, rejections, answers and arrays, whatever the input."""
    EXAMPLES["Emulator.receive_all"] = EXAMPLES.get("Emulator.receive_all", 0) + 1
    key = KEY if signed else None
    (fleet, gs), (each, _) = flying(key), flying(key)
    sender = mavlink.MAVLink(None, srcSystem=gs.mav.srcSystem, srcComponent=gs.mav.srcComponent)
    if signed:  # a clock after both ground stations': its signatures are fresh at either emulator
        SignedLink(sender, key)
    datagrams = list(items)
    for k, (i, roll, thrust) in enumerate(steady):  # valid set-points among the hostile datagrams
        msg = sender.set_attitude_target_encode(0, i + 1, 1, 0x05, [math.cos(roll / 2), math.sin(roll / 2), 0.0, 0.0],
                                                0.0, 0.1, 0.0, thrust)
        datagrams.insert(k % (len(datagrams) + 1), (i, msg.pack(sender)))
        sender.seq = (sender.seq + 1) % 256
    assert _endpoint_state(fleet) == _endpoint_state(each)
    accepted = fleet.receive_all(datagrams)
    assert accepted == [each.receive(i, data) for i, data in datagrams]
    assert _endpoint_state(fleet) == _endpoint_state(each)
    fleet.advance(0.05)
    each.advance(0.05)
    assert _endpoint_state(fleet) == _endpoint_state(each)
    assert np.array_equal(fleet.fleet.position, each.fleet.position)


def _two_swarms():
    """Two emulators of swarm-100 (one for the fleet path, one to receive each datagram in turn) and a sender."""
    mission = load_mission(Path(mission_package.__file__).parent / "swarm-100.yaml")
    return Emulator(mission), Emulator(mission), mavlink.MAVLink(None, srcSystem=255, srcComponent=190)


def _rolled(rng, i: int) -> list[float]:
    """A set-point quaternion rolled by a random angle; every seventh one not a unit quaternion (unflyable)."""
    roll = float(rng.uniform(-0.6, 0.6))
    return [math.cos(roll / 2), math.sin(roll / 2), 0.0, 0.0] if i % 7 else [2.0, 0.0, 0.0, 0.0]


def test_receive_all_of_a_fleets_worth_of_set_points_and_damage_is_receive_of_each():
    """100 vehicles, a set-point each (some damaged, unflyable, without pitch rate, addressed elsewhere), among
    commands: the numpy decode of the fleet path and the one-by-one path agree on every vehicle's set-point."""
    fleet, each, sender = _two_swarms()
    rng = np.random.default_rng(3)
    datagrams = []
    for i, sysid in enumerate(fleet.sysids):
        q = _rolled(rng, i)
        target = sysid if i % 11 else 0
        mask = [0x05, 0x07, 0x80, 0x05, 0x00][i % 5]
        packet = bytearray(sender.set_attitude_target_encode(i, target, 1, mask, q, 0.0, float(rng.normal()), 0.0,
                                                             float(rng.uniform(-0.2, 1.2))).pack(sender))
        sender.seq = (sender.seq + 1) % 256
        if i % 13 == 5:
            packet[-1] ^= 0x40  # a bad CRC
        datagrams.append((i, bytes(packet)))
        if i % 9 == 0:
            datagrams.append((i, sender.command_long_encode(sysid, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0,
                                                            0, 0, 0, 0).pack(sender)))
    accepted = fleet.receive_all(datagrams)
    assert accepted == [each.receive(i, data) for i, data in datagrams]
    assert _endpoint_state(fleet) == _endpoint_state(each)
    decoded = [v.set_point for v in fleet.vehicles]
    assert sum(sp is not None for sp in decoded) > 50 and any(v.rejected for v in fleet.vehicles)


def test_receive_all_of_a_set_point_each_stores_the_flyable_ones_at_once(monkeypatch):
    """The usual tick, one clean SET_ATTITUDE_TARGET per vehicle (some unflyable, some without pitch rate, some
    addressed elsewhere or rates only): the flyable ones are stored for all at once, and every vehicle's
    set-point, rejections and the emulator's arrays are those of receiving each datagram in turn."""
    fleet, each, sender = _two_swarms()
    fleet.fleet.velocity[:] = each.fleet.velocity[:] = np.random.default_rng(4).normal(20.0, 3.0, (100, 3))
    rng = np.random.default_rng(5)
    datagrams = []
    for i, sysid in enumerate(fleet.sysids):
        q = _rolled(rng, i)
        rate = float(rng.normal()) if i % 17 else 2000.0  # beyond MAX_BODY_PITCH_RATE_RADPS
        datagrams.append((i, sender.set_attitude_target_encode(i, sysid if i % 11 else 0, 1, [0x05, 0x07, 0x80, 0x05][i % 4],
                                                               q, 0.0, rate, 0.0, float(rng.uniform(-0.2, 1.2)))
                          .pack(sender)))
        sender.seq = (sender.seq + 1) % 256
    stored = []
    store = px4._store_set_points
    monkeypatch.setattr(px4, "_store_set_points", lambda *a: stored.append(1) or store(*a))
    accepted = fleet.receive_all(datagrams)
    assert stored == [1]
    assert accepted == [each.receive(i, data) for i, data in datagrams]
    assert _endpoint_state(fleet) == _endpoint_state(each)
    assert 40 < sum(v.set_point is not None for v in fleet.vehicles) < 100 and any(v.rejected for v in fleet.vehicles)
