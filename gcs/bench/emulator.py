"""The emulator's 1 kHz step: N vehicles armed in OFFBOARD holding set-points, against the dynamics alone.

A block is ``seconds`` of simulated time in steps of ``Emulator.advance(0.001)``, so that every telemetry
stream's schedule comes round (50 Hz, 10 Hz, 4 Hz, 1 Hz, 0.5 Hz); a block's figure is its mean step, and
each size's figure the median (min..max) over the repeats.  A ground station (:class:`Station`) refreshes
every vehicle's set-point every 20 ms and takes the packets out, outside the timed calls.  The baseline,
interleaved block by block in this process, is the dynamics alone (``FixedWingFleet.advance(0.001)`` of a
fleet of the same size): the difference is the MAVLink endpoints, the failsafe and the telemetry.  The
vehicles are the synthetic fleet of :mod:`gcs.bench.fleet`; system ids above 255 are reused.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable

from pymavlink.dialects.v20 import common as mavlink

from ..flight.embedded import emulator_and_dynamics
from .fleet import fleet_mission

STEP_S = 0.001
"""One emulator step, s (1 kHz)."""
SETPOINT_PERIOD_STEPS = 20
"""The ground station sends every vehicle a set-point every this many steps (50 Hz)."""
TARGET_VEHICLES = 1000
"""The target: the emulator steps this many vehicles at 1 kHz faster than real time (a step within STEP_S)."""
SIZES = (10, 100, TARGET_VEHICLES)
"""Fleet sizes measured by default."""


class Station:
    """Packs set-points and commands for every vehicle of an emulator and feeds them in."""

    def __init__(self, emulator):
        self.e = emulator
        self.mav = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)

    def send(self, index: int, msg) -> None:
        self.e.receive(index, msg.pack(self.mav))
        self.mav.seq = (self.mav.seq + 1) % 256

    def set_points(self) -> None:
        for i, sysid in enumerate(self.e.sysids):  # wings level at 1 g, half thrust, heading east
            self.send(i, self.mav.set_attitude_target_encode(0, sysid, 1, 0x05, [0.7071068, 0.0, 0.0, 0.7071068],
                                                             0.0, 0.0, 0.0, 0.5))

    def engage(self) -> None:
        """Set-points first, then OFFBOARD and arm, as a ground station engages; every vehicle must take them."""
        self.set_points()
        for i, sysid in enumerate(self.e.sysids):
            for command, params in ((mavlink.MAV_CMD_DO_SET_MODE, (129, 6, 0)),
                                    (mavlink.MAV_CMD_COMPONENT_ARM_DISARM, (1,))):
                self.send(i, self.mav.command_long_encode(sysid, 1, command, 0, *params, *[0.0] * (7 - len(params))))
        self.drain()
        if not all(self.e.mode(i) == "OFFBOARD" and self.e.armed(i) for i in range(len(self.e.sysids))):
            raise RuntimeError("the emulated vehicles did not all arm in OFFBOARD")

    def drain(self) -> int:
        """Take every vehicle's packets out; how many there were."""
        return sum(len(self.e.outgoing(i)) for i in range(len(self.e.sysids)))


def emulator_block(station: Station, steps: int) -> tuple[float, float, int]:
    """Wall and CPU seconds of ``advance`` per step over ``steps`` steps, and the packets sent."""
    e, wall, cpu, packets = station.e, 0.0, 0.0, 0
    for k in range(steps):
        if k % SETPOINT_PERIOD_STEPS == 0:
            station.set_points()
        start, start_cpu = time.perf_counter(), time.process_time()
        e.advance(STEP_S)
        wall += time.perf_counter() - start
        cpu += time.process_time() - start_cpu
        packets += station.drain()
    if not all(e.mode(i) == "OFFBOARD" for i in range(len(e.sysids))):  # the set-points held them all along
        raise RuntimeError("an emulated vehicle left OFFBOARD during the block")
    return wall / steps, cpu / steps, packets


def dynamics_block(fleet, substep: float, steps: int) -> tuple[float, float]:
    """Wall and CPU seconds per step of the dynamics alone over ``steps`` steps."""
    start, start_cpu = time.perf_counter(), time.process_time()
    for _ in range(steps):
        fleet.advance(STEP_S, substep)
    return (time.perf_counter() - start) / steps, (time.process_time() - start_cpu) / steps


def measure(vehicles: int, repeats: int, seconds: float = 1.0) -> dict:
    """One fleet size: the emulator's step and the dynamics' alone, in us, medians over ``repeats`` blocks."""
    mission = fleet_mission(vehicles, 0)
    emulator, fleet = emulator_and_dynamics(mission, [k % 255 + 1 for k in range(vehicles)])
    station = Station(emulator)
    station.engage()
    steps = max(1, round(seconds / STEP_S))
    ours, ours_cpu, base, base_cpu, packets = [], [], [], [], 0
    for _ in range(repeats):
        wall, cpu, sent = emulator_block(station, steps)
        ours.append(wall * 1e6)
        ours_cpu.append(cpu * 1e6)
        packets += sent
        wall, cpu = dynamics_block(fleet, mission.run.plant_substep_s, steps)
        base.append(wall * 1e6)
        base_cpu.append(cpu * 1e6)
    med, dyn = statistics.median(ours), statistics.median(base)
    return {"vehicles": vehicles, "repeats": repeats, "steps_per_block": steps, "step_us": STEP_S * 1e6,
            "emulator_median_us": med, "emulator_min_us": min(ours), "emulator_max_us": max(ours),
            "emulator_cpu_median_us": statistics.median(ours_cpu),
            "dynamics_median_us": dyn, "dynamics_min_us": min(base), "dynamics_max_us": max(base),
            "dynamics_cpu_median_us": statistics.median(base_cpu),
            "endpoints_and_telemetry_us": med - dyn, "emulator_over_dynamics": med / dyn,
            "realtime_factor": STEP_S * 1e6 / med, "packets_per_step": packets / (repeats * steps)}


def measure_all(sizes, repeats: int, seconds: float = 1.0,
                progress: Callable[[str], None] | None = None) -> list[dict]:
    """:func:`measure` for every fleet size."""
    out = []
    for n in sizes:
        if progress is not None:
            progress(f"emulator: {n} vehicles, {repeats} x {seconds:g} s at 1 kHz and the dynamics alone")
        out.append(measure(n, repeats, seconds))
    return out
