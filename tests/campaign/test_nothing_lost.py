"""Nothing lost: Ctrl-C leaves a consistent dataset and report, SIGKILL loses only the flights in progress,
and ``--resume`` flies only what is missing, to the same rows as an uninterrupted sweep."""

import json
import os
import signal
import subprocess
import time
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from tests.campaign.support import env, gcs, rows, same_rows

WAIT_S = 120.0
FLIGHTS = 8


def _parts(out: Path) -> list[Path]:
    return sorted((out / "parts").glob("[0-9]*.parquet")) if (out / "parts").exists() else []


def _start(campaign: Path, out: Path, *extra: str) -> subprocess.Popen:
    return subprocess.Popen(gcs("sweep", str(campaign), "--out", str(out), "--workers", "1", "--flights",
                                str(FLIGHTS), *extra), env=env(), start_new_session=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _signal_after_parts(proc: subprocess.Popen, out: Path, sig: int, parts: int = 2) -> None:
    """Send ``sig`` to the sweep's whole process group (as a terminal's Ctrl-C does) once ``parts`` flights are in."""
    deadline = time.monotonic() + WAIT_S
    while len(_parts(out)) < parts and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    assert proc.poll() is None and len(_parts(out)) < FLIGHTS, "the sweep ended before it could be interrupted"
    os.killpg(proc.pid, sig)


def _finish(proc: subprocess.Popen) -> tuple[int, str, str]:
    try:
        out, err = proc.communicate(timeout=WAIT_S)
        return proc.returncode, out, err
    finally:
        try:
            os.killpg(proc.pid, signal.SIGKILL)  # whatever of the group is left (its Dask workers)
        except ProcessLookupError:
            pass


def _resume_and_check(campaign: Path, out: Path, reference: Path) -> None:
    before = {int(p.stem) for p in _parts(out)}
    code, _, err = _finish(_start(campaign, out, "--resume"))
    assert code == 0, err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["complete"] and summary["flights"]["written"] == FLIGHTS
    got = rows(out)
    missing = [r for r in got if r["flight"] not in before]
    assert summary["this_sweep"]["flown"] == sum(r["status"] == "flown" for r in missing)  # only those were flown
    assert [r["flight"] for r in got] == list(range(FLIGHTS))
    assert same_rows(got[:4], rows(reference))  # the first four are the reference campaign's


@pytest.mark.slow
def test_ctrl_c_leaves_a_consistent_dataset_and_resume_flies_the_rest(tmp_path, sweep_folder, two_workers):
    campaign, out = sweep_folder / "campaign.yaml", tmp_path / "out"
    proc = _start(campaign, out)
    _signal_after_parts(proc, out, signal.SIGINT)
    code, _, err = _finish(proc)
    assert code == 130, err
    assert "Traceback" not in err and "--resume flies the rest" in err
    written = len(_parts(out))
    table = pq.read_table(out / "flights.parquet").to_pylist()
    assert 2 <= written < FLIGHTS
    assert [r["flight"] for r in table] == [int(p.stem) for p in _parts(out)]
    summary = json.loads((out / "summary.json").read_text())
    assert not summary["complete"] and summary["flights"]["written"] == written
    assert f"**Incomplete:** {written} of {FLIGHTS} flights" in (out / "report.md").read_text()
    _resume_and_check(campaign, out, two_workers)


@pytest.mark.slow
def test_sigkill_loses_at_most_the_flights_in_progress(tmp_path, sweep_folder, two_workers):
    campaign, out = sweep_folder / "campaign.yaml", tmp_path / "out"
    proc = _start(campaign, out)
    _signal_after_parts(proc, out, signal.SIGKILL, parts=3)
    _finish(proc)
    parts = _parts(out)
    for part in parts:  # every part on disk is whole
        assert pq.read_table(part).num_rows == 1
    assert len(parts) >= 3  # the flights written before the kill are all there
    _resume_and_check(campaign, out, two_workers)


def test_a_folder_with_results_is_not_overwritten_without_resume(sweep_folder, two_workers):
    code = subprocess.run(gcs("sweep", str(sweep_folder / "campaign.yaml"), "--out", str(two_workers)),
                          env=env(), capture_output=True, text=True, timeout=WAIT_S)
    assert code.returncode == 1
    assert code.stderr.strip() == (f"gcs: --out {two_workers}: holds the results of campaign 'tiny'; pass --resume "
                                   "to fly what is missing, or choose another folder")
