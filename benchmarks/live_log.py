"""What the live telemetry table costs a lockstep flight of the paper mission.

    python benchmarks/live_log.py [--repeats 7]

Each repeat flies cbf_ido twice in this process, with its tlog, once
without and once with the live table (gcs.results.live.LiveTable) as the runner's
sink, in alternating order.  The figures are the median of the per-pair
ratios (with the live table / without), so a load change on the shared
machine touches both flights of a pair alike, and, less noisy, the share of
the flight's wall time spent inside the sink (its calls timed one by one).
"""

from __future__ import annotations

import argparse
import platform
import statistics
import tempfile
import time
from pathlib import Path

from gcs.flight import assemble
from gcs.flight.embedded import lockstep_transport
from gcs.flight.runner import fly
from gcs.results.live import LiveTable
from mission import load_mission

PAPER = Path(__file__).resolve().parents[1] / "mission" / "paper.yaml"


def flight(mission, cfg, folder: Path, live: bool) -> tuple[float, float]:
    """Wall time of the flight, and of it the time spent in the live table, s."""
    transport = lockstep_transport(mission, folder / f"{cfg.name}.tlog")
    table = LiveTable(folder / f"{cfg.name}.telemetry.csv", cfg.name) if live else None
    inside = [0.0]

    def sink(ticks, flown):
        t = time.perf_counter()
        table(ticks, flown)
        inside[0] += time.perf_counter() - t

    start = time.perf_counter()
    try:
        fly(mission, cfg, transport, sink=sink if live else None)
        if table is not None:
            t = time.perf_counter()
            table.close()
            inside[0] += time.perf_counter() - t
    finally:
        transport.close()
    return time.perf_counter() - start, inside[0]


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeats", type=int, default=7)
    args = p.parse_args(argv)
    mission = load_mission(PAPER)
    cfg = assemble.Configuration("cbf", "ido")
    print(f"# {platform.machine()}, Python {platform.python_version()}; paper mission {mission.run.duration_s} s "
          f"at {mission.run.control_rate_hz:g} Hz, {args.repeats} pairs")
    without, with_, ratios, shares = [], [], [], []
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(args.repeats):
            order = (False, True) if k % 2 == 0 else (True, False)
            walls = {live: flight(mission, cfg, Path(tmp), live) for live in order}
            without.append(walls[False][0])
            with_.append(walls[True][0])
            ratios.append(walls[True][0] / walls[False][0])
            shares.append(walls[True][1] / walls[True][0])
    for label, xs in (("without the live table", without), ("with the live table", with_)):
        print(f"{label}: {statistics.median(xs):.3f} s (min {min(xs):.3f}, max {max(xs):.3f})")
    print(f"ratio, median of pairs: {statistics.median(ratios):.4f} (min {min(ratios):.4f}, max {max(ratios):.4f})")
    print(f"share of the flight inside the live table: {statistics.median(shares):.2%} "
          f"(min {min(shares):.2%}, max {max(shares):.2%})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
