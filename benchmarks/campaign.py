"""Campaign throughput: flight-seconds per wall-second of `gcs sweep` against flying the same flights one at a time.

    python benchmarks/campaign.py [--flights 256] [--serial 4] [--repeats 3] [--workers N] [--batch 64]

The campaign is campaign/paper-mc.yaml (the full 31.6 s paper mission, the
robust filter with the IDO) cut to ``--flights`` flights.  Each repeat,
interleaved in this process:

- *serial*: the campaign's first ``--serial`` flights flown one after another
  in this process through gcs run's path (gcs.campaign.flight.fly_flight:
  gcs.flight.runner.fly over MAVLink against the embedded emulator in lockstep);
- *sweep*: the ``--flights`` flights as a sweep on an embedded Dask
  LocalCluster of ``--workers`` processes, in batches of up to ``--batch``
  flights (gcs.campaign.engine.Sweep), timed with the cluster's start and stop
  (what ``gcs sweep`` costs end to end, without the report) and without them
  (the flights alone).

Each figure is the median over the repeats; the spread is min..max.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import tempfile
import time
from pathlib import Path

from gcs.campaign.engine import Sweep, dask_client, sample
from gcs.campaign.flight import fly_flight
from gcs.campaign.results import Store
from gcs.campaign.sampling import points_for
from mission.campaign import load_campaign

ROOT = Path(__file__).resolve().parents[1]
CAMPAIGN = ROOT / "campaign" / "paper-mc.yaml"
TARGET = 100.0
"""Flight-seconds per wall-second that a campaign should reach on two cores."""


def serial(campaign, flights: int) -> tuple[float, float]:
    """(flight-s, wall-s) of the flights flown one at a time in this process."""
    points = points_for(campaign)
    flown = 0.0
    start = time.perf_counter()
    for i in range(flights):
        row, data = sample(campaign, i, points.point(i))
        if row.get("status") != "invalid":
            flown += fly_flight(data, campaign.spec.avoidance, campaign.spec.observer)["duration_s"]
    return flown, time.perf_counter() - start


def sweep(campaign, flights: int, workers: int, batch: int | None = None) -> tuple[float, float, float]:
    """(flight-s, wall-s with the cluster's start and stop, wall-s of the flights alone) of one sweep."""
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        with dask_client(None, workers) as client:
            outcome = Sweep(campaign, Store(Path(tmp) / "out", campaign, False), flights, client, batch=batch).run()
        total = time.perf_counter() - start
    return outcome.flight_s_now, total, outcome.wall_s


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--flights", type=int, default=256)
    p.add_argument("--serial", type=int, default=4, help="flights flown one at a time (the baseline)")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    p.add_argument("--batch", type=int, default=None, help="most flights per task (default gcs sweep's)")
    args = p.parse_args(argv)
    campaign = load_campaign(CAMPAIGN)
    print(f"# {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}; "
          f"{CAMPAIGN.name}: {args.flights} flights of {campaign.base['run']['duration_s']} s, "
          f"{args.workers} workers, {args.repeats} repeats; serial: the first {args.serial}")
    rates: dict[str, list[float]] = {"serial": [], "sweep": [], "sweep_flights": []}
    for r in range(args.repeats):
        flown, wall = serial(campaign, args.serial)
        rates["serial"].append(flown / wall)
        flown, total, flights_only = sweep(campaign, args.flights, args.workers, args.batch)
        rates["sweep"].append(flown / total)
        rates["sweep_flights"].append(flown / flights_only)
        print(f"repeat {r + 1}: serial {rates['serial'][-1]:.1f}, sweep {rates['sweep'][-1]:.1f} "
              f"(flights alone {rates['sweep_flights'][-1]:.1f}) flight-s per wall-s", flush=True)
    med = {k: statistics.median(v) for k, v in rates.items()}
    for key, label in (("serial", "one at a time, gcs run's path"), ("sweep", "gcs sweep, with cluster start/stop"),
                       ("sweep_flights", "gcs sweep, flights alone")):
        print(f"{label}: {med[key]:.1f} flight-s per wall-s (median; {min(rates[key]):.1f}..{max(rates[key]):.1f})")
    print(f"sweep / serial: {med['sweep'] / med['serial']:.1f}x (flights alone {med['sweep_flights'] / med['serial']:.1f}x); "
          f"target {TARGET:g} flight-s per wall-s: {med['sweep'] / TARGET:.0%} of it end to end, "
          f"{med['sweep_flights'] / TARGET:.0%} for the flights alone; load average now {os.getloadavg()[0]:.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
