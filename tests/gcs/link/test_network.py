"""Every kind of URL the link opens, against a minimal vehicle on 127.0.0.1 or a pseudo-terminal."""

import os
import socket
import time

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink

from gcs.link.errors import LinkError
from gcs.link.network import UrlConnection
from gcs.link.vehicles import Link
from tests.ports import free_port


def _heartbeat(mav: mavlink.MAVLink) -> bytes:
    return mav.heartbeat_encode(mavlink.MAV_TYPE_FIXED_WING, mavlink.MAV_AUTOPILOT_PX4,
                                mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 4 << 16 | 3 << 24, 3).pack(mav)


def _hears_the_vehicle(link: Link, vehicle_sends, timeout=5.0) -> bool:
    """Service the link while the vehicle sends heartbeats; True once the link has heard sysid 1 in HOLD."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        vehicle_sends()
        link.service()
        if link.vehicles[1].heartbeat_at is not None:
            return link.vehicles[1].mode == "HOLD"
        time.sleep(0.02)
    return False


@pytest.mark.parametrize("ours, theirs", [("udpout:127.0.0.1:{port}", "udpin:127.0.0.1:{port}"),
                                          ("tcp:127.0.0.1:{port}", "tcpin:127.0.0.1:{port}")])
def test_udpout_and_tcp_reach_a_vehicle_and_it_hears_us(ours, theirs):
    port = free_port(socket.SOCK_STREAM if ours.startswith("tcp") else socket.SOCK_DGRAM)
    vehicle = mavutil.mavlink_connection(theirs.format(port=port), source_system=1, source_component=1)
    link = None
    try:
        link = Link([UrlConnection(ours.format(port=port))], [(1, "UAV1")])
        got = []

        def vehicle_sends():
            m = vehicle.recv_match(blocking=False)
            if m is not None and m.get_type() == "HEARTBEAT":
                got.append(m)
            if got:  # a udpin/tcpin peer answers once it has heard us
                vehicle.mav.heartbeat_send(mavlink.MAV_TYPE_FIXED_WING, mavlink.MAV_AUTOPILOT_PX4,
                                           mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 4 << 16 | 3 << 24, 3)
        assert _hears_the_vehicle(link, vehicle_sends)
        assert got[0].type == mavlink.MAV_TYPE_GCS and got[0].get_srcSystem() == 255
    finally:
        if link is not None:
            link.close()
        vehicle.close()


def test_serial_reaches_a_vehicle_on_a_pseudo_terminal():
    master, slave = os.openpty()
    try:
        link = Link([UrlConnection(f"serial:{os.ttyname(slave)}:57600")], [(1, "UAV1")])
        mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
        try:
            assert _hears_the_vehicle(link, lambda: os.write(master, _heartbeat(mav)))
            link.service()
            time.sleep(0.05)
            sent = mavlink.MAVLink(None).parse_buffer(os.read(master, 4096)) or []
            assert any(m.get_type() == "HEARTBEAT" and m.type == mavlink.MAV_TYPE_GCS for m in sent)
        finally:
            link.close()
    finally:
        os.close(master)
        os.close(slave)


@pytest.mark.parametrize("url, fragment", [
    ("http://example.org", "expected one of udpin:"),
    ("serial:/dev/no-such-device-here:57600", "cannot open serial:/dev/no-such-device-here:57600"),
    ("udpin:256.1.1.1:14540", "cannot open udpin:256.1.1.1:14540"),
])
def test_a_bad_url_is_one_clear_error(url, fragment):
    with pytest.raises(LinkError, match=fragment.replace(".", r"\.")):
        UrlConnection(url)


class _Counting(UrlConnection):
    """A udpin connection that counts its reads of the socket."""

    def __init__(self, url):
        super().__init__(url)
        self.reads = 0

    def read_chunks(self):
        self.reads += 1
        return super().read_chunks()


class _Due:
    """A fault model stand-in with packets possibly due: the connection must be read to release them."""

    active = True

    def push(self, sysid, direction, item):
        pass

    def due(self, now=None):
        return []


def test_poll_reads_only_the_connections_with_a_datagram_waiting():
    ports = [free_port() for _ in range(3)]
    conns = [_Counting(f"udpin:127.0.0.1:{p}") for p in ports]
    link = Link(conns, [(1, "UAV1"), (2, "UAV2")])
    try:
        link.poll()
        assert [c.reads for c in conns] == [0, 0, 0]  # nothing waiting: not one read
        vehicle = mavlink.MAVLink(None, srcSystem=2, srcComponent=1)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as tx:
            tx.sendto(_heartbeat(vehicle), ("127.0.0.1", ports[1]))
            end = time.monotonic() + 5.0
            while link.vehicles[2].heartbeat_at is None and time.monotonic() < end:
                link.poll()
                time.sleep(0.001)
        assert link.vehicles[2].mode == "HOLD" and link.vehicles[1].heartbeat_at is None
        assert conns[0].reads == 0 and conns[2].reads == 0 and conns[1].reads >= 1
        conns[2].faults = _Due()  # delayed packets may be due without a datagram: read it anyway
        before = [c.reads for c in conns]
        link.poll()
        assert [c.reads - b for c, b in zip(conns, before)] == [0, 0, 1]
    finally:
        link.close()


def test_real_time_ground_station_runs_blas_on_one_thread():
    import threadpoolctl

    from gcs.link.transport import single_threaded_blas
    single_threaded_blas()
    blas = [pool for pool in threadpoolctl.threadpool_info() if pool["user_api"] == "blas"]
    assert blas and all(pool["num_threads"] == 1 for pool in blas)
