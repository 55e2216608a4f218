"""Cost of one 1 ms emulator step for N vehicles, all armed in OFFBOARD holding set-points, telemetry at default rates.

    python benchmarks/emulator_step.py [--sizes 10 100 1000] [--repeats 5] [--seconds 1.0]

A block is ``--seconds`` of simulated time in steps of ``Emulator.advance(0.001)``
(so every stream's schedule comes round: 50 Hz, 10 Hz, 4 Hz, 1 Hz, 0.5 Hz);
the figure is the mean step of a block, and the median (min..max) over the
repeats.  A ground station refreshes every vehicle's set-point every 20 ms and
takes the packets out, outside the timed calls.  The baseline, interleaved
block by block in this process, is the dynamics alone
(``FixedWingFleet.advance(0.001)`` of a fleet of the same size): the
difference is the MAVLink endpoints, the failsafe and the telemetry.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time

from pymavlink.dialects.v20 import common as mavlink

from gcs.bench.command import machine
from gcs.bench.fleet import fleet_mission
from plant_sim.emulator import Emulator
from plant_sim.scenario import fleet_from_mission

STEP_S = 0.001
SETPOINT_PERIOD_STEPS = 20


class Station:
    """Packs set-points and commands for every vehicle of an emulator and feeds them in."""

    def __init__(self, emulator: Emulator):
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
        self.set_points()
        for i, sysid in enumerate(self.e.sysids):
            for command, params in ((mavlink.MAV_CMD_DO_SET_MODE, (129, 6, 0)),
                                    (mavlink.MAV_CMD_COMPONENT_ARM_DISARM, (1,))):
                self.send(i, self.mav.command_long_encode(sysid, 1, command, 0, *params, *[0.0] * (7 - len(params))))
        self.drain()
        assert all(self.e.mode(i) == "OFFBOARD" and self.e.armed(i) for i in range(len(self.e.sysids)))

    def drain(self) -> int:
        return sum(len(self.e.outgoing(i)) for i in range(len(self.e.sysids)))


def emulator_block(station: Station, steps: int) -> tuple[float, float, int]:
    """Wall and CPU seconds of advance() per step over ``steps`` steps, and the packets sent."""
    e, wall, cpu, packets = station.e, 0.0, 0.0, 0
    for k in range(steps):
        if k % SETPOINT_PERIOD_STEPS == 0:
            station.set_points()
        start, start_cpu = time.perf_counter(), time.process_time()
        e.advance(STEP_S)
        wall += time.perf_counter() - start
        cpu += time.process_time() - start_cpu
        packets += station.drain()
    assert all(e.mode(i) == "OFFBOARD" for i in range(len(e.sysids)))  # held set-points all along
    return wall / steps, cpu / steps, packets


def dynamics_block(fleet, substep: float, steps: int) -> tuple[float, float]:
    start, start_cpu = time.perf_counter(), time.process_time()
    for _ in range(steps):
        fleet.advance(STEP_S, substep)
    return (time.perf_counter() - start) / steps, (time.process_time() - start_cpu) / steps


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--sizes", type=int, nargs="+", default=[10, 100, 1000])
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--seconds", type=float, default=1.0, help="simulated time per block")
    args = p.parse_args(argv)
    steps = round(args.seconds / STEP_S)
    m = machine()
    print(f"# {m['cpus']} cores of {m['cpu']}, Python {m['python']}; {steps} steps of "
          f"{STEP_S * 1e3:g} ms per block, {args.repeats} blocks")
    print("| N | emulator step, wall: median (min..max) (us) | CPU (us) | dynamics alone, wall (us) | CPU (us) | "
          "endpoints + telemetry, wall (us) | emulator / dynamics | packets per step |")
    print("|---:|---:|---:|---:|---:|---:|---:|---:|")
    for n in args.sizes:
        mission = fleet_mission(n, 0)
        station = Station(Emulator(mission, sysids=[k % 255 + 1 for k in range(n)]))  # ids > 255: reused
        station.engage()
        fleet = fleet_from_mission(mission)
        ours, ours_cpu, base, base_cpu, packets = [], [], [], [], 0
        for _ in range(args.repeats):
            wall, cpu, sent = emulator_block(station, steps)
            ours.append(wall * 1e6)
            ours_cpu.append(cpu * 1e6)
            packets = sent / steps
            wall, cpu = dynamics_block(fleet, mission.run.plant_substep_s, steps)
            base.append(wall * 1e6)
            base_cpu.append(cpu * 1e6)
        med, dyn = statistics.median(ours), statistics.median(base)
        print(f"| {n} | {med:.0f} ({min(ours):.0f}..{max(ours):.0f}) | {statistics.median(ours_cpu):.0f} "
              f"| {dyn:.0f} ({min(base):.0f}..{max(base):.0f}) | {statistics.median(base_cpu):.0f} "
              f"| {med - dyn:.0f} | {med / dyn:.1f} | {packets:.1f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
