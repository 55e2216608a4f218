"""The vectorised emulator sends, byte for byte, what the per-vehicle scalar one sent (commit 6ea1640).

The scripted traffic (tests/plant_sim/telemetry_script.py) covers OFFBOARD
flight, the offboard-loss failsafe with its STATUSTEXT, a disarmed frozen
vehicle, a stream interval that does not divide the step and irregular steps.
"""

import pytest
from pymavlink.dialects.v20 import common as mavlink

from .support import cruise, paper
from .telemetry_script import DATA, read, record


def describe(packet: bytes) -> str:
    (msg,) = mavlink.MAVLink(None).parse_buffer(packet)
    return f"{msg} seq {msg.get_seq()}"


@pytest.mark.parametrize("name, load", [("paper", paper), ("cruise", cruise)])
def test_telemetry_bytes_are_those_of_the_scalar_emulator(name, load):
    expected = read(DATA / f"telemetry_{name}.bin")
    got = record(load())
    for k, (new, old) in enumerate(zip(got, expected)):
        assert new == old, f"packet {k}: vehicle {new[0]} sent {describe(new[1])}, before {describe(old[1])}"
    assert len(got) == len(expected)
