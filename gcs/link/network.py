"""Connections of the ground station: pymavlink URLs, in-memory byte pipes, and the tlog.

A :class:`Connection` sends and receives pymavlink messages and copies every
packet, in both directions, into a shared :class:`Tlog`.  Several vehicles
may share one connection (a radio, a router), or each have their own; the
:class:`~gcs.link.vehicles.Link` routes by system id.
"""

from __future__ import annotations

import struct
import time
from collections.abc import Callable, Iterable
from pathlib import Path

from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink

from .enums import GCS_COMPONENT_ID, GCS_SYSTEM_ID
from .errors import LinkError

MAX_MESSAGES_PER_POLL = 10_000
"""Bound on the messages one receive() takes from one connection."""

URL_SCHEMES = ("udpin:", "udpout:", "udp:", "tcp:", "tcpin:", "serial:")


class Tlog:
    """A telemetry log in the standard format: per packet an 8-byte big-endian
    microsecond Unix timestamp, then the raw MAVLink packet.  pymavlink's
    ``mavlogdump.py`` and MAVProxy read it.

    Parameters
    ----------
    clock : callable, optional
        Seconds to stamp with; the wall clock by default.  A lockstep run
        stamps its simulated time from the start of the run.
    """

    def __init__(self, path: Path, clock: Callable[[], float] | None = None):
        self.path = Path(path)
        self._fh = open(self.path, "wb")
        self._clock = clock or time.time
        self.packets = 0

    def write(self, packet: bytes) -> None:
        self._fh.write(struct.pack(">Q", int(self._clock() * 1e6)) + packet)
        self.packets += 1

    def close(self) -> None:
        if not self._fh.closed:
            self._fh.close()


class Connection:
    """One MAVLink connection; subclasses say how bytes move."""

    def __init__(self, name: str, mav: mavlink.MAVLink, tlog: Tlog | None):
        self.name = name
        self.mav = mav
        self.tlog = tlog

    def send(self, msg: mavlink.MAVLink_message) -> None:
        self.mav.send(msg)
        if self.tlog is not None:
            self.tlog.write(msg.get_msgbuf())

    def receive(self) -> list[mavlink.MAVLink_message]:
        msgs = [m for m in self._read() if m.get_type() != "BAD_DATA"]
        if self.tlog is not None:
            for m in msgs:
                self.tlog.write(m.get_msgbuf())
        return msgs

    def _read(self) -> Iterable[mavlink.MAVLink_message]:
        raise NotImplementedError

    def fileno(self) -> int | None:
        """A descriptor to wait on with select(), or None."""
        return None

    def close(self) -> None:
        pass


class UrlConnection(Connection):
    """A connection pymavlink opens from a URL: ``udpin:HOST:PORT``, ``udpout:HOST:PORT``,
    ``tcp:HOST:PORT``, ``tcpin:HOST:PORT`` or ``serial:DEVICE[:BAUD]`` (default 57600 baud)."""

    def __init__(self, url: str, tlog: Tlog | None = None):
        if not url.startswith(URL_SCHEMES):
            raise LinkError(f"connection URL {url!r}: expected one of {', '.join(s + '...' for s in URL_SCHEMES)}")
        device, kwargs = url, {}
        if url.startswith("serial:"):
            device, _, baud = url[len("serial:"):].rpartition(":")
            if not device or not baud.isdigit():
                device, baud = url[len("serial:"):], "57600"
            kwargs["baud"] = int(baud)
        try:
            self._file = mavutil.mavlink_connection(device, source_system=GCS_SYSTEM_ID,
                                                    source_component=GCS_COMPONENT_ID, autoreconnect=False, **kwargs)
        except (OSError, ValueError, IndexError) as exc:
            raise LinkError(f"cannot open {url}: {getattr(exc, 'strerror', None) or exc}") from None
        self._file.mav.robust_parsing = True
        super().__init__(url, self._file.mav, tlog)

    def _read(self):
        out = []
        for _ in range(MAX_MESSAGES_PER_POLL):
            try:
                m = self._file.recv_msg()
            except OSError:
                break
            if m is None:
                break
            out.append(m)
        return out

    def fileno(self) -> int | None:
        fd = getattr(self._file, "fd", None)
        return fd if isinstance(fd, int) and fd >= 0 else None

    def close(self) -> None:
        self._file.close()


class PipeConnection(Connection):
    """A connection over in-memory byte pipes: ``write(bytes)`` and ``read() -> list[bytes]``."""

    def __init__(self, name: str, write: Callable[[bytes], None], read: Callable[[], list[bytes]],
                 tlog: Tlog | None = None):
        self._write, self._read_bytes = write, read
        mav = mavlink.MAVLink(self, srcSystem=GCS_SYSTEM_ID, srcComponent=GCS_COMPONENT_ID)
        mav.robust_parsing = True
        super().__init__(name, mav, tlog)

    def write(self, buf: bytes) -> None:
        """The pymavlink file interface: ``MAVLink.send`` writes the packed packet here."""
        self._write(bytes(buf))

    def _read(self):
        out = []
        for chunk in self._read_bytes():
            out.extend(self.mav.parse_buffer(chunk) or ())
        return out
