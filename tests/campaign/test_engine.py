"""The engine with a synthetic flight (the ``fly`` hook) on an in-process Dask cluster: errors are rows,
a campaign can be extended with --flights on resume, and a folder of another campaign is refused."""

import math

import pytest

from gcs.campaign.engine import Sweep
from gcs.campaign.flight import HEADLINE
from gcs.campaign.results import Store
from gcs.results.output import OutputError
from mission.campaign import load_campaign
from tests.campaign.support import same_rows, write_campaign


def synthetic_flight(data: dict, avoidance: str, observer: str) -> dict:
    amplitude = data["disturbance"]["input"]["amplitude"][0]
    if amplitude < 0.8:
        raise ValueError(f"planted error at amplitude {amplitude:.3f}")
    row = {k: math.nan for k in HEADLINE}
    row.update(barrier_m=amplitude, duration_s=2.0, complete=True, failed=False)
    return row


def test_a_flight_that_raises_is_a_row_with_its_error_and_the_sweep_goes_on(tmp_path, client):
    campaign = load_campaign(write_campaign(tmp_path, flights=12))
    out = Sweep(campaign, Store(tmp_path / "out", campaign, False), 12, client, fly=synthetic_flight).run()
    errors = [r for r in out.rows.values() if r["status"] == "error"]
    assert out.complete and len(out.rows) == 12 and errors
    assert all(r["problem"].startswith("ValueError: planted error at amplitude") for r in errors)


def test_resume_extends_a_campaign_and_refuses_another_one(tmp_path, client):
    campaign = load_campaign(write_campaign(tmp_path, flights=4))
    store = Store(tmp_path / "out", campaign, False)
    Sweep(campaign, store, 4, client, fly=synthetic_flight).run()
    first = store.done()
    more = Sweep(campaign, Store(tmp_path / "out", campaign, True), 10, client, fly=synthetic_flight).run()
    assert sorted(more.rows) == list(range(10))
    assert more.flown_now == sum(r["status"] == "flown" for i, r in more.rows.items() if i >= 4)
    assert same_rows([more.rows[i] for i in range(4)], [first[i] for i in range(4)])  # kept, not flown again
    other = load_campaign(write_campaign(tmp_path, seed=8))
    with pytest.raises(OutputError, match="holds the results of a different campaign"):
        Store(tmp_path / "out", other, True)
    with pytest.raises(OutputError, match="pass --resume to fly what is missing"):
        Store(tmp_path / "out", campaign, False)
