"""Nothing flown is lost: the live logs while a flight runs, SIGKILL, Ctrl-C in lockstep.

During a flight `gcs run` keeps its tlog and a live telemetry table in a
visible in-flight folder beside the destination, flushed at least once a
second of wall time.  A killed run leaves that folder, readable: the tlog
parses with pymavlink and every complete line of the table parses.  The
subprocess tests bound every wait and kill what they start in ``finally``.
"""

from __future__ import annotations

import csv
import io
import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from gcs.bench.realtime import stop
from gcs.flight import assemble
from gcs.flight.embedded import lockstep_transport
from gcs.flight.flights import fly_all, write_results
from gcs.flight.runner import fly
from gcs.link.network import Tlog
from gcs.results import report
from gcs.results.live import SUFFIX, LiveTable, holds_flight
from gcs.results.output import FLUSH_INTERVAL_S, FlushPolicy, OutputError, inflight_directory
from mission import load_mission
from tests.conftest import mission_variant, tlog_messages
from tests.test_end_to_end import held_at_the_end

RUN = "cbf_ido"
NAMES = {"UAV1", "UAV2", "UAV3", "UAV4"}


class FakeClock:
    def __init__(self):
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


# -- the flush policy, the tlog and the live table, with an injected clock ---------------
def test_flush_policy_goes_by_its_clock_and_restarts_at_each_flush():
    """Pins nothing-lost: the flush policy is due once its interval has passed, by its own clock."""
    clock = FakeClock()
    policy = FlushPolicy(1.0, clock)
    answers = []
    for t in (0.0, 0.5, 0.999, 1.0, 1.2, 1.999, 2.0, 5.0, 5.5):
        clock.t = t
        answers.append(policy.due())
    assert answers == [False, False, False, True, False, False, True, True, False]


@pytest.mark.parametrize("interval", [0.0, -1.0, float("nan")])
def test_flush_policy_refuses_a_non_positive_interval(interval):
    """Pins nothing-lost: a flush interval that would never flush is refused."""
    with pytest.raises(ValueError, match="flush interval must be positive"):
        FlushPolicy(interval)


def test_tlog_hands_its_buffer_to_the_os_when_the_policy_says(tmp_path):
    """Pins nothing-lost: the tlog reaches the OS at every flush the policy calls."""
    clock = FakeClock()
    log = Tlog(tmp_path / "x.tlog", clock=lambda: 100.0, flush_policy=FlushPolicy(1.0, clock))
    packet = bytes(range(20))
    try:
        for _ in range(10):
            log.write(packet)
        assert (tmp_path / "x.tlog").stat().st_size == 0  # still in the process's buffer
        clock.t = 1.0
        log.write(packet)
        assert (tmp_path / "x.tlog").stat().st_size == 11 * 28
        log.write(packet)
        assert (tmp_path / "x.tlog").stat().st_size == 11 * 28  # the interval restarted
    finally:
        log.close()
    assert (tmp_path / "x.tlog").stat().st_size == 12 * 28


@pytest.fixture(scope="module")
def short_mission(tmp_path_factory):
    return load_mission(mission_variant(tmp_path_factory.mktemp("m"), "paper.yaml", run={"duration_s": 3.0}))


def test_live_table_writes_on_the_policy_and_ends_with_the_rows_of_telemetry_csv(short_mission, tmp_path):
    """Every 10th tick on the injected clock the ticks so far are on disk; at the end, exactly telemetry.csv's rows.

    Pins nothing-lost: the live table is on disk at each flush and ends as telemetry.csv.
    """
    clock = FakeClock()
    table = LiveTable(tmp_path / f"{RUN}{SUFFIX}", RUN, FlushPolicy(10.0, clock))
    on_disk = []

    def sink(ticks, flown):
        clock.t = float(ticks)
        table(ticks, flown)
        on_disk.append(len(table.path.read_text().splitlines()) - 1)

    transport = lockstep_transport(short_mission)
    try:
        rec = fly(short_mission, assemble.Configuration("cbf", "ido"), transport, sink=sink)
    finally:
        transport.close()
    n = len(short_mission.vehicles)
    ticks = np.arange(1, len(on_disk) + 1)
    np.testing.assert_array_equal(on_disk, n * 10 * (ticks // 10))
    assert len(on_disk) == len(rec.time) == 151
    table.close()
    assert table.path.read_text() == report.telemetry_csv({RUN: rec})


def test_telemetry_rows_quote_names_as_csv_does(tmp_path):
    """Pins nothing-lost: live rows stay whole CSV rows whatever the vehicle names."""
    path = mission_variant(tmp_path, "paper.yaml", run={"duration_s": 0.1})
    data = yaml.safe_load(path.read_text())
    data["vehicles"][0]["name"] = 'UAV,1 "lead"'
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    mission = load_mission(path)
    transport = lockstep_transport(mission)
    try:
        rec = fly(mission, assemble.Configuration("cbf", "ido"), transport)
    finally:
        transport.close()
    rows = list(csv.reader(io.StringIO(report.telemetry_csv({"a,b": rec}))))
    assert rows[0] == report.TELEMETRY_COLUMNS
    assert {r[0] for r in rows[1:]} == {"a,b"}
    assert rows[1][2] == 'UAV,1 "lead"' and rows[2][2] == "UAV2"
    assert all(len(r) == len(report.TELEMETRY_COLUMNS) for r in rows)


def test_live_logs_stay_in_the_folder_until_the_results_are_in_place(short_mission, tmp_path):
    """Pins nothing-lost: the live logs go only once the results are in place."""
    live = tmp_path / "live"
    live.mkdir()
    records = fly_all(short_mission, [assemble.Configuration("cbf", "ido")], tlog_dir=live)
    assert holds_flight(live)
    assert (live / f"{RUN}{SUFFIX}").read_text() == report.telemetry_csv(records)
    write_results(tmp_path / "out", short_mission, "m.yaml", records)
    assert (live / f"{RUN}.tlog").read_bytes() == (tmp_path / "out" / f"{RUN}.tlog").read_bytes()
    assert (tmp_path / "out" / "telemetry.csv").read_text() == (live / f"{RUN}{SUFFIX}").read_text()


def test_results_telemetry_is_the_same_from_the_live_tables_or_formatted_afresh(short_mission, tmp_path):
    """write_results takes each run's rows from its live table where that holds every tick, else formats them.

    Pins nothing-lost: the results written from the live tables equal those formatted afresh.
    """
    live = tmp_path / "live"
    live.mkdir()
    records = fly_all(short_mission, [assemble.Configuration("cbf", "ido")], tlog_dir=live)
    [rec] = records.values()
    assert rec.telemetry == live / f"{RUN}{SUFFIX}"
    expected = report.telemetry_csv(records)
    write_results(tmp_path / "from-live", short_mission, "m.yaml", records)
    assert (tmp_path / "from-live" / "telemetry.csv").read_text() == expected
    rec.telemetry = None  # as for a run whose live table missed ticks (a flight interrupted between the two)
    write_results(tmp_path / "formatted", short_mission, "m.yaml", records)
    assert (tmp_path / "formatted" / "telemetry.csv").read_text() == expected


def test_inflight_folders_are_visible_and_never_reuse_a_left_one(tmp_path):
    """Pins nothing-lost: a killed run's in-flight folder is never reused or overwritten."""
    first = inflight_directory(tmp_path / "runs" / "paper")
    second = inflight_directory(tmp_path / "runs" / "paper")
    assert (first.name, second.name) == ("paper.inflight", "paper.inflight-2")
    assert not holds_flight(first)
    (tmp_path / "file").write_text("")
    with pytest.raises(OutputError, match="cannot write beside .*file/out"):
        inflight_directory(tmp_path / "file" / "out")


# -- gcs run in a subprocess ---------------------------------------------------------------
def _start(mission: Path, out: Path, err: Path):
    with open(err, "w") as fh:
        return subprocess.Popen([sys.executable, "-m", "gcs.cli", "run", "--avoidance", "cbf", str(mission), "--out", str(out)],
                                stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=fh)


def _wait(condition, timeout_s: float, poll_s: float = 0.01):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        value = condition()
        if value:
            return value
        time.sleep(poll_s)
    return condition()


def _live_folder(err: Path) -> Path | None:
    for line in err.read_text().splitlines():
        if line.startswith("gcs: live log in "):
            return Path(line[len("gcs: live log in "):])
    return None


def _size(path: Path) -> int:
    return path.stat().st_size if path.exists() else 0


def _last_time(data: bytes) -> float:
    """The mission time of the last complete row of a live table's bytes."""
    return float(data[: data.rfind(b"\n")].rsplit(b"\n", 1)[-1].split(b",")[1])


def _complete_rows(path: Path) -> list[list[str]]:
    """Every complete line of a live table, parsed; asserts each one is a whole row."""
    text = path.read_text()
    header, *rows = list(csv.reader(io.StringIO(text[: text.rfind("\n") + 1])))
    assert header == report.TELEMETRY_COLUMNS
    for row in rows:
        assert len(row) == len(header) and row[0] == RUN and row[2] in NAMES, row
        assert np.isfinite(float(row[1])), row
        [float(x) for x in row[3:]]
    return rows


def _watch_then_kill(gcs, err: Path, watch_s: float = 2.5) -> dict:
    """Wait for the flight, watch the live table grow for ``watch_s``, SIGKILL ``gcs``; what was seen."""
    live = _wait(lambda: _live_folder(err), 60)
    assert live is not None, err.read_text()
    table, tlog = live / f"{RUN}{SUFFIX}", live / f"{RUN}.tlog"
    assert _wait(lambda: holds_flight(live), 60), err.read_text()
    grew = [(time.monotonic(), _size(table))]  # (wall time, size) each time the table is seen to grow
    watch_until = time.monotonic() + watch_s
    while time.monotonic() < watch_until and gcs.poll() is None:
        size = _size(table)
        if size > grew[-1][1]:
            grew.append((time.monotonic(), size))
        time.sleep(0.005)
    seen_table, seen_tlog = table.read_bytes(), tlog.read_bytes()
    gcs.send_signal(signal.SIGKILL)
    killed = time.monotonic()
    assert gcs.wait(timeout=10) == -signal.SIGKILL
    return dict(live=live, table=table, tlog=tlog, grew=grew, killed=killed, seen_table=seen_table,
                seen_tlog=seen_tlog)


def _check_after_kill(seen: dict, label: str) -> float:
    """The live logs after a SIGKILL: flushed on time, nothing on disk vanished, everything complete reads.

    Returns the flight's pace, mission seconds per wall second.
    """
    table, tlog, grew = seen["table"], seen["tlog"], seen["grew"]
    # flushed on time: the table grew several times, never more than a second apart, the last within a second
    gaps = np.diff([t for t, _ in grew])
    assert len(grew) >= 3 and gaps.max() <= 1.0, gaps
    unwritten_wall_s = seen["killed"] - grew[-1][0]
    assert unwritten_wall_s <= 1.0
    assert table.read_bytes().startswith(seen["seen_table"]) and tlog.read_bytes().startswith(seen["seen_tlog"])
    rows = _complete_rows(table)
    t_rows = np.array([float(r[1]) for r in rows])
    assert np.all(np.diff(t_rows) >= 0) and len(rows) % 4 == 0
    messages = tlog_messages(tlog)  # pymavlink reads the tlog up to its last whole packet
    assert len(messages) > 500
    # what the kill cost, in seconds of flight: the flight's pace (mission s per wall s) times the unwritten wall time
    data = seen["seen_table"]
    pace = (_last_time(data[: grew[-1][1]]) - _last_time(data[: grew[1][1]])) / (grew[-1][0] - grew[1][0])
    lost_s = unwritten_wall_s * pace
    rate = len(messages) / (messages[-1]._timestamp - messages[0]._timestamp)
    print(f"\nSIGKILL, {label}: {t_rows[-1]:.2f} s of flight in the table, {len(messages)} packets in the tlog; "
          f"pace {pace:.2f}x real time; last flush {unwritten_wall_s:.3f} s of wall before the kill = "
          f"{lost_s:.2f} s of flight, about {lost_s * rate:.0f} packets; flush gaps max {gaps.max():.3f} s, "
          f"median {np.median(gaps):.3f} s")
    return pace


@pytest.fixture
def long_paper(tmp_path):
    """Longer than any of these tests waits: the flight is always stopped mid-way."""
    return mission_variant(tmp_path, "paper.yaml", run={"duration_s": 120.0})


def test_sigkill_in_lockstep_leaves_readable_live_logs_lacking_at_most_a_second(long_paper, tmp_path):
    """Pins nothing-lost under SIGKILL in lockstep: readable live logs lacking at most a second of wall time."""
    out, err = tmp_path / "out", tmp_path / "gcs.err"
    gcs = _start(long_paper, out, err)
    try:
        seen = _watch_then_kill(gcs, err)
    finally:
        stop(gcs)
    pace = _check_after_kill(seen, "lockstep")
    # a lockstep tlog is stamped in mission time: it reaches as far as the table, give or take a flush interval
    messages = tlog_messages(seen["tlog"])
    span_s = messages[-1]._timestamp - messages[0]._timestamp
    assert abs(span_s - _last_time(seen["table"].read_bytes())) <= 2 * FLUSH_INTERVAL_S * pace + 0.1
    # the in-flight folder is left for the user, and no results folder, whole or partial, exists
    live = seen["live"]
    assert live.is_dir() and live.parent == tmp_path and live.name == "out.inflight"
    assert not out.exists() and not list(tmp_path.glob(".out*"))


def test_sigkill_in_real_time_leaves_readable_live_logs_lacking_at_most_a_second(tmp_path):
    """Pins nothing-lost under SIGKILL in real time: readable live logs lacking at most a second of wall time."""
    from tests.interop.conftest import free_udp_ports, plant_sim_process

    mission = mission_variant(tmp_path, "paper.yaml", run={"duration_s": 20.0})
    base = free_udp_ports(4)
    out, err = tmp_path / "out", tmp_path / "gcs.err"
    urls = [arg for i in range(4) for arg in ("--connect", f"udpin:127.0.0.1:{base + i}")]
    with plant_sim_process(tmp_path / "plant.log", "--base-port", base, mission=mission), open(err, "w") as fh:
        gcs = subprocess.Popen([sys.executable, "-m", "gcs.cli", "run", "--avoidance", "cbf", str(mission), "--out", str(out), *urls],
                               stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=fh)
        try:
            seen = _watch_then_kill(gcs, err)
        finally:
            stop(gcs)
    pace = _check_after_kill(seen, "real time")
    assert 0.5 < pace < 1.5  # paced by the vehicles' clock
    assert seen["live"].is_dir() and not out.exists()


def test_ctrl_c_in_lockstep_holds_writes_incomplete_results_and_removes_the_live_logs(long_paper, tmp_path):
    """Pins nothing-lost on Ctrl-C: the vehicles hold, what was flown is written as incomplete, the live logs go."""
    out, err = tmp_path / "out", tmp_path / "gcs.err"
    gcs = _start(long_paper, out, err)
    try:
        live = _wait(lambda: _live_folder(err), 60)
        assert live is not None, err.read_text()
        assert _wait(lambda: holds_flight(live), 60), err.read_text()
        time.sleep(1.0)
        seen = len(_complete_rows(live / f"{RUN}{SUFFIX}"))
        gcs.send_signal(signal.SIGINT)
        status = gcs.wait(timeout=120)
    finally:
        stop(gcs)
    text = err.read_text()
    assert status == 130, text
    assert "interrupted; writing what was flown" in text and "Traceback" not in text
    doc = json.loads((out / "metrics.json").read_text())
    assert doc["complete"] is False and doc["runs"][RUN]["complete"] is False
    assert held_at_the_end(out / f"{RUN}.tlog") == {1, 2, 3, 4}
    header, *rows = (out / "telemetry.csv").read_text().splitlines()
    assert len(rows) >= seen > 0  # the results hold at least what the live table had
    assert not live.exists() and sorted(p.name for p in tmp_path.iterdir()) == sorted(
        ["gcs.err", "out", long_paper.name])
