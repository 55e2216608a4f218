"""``gcs sweep --scheduler`` on a real Dask cluster on 127.0.0.1: the same rows as the embedded cluster, and a
campaign that survives the death of a worker with every flight written exactly once."""

import os
import signal
import subprocess
import sys
import time
from contextlib import contextmanager

import pytest

from tests.campaign.support import env, gcs, rows, same_rows
from tests.ports import free_port

WAIT_S = 120.0


@contextmanager
def cluster(workers: int = 2):
    """A ``dask scheduler`` and ``workers`` single-threaded ``dask worker`` processes on 127.0.0.1, without
    nannies (a killed worker stays dead); every process is killed on the way out."""
    port = free_port(__import__("socket").SOCK_STREAM)
    address = f"tcp://127.0.0.1:{port}"
    dask = [sys.executable, "-m", "dask"]
    procs = [subprocess.Popen(dask + ["scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"],
                              env=env(), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                              start_new_session=True)]
    try:
        for _ in range(workers):
            procs.append(subprocess.Popen(dask + ["worker", address, "--host", "127.0.0.1", "--nthreads", "1",
                                                  "--no-nanny", "--no-dashboard"], env=env(),
                                          stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                          start_new_session=True))
        from distributed import Client
        with Client(address, timeout=WAIT_S) as client:
            client.wait_for_workers(workers, timeout=WAIT_S)
        yield address, procs[1:]
    finally:
        for proc in procs:
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=WAIT_S)


@pytest.mark.slow
def test_a_campaign_on_a_dask_cluster_gives_the_rows_of_the_embedded_one(tmp_path, sweep_folder, two_workers):
    with cluster() as (address, _):
        done = subprocess.run(gcs("sweep", str(sweep_folder / "campaign.yaml"), "--out", str(tmp_path / "out"),
                                  "--scheduler", address), env=env(), capture_output=True, text=True, timeout=WAIT_S)
    assert done.returncode == 0, done.stderr
    assert same_rows(rows(tmp_path / "out"), rows(two_workers))


@pytest.mark.slow
def test_a_campaign_completes_when_a_worker_dies_with_every_flight_written_once(tmp_path, sweep_folder,
                                                                                two_workers):
    out, flights = tmp_path / "out", 8
    with cluster() as (address, workers):
        proc = subprocess.Popen(gcs("sweep", str(sweep_folder / "campaign.yaml"), "--out", str(out), "--scheduler",
                                    address, "--flights", str(flights)), env=env(), stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True, start_new_session=True)
        try:
            deadline = time.monotonic() + WAIT_S
            parts = lambda: list((out / "parts").glob("[0-9]*.parquet")) if (out / "parts").exists() else []
            while len(parts()) < 2 and proc.poll() is None and time.monotonic() < deadline:
                time.sleep(0.05)
            assert proc.poll() is None and len(parts()) < flights, "the campaign ended before a worker could die"
            os.killpg(workers[0].pid, signal.SIGKILL)  # mid-campaign: it is flying a flight
            _, stderr = proc.communicate(timeout=WAIT_S)
        finally:
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 0, stderr
    got = rows(out)
    assert [r["flight"] for r in got] == list(range(flights))
    assert all(r["status"] in ("flown", "invalid") for r in got)
    assert same_rows(got[:4], rows(two_workers))
