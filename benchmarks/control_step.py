"""Time one control step (observer, formation law, safety QP, allocation) against a naive baseline.

The detailed version of ``gcs bench --only control``: the same code
(:mod:`gcs.bench.control_step`, :mod:`gcs.bench.naive`), one line per (N, M)
with the QP's rows.  The baseline sets up and solves a fresh OSQP problem
per vehicle per step, with one row per obstacle and one per other vehicle;
above 100 vehicles it solves an even sample of 100 and scales by N / 100.

    python benchmarks/control_step.py [--vehicles 4 100 1000] [--obstacles 20] [--repeats 30]
"""

from __future__ import annotations

import argparse
import sys

from gcs.bench.command import machine
from gcs.bench.control_step import measure


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--vehicles", type=int, nargs="+", default=[4, 100, 1000])
    p.add_argument("--obstacles", type=int, nargs="+", default=[20])
    p.add_argument("--repeats", type=int, default=30)
    args = p.parse_args(argv)
    m = machine()
    print(f"# {m['cpu']} x {m['cpus']}, Python {m['python']}, numpy {m['numpy']}, osqp {m['osqp']}, "
          f"load {m['load_average_1min']}")
    print(f"{'N':>5} {'M':>4} {'ours ms (median)':>17} {'p10..p90':>14} {'per vehicle us':>15} {'QP rows':>8} "
          f"{'naive ms':>10} {'naive/ours':>10}")
    for m in args.obstacles:
        for n in args.vehicles:
            r = measure(n, m, args.repeats)
            scaled = "*" if r["naive_scaled_by"] != 1 else " "
            print(f"{n:5d} {m:4d} {r['ours_median_ms']:17.3f} {r['ours_p10_ms']:6.3f}..{r['ours_p90_ms']:6.3f} "
                  f"{r['ours_per_vehicle_us']:15.1f} {r['qp_rows_median']:8g} {r['naive_median_ms']:9.2f}{scaled} "
                  f"{r['naive_over_ours']:10.1f}", flush=True)
    print("# * naive timed on an even sample of vehicles and scaled by N / sample")
    return 0


if __name__ == "__main__":
    sys.exit(main())
