"""``--ui [HOST:]PORT``: parsing the bind, and the errors of the page's server (no web imports here)."""

from __future__ import annotations

import ipaddress


class BindError(ValueError):
    """A ``--ui`` value that is not ``[HOST:]PORT``."""


class ServerError(Exception):
    """The page's server could not start (the port is taken, the address is not this machine's)."""


def parse_bind(text: str) -> tuple[str, int]:
    """``[HOST:]PORT`` as (host, port); 127.0.0.1 when no host is given."""
    host, _, port = text.rpartition(":")
    host = host.strip("[]") or "127.0.0.1"
    try:
        number = int(port)
    except ValueError:
        raise BindError(f"--ui {text}: the port {port!r} is not a number (expected [HOST:]PORT)") from None
    if not 0 <= number <= 65535:
        raise BindError(f"--ui {text}: the port {number} is not in 0..65535")
    return host, number


def is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False
