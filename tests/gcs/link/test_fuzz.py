"""Fuzzing the ground station's receive path: hostile bytes never crash Link.poll or poison a state.

The rule (gcs.link.vehicles): a non-finite position, velocity or DIST sample
is refused and counted (``rejected_packets["non_finite"]``) and the previous
state stands, so every vehicle's position and velocity are either finite or
still the initial all-NaN of "not heard yet".
"""

from __future__ import annotations

import socket
import time

import numpy as np
from hypothesis import given
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as mavlink

from gcs.link.network import PipeConnection, UrlConnection
from gcs.link.vehicles import Link
from tests.fuzz_frames import FUZZ, examples, hostile_datagram, to_ground_station
from tests.ports import free_port

KEY = bytes(range(90, 122))
VEHICLES = [(s, f"UAV{s}") for s in (1, 2, 3, 4)]
EXAMPLES: dict[str, int] = {}


def piped(inbox: list[bytes], signing_key: bytes | None = None) -> Link:
    def read():
        out = list(inbox)
        inbox.clear()
        return out
    pipe = PipeConnection("pipe:fuzz", lambda data: None, read)
    if signing_key is not None:
        pipe.sign(signing_key)
    return Link([pipe], VEHICLES, clock=lambda: 0.0, sleep=lambda s: None)


def known_position(sysid: int = 1) -> bytes:
    """A valid state for vehicle ``sysid``, so that the fuzz also meets a vehicle already heard."""
    return mavlink.MAVLink_local_position_ned_message(20, 1.0, 2.0, -3.0, 0.5, 0.0, 0.0).pack(
        mavlink.MAVLink(None, sysid, 1))


def assert_sane(link: Link) -> None:
    for v in link.vehicles.values():
        for vector in (v.position, v.velocity):
            assert np.isfinite(vector).all() or np.isnan(vector).all(), (v.name, vector)
        assert v.disturbance is None or np.isfinite(v.disturbance).all()
        assert all(np.isfinite(d).all() for _, d in v.truth.values())


def finite_states_of_vehicle_1(datagrams: list[bytes]) -> list[tuple[np.ndarray, np.ndarray]]:
    """(position, velocity) in ENU of every LOCAL_POSITION_NED of system 1 with six finite fields in the
    datagrams, decoded by pymavlink alone (a superset of what the link may take: it also drops stale ones)."""
    parser, states = mavlink.MAVLink(None), []
    parser.robust_parsing = True
    for data in datagrams:
        for msg in parser.parse_buffer(data) or []:
            if msg.get_type() == "LOCAL_POSITION_NED" and msg.get_srcSystem() == 1:
                ned = (msg.x, msg.y, msg.z, msg.vx, msg.vy, msg.vz)
                if all(map(np.isfinite, ned)):
                    states.append((np.array([msg.y, msg.x, -msg.z]), np.array([msg.vy, msg.vx, -msg.vz])))
    return states


@FUZZ
@given(datagrams=st.lists(hostile_datagram(to_ground_station()), min_size=1, max_size=5))
def test_fuzz_link_poll_over_a_pipe(datagrams):
    EXAMPLES["Link.poll (pipe)"] = EXAMPLES.get("Link.poll (pipe)", 0) + 1
    inbox = [known_position()]
    link = piped(inbox)
    link.poll()
    heard, heard_velocity = link.vehicles[1].position.copy(), link.vehicles[1].velocity.copy()
    inbox.extend(datagrams)
    link.service()
    assert_sane(link)
    v = link.vehicles[1]
    assert np.isfinite(v.position).all()  # once known, a state never goes back to unknown
    # the previous state stands unless a finite state of vehicle 1 came in: the state is that of one frame
    states = [(heard, heard_velocity)] + finite_states_of_vehicle_1(datagrams)
    assert any(np.array_equal(v.position, p) and np.array_equal(v.velocity, u) for p, u in states), (
        v.position, v.velocity, states)


@FUZZ
@given(data=hostile_datagram(to_ground_station()))
def test_fuzz_signed_link_acts_on_nothing_unsigned(data):
    EXAMPLES["Link.poll (pipe, signed)"] = EXAMPLES.get("Link.poll (pipe, signed)", 0) + 1
    link = piped([data], KEY)
    link.poll()
    for v in link.vehicles.values():
        assert v.heartbeat_at is None and np.isnan(v.position).all() and v.acks == {} and v.messages == []


def test_non_finite_telemetry_is_refused_counted_and_the_previous_state_stands():
    inbox = [known_position()]
    link = piped(inbox)
    link.poll()
    vehicle = mavlink.MAVLink(None, 1, 1)
    inbox += [mavlink.MAVLink_local_position_ned_message(40, np.nan, 0, 0, 0, 0, 0).pack(vehicle),
              mavlink.MAVLink_local_position_ned_message(60, 0, 0, 0, 0, np.inf, 0).pack(vehicle),
              mavlink.MAVLink_debug_vect_message(b"DIST", 20_000, 0, -np.inf, 0).pack(vehicle)]
    link.poll()
    v = link.vehicles[1]
    np.testing.assert_allclose(v.position, [2.0, 1.0, 3.0])  # ENU of NED (1, 2, -3)
    np.testing.assert_allclose(v.velocity, [0.0, 0.5, 0.0])
    assert v.state_boot_ms == 20 and v.disturbance is None
    assert link.rejected_packets() == {"non_finite": 3}


def test_fuzz_url_connection_over_udp():
    """The same hostile datagrams at a real udpin connection, read by Link.poll."""
    cases = examples(hostile_datagram(to_ground_station()))
    port = free_port()
    conn = UrlConnection(f"udpin:127.0.0.1:{port}")
    link = Link([conn], VEHICLES)
    sender = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        for data in [known_position(), *cases]:
            sender.sendto(data or b"\x00", ("127.0.0.1", port))
            link.poll()
        deadline = time.monotonic() + 2.0
        while time.monotonic() < deadline:
            link.poll()
            time.sleep(0.01)
        assert_sane(link)
        assert np.isfinite(link.vehicles[1].position).all()
    finally:
        sender.close()
        link.close()
    EXAMPLES["Link.poll (UrlConnection udpin)"] = len(cases)


def test_zz_print_fuzz_counts(capsys):
    """Prints the examples run per target by this test run (the counts docs/reliability.md quotes)."""
    with capsys.disabled():
        print("\nfuzz examples:", ", ".join(f"{k}: {n}" for k, n in EXAMPLES.items()))
