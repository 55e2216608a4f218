"""The falsifier finds a planted weak spot with far fewer flights than random sampling.

The weak spot is a small ball of obstacle placements (0.022 % of the range)
where the barrier is crossed.  The flight is replaced by that synthetic
barrier through the engine's ``fly`` hook, so the test runs the real
engine, sampler and results folder in seconds.
"""

import math

import numpy as np
import pytest

from gcs.campaign.engine import Sweep
from gcs.campaign.flight import HEADLINE
from gcs.campaign.results import Store
from gcs.campaign.sampling import points_for, values
from mission.campaign import load_campaign
from tests.campaign.support import write_campaign

WEAK_SPOT = np.array([70.0, 20.0, 40.0])
RADIUS = 3.0
"""Ball of obstacle-0 centres where the barrier fails: (4/3) pi 3^3 / 80^3 = 0.022 % of the box, so random
sampling needs 1 / 0.00022 = 4500 flights on average to find it."""
CHANCE = 4 / 3 * math.pi * RADIUS**3 / 80.0**3
BOX = {"kind": "uniform", "low": 20.0, "high": 100.0}


def planted_barrier(centre) -> float:
    return float(np.linalg.norm(np.asarray(centre) - WEAK_SPOT) - RADIUS)


def synthetic_flight(data: dict, avoidance: str, observer: str) -> dict:
    """A flight's row whose barrier value is the planted one."""
    row = {k: math.nan for k in HEADLINE}
    row.update(barrier_m=planted_barrier(data["obstacles"][0]["center_m"]), duration_s=1.0, complete=True)
    row["failed"] = row["barrier_m"] < 0
    return row


def _campaign(folder, seed: int, sampler: dict, flights: int):
    folder.mkdir(exist_ok=True)
    return load_campaign(write_campaign(folder, seed=seed, sampler=sampler, flights=flights, parameters=[
        {"path": "obstacles[0].center_m", "distribution": BOX}]))


@pytest.fixture(scope="module")
def client():
    from distributed import Client
    with Client(processes=False, n_workers=1, threads_per_worker=4, dashboard_address=None) as c:
        yield c


def _first_hit_random(tmp_path, seed: int, limit: int = 20_000) -> int:
    campaign = _campaign(tmp_path, seed, {"kind": "random"}, 1)
    gen = points_for(campaign)
    for i in range(limit):
        centre = [values(campaign, gen.point(i))[f"obstacles[0].center_m[{k}]"] for k in range(3)]
        if planted_barrier(centre) < 0:
            return i + 1
    return limit


@pytest.mark.parametrize("seed", [1, 2])
def test_the_falsifier_finds_the_weak_spot_with_far_fewer_flights_than_random(tmp_path, client, seed):
    flights = 240
    campaign = _campaign(tmp_path, seed, {"kind": "falsifier", "population": 20}, flights)
    out = Sweep(campaign, Store(tmp_path / "out", campaign, False), flights, client, fly=synthetic_flight).run()
    hits = sorted(i for i, r in out.rows.items() if r["failed"])
    assert hits, "the falsifier never found the weak spot"
    best = [h["best_so_far"] for h in out.history]
    assert best == sorted(best, reverse=True) and best[-1] < 0  # it converges onto the spot
    random_first = _first_hit_random(tmp_path / "random", seed)
    print(f"seed {seed}: falsifier's first failure at flight {hits[0] + 1}, random's at {random_first}")
    assert hits[0] + 1 < 0.1 / CHANCE  # a tenth of random sampling's mean
    assert random_first > 3 * (hits[0] + 1), (hits[0], random_first)
    # and it keeps finding it: most of the last generation fails, as almost no random flight does
    last = [out.rows[i]["failed"] for i in range(flights - 20, flights)]
    assert sum(last) >= 10
