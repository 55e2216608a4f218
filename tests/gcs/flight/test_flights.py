"""A series of lockstep flights in forked processes: the same records, Ctrl-C and errors as in one process."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from gcs.bench.realtime import stop
from gcs.flight import assemble, flights
from gcs.link.errors import LinkError
from mission import load_mission
from tests.conftest import mission_variant
from tests.test_end_to_end import held_at_the_end

CONFIGS = [assemble.Configuration("cbf", "ido"), assemble.Configuration("apf", "ido"),
           assemble.Configuration("cbf", "none")]


@pytest.fixture
def short(tmp_path):
    return load_mission(mission_variant(tmp_path, "paper.yaml", run={"duration_s": 2.0}))


def test_forked_flights_give_the_records_of_one_process_in_order(short):
    seen = []
    forked = flights.fly_all(short, CONFIGS, progress=lambda name, f: seen.append((name, f)), workers=2)
    serial = flights.fly_all(short, CONFIGS, workers=1)
    assert list(forked) == list(serial) == [c.name for c in CONFIGS]
    for name in serial:
        np.testing.assert_array_equal(forked[name].position, serial[name].position)
        np.testing.assert_array_equal(forked[name].thrust, serial[name].thrust)
        assert forked[name].complete and forked[name].link == serial[name].link
    assert {name for name, _ in seen} == set(serial) and (CONFIGS[-1].name, 1.0) in seen


def test_an_error_in_a_flight_process_reaches_the_caller(short, monkeypatch):
    def broken(mission, tlog=None, **kwargs):
        raise LinkError("lockstep: the emulator would not answer")
    monkeypatch.setattr(flights, "lockstep_transport", broken)
    with pytest.raises(LinkError, match="the emulator would not answer"):
        flights.fly_all(short, CONFIGS, workers=2)


def test_ctrl_c_stops_the_forked_series_holds_and_writes_what_was_flown(tmp_path):
    mission = mission_variant(tmp_path, "paper.yaml", run={"duration_s": 600.0})
    out, err = tmp_path / "out", tmp_path / "gcs.err"
    with open(err, "w") as fh:
        gcs = subprocess.Popen([sys.executable, "-m", "gcs.cli", "compare", str(mission), "--out", str(out)],
                               stdout=subprocess.DEVNULL, stderr=fh)
        try:
            live = tmp_path / "out.inflight"
            deadline = time.monotonic() + 60
            while time.monotonic() < deadline and not all(
                    (live / f"{c}.telemetry.csv").exists() and (live / f"{c}.telemetry.csv").stat().st_size > 5000
                    for c in ("robust_ido", "cbf_ido")):
                time.sleep(0.1)
            gcs.send_signal(signal.SIGINT)  # to the parent only, as `kill -INT` does
            status = gcs.wait(timeout=90)
        finally:
            stop(gcs)
    assert status == 130, err.read_text()
    doc = json.loads((out / "metrics.json").read_text())
    assert doc["complete"] is False and list(doc["runs"]) == ["robust_ido"]  # the series ends at its first stop
    assert doc["runs"]["robust_ido"]["complete"] is False
    assert held_at_the_end(out / "robust_ido.tlog") == {1, 2, 3, 4}  # every vehicle sent to HOLD, and accepting
    assert not (tmp_path / "out.inflight").exists()
    assert "Traceback" not in err.read_text()


def test_a_flight_runs_blas_on_one_thread_and_gives_the_threads_back(short):
    import threadpoolctl

    from gcs.flight.embedded import lockstep_transport
    from gcs.flight.runner import fly

    def blas_threads():
        return {pool["num_threads"] for pool in threadpoolctl.threadpool_info() if pool["user_api"] == "blas"}

    with threadpoolctl.threadpool_limits(2, user_api="blas"):  # as on a 2-core machine, whatever this one has
        seen = []
        transport = lockstep_transport(short)
        try:
            fly(short, assemble.Configuration("robust", "ido"), transport, on_start=lambda _: seen.append(blas_threads()))
        finally:
            transport.close()
        assert seen == [{1}]  # under load, OpenBLAS's spinning threads made small calls 100x slower
        assert blas_threads() == {2}
