"""Campaign throughput: flight-seconds per wall-second of a batch of flights against the same flights alone.

The flights are those of ``campaign/paper-mc.yaml`` (the full 31.6 s paper mission, the robust filter with
the IDO).  Each repeat, interleaved in this process, on one core:

- *alone*: the first ``alone`` flights flown one at a time through ``gcs run``'s path
  (:func:`gcs.campaign.flight.fly_flight`: MAVLink bytes against the embedded emulator in lockstep);
- *batch*: ``flights`` flights flown as one batch (:func:`gcs.campaign.flight.fly_flights`), as a
  ``gcs sweep`` worker flies them, rows and metrics included.

A sweep runs one such worker per core (``benchmarks/campaign.py`` times whole sweeps on a Dask cluster).
Each figure is a median over the repeats; the ratio is batch / alone of the medians.
"""

from __future__ import annotations

import math
import statistics
import time
from collections.abc import Callable
from pathlib import Path

CAMPAIGN = Path(__file__).resolve().parents[2] / "campaign" / "paper-mc.yaml"
TARGET = 100.0
"""Flight-seconds per wall-second a campaign of the paper mission should reach on two cores."""


def flights_of(count: int, path: Path = CAMPAIGN) -> tuple[list[dict], str, str]:
    """The first ``count`` valid sampled missions of a campaign, with its avoidance and observer."""
    from mission.campaign import load_campaign

    from ..campaign.engine import sample  # the campaign code (scipy.stats) only when this part runs
    from ..campaign.sampling import points_for
    campaign = load_campaign(path)
    points = points_for(campaign)
    out, index = [], 0
    while len(out) < count and index < 100 * count:
        row, data = sample(campaign, index, points.point(index))
        if row.get("status") != "invalid":
            out.append(data)
        index += 1
    return out, campaign.spec.avoidance, campaign.spec.observer


def measure(flights: int, alone: int, repeats: int, say: Callable[[str], None] = lambda text: None,
            path: Path = CAMPAIGN) -> dict:
    """Flight-s per wall-s of ``flights`` flights in one batch and of ``alone`` of them one at a time; medians."""
    from ..campaign.flight import fly_flight, fly_flights

    datas, avoidance, observer = flights_of(flights, path)
    batch_rates, alone_rates = [], []
    for r in range(repeats):
        say(f"campaign: {len(datas)} flights in one batch (repeat {r + 1} of {repeats})")
        start = time.perf_counter()
        rows = fly_flights(datas, avoidance, observer)
        wall = time.perf_counter() - start
        batch_rates.append(sum(_flown(row) for row in rows) / wall)
        say(f"campaign: {alone} flights one at a time (repeat {r + 1} of {repeats})")
        start = time.perf_counter()
        flown = sum(_flown(fly_flight(data, avoidance, observer)) for data in datas[:alone])
        alone_rates.append(flown / (time.perf_counter() - start))
    batch, one = statistics.median(batch_rates), statistics.median(alone_rates)
    return {"campaign": path.name, "flight_s": datas[0]["run"]["duration_s"], "avoidance": avoidance,
            "observer": observer, "batch_flights": len(datas), "alone_flights": alone, "repeats": repeats,
            "batch_flight_s_per_wall_s": batch, "batch_spread": [min(batch_rates), max(batch_rates)],
            "alone_flight_s_per_wall_s": one, "alone_spread": [min(alone_rates), max(alone_rates)],
            "batch_over_alone": batch / one, "target_flight_s_per_wall_s_two_cores": TARGET,
            "two_cores_flight_s_per_wall_s_at_most": 2 * batch}


def _flown(row: dict) -> float:
    duration = row.get("duration_s", math.nan)
    return duration if isinstance(duration, float) and math.isfinite(duration) else 0.0
