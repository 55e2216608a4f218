"""A free port on 127.0.0.1 for a test to open (several consecutive UDP ports: gcs.bench.realtime.free_udp_ports)."""

from __future__ import annotations

import socket


def free_port(kind: int = socket.SOCK_DGRAM) -> int:
    """A port the kernel just gave out and took back: free unless another program takes it meanwhile."""
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]
