"""The emulator in real time over UDP, laid out like PX4 SITL.

Vehicle i has a UDP socket of its own, bound to an ephemeral port on
127.0.0.1.  It sends to 127.0.0.1:(base_port + i) and, once a valid packet
arrives, answers whoever sent the last one (garbage, and with a signing key
any packet without a good signature, never moves the link); so a client listening on
``udpin:0.0.0.0:14540`` finds vehicle 1 with no further setup.  An optional
second link per vehicle (``udpout:HOST:PORT``, e.g. QGroundControl on 14550)
gets the same telemetry and may command the vehicle too.

One loop serves every vehicle: ``select`` on all sockets until the next
telemetry due time (or at most a tick, about 4 ms).  On every wake the
emulator integrates to each datagram's kernel arrival time (SO_TIMESTAMPNS)
before taking it, so that a set-point holds from the moment it arrived, then
to the wall clock, stopping at each due time so that samples are taken on
time; then it sends what it emitted.
"""

from __future__ import annotations

import logging
import math
import select
import socket
import struct
import threading
import time
from dataclasses import dataclass, field

from .emulator import Emulator

log = logging.getLogger(__name__)

HOST = "127.0.0.1"
TICK_S = 0.004
MAX_DATAGRAM = 65535
DATAGRAM_BYTES = 1200
"""Most bytes of MAVLink packets sent in one datagram, well below a path MTU (1500 on Ethernet)."""
MAX_DATAGRAMS_PER_DRAIN = 1000
SO_TIMESTAMPNS = getattr(socket, "SO_TIMESTAMPNS", None)
ANCILLARY_SPACE = socket.CMSG_SPACE(16) if SO_TIMESTAMPNS is not None else 0


def parse_udpout(url: str) -> tuple[str, int]:
    """``udpout:HOST:PORT`` -> (HOST, PORT); ValueError with the reason otherwise."""
    scheme, _, rest = url.partition(":")
    host, _, port = rest.rpartition(":")
    if scheme != "udpout" or not host or not port:
        raise ValueError(f"{url!r} is not udpout:HOST:PORT")
    if not port.isdigit() or not 1 <= int(port) <= 65535:
        raise ValueError(f"{url!r}: the port must be a number in 1..65535")
    return host, int(port)


def resolve_udpout(url: str) -> tuple[str, int]:
    """:func:`parse_udpout` with the host resolved once to an IPv4 address, so that no send waits on a lookup;
    ValueError naming a host that does not resolve."""
    host, port = parse_udpout(url)
    try:
        return socket.getaddrinfo(host, port, socket.AF_INET, socket.SOCK_DGRAM)[0][4][0], port
    except (socket.gaierror, UnicodeError) as exc:
        raise ValueError(f"{url!r}: cannot resolve the host {host!r} "
                         f"({getattr(exc, 'strerror', None) or exc})") from None


@dataclass
class Link:
    """One UDP socket of one vehicle: it sends to its peer, or to its default address until a peer speaks."""

    vehicle: int
    sock: socket.socket
    default: tuple[str, int]
    peer: tuple[str, int] | None = field(default=None)

    def send(self, packets: list[bytes]) -> None:
        """The packets in as few datagrams as fit DATAGRAM_BYTES (MAVLink over UDP allows several a
        datagram): a wake's position and DIST cost the ground station one read, not two."""
        target = self.peer or self.default
        for datagram in _batches(packets):
            try:
                self.sock.sendto(datagram, target)
            except OSError:  # e.g. ECONNREFUSED when nobody listens yet: UDP carries on
                pass

    def drain(self) -> list[tuple[float | None, bytes, tuple]]:
        """Every datagram waiting on the socket, with its arrival time (``time.monotonic`` s, None if the
        kernel gave no timestamp) and its sender."""
        out = []
        to_monotonic = time.monotonic() - time.time()
        for _ in range(MAX_DATAGRAMS_PER_DRAIN):
            try:
                data, ancillary, _, addr = self.sock.recvmsg(MAX_DATAGRAM, ANCILLARY_SPACE)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:  # an ICMP error from an earlier send: not a datagram
                continue
            out.append((_arrival(ancillary, to_monotonic), data, addr))
        return out


def _batches(packets: list[bytes]) -> list[bytes]:
    """Whole packets joined, in order, into datagrams of at most DATAGRAM_BYTES (a longer packet alone)."""
    out, batch, size = [], [], 0
    for packet in packets:
        if batch and size + len(packet) > DATAGRAM_BYTES:
            out.append(b"".join(batch))
            batch, size = [], 0
        batch.append(packet)
        size += len(packet)
    if batch:
        out.append(b"".join(batch))
    return out


def _arrival(ancillary, to_monotonic: float) -> float | None:
    """The kernel's receive timestamp (SO_TIMESTAMPNS, wall clock) on the monotonic clock."""
    for level, kind, data in ancillary:
        if level == socket.SOL_SOCKET and kind == SO_TIMESTAMPNS and len(data) >= 16:
            sec, nsec = struct.unpack("qq", data[:16])
            return sec + nsec * 1e-9 + to_monotonic
    return None


class UdpVehicles:
    """Serve an :class:`Emulator`'s vehicles over UDP in real time.

    Parameters
    ----------
    emulator : Emulator
    base_port : int
        Vehicle i sends to 127.0.0.1:(base_port + i) until someone talks to it.
    gcs_url : str, optional
        ``udpout:HOST:PORT``: a second link per vehicle, to that address.
    tick_s : float
        Longest integration step between wakes, s.

    Use it as a context manager, or call :meth:`open` and :meth:`close`;
    :meth:`serve` runs until ``stop_event`` is set or ``duration`` passes,
    so that a test can run it in a thread.
    """

    def __init__(self, emulator: Emulator, base_port: int = 14540, gcs_url: str | None = None,
                 tick_s: float = TICK_S):
        if not 1 <= base_port <= 65535 - (len(emulator.sysids) - 1):
            raise ValueError(f"base port {base_port} leaves no room for {len(emulator.sysids)} vehicles below 65536")
        self.emulator = emulator
        self.base_port = base_port
        self.gcs = resolve_udpout(gcs_url) if gcs_url else None
        self.tick_s = tick_s
        self.links: list[Link] = []
        self._links_of: list[list[Link]] = []
        """Per vehicle, its links (primary first)."""

    def __enter__(self) -> UdpVehicles:
        self.open()
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def open(self) -> None:
        """Bind one socket per vehicle and link; OSError (closed again) if one cannot be opened."""
        try:
            for i in range(len(self.emulator.sysids)):
                self._links_of.append([Link(i, _socket(), (HOST, self.base_port + i))])
                if self.gcs:
                    self._links_of[i].append(Link(i, _socket(), self.gcs))
                self.links.extend(self._links_of[i])
        except OSError:
            self.close()
            raise

    def close(self) -> None:
        for link in self.links:
            link.sock.close()
        self.links, self._links_of = [], []

    def ports(self, vehicle: int) -> list[int]:
        """Local ports of vehicle ``vehicle``'s sockets (its primary link first)."""
        return [link.sock.getsockname()[1] for link in self._links_of[vehicle]]

    def serve(self, stop_event: threading.Event | None = None, duration: float | None = None) -> float:
        """Run in real time until ``stop_event`` is set or ``duration`` seconds pass; returns the time run, s.

        The loop wakes for each datagram, each telemetry due time and at
        least every ``tick_s``.  On every wake the emulator integrates up to
        each datagram's kernel arrival time before it takes the datagram, so a
        set-point holds from the moment it arrived however late this process
        wakes, and then catches up with the wall clock; telemetry is sampled
        exactly at its due times on the way.
        """
        stop_event = stop_event or threading.Event()
        start = time.monotonic()
        end = start + duration if duration is not None else float("inf")
        self._catch_up(start)
        by_socket = {link.sock: link for link in self.links}
        while not stop_event.is_set():
            now = time.monotonic()
            if now >= end:
                break
            due = self.emulator.next_due_us()
            wake = min(now + self.tick_s, end, start + due * 1e-6 if due is not None else end)
            readable, _, _ = select.select(list(by_socket), [], [], max(0.0, wake - now))
            arrivals = [(t, by_socket[sock], data, addr) for sock in readable
                        for t, data, addr in by_socket[sock].drain()]
            arrivals.sort(key=lambda a: math.inf if a[0] is None else a[0])
            for t, link, data, addr in arrivals:  # a set-point holds from its arrival, not from our wake
                if t is not None:
                    self.emulator.advance_until(round((t - start) * 1e6))
                if self.emulator.receive(link.vehicle, data):  # garbage or a forgery must not take the link
                    link.peer = addr
            self._catch_up(start)
        return time.monotonic() - start

    def _catch_up(self, start: float) -> None:
        """Advance the emulator to the wall clock and send what it emitted."""
        self.emulator.advance_until(round((time.monotonic() - start) * 1e6))
        self._send()

    def _send(self) -> None:
        for i, links in enumerate(self._links_of):
            packets = self.emulator.outgoing(i)
            if packets:
                for link in links:
                    link.send(packets)


def _socket() -> socket.socket:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        sock.bind((HOST, 0))
        sock.setblocking(False)
        if SO_TIMESTAMPNS is not None:  # Linux: the kernel stamps each datagram's arrival
            sock.setsockopt(socket.SOL_SOCKET, SO_TIMESTAMPNS, 1)
    except OSError:
        sock.close()
        raise
    return sock
