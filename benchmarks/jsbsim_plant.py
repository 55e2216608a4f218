"""Real-time factor of the JSBSim plant: N Aerosonde aircraft under PX4's attitude loop.

Usage: ``python benchmarks/jsbsim_plant.py [--aircraft 4 6] [--seconds 20] [--runs 5]``.
Prints, per fleet size, the median over the runs of simulated seconds per
wall-clock second (JSBSim at 240 Hz, the loop at 120 Hz, set-points changed
every 0.1 s as a ground station would).
"""

from __future__ import annotations

import argparse
import math
import statistics
import time

import numpy as np

from plant_sim.jsbsim import JSBSimFleet, identify_gains


def real_time_factor(count: int, seconds: float, parameters) -> float:
    """Simulated / wall time for ``count`` aircraft flying ``seconds`` of S-turns."""
    positions = np.array([[0.0, 60.0 * i, 100.0] for i in range(count)])
    fleet = JSBSimFleet(positions, [[25.0, 0.0, 0.0]] * count, parameters=parameters)
    pitch, throttle = fleet.trims[0].alpha, fleet.trims[0].throttle
    start = time.perf_counter()
    for k in range(round(seconds / 0.1)):
        fleet.set_attitude_setpoint(math.radians(20.0) * math.sin(0.5 * k * 0.1) * np.ones(count), pitch, throttle)
        fleet.advance(0.1)
        _ = fleet.position, fleet.velocity, fleet.attitude  # what telemetry reads each tick
    return seconds / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--aircraft", type=int, nargs="+", default=[4, 6])
    parser.add_argument("--seconds", type=float, default=20.0)
    parser.add_argument("--runs", type=int, default=5)
    args = parser.parse_args()
    parameters = identify_gains()
    for count in args.aircraft:
        factors = [real_time_factor(count, args.seconds, parameters) for _ in range(args.runs)]
        print(f"{count} aircraft: median {statistics.median(factors):.1f}x real time "
              f"(runs: {', '.join(f'{f:.1f}' for f in factors)})")


if __name__ == "__main__":
    main()
