"""`gcs run` and `gcs compare` as a user runs them: the files they write, and what they never leave behind."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
import yaml

from gcs import cli
from gcs.flight import flights
from gcs.flight.embedded import lockstep_pair
from tests.conftest import MISSIONS, mission_variant

PNG = b"\x89PNG\r\n\x1a\n"
FOLLOWER_KEYS = {"ido_coverage", "disturbance_rmse", "tracking_mae", "tracking_rmse", "avoidance_window_s",
                 "min_clearance_m", "min_separation_m", "collisions", "formation_converged_s",
                 "final_slot_error_m", "input_envelope", "qp"}


@pytest.fixture
def short_paper(tmp_path):
    """The paper mission cut to 19 s: long enough to reach the first obstacles."""
    return mission_variant(tmp_path, "paper.yaml", run={"duration_s": 19.0})


@pytest.fixture
def brief_paper(tmp_path):
    """The paper mission cut to 3 s, for what a flight writes rather than how it flies."""
    return mission_variant(tmp_path, "paper.yaml", run={"duration_s": 3.0})


def test_compare_writes_the_report(short_paper, tmp_path, capsys):
    out = tmp_path / "out"
    assert cli.main(["compare", str(short_paper), "--out", str(out)]) == 0
    doc = json.loads((out / "metrics.json").read_text())
    assert set(doc["runs"]) == {"robust_ido", "cbf_ido", "apf_ido", "cbf_eso", "cbf_none"}
    for run in doc["runs"].values():
        assert set(run["followers"]) == {"UAV1", "UAV2", "UAV3", "UAV4"}
        for f in run["followers"].values():
            assert FOLLOWER_KEYS <= set(f)
        assert run["complete"] is True
    assert doc["runs"]["cbf_ido"]["qp"]["solves"] > 0
    assert {"p50", "p99", "max"} <= set(doc["runs"]["cbf_ido"]["qp"]["solve_time_ms"])
    tables = (out / "tables.md").read_text()
    assert "Table 3" in tables and "Table 4" in tables and "4.71" in tables  # printed values beside ours
    report = (out / "report.md").read_text()
    figures = sorted((out / "figures").glob("*.png"))
    assert len(figures) >= 9
    for fig in figures:
        assert fig.read_bytes()[:8] == PNG
        assert f"figures/{fig.name}" in report
    assert "Where we differ from the paper" in report
    page = (out / "report.html").read_text()  # the same report as one page, its figures inlined, every run in 3-D
    assert page.count('src="data:image/png;base64,') == len(figures) and "figures/" not in page.split("<body>")[1]
    assert all(f'"{run}":{{"vehicles"' in page for run in doc["runs"])
    summary = doc["runs"]["robust_ido"]["summary"]
    assert summary["barrier_measured_on"] == "plant substeps" and summary["min_barrier_m"] >= 0
    assert summary["disturbance_bound"] == "the IDO's guaranteed interval" and "## Barriers" in report
    header, *rows = (out / "telemetry.csv").read_text().splitlines()
    samples = int(round(19.0 * 50)) + 1
    assert len(rows) == 5 * samples * 4
    assert header.startswith("run,t_s,vehicle,pos_x_m")
    assert "cbf_ido" in capsys.readouterr().out
    assert sorted(p.name for p in out.glob("*.tlog")) == sorted(f"{name}.tlog" for name in doc["runs"])
    link = doc["runs"]["cbf_ido"]["link"]
    assert link["mode"] == "lockstep" and link["samples_skipped"] == 0 and link["setpoint_delay_ms"] is None
    assert link["packets_logged"] > 4 * samples * 3  # a set-point, a position and the truth per vehicle and tick
    assert not list(tmp_path.glob(".*partial")) and not list(tmp_path.glob("*.inflight*"))


def test_run_flies_one_configuration(short_paper, tmp_path):
    out = tmp_path / "one"
    assert cli.main(["run", str(short_paper), "--out", str(out), "--avoidance", "apf", "--observer", "eso"]) == 0
    doc = json.loads((out / "metrics.json").read_text())
    assert list(doc["runs"]) == ["apf_eso"]
    assert doc["runs"]["apf_eso"]["qp"] is None
    assert sorted(p.name for p in out.glob("*.tlog")) == ["apf_eso.tlog"]


def test_output_folder_is_replaced_whole(brief_paper, tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "stale.txt").write_text("from an older run")
    assert cli.main(["run", str(brief_paper), "--out", str(out)]) == 0
    assert not (out / "stale.txt").exists()
    assert (out / "metrics.json").exists()


def test_failure_while_writing_leaves_no_partial_folder(brief_paper, tmp_path, monkeypatch, capsys):
    """No results folder, whole or partial; what was flown stays in the in-flight folder, and gcs says where."""
    out = tmp_path / "out"

    def broken(*args, **kwargs):
        raise RuntimeError("disk on fire")

    monkeypatch.setattr(flights.report, "figures", broken)
    with pytest.raises(RuntimeError, match="disk on fire"):
        cli.main(["run", str(brief_paper), "--out", str(out)])
    assert not out.exists()
    live = tmp_path / "out.inflight"
    assert sorted(tmp_path.iterdir()) == sorted([brief_paper, live])
    assert sorted(p.name for p in live.iterdir()) == ["robust_ido.telemetry.csv", "robust_ido.tlog"]
    assert f"gcs: the live log of the flight stays in {live}" in capsys.readouterr().err


def test_previous_results_survive_a_failed_run(brief_paper, tmp_path, monkeypatch):
    out = tmp_path / "out"
    assert cli.main(["run", str(brief_paper), "--out", str(out)]) == 0
    before = (out / "metrics.json").read_text()
    monkeypatch.setattr(flights, "_telemetry_csv", lambda records: 1 / 0)  # writing the results fails
    with pytest.raises(ZeroDivisionError):
        cli.main(["run", str(brief_paper), "--out", str(out)])
    assert (out / "metrics.json").read_text() == before


def test_interrupt_mid_flight_holds_the_vehicles_and_writes_an_incomplete_report(short_paper, tmp_path, monkeypatch,
                                                                                 capsys):
    """Ctrl-C during a flight: every vehicle goes to HOLD, and what was flown is written, marked incomplete."""
    made = []

    def interrupted_after_40_ticks(mission, tlog=None, **kwargs):
        transport, emulator = lockstep_pair(mission, tlog, **kwargs)
        made.append(emulator)
        advance, ticks = transport.advance, iter(range(40))

        def advance_or_interrupt(dt):
            if next(ticks, None) is None:
                raise KeyboardInterrupt
            advance(dt)
        transport.advance = advance_or_interrupt
        return transport

    monkeypatch.setattr(flights, "lockstep_transport", interrupted_after_40_ticks)
    monkeypatch.setattr(flights, "FLIGHT_WORKERS", 1)  # in this process, where the test sees the emulators
    out = tmp_path / "out"
    assert cli.main(["compare", str(short_paper), "--out", str(out)]) == cli.EXIT_INTERRUPTED
    assert "interrupted; writing what was flown" in capsys.readouterr().err
    doc = json.loads((out / "metrics.json").read_text())
    assert doc["complete"] is False and list(doc["runs"]) == ["robust_ido"]  # the series stops at the interrupted run
    assert doc["runs"]["robust_ido"]["complete"] is False
    assert "incomplete" in (out / "report.md").read_text()
    emulator = made[0]
    assert [emulator.mode(i) for i in range(4)] == ["HOLD"] * 4
    assert (out / "robust_ido.tlog").stat().st_size > 0


def test_interrupt_before_the_flight_writes_nothing_and_exits_130(short_paper, tmp_path, monkeypatch, capsys):
    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(flights, "fly_all", interrupted)
    out = tmp_path / "out"
    assert cli.main(["compare", str(short_paper), "--out", str(out)]) == cli.EXIT_INTERRUPTED
    assert not out.exists()
    assert "interrupted" in capsys.readouterr().err


def test_bad_mission_exits_1_with_one_message_and_no_folder(tmp_path, capsys):
    bad = mission_variant(tmp_path, "paper.yaml", run={"duration_s": -3})
    out = tmp_path / "out"
    assert cli.main(["run", str(bad), "--out", str(out)]) == 1
    err = capsys.readouterr().err
    assert f"{bad}:" in err and "run.duration_s" in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1
    assert not out.exists()


def test_unwritable_output_location_is_a_clear_error(brief_paper, tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    assert cli.main(["run", str(brief_paper), "--out", str(blocker / "out")]) == 1
    err = capsys.readouterr().err
    assert "gcs:" in err and "Traceback" not in err


def test_lockstep_flight_is_deterministic(tmp_path):
    from gcs.flight import assemble
    from mission import load_mission

    path = mission_variant(tmp_path, "paper.yaml", run={"duration_s": 8.0})
    mission = load_mission(path)
    cfg = [assemble.Configuration("cbf", "ido")]
    a = flights.fly_all(mission, cfg)["cbf_ido"]
    b = flights.fly_all(mission, cfg)["cbf_ido"]
    for key in ("position", "velocity", "ido_lower", "ido_upper", "thrust", "lift", "bank"):
        np.testing.assert_array_equal(getattr(a, key), getattr(b, key), err_msg=key)


def test_quiet_when_not_a_terminal(brief_paper, tmp_path, capsys):
    """One line only: where the live log is while it flies (gone once the results are written)."""
    assert cli.main(["run", str(brief_paper), "--out", str(tmp_path / "q")]) == 0
    assert capsys.readouterr().err == f"gcs: live log in {tmp_path / 'q.inflight'}\n"
    assert not (tmp_path / "q.inflight").exists()


def test_stall_is_reported_when_crossed(tmp_path):
    """A vehicle that starts below its stall speed is reported, once, and again when it recovers."""
    path = mission_variant(tmp_path, "cruise.yaml", run={"duration_s": 6.0})
    data = yaml.safe_load(path.read_text())
    data["vehicles"][0]["velocity_mps"] = [5.0, 5.0, 0.5]  # 7.1 m/s, below the 11 m/s stall speed
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    out = tmp_path / "out"
    assert cli.main(["run", str(path), "--out", str(out)]) == 0
    doc = json.loads((out / "metrics.json").read_text())
    events = [e for e in doc["runs"]["robust_ido"]["events"] if "stall" in e]
    assert events[0].startswith("t=0.00s: UAV1 below its stall speed 11 m/s")
    assert any("UAV1 back above" in e for e in events[1:])
    assert doc["runs"]["robust_ido"]["followers"]["UAV1"]["input_envelope"]["samples_below_stall"] > 0
    assert doc["runs"]["robust_ido"]["summary"]["samples_below_stall"] > 0


def test_system_ids_beyond_mavlink_are_refused_by_check(tmp_path, capsys):
    data = yaml.safe_load((MISSIONS / "paper.yaml").read_text())
    data["vehicles"][3]["id"] = 300
    data["formation"]["edges"] = [[300 if x == 4 else x for x in e] for e in data["formation"]["edges"]]
    path = tmp_path / "big-ids.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    assert cli.main(["check", str(path)]) == 1
    (line,) = capsys.readouterr().err.strip().splitlines()
    assert line.startswith(f"{path}:") and "vehicles[3].id: 300 is not a MAVLink system id (1..255)" in line


def test_vehicles_without_truth_give_no_coverage_rather_than_zero(tmp_path):
    """Real aircraft send no DIST: the coverage is unknown (null, 'n/a'), not 0 %, and the report still renders."""
    from gcs.flight import assemble
    from gcs.flight.embedded import lockstep_transport
    from gcs.flight.runner import fly
    from mission import load_mission

    path = mission_variant(tmp_path, "paper.yaml", run={"duration_s": 2.0})
    mission = load_mission(path)
    transport = lockstep_transport(mission)
    rec = fly(mission, assemble.Configuration("cbf", "ido"), transport)
    transport.close()
    rec.disturbance[:] = np.nan
    doc = flights.write_results(tmp_path / "out", mission, str(path), {"cbf_ido": rec})
    run = doc["runs"]["cbf_ido"]
    assert run["summary"]["ido_coverage_min"] is None
    assert all(f["ido_coverage"] == [None, None, None] for f in run["followers"].values())
    assert "n/a (no truth)" in (tmp_path / "out" / "report.md").read_text()


def test_gcs_starts_without_the_plotting_and_filtering_libraries():
    """`gcs check` (and every command that does not fly) never imports matplotlib, nor filterpy, whose package
    imports scipy.stats: together about a second of start-up."""
    code = ("import sys; from gcs import cli; status = cli.main(['check', sys.argv[1]]); "
            "print(status, sorted(m for m in ('matplotlib', 'filterpy', 'scipy.stats') if m in sys.modules))")
    run = subprocess.run([sys.executable, "-c", code, str(MISSIONS / "paper.yaml")], capture_output=True, text=True,
                         timeout=120)
    assert run.stdout.split("\n")[-2] == "0 []", run.stdout + run.stderr
