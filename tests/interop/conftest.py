"""Fixtures for the interop tests: free UDP ports, and plant-sim run as a subprocess or in a thread.

Everything here is bounded in time and stopped in ``finally``: a subprocess
is terminated (then killed), a server thread is told to stop and joined.
"""

from __future__ import annotations

import contextlib
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from gcs.bench.realtime import free_udp_ports, stop  # noqa: F401 - the tests import them from here
from mission import load_mission
from plant_sim.emulator import Emulator
from plant_sim.udp import UdpVehicles

MISSIONS = Path(__file__).resolve().parents[2] / "mission"
PAPER = MISSIONS / "paper.yaml"
SAFETY_NET_S = 30.0
"""plant-sim's --duration in these tests: it stops by itself even if a test leaks it."""


@contextlib.contextmanager
def process(log: Path, command: list, **kwargs):
    """A subprocess with stdout and stderr in ``log``; terminated (then killed) on the way out."""
    with open(log, "w") as out:
        proc = subprocess.Popen(command, stdout=out, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, **kwargs)
        try:
            yield proc
        finally:
            stop(proc)


@contextlib.contextmanager
def plant_sim_process(log: Path, *args, mission: Path = PAPER):
    """``python -m plant_sim.cli MISSION ARGS`` with a safety-net duration; its output goes to ``log``."""
    with process(log, [sys.executable, "-m", "plant_sim.cli", str(mission), *map(str, args),
                       "--duration", str(SAFETY_NET_S)]) as proc:
        yield proc


@contextlib.contextmanager
def plant_sim_thread(base_port: int, mission: Path = PAPER, gcs_url: str | None = None, rates_hz=None,
                     signing_key: bytes | None = None):
    """The UDP server in a thread of this process; yields it (its emulator is ``.emulator``)."""
    server = UdpVehicles(Emulator(load_mission(mission), rates_hz, signing_key), base_port, gcs_url)
    stop = threading.Event()
    server.open()
    thread = threading.Thread(target=server.serve, args=(stop, SAFETY_NET_S), daemon=True)
    thread.start()
    try:
        yield server
    finally:
        stop.set()
        thread.join(timeout=5)
        server.close()


@pytest.fixture
def base_port():
    return free_udp_ports(4)
