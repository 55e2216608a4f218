"""The embedded emulator for the default lockstep run.

This is the one module of ``gcs`` that imports ``plant_sim`` (ARCHITECTURE.md).
It starts the mission's emulated vehicles in this process and connects each
to the ground station's link by an in-memory byte pipe.  The bytes are the
MAVLink packets that would cross UDP; the plant advances exactly one control
period per tick, so the run is deterministic and much faster than real time.
"""

from __future__ import annotations

import time
from functools import partial
from pathlib import Path

from mission import Mission
from plant_sim.emulator import Emulator

from .link.network import PipeConnection, Tlog
from .link.transport import MavlinkTransport, SimClock
from .link.vehicles import Link


def lockstep_transport(mission: Mission, tlog_path: Path | None = None) -> MavlinkTransport:
    """The embedded emulator behind byte pipes, one per vehicle; ``tlog_path`` logs every packet."""
    emulator = Emulator(mission)
    clock = SimClock()
    start = time.time()
    tlog = Tlog(tlog_path, clock=lambda: start + clock()) if tlog_path is not None else None
    pipes = [PipeConnection(f"pipe:{sysid}", partial(emulator.receive, i), partial(emulator.outgoing, i), tlog)
             for i, sysid in enumerate(emulator.sysids)]
    link = Link(pipes, [(v.id, v.label) for v in mission.vehicles], clock=clock, sleep=lambda s: None)
    emulator.advance(0.0)  # what is due at t = 0: heartbeats and the first telemetry
    return MavlinkTransport(mission, link, step_plant=emulator.advance, sim_clock=clock, tlog=tlog)
