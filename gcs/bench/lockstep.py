"""Lockstep simulation speed: real-time factor over the in-memory MAVLink path, and where a tick's time goes.

A flight is :func:`gcs.flight.runner.fly` against the embedded emulator (every
set-point and every telemetry message packed and parsed by pymavlink).  The
baseline, interleaved with it in this process, flies the same mission against
the same plant driven directly (:class:`gcs.flight.embedded.DirectTransport`), so
baseline / ours of the wall times is what the wire leaves of the speed.

The profile times sections of one MAVLink flight by wrapping the methods
that bound them: the plant's integration (``fleet.advance``), the emulated
vehicles' MAVLink work (``Emulator.advance`` and ``receive_all`` less the
plant: parsing set-points, encoding telemetry, the PX4 logic), the ground
station's link (the transport's read/send/advance less the emulator), and
the rest of the loop (the controller and the recorder).
"""

from __future__ import annotations

import statistics
import time
from collections import defaultdict
from collections.abc import Callable
from pathlib import Path

from mission import Mission, load_mission

from ..flight import assemble
from ..flight.embedded import DirectTransport, lockstep_pair, lockstep_transport
from ..flight.runner import fly
from .fleet import PAPER
from .timing import time_calls

SWARM = PAPER.parent / "swarm-100.yaml"
"""The 100-vehicle mission (shipped with the package, like paper.yaml)."""
SIX_DOF = PAPER.parent / "cruise-6dof.yaml"
"""Four Aerosondes, the mission flown on the JSBSim plant."""
JSBSIM_SECONDS = 15.0
"""How much of cruise-6dof.yaml the JSBSim speed flies: the formation closing up, before the obstacle field."""
CONFIG = assemble.Configuration("cbf", "ido")


def _flight_seconds(mission: Mission, transport, config: assemble.Configuration = CONFIG) -> float:
    start = time.perf_counter()
    try:
        fly(mission, config, transport)
    finally:
        transport.close()
    return time.perf_counter() - start


def realtime_factor(mission: Mission, repeats: int, config: assemble.Configuration = CONFIG) -> dict:
    """Wall time of a flight over MAVLink and without the wire, interleaved; medians, s."""
    wire, direct = [], []
    for _ in range(repeats):
        wire.append(_flight_seconds(mission, lockstep_transport(mission), config))
        direct.append(_flight_seconds(mission, DirectTransport(mission), config))
    med, base = statistics.median(wire), statistics.median(direct)
    flown = mission.run.duration_s
    return {"vehicles": len(mission.vehicles), "flown_s": flown, "repeats": repeats,
            "mavlink_median_s": med, "mavlink_realtime_factor": flown / med,
            "direct_median_s": base, "direct_realtime_factor": flown / base, "direct_over_mavlink": base / med}


class _Timers:
    """Cumulative seconds inside wrapped methods, by name."""

    def __init__(self):
        self.seconds: dict[str, float] = defaultdict(float)

    def wrap(self, owner, method: str, name: str) -> None:
        def add(seconds: float) -> None:
            self.seconds[name] += seconds
        time_calls(owner, method, add)


def profile(mission: Mission, config: assemble.Configuration = CONFIG, plant: str = "point-mass") -> dict:
    """Per-tick time of the sections of one MAVLink lockstep flight, ms, and the share spent on MAVLink I/O."""
    transport, emulator = lockstep_pair(mission, plant=plant)
    timers = _Timers()
    for method in ("read_states", "send_commands", "advance"):
        timers.wrap(transport, method, "transport")
    timers.wrap(emulator, "advance", "emulator")  # the plant and the telemetry it emits
    timers.wrap(emulator, "receive_all", "emulator")  # set-points parsed and decoded (receive goes through it)
    timers.wrap(emulator.fleet, "advance", "plant")
    total = _flight_seconds(mission, transport, config)
    s = timers.seconds
    ticks = round(mission.run.duration_s * mission.run.control_rate_hz) + 1
    parts = {"ground_station_link": s["transport"] - s["emulator"], "emulator_mavlink": s["emulator"] - s["plant"],
             "plant_dynamics": s["plant"], "control_and_runner": total - s["transport"]}
    out = {f"{key}_ms_per_tick": value / ticks * 1e3 for key, value in parts.items()}
    out["tick_ms"] = total / ticks * 1e3
    out["mavlink_io_share"] = (parts["ground_station_link"] + parts["emulator_mavlink"]) / total
    return out


def jsbsim_factor(repeats: int, seconds: float = JSBSIM_SECONDS) -> dict:
    """The first ``seconds`` of cruise-6dof.yaml on the JSBSim plant over MAVLink, robust filter and IDO (the
    mission's default flight): wall times, their median, the real-time factor and one profiled flight."""
    import os
    mission = load_mission(SIX_DOF)
    mission = mission.model_copy(update={"run": mission.run.model_copy(update={"duration_s": seconds})})
    config = assemble.Configuration()
    walls = [_flight_seconds(mission, lockstep_transport(mission, plant="jsbsim"), config) for _ in range(repeats)]
    med = statistics.median(walls)
    return {"mission": SIX_DOF.name, "plant": "jsbsim", "configuration": config.name,
            "vehicles": len(mission.vehicles), "flown_s": seconds, "repeats": repeats, "wall_s": walls,
            "median_s": med, "realtime_factor": seconds / med, "load_average_1min": os.getloadavg()[0],
            "profile": profile(mission, config, plant="jsbsim")}


def measure(repeats: int, swarm_repeats: int, progress: Callable[[str], None] | None = None) -> dict:
    """The paper mission and the 100-vehicle mission: real-time factors and one profiled flight each."""
    out = {}
    for key, mission, count in (("paper", load_mission(PAPER), repeats), ("swarm", load_mission(SWARM), swarm_repeats)):
        if progress is not None:
            progress(f"lockstep {key} mission ({len(mission.vehicles)} vehicles), {count} x 2 flights + profile")
        out[key] = {**realtime_factor(mission, count), "profile": profile(mission)}
    out["swarm"]["mission"] = SWARM.name
    out["paper"]["mission"] = Path(PAPER).name
    return out
