"""Tests of plant_sim.udp: the SITL-like port layout, answering the last sender, the second (GCS) link."""

from __future__ import annotations

import socket
import threading
import time

import pytest
from pymavlink.dialects.v20 import common as mavlink

from plant_sim.emulator import Emulator
from plant_sim.udp import UdpVehicles, parse_udpout

from .support import paper


@pytest.fixture
def listener():
    """A UDP socket on an ephemeral port of 127.0.0.1, as a ground station listening with udpin."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(0.2)
    try:
        yield sock
    finally:
        sock.close()


@pytest.fixture
def serve():
    """``serve(base_port, gcs_url=None)`` runs UdpVehicles for the paper mission in a thread until the test ends."""
    running = []

    def start(base_port, gcs_url=None):
        server = UdpVehicles(Emulator(paper()), base_port, gcs_url)
        server.open()
        stop = threading.Event()
        thread = threading.Thread(target=server.serve, args=(stop, 20.0), daemon=True)
        thread.start()
        running.append((server, stop, thread))
        return server

    try:
        yield start
    finally:
        for server, stop, thread in running:
            stop.set()
            thread.join(timeout=5)
            server.close()


def messages(sock, seconds: float) -> list:
    """Every MAVLink message arriving on ``sock`` within ``seconds``, with the sender's address."""
    parser = mavlink.MAVLink(file=None)
    out = []
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        try:
            data, addr = sock.recvfrom(65535)
        except TimeoutError:
            continue
        out += [(m, addr) for m in parser.parse_buffer(data) or []]
    return out


def test_parse_udpout():
    assert parse_udpout("udpout:127.0.0.1:14550") == ("127.0.0.1", 14550)
    for bad in ("udpin:127.0.0.1:14550", "udpout:127.0.0.1", "udpout::5", "udpout:h:0", "udpout:h:port"):
        with pytest.raises(ValueError, match="udpout"):
            parse_udpout(bad)


def test_base_port_must_leave_room_for_every_vehicle():
    with pytest.raises(ValueError, match="base port 65534"):
        UdpVehicles(Emulator(paper()), 65534)


def test_vehicle_sends_to_base_port_plus_index_and_answers_the_last_sender(serve, listener):
    port = listener.getsockname()[1]
    server = serve(port - 1)  # vehicle 2 sends to base + 1
    got = messages(listener, 1.2)
    assert {m.get_srcSystem() for m, _ in got} == {2}
    kinds = {m.get_type() for m, _ in got}
    assert {"HEARTBEAT", "GLOBAL_POSITION_INT", "ATTITUDE", "LOCAL_POSITION_NED"} <= kinds
    vehicle_addr = got[0][1]
    assert vehicle_addr == ("127.0.0.1", server.ports(1)[0])
    gcs = mavlink.MAVLink(file=None, srcSystem=255, srcComponent=190)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as other:
        other.bind(("127.0.0.1", 0))
        other.settimeout(0.2)
        other.sendto(gcs.command_long_encode(2, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0).pack(gcs), vehicle_addr)
        acks = [m for m, _ in messages(other, 0.5) if m.get_type() == "COMMAND_ACK"]
        assert [(a.command, a.result) for a in acks] == [(400, mavlink.MAV_RESULT_ACCEPTED)]
    assert server.emulator.armed(1)


def test_second_link_gets_telemetry_and_may_command(serve, listener):
    port = listener.getsockname()[1]
    server = serve(port + 100, gcs_url=f"udpout:127.0.0.1:{port}")
    got = messages(listener, 1.2)
    assert {m.get_srcSystem() for m, _ in got} == {1, 2, 3, 4}
    addr = next(a for m, a in got if m.get_srcSystem() == 3)
    assert addr[1] == server.ports(2)[1]
    gcs = mavlink.MAVLink(file=None, srcSystem=255, srcComponent=190)
    listener.sendto(gcs.command_long_encode(3, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0).pack(gcs), addr)
    acks = [m for m, _ in messages(listener, 0.5) if m.get_type() == "COMMAND_ACK"]
    assert len(acks) == 1 and acks[0].get_srcSystem() == 3
    assert server.emulator.armed(2)


def test_serve_runs_in_real_time(listener):
    with UdpVehicles(Emulator(paper()), listener.getsockname()[1]) as server:
        ran = server.serve(duration=0.5)
    assert ran == pytest.approx(0.5, abs=0.1)
    assert server.emulator.time_us == pytest.approx(500_000, abs=20_000)
    assert server.links == []


def test_packets_share_datagrams_whole_and_in_order_up_to_the_size_bound():
    from plant_sim.udp import DATAGRAM_BYTES, _batches
    small = [bytes([i]) * 100 for i in range(30)]
    datagrams = _batches(small)
    assert b"".join(datagrams) == b"".join(small)
    assert all(len(d) <= DATAGRAM_BYTES for d in datagrams)
    assert [len(d) for d in datagrams] == [1200, 1200, 600]
    big = b"x" * (DATAGRAM_BYTES + 1)  # never split: a packet that does not fit goes alone
    assert _batches([b"a", big, b"b"]) == [b"a", big, b"b"]
    assert _batches([]) == []
