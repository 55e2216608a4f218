"""``gcs sweep`` on Dask: the same rows for any worker count, the worst flights reproduce with ``gcs run``."""

import json
import math

import pytest

from gcs.campaign.flight import HEADLINE, row_of
from gcs.cli import main
from gcs.flight import assemble
from gcs.flight.flights import fly_all
from gcs.results.metrics import run_metrics
from mission import load_mission
from tests.campaign.support import rows, same_rows


def test_results_are_the_same_for_one_worker_as_for_two(sweep_folder, two_workers):
    folder = sweep_folder
    campaign = folder / "campaign.yaml"
    assert main(["sweep", str(campaign), "--out", str(folder / "one"), "--workers", "1"]) == 0
    one, two = rows(folder / "one"), rows(two_workers)
    assert len(one) == 4 and same_rows(one, two)
    status = [r["status"] for r in one]
    assert "flown" in status and "invalid" in status  # the tiny campaign samples both


def test_a_row_per_flight_with_its_seed_parameters_and_metrics(two_workers):
    table = rows(two_workers)
    assert [r["flight"] for r in table] == [0, 1, 2, 3]
    flown = [r for r in table if r["status"] == "flown"]
    for r in flown:
        assert r["min_separation_m"] > 0 and r["collisions"] == 0 and r["duration_s"] == pytest.approx(2.0)
        assert set(HEADLINE) <= set(r) and "vehicles[3].position_m[2]" in r
    invalid = [r for r in table if r["status"] == "invalid"]
    assert all(r["disturbance.input.amplitude[0]"] > 2.0 and "beyond input_bound" in r["problem"] for r in invalid)
    assert all(r["min_separation_m"] is None for r in invalid)  # not flown
    summary = json.loads((two_workers / "summary.json").read_text())
    assert summary["complete"] and summary["flights"] == {"written": 4, "flown": len(flown),
                                                          "invalid": len(invalid), "error": 0, "lost_tasks": []}
    report = (two_workers / "report.md").read_text()
    assert "## Samples not flown" in report and f"flight {invalid[0]['flight']} (invalid)" in report
    assert "at most" in report and "Wilson" in report
    for png in ("failure_rate", "margins", "parameters_01"):
        assert (two_workers / "figures" / f"{png}.png").stat().st_size > 1000
    page = (two_workers / "report.html").read_text()  # the same report as one page, its figures inlined
    assert "Wilson" in page and page.count('src="data:image/png;base64,') == report.count("](figures/")


def _same(a: float, b: float) -> bool:
    """Equal, or both NaN."""
    return a == b or (math.isnan(a) and math.isnan(b))


def test_the_worst_flight_file_reproduces_the_campaign_row_with_gcs_run(two_workers):
    by_index = {r["flight"]: r for r in rows(two_workers)}
    summary = json.loads((two_workers / "summary.json").read_text())
    worst = summary["worst"][0]
    path = two_workers / worst["file"]
    mission = load_mission(path)  # gcs run's loader and checks
    assemble.check(mission, str(path))
    record = fly_all(mission, [assemble.Configuration("cbf", "ido")])["cbf_ido"]  # gcs run's flight
    again = row_of(run_metrics(record), mission)
    row = by_index[worst["flight"]]
    assert row["barrier_m"] == min(r["barrier_m"] for r in by_index.values() if r["status"] == "flown")
    for key, value in again.items():
        assert _same(value, row[key]), (key, value, row[key])


def test_the_batch_flag_sets_the_flights_per_task_and_the_rows_stay_the_same(sweep_folder, two_workers,
                                                                               monkeypatch):
    from gcs.campaign import engine

    seen = []
    tasks = engine.Sweep._tasks

    def spy(self, todo):
        out = tasks(self, todo)
        seen.append((self.batch, [len(t) for t in out]))
        return out

    monkeypatch.setattr(engine.Sweep, "_tasks", spy)
    campaign = sweep_folder / "campaign.yaml"
    assert main(["sweep", str(campaign), "--out", str(sweep_folder / "alone"), "--workers", "1",
                 "--batch", "1"]) == 0
    assert seen and all(batch == 1 and set(sizes) <= {1} for batch, sizes in seen)
    assert same_rows(rows(sweep_folder / "alone"), rows(two_workers))


def test_the_batch_flag_refuses_zero(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["sweep", "campaign.yaml", "--out", "out", "--batch", "0"])
    assert exc.value.code == 2 and "'0' must be at least 1" in capsys.readouterr().err


def test_the_batch_flags_default_is_the_flight_codes():
    from gcs.campaign.command import BATCH_SIZE
    from gcs.flight.batch import BATCH_SIZE as FLIGHT_BATCH_SIZE

    assert BATCH_SIZE == FLIGHT_BATCH_SIZE
