"""Connections of the ground station: pymavlink URLs, in-memory byte pipes, and the tlog.

A :class:`Connection` sends and receives pymavlink messages and copies every
packet, in both directions, into a shared :class:`Tlog`.  Several vehicles
may share one connection (a radio, a router), or each have their own; the
:class:`~gcs.link.vehicles.Link` routes by system id.
"""

from __future__ import annotations

import contextlib
import io
import struct
import time
from collections import Counter
from collections.abc import Callable, Iterable
from pathlib import Path

from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink

import mavwire
from mission.signing import SignedLink, count_refused

from ..results.output import FlushPolicy
from .enums import GCS_COMPONENT_ID, GCS_SYSTEM_ID
from .errors import LinkError
from .faults import DOWNLINK, UPLINK, LinkFaultModel
from .urls import check_url

MAX_MESSAGES_PER_POLL = 10_000
"""Bound on the reads one receive() makes on one connection."""
READ_BYTES = 65_535
"""Most bytes one read takes: a whole datagram (UDP), or what a stream (TCP, serial) holds."""


class Tlog:
    """A telemetry log in the standard format: per packet an 8-byte big-endian
    microsecond Unix timestamp, then the raw MAVLink packet.  pymavlink's
    ``mavlogdump.py`` and MAVProxy read it.

    What is written leaves the process's buffer at least once per
    ``flush_policy`` interval of wall time (checked on every packet, and
    the ground station sends a heartbeat every second), so a killed run's
    log parses up to its last whole packet and lacks at most that interval.

    Parameters
    ----------
    clock : callable, optional
        Seconds to stamp with; the wall clock by default.  A lockstep run
        stamps its simulated time from the start of the run.
    flush_policy : FlushPolicy, optional
        When to flush; every :data:`gcs.results.output.FLUSH_INTERVAL_S` of wall time by default.
    """

    def __init__(self, path: Path, clock: Callable[[], float] | None = None,
                 flush_policy: FlushPolicy | None = None):
        self.path = Path(path)
        self._fh = open(self.path, "wb")
        self._clock = clock or time.time
        self._flush_due = (flush_policy or FlushPolicy()).due
        self.packets = 0

    def write(self, packet: bytes) -> None:
        self._fh.write(struct.pack(">Q", int(self._clock() * 1e6)) + packet)
        self.packets += 1
        if self._flush_due():
            self._fh.flush()

    def close(self) -> None:
        if not self._fh.closed:
            self._fh.close()


class Connection:
    """One MAVLink connection; subclasses say how bytes move."""

    def __init__(self, name: str, mav: mavlink.MAVLink, tlog: Tlog | None):
        self.name = name
        self.mav = mav
        mav.robust_parsing = True  # bad CRCs become BAD_DATA messages (counted), not exceptions
        self._parser = mavwire.Parser(mav)  # mav.parse_buffer, with whole valid frames decoded faster
        self.tlog = tlog
        self.write_many: Callable[[list[tuple[object, bytes]]], None] | None = None
        """Where several connections' packets may go in one call (with :attr:`key`); None: one write each."""
        self.key: object = None
        self.read_many: Callable[[list[object]], list[list[bytes]]] | None = None
        """Where several connections' waiting bytes may be read in one call (by their :attr:`key`, as
        :meth:`read_chunks` of each); None: each reads its own."""
        self.faults: LinkFaultModel | None = None
        """Injected faults between this end and the vehicles (tests, ``link_faults:``); None: a clean link."""
        self.vehicle: int = 0
        """The system id of the one vehicle on this connection, if known (whose uplink channel a broadcast takes)."""
        self.shared = False
        """Several vehicles were heard on this connection."""
        self._arrived: list[mavlink.MAVLink_message] = []
        self.signing: SignedLink | None = None
        """MAVLink 2 signing, once :meth:`sign` switched it on."""
        self.rejected: Counter = Counter()
        """Packets refused on receipt, by reason: unsigned, bad_signature, replay, bad_crc, malformed;
        and unknown_message (passed on, but neither its CRC nor its signature could be checked)."""

    def sign(self, key: bytes, link_id: int = 0) -> None:
        """Sign everything sent with ``key`` and refuse every packet not signed with it."""
        self.signing = SignedLink(self.mav, key, link_id, self.rejected)

    def send(self, msg: mavlink.MAVLink_message) -> None:
        """Pack (and sign, where the link signs) and send, or hand the packet to the fault model."""
        mav = self.mav
        if self.signing is not None:
            self.signing.before_send()
        buf = mavwire.pack(mav, msg)  # msg.pack(mav), same bytes, fewer Python steps
        mav.seq = (mav.seq + 1) % 256
        mav.total_packets_sent += 1
        mav.total_bytes_sent += len(buf)
        if self.faults is not None and self.faults.active:
            self.faults.push(getattr(msg, "target_system", 0) or self.vehicle, UPLINK, buf)
            self.release_faults()
        else:
            self._emit(buf)

    def _emit(self, buf: bytes) -> None:
        self._write_packet(buf)
        if self.tlog is not None:
            self.tlog.write(bytes(buf))

    def _write_packet(self, buf: bytes) -> None:
        raise NotImplementedError

    def receive(self) -> list[mavlink.MAVLink_message]:
        msgs = self._counted(self._read())
        if self.faults is not None and self.faults.active:
            for m in msgs:
                self.faults.push(m.get_srcSystem(), DOWNLINK, m)
            self.release_faults()
            msgs, self._arrived = self._arrived, []
        if self.tlog is not None:
            for m in msgs:
                self.tlog.write(m.get_msgbuf())
        return msgs

    @property
    def faulty(self) -> bool:
        """Injected faults act on this connection now: what it receives goes through the fault model."""
        return self.faults is not None and self.faults.active

    def read_chunks(self) -> list[bytes]:
        """The bytes waiting, unparsed, as they came (datagrams, stream reads, pipe packets)."""
        raise NotImplementedError

    def _read(self) -> Iterable[mavlink.MAVLink_message]:
        out = []
        for chunk in self.read_chunks():
            out.extend(self._parser.parse(chunk))
        return out

    def parse_rest(self, data: bytes) -> list[mavlink.MAVLink_message]:
        """pymavlink's parse of ``data`` (what :func:`mavwire.parse_fleet` leaves it), less what is refused
        (counted as :meth:`receive` counts it)."""
        return self._counted(self.mav.parse_buffer(data) or ())

    def sent(self, buf: bytes) -> None:
        """Count a packet packed elsewhere with this connection's sequence number (already advanced)."""
        self.mav.total_packets_sent += 1
        self.mav.total_bytes_sent += len(buf)

    def _counted(self, messages) -> list[mavlink.MAVLink_message]:
        """The messages without BAD_DATA (unknown ids are passed on); what was refused, and why, counted in
        :attr:`rejected`."""
        return [m for m in messages if count_refused(m, self.rejected, self.signing) != "bad"]

    def release_faults(self, now: float | None = None) -> None:
        """Send the uplink packets and keep the downlink messages that the fault model delivers by ``now``."""
        for direction, item in self.faults.due(now):
            if direction == UPLINK:
                self._emit(item)
            else:
                self._arrived.append(item)

    def fileno(self) -> int | None:
        """A descriptor to wait on with select(), or None."""
        return None

    def close(self) -> None:
        pass


class UrlConnection(Connection):
    """A connection pymavlink opens from a URL: ``udpin:HOST:PORT``, ``udpout:HOST:PORT``,
    ``tcp:HOST:PORT``, ``tcpin:HOST:PORT`` or ``serial:DEVICE[:BAUD]`` (default 57600 baud)."""

    def __init__(self, url: str, tlog: Tlog | None = None):
        parsed = check_url(url)  # one LinkError line for what pymavlink would report badly or not at all
        kwargs = {"baud": parsed.port} if parsed.scheme == "serial" else {}
        try:
            with contextlib.redirect_stdout(io.StringIO()):  # pymavlink prints "... sleeping" per TCP retry
                self._file = mavutil.mavlink_connection(parsed.device, source_system=GCS_SYSTEM_ID,
                                                        source_component=GCS_COMPONENT_ID, autoreconnect=False,
                                                        **kwargs)
        except (OSError, ValueError, IndexError) as exc:
            raise LinkError(f"cannot open {url}: {getattr(exc, 'strerror', None) or exc}") from None
        # mavutil starts in MAVLink 1 and replaces its parser on the first MAVLink 2 byte; switch now, so that
        # the parser that receives is the one that signs and counts.
        self._file.auto_mavlink_version(b"\xfd")
        super().__init__(url, self._file.mav, tlog)

    def _write_packet(self, buf: bytes) -> None:
        self._file.write(buf)

    def read_chunks(self) -> list[bytes]:
        # Raw reads, parsed whole (mavwire), not mavutil's recv_msg: that parses byte by byte and copies every
        # message into its own tables, about half of a real-time tick at 50 vehicles.
        out = []
        for _ in range(MAX_MESSAGES_PER_POLL):
            try:
                data = self._file.recv(READ_BYTES)
            except OSError:
                break
            if not data:
                break
            out.append(bytes(data))
        return out

    def fileno(self) -> int | None:
        fd = getattr(self._file, "fd", None)
        return fd if isinstance(fd, int) and fd >= 0 else None

    def close(self) -> None:
        self._file.close()


class PipeConnection(Connection):
    """A connection over in-memory byte pipes: ``write(bytes)`` and ``read() -> list[bytes]``.

    ``write_many``, optional, takes several pipes' packets in one call, as a
    list of (``key``, bytes): :meth:`~gcs.link.vehicles.Link.send_rows`
    hands the fleet's set-points to the pipes that share it at once.
    ``read_many``, optional, gives several pipes' waiting packets in one
    call, ``read_many(keys)`` -> one list per key as ``read`` gives it:
    :meth:`~gcs.link.vehicles.Link.poll` reads the pipes that share it at once.
    """

    def __init__(self, name: str, write: Callable[[bytes], None], read: Callable[[], list[bytes]],
                 tlog: Tlog | None = None, write_many: Callable[[list[tuple[object, bytes]]], None] | None = None,
                 key: object = None, read_many: Callable[[list[object]], list[list[bytes]]] | None = None):
        self._write, self._read_bytes = write, read
        mav = mavlink.MAVLink(self, srcSystem=GCS_SYSTEM_ID, srcComponent=GCS_COMPONENT_ID)
        super().__init__(name, mav, tlog)
        self.write_many, self.key, self.read_many = write_many, key, read_many

    def write(self, buf: bytes) -> None:
        """The pymavlink file interface: ``MAVLink.send`` writes the packed packet here."""
        self._write(bytes(buf))

    _write_packet = write

    def read_chunks(self) -> list[bytes]:
        return self._read_bytes()
