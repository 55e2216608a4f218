"""Connection URLs of the ground station: parse them, and find what stops one opening, before pymavlink tries.

pymavlink reports a bad URL as a bare ``int()`` error, an ``OverflowError``
traceback (port 70000), a silent connection to nowhere (an unresolvable
``udpout:`` host) or, for a UDP port another program holds, nothing at all:
its ``udpin:`` socket sets ``SO_REUSEADDR`` and shares the port, and the
datagrams go to one of the two.  :func:`check_url` turns each of these into
one :class:`~gcs.link.errors.LinkError` line that names the URL and what is
wrong with it.
"""

from __future__ import annotations

import errno
import os
import re
import socket
from dataclasses import dataclass

from .errors import LinkError

SCHEMES = ("udpin", "udpout", "udp", "tcp", "tcpin", "serial")
LISTENING = ("udpin", "udp", "tcpin")
"""Schemes whose socket binds HOST:PORT on this machine."""
DEFAULT_BAUD = 57600


@dataclass(frozen=True)
class Url:
    """A parsed connection URL."""

    scheme: str
    host: str
    """Host name or address; for ``serial:``, the device."""
    port: int
    """UDP or TCP port; for ``serial:``, the baud rate."""

    @property
    def device(self) -> str:
        """What pymavlink's ``mavlink_connection`` takes."""
        return self.host if self.scheme == "serial" else f"{self.scheme}:{self.host}:{self.port}"


def parse_url(url: str) -> Url:
    """``udpin:HOST:PORT``, ``udpout:``, ``udp:``, ``tcp:``, ``tcpin:`` or ``serial:DEVICE[:BAUD]`` -> :class:`Url`.

    Raises LinkError naming the URL and what is wrong: an unknown scheme, a
    missing host or port, a port that is not a number or outside 1..65535.
    """
    scheme, sep, rest = url.partition(":")
    if not sep or scheme not in SCHEMES:
        raise LinkError(f"connection URL {url!r}: unknown scheme; expected one of "
                        f"{', '.join(s + ':...' for s in SCHEMES)}")
    if scheme == "serial":
        device, _, baud = rest.rpartition(":")
        if not device or not baud.isdigit():
            device, baud = rest, str(DEFAULT_BAUD)
        if not device:
            raise LinkError(f"connection URL {url!r}: expected serial:DEVICE[:BAUD]")
        return Url(scheme, device, int(baud))
    host, sep, port = rest.rpartition(":")
    if not sep:
        host, port = rest, ""
    for what, value in (("host", host), ("port", port)):
        if not value:
            raise LinkError(f"connection URL {url!r}: the {what} is missing; expected {scheme}:HOST:PORT, "
                            f"e.g. {scheme}:127.0.0.1:14540")
    if not re.fullmatch(r"-?[0-9]+", port):
        raise LinkError(f"connection URL {url!r}: the port {port!r} is not a number")
    if not 1 <= int(port) <= 65535:
        raise LinkError(f"connection URL {url!r}: the port {int(port)} is outside 1..65535")
    return Url(scheme, host, int(port))


def check_url(url: str) -> Url:
    """:func:`parse_url`, then resolve the host and, for a listening scheme, try to bind its port alone.

    Raises LinkError for an unresolvable host, an address that is not on this
    machine, a port another program already holds, or a serial device that
    does not exist.
    """
    parsed = parse_url(url)
    if parsed.scheme == "serial":
        if not os.path.exists(parsed.host):
            raise LinkError(f"cannot open {url}: no such device {parsed.host}")
        return parsed
    kind = socket.SOCK_STREAM if parsed.scheme.startswith("tcp") else socket.SOCK_DGRAM
    try:  # pymavlink's sockets are IPv4
        socket.getaddrinfo(parsed.host, parsed.port, socket.AF_INET, kind)
    except (socket.gaierror, UnicodeError) as exc:
        why = getattr(exc, "strerror", None) or str(exc)
        raise LinkError(f"cannot open {url}: cannot resolve the host {parsed.host!r} ({why})") from None
    if parsed.scheme in LISTENING:
        _probe_bind(url, parsed, kind)
    return parsed


def _probe_bind(url: str, parsed: Url, kind: int) -> None:
    """Bind HOST:PORT without SO_REUSEADDR and let go: on Linux this fails while anyone else holds the port."""
    probe = socket.socket(socket.AF_INET, kind)
    if kind == socket.SOCK_STREAM:  # as pymavlink does; TCP still refuses a port with a live listener
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        probe.bind((parsed.host, parsed.port))
    except OSError as exc:
        if exc.errno == errno.EADDRINUSE:
            raise LinkError(f"cannot open {url}: {parsed.scheme} port {parsed.port} on {parsed.host} is already "
                            "in use by another program (another ground station, MAVProxy, QGroundControl?)") from None
        raise LinkError(f"cannot open {url}: cannot bind {parsed.host}:{parsed.port}: {exc.strerror}") from None
    finally:
        probe.close()
