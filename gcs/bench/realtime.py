"""Real time over UDP: ``plant-sim`` with a fleet in one process, the ground station in this one.

The fleet is :func:`gcs.bench.fleet.fleet_data` (50 followers by default)
written to a temporary mission file; ``plant-sim`` serves it on 127.0.0.1,
and this process flies it as ``gcs run --connect`` does (one ``udpin:``
connection per vehicle), at the mission's 50 Hz, for ``duration_s``.

Definitions (as :meth:`gcs.link.transport.MavlinkTransport._time_tick` records them):

- tick latency: from the arrival, as the ground station's process reads it,
  of the last message (LOCAL_POSITION_NED or DEBUG_VECT DIST) of the
  samples a tick uses, to the last set-point of that tick leaving
  (``sendto`` returned);
- on time: the set-points answering sample k all left before sample k + 1
  is due, on the ground station's clock (each vehicle's sample time plus its
  least arrival lag, plus one period; the earliest vehicle);
- fraction on time: ticks on time over the samples the vehicles took while
  the loop flew (a sample the loop skipped counts as late).

The baseline, in the same run: an empty loop at the control rate in a third
process (:mod:`gcs.bench.empty_loop`), for as long as the flight.  The share
of its wakes that come less than a period late is what the machine allowed
any loop at that rate; its p99 lateness is a floor under the tick latency.
"""

from __future__ import annotations

import json
import os
import random
import resource
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import yaml

from mission import load_mission

from ..flight import assemble
from ..flight.runner import fly
from ..link.errors import LinkError
from ..link.transport import connect
from ..results.metrics import samples_skipped
from .fleet import fleet_data

HOST = "127.0.0.1"
CONNECT_TIMEOUT_S = 30.0
"""50 vehicles' first heartbeats and positions on a loaded machine."""
ENGAGE_S = 1.5
"""From the vehicles' answer to the flight's start (set-points stream 1 s, then OFFBOARD and arming)."""
PLANT_SLACK_S = 60.0
"""plant-sim's --duration beyond the flight: it stops by itself even if this process dies."""


def stop(proc: subprocess.Popen, timeout_s: float = 5.0) -> None:
    """End a child process: SIGTERM, then SIGKILL if it is still there after ``timeout_s``; nothing if it ended."""
    if proc.poll() is not None:
        return
    proc.terminate()
    try:
        proc.wait(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait(timeout=timeout_s)


def free_udp_ports(count: int, attempts: int = 50) -> int:
    """A base port such that base .. base + count - 1 are all free for UDP on 127.0.0.1 right now."""
    rng = random.Random()
    for _ in range(attempts):
        base = rng.randrange(20000, 32768 - count)  # below Linux's ephemeral range, which port-0 binds draw from
        socks = []
        try:
            for port in range(base, base + count):
                sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                socks.append(sock)
                sock.bind((HOST, port))
            return base
        except OSError:
            continue
        finally:
            for sock in socks:
                sock.close()
    raise RuntimeError(f"no {count} consecutive free UDP ports found")


def fly_over_udp(mission_path: Path, progress: Callable[[float], None] | None = None,
                 plant_log: Path | None = None,
                 on_connected: Callable[[], None] | None = None) -> tuple[object, object]:
    """plant-sim in a subprocess (its stderr to ``plant_log``), the ground station here.

    ``on_connected`` is called once every vehicle answered, just before the flight.
    Returns the record and the transport after the flight.
    """
    mission = load_mission(mission_path)
    n = len(mission.vehicles)
    base = free_udp_ports(n)
    log = open(plant_log, "wb") if plant_log is not None else subprocess.DEVNULL
    plant = subprocess.Popen([sys.executable, "-m", "plant_sim.cli", str(mission_path), "--base-port", str(base),
                              "--duration", str(mission.run.duration_s + PLANT_SLACK_S)],
                             stdout=subprocess.DEVNULL, stderr=log)
    try:
        transport = connect(mission, [f"udpin:{HOST}:{base + i}" for i in range(n)],
                            connect_timeout_s=CONNECT_TIMEOUT_S)
        try:
            if on_connected is not None:
                on_connected()
            rec = fly(mission, assemble.Configuration("cbf", "ido"), transport, progress)
        finally:
            transport.close()
    finally:
        stop(plant)
        if plant_log is not None:
            log.close()
    return rec, transport


def _last_line(path: Path) -> str:
    lines = path.read_text(errors="replace").strip().splitlines() if path.exists() else []
    return lines[-1] if lines else "nothing"


def measure(duration_s: float = 60.0, vehicles: int = 50, obstacles: int = 20,
            progress: Callable[[float], None] | None = None) -> dict:
    """One real-time flight: on-time fraction and tick latency; set-point delay and CPU use beside them.

    ``empty_loop``: the baseline, :mod:`gcs.bench.empty_loop` at the control rate in a third process
    for the length of the flight.
    """
    data = fleet_data(vehicles, obstacles)
    data["run"]["duration_s"] = float(duration_s)
    period = 1.0 / data["run"]["control_rate_hz"]
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else None
    baseline: list[subprocess.Popen] = []

    def start_baseline():
        baseline.append(subprocess.Popen([sys.executable, "-m", "gcs.bench.empty_loop",
                                          str(duration_s + ENGAGE_S), str(period)],
                                         stdout=subprocess.PIPE, stderr=subprocess.DEVNULL))
    with tempfile.TemporaryDirectory(prefix="gcs-bench-") as tmp:
        path, log = Path(tmp) / "fleet.yaml", Path(tmp) / "plant-sim.log"
        path.write_text(yaml.safe_dump(data))
        cpu, child = time.process_time(), _children_cpu()
        try:
            rec, transport = fly_over_udp(path, progress, log, on_connected=start_baseline)
            empty = _baseline_result(baseline[0]) if baseline else None
        except LinkError as exc:
            raise LinkError(f"bench, real time: {exc} (plant-sim's last words: {_last_line(log)})") from None
        finally:
            for proc in baseline:
                stop(proc)
        cpu, child = time.process_time() - cpu, _children_cpu() - child
        crashed = _last_line(log) if "Traceback" in log.read_text(errors="replace") else None
    timing = transport.timing()
    flown = float(rec.time[-1] - rec.time[0])
    return {"vehicles": vehicles, "rate_hz": 1.0 / period, "flown_s": flown, "complete": rec.complete,
            "ticks": len(transport.ticks), "samples": timing["samples"], "samples_skipped": samples_skipped(rec),
            "on_time_fraction": timing["ticks_on_time"], "tick_latency_ms": timing["tick_latency_ms"],
            "setpoint_delay_ms": timing["setpoint_delay_ms"],
            "gcs_cpu_ms_per_tick": cpu / max(len(rec.time), 1) * 1e3,
            "plant_sim_cpu_share": (child - (empty or {}).get("cpu_s", 0.0)) / max(flown, period),
            "load_average_1min": load,
            "vehicles_lost": transport.summary()["vehicles_lost"], "plant_sim_error": crashed,
            "empty_loop": empty}


def _baseline_result(proc: subprocess.Popen) -> dict | None:
    """The empty loop's JSON, once it ends (it runs as long as the flight); None if it failed."""
    try:
        out, _ = proc.communicate(timeout=ENGAGE_S + 10.0)
        return json.loads(out)
    except (subprocess.TimeoutExpired, ValueError):
        return None


def _children_cpu() -> float:
    """CPU seconds of this process's waited-for children (plant-sim, once it has exited)."""
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime
