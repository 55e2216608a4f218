"""The vectorised emulator sends, byte for byte, what the per-vehicle scalar one sent (commit 6ea1640).

The scripted traffic (tests/plant_sim/telemetry_script.py) covers OFFBOARD
flight, the offboard-loss failsafe with its STATUSTEXT, a disarmed frozen
vehicle, a stream interval that does not divide the step and irregular steps.
"""

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

import mavwire
from mission import load_mission
from plant_sim.emulator import Emulator
from plant_sim.telemetry import STREAM_CLASSES

from .support import MISSIONS, cruise_ideal, paper
from .telemetry_script import DATA, read, record


def describe(packet: bytes) -> str:
    (msg,) = mavlink.MAVLink(None).parse_buffer(packet)
    return f"{msg} seq {msg.get_seq()}"


@pytest.mark.parametrize("name, load", [("paper", paper), ("cruise", cruise_ideal)])  # the scalar one: ideal only
def test_telemetry_bytes_are_those_of_the_scalar_emulator(name, load):
    expected = read(DATA / f"telemetry_{name}.bin")
    got = record(load())
    for k, (new, old) in enumerate(zip(got, expected)):
        assert new == old, f"packet {k}: vehicle {new[0]} sent {describe(new[1])}, before {describe(old[1])}"
    assert len(got) == len(expected)


@pytest.mark.parametrize("name", ["paper", "swarm-100"])
def test_fleet_wide_streams_are_the_per_vehicle_encoders_bytes(name):
    """LOCAL_POSITION_NED and DEBUG_VECT packed from the fleet's arrays, by plain floats for a few vehicles and
    in numpy from NUMPY_ROWS on, are what each vehicle's own encoder packs for its state."""
    mission = load_mission(MISSIONS / f"{name}.yaml")
    vehicles = len(mission.vehicles)
    assert (vehicles < mavwire.NUMPY_ROWS) == (name == "paper")
    emulator = Emulator(mission)
    emulator.fleet.advance(0.37, 0.01)  # off the initial grid: every coordinate and the disturbance non-trivial
    emulator.advance(0.0)  # everything is due at t = 0
    states = emulator._states()
    checked = 0
    for i, vehicle in enumerate(emulator.vehicles):
        for packet in emulator.outgoing(i):
            (msg,) = mavlink.MAVLink(None).parse_buffer(packet)
            stream = msg.get_type()
            if stream not in ("LOCAL_POSITION_NED", "DEBUG_VECT"):
                continue
            mav = mavlink.MAVLink(None, vehicle.sysid, msg.get_srcComponent())
            mav.seq = msg.get_seq()
            assert packet == STREAM_CLASSES[stream](*vehicle.encoder.fields(stream, states[i])).pack(mav), (i, stream)
            checked += 1
    assert checked == 2 * vehicles


@pytest.mark.parametrize("name", ["swarm-100"])
def test_streams_built_for_the_fleet_at_once_are_each_vehicles_encoders_bytes(monkeypatch, name):
    """GLOBAL_POSITION_INT, ATTITUDE, ATTITUDE_QUATERNION and VFR_HUD built in numpy for many vehicles
    (FleetEncoder) are, packet for packet, what each vehicle's own encoder sends: the attitude rates over
    several samples (turning, streams at intervals of their own, some sent one by one at the instant the fleet's
    rates were taken) and integer fields clamped off the map included."""
    mission = load_mission(MISSIONS / f"{name}.yaml")
    together, each = Emulator(mission), Emulator(mission)
    built = []
    fleet_emit = Emulator._emit_fleet
    monkeypatch.setattr(Emulator, "_emit_fleet",
                        lambda self, name, rows, encoder: built.append(name) or fleet_emit(self, name, rows, encoder))
    n = len(together.vehicles)
    bank = np.linspace(-0.6, 0.6, n)
    for e in (together, each):
        for i in range(70):  # ATTITUDE at 20 Hz for most, so that the ATTITUDE_QUATERNIONs of a few come (one by
            e.schedule.rows[i].set_interval("ATTITUDE", 50_000, 0)  # one) at the instant the fleet's rates were taken
            if i % 6 == 0:
                e.schedule.rows[i].set_interval("ATTITUDE_QUATERNION", 50_000, 0)
        e.fleet.set_command(np.full(n, 5.0), e.fleet.mass * e.fleet.g * 1.1, bank)
    got = {id(together): [], id(each): []}
    numpy_rows = mavwire.NUMPY_ROWS
    for step in range(12):
        for e in (together, each):
            e.fleet.advance(0.05, 0.01)  # the plant moves (its vehicles are disarmed, so the emulator would not)
            e.fleet.position[::7, 2] += 1e9 * (step == 5)  # off the map once: clamped integer fields
            if e is each:
                monkeypatch.setattr(mavwire, "NUMPY_ROWS", 10 ** 6)
            e.advance(0.05)
            monkeypatch.setattr(mavwire, "NUMPY_ROWS", numpy_rows)
            for i in range(n):
                got[id(e)].extend((i, p) for p in e.outgoing(i))
    assert {"GLOBAL_POSITION_INT", "ATTITUDE", "ATTITUDE_QUATERNION", "VFR_HUD"} <= set(built)
    fleet, alone = got[id(together)], got[id(each)]
    assert len(fleet) == len(alone)
    for k, (new, old) in enumerate(zip(fleet, alone)):
        assert new == old, f"packet {k}: vehicle {new[0]} sent {describe(new[1])}, alone {describe(old[1])}"
