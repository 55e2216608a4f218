"""Cost of one 1 ms emulator step for N vehicles, all armed in OFFBOARD holding set-points, telemetry at default rates.

    python benchmarks/emulator_step.py [--sizes 10 100 1000] [--repeats 5] [--seconds 1.0]

The measurement is ``gcs bench``'s emulator part (:mod:`gcs.bench.emulator`; ``gcs bench --only emulator``):
a block is ``--seconds`` of simulated time in steps of ``Emulator.advance(0.001)``, the figure the mean
step of a block, and the median (min..max) over the repeats.  The baseline, interleaved block by block in
this process, is the dynamics alone (``FixedWingFleet.advance(0.001)`` of a fleet of the same size): the
difference is the MAVLink endpoints, the failsafe and the telemetry.  This script prints the CPU times
beside the wall times.
"""

from __future__ import annotations

import argparse
import sys

from gcs.bench.command import machine
from gcs.bench.emulator import SIZES, STEP_S, measure


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--sizes", type=int, nargs="+", default=list(SIZES))
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--seconds", type=float, default=1.0, help="simulated time per block")
    args = p.parse_args(argv)
    m = machine()
    print(f"# {m['cpus']} cores of {m['cpu']}, Python {m['python']}; {round(args.seconds / STEP_S)} steps of "
          f"{STEP_S * 1e3:g} ms per block, {args.repeats} blocks")
    print("| N | emulator step, wall: median (min..max) (us) | CPU (us) | dynamics alone, wall (us) | CPU (us) | "
          "endpoints + telemetry, wall (us) | emulator / dynamics | packets per step |")
    print("|---:|---:|---:|---:|---:|---:|---:|---:|")
    for n in args.sizes:
        r = measure(n, args.repeats, args.seconds)
        print(f"| {n} | {r['emulator_median_us']:.0f} ({r['emulator_min_us']:.0f}..{r['emulator_max_us']:.0f}) "
              f"| {r['emulator_cpu_median_us']:.0f} | {r['dynamics_median_us']:.0f} ({r['dynamics_min_us']:.0f}.."
              f"{r['dynamics_max_us']:.0f}) | {r['dynamics_cpu_median_us']:.0f} | {r['endpoints_and_telemetry_us']:.0f} "
              f"| {r['emulator_over_dynamics']:.1f} | {r['packets_per_step']:.1f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
