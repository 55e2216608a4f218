"""`gcs bench`: well-formed JSON and tables from short runs, ratios from the measured values, clear usage errors."""

from __future__ import annotations

import json
import math
import re
import time

import numpy as np
import pytest

from gcs import cli
from gcs.bench import naive, realtime, robust_step
from gcs.bench.fleet import fleet_mission, shifted_polynomial
from gcs.flight import assemble


def _bench(capsys, *args) -> str:
    assert cli.main(["bench", *args]) == 0
    return capsys.readouterr().out


def _positive(*values):
    for v in values:
        assert math.isfinite(v) and v > 0, v


def test_bench_json_control_wire_compare_and_emulator(capsys, monkeypatch):
    """The quick document's parts are well formed, and tools/performance_table.py renders every one of them."""
    from gcs.bench import compare

    commands = []

    def gcs(*args):  # gcs compare's subprocesses (test_compare_runs_gcs_in_a_fresh_interpreter runs them)
        commands.append(args)
        return 2.0 if args[0] == "compare" else 0.5
    monkeypatch.setattr(compare, "_gcs", gcs)
    doc = json.loads(_bench(capsys, "--vehicles", "4", "--obstacles", "5", "--only", "control,wire,compare,emulator",
                            "--quick", "--udp-vehicles", "10", "--json"))
    assert set(doc) == {"machine", "quick", "control_step", "robust_filter", "robust_targets", "wire", "compare",
                        "emulator"}
    assert doc["machine"]["cpus"] >= 1 and doc["machine"]["python"]
    [row] = doc["control_step"]
    assert (row["vehicles"], row["obstacles"], row["naive_vehicles_solved"], row["naive_scaled_by"]) == (4, 5, 4, 1)
    _positive(row["ours_median_ms"], row["ours_p10_ms"], row["ours_p90_ms"], row["naive_median_ms"])
    assert row["ours_p10_ms"] <= row["ours_median_ms"] <= row["ours_p90_ms"]
    np.testing.assert_allclose(row["naive_over_ours"], row["naive_median_ms"] / row["ours_median_ms"], rtol=1e-12)
    np.testing.assert_allclose(row["ours_per_vehicle_us"], row["ours_median_ms"] * 1e3 / 4, rtol=1e-12)
    assert 0 < row["ours_safety_median_ms"] < row["ours_median_ms"]  # the filter is a part of the step
    np.testing.assert_allclose(row["naive_over_ours_safety"], row["naive_median_ms"] / row["ours_safety_median_ms"],
                               rtol=1e-12)
    [rob] = doc["robust_filter"]
    assert (rob["vehicles"], rob["obstacles"], rob["repeats"]) == (4, 5, 10)
    for part in ("velocity_filter", "robust_filter", "robust_step"):
        _positive(rob[f"{part}_median_ms"], rob[f"{part}_p10_ms"], rob[f"{part}_p90_ms"])
        assert rob[f"{part}_p10_ms"] <= rob[f"{part}_median_ms"] <= rob[f"{part}_p90_ms"]
    _positive(rob["cbf_step_median_ms"])
    np.testing.assert_allclose(rob["robust_over_velocity_filter"],
                               rob["robust_filter_median_ms"] / rob["velocity_filter_median_ms"], rtol=1e-12)
    np.testing.assert_allclose(rob["robust_step_over_cbf_step"],
                               rob["robust_step_median_ms"] / rob["cbf_step_median_ms"], rtol=1e-12)
    assert rob["robust_filter_median_ms"] < rob["robust_step_median_ms"]  # the filter is a part of the step
    assert sum(rob["robust_status"].values()) == 10 and rob["robust_status"].get("solved", 0) >= 9
    assert rob["robust_osqp_setups"] + rob["robust_osqp_updates"] >= 10  # at least one solve per step
    assert rob["velocity_filter_osqp_setups"] + rob["velocity_filter_osqp_updates"] \
        + rob["velocity_filter_without_qp"] == 10
    assert rob["robust_qp_rows_median"] >= 4 * robust_step_rows_per_vehicle()
    assert 0 <= rob["robust_barrier_rows_median"] <= rob["robust_barrier_rows_max"]
    assert doc["robust_targets"] == []  # neither N = 100, M = 20 nor N = 1000 was measured
    assert set(doc["wire"]) == {"paper", "fleet_10"}
    assert doc["wire"]["fleet_10"]["vehicles"] == 10
    for w in doc["wire"].values():
        for op in ("encode", "decode"):
            ours, raw = w[f"{op}_ours_us"], w[f"{op}_pymavlink_us"]
            _positive(ours, raw)
            np.testing.assert_allclose(w[f"{op}_pymavlink_over_ours"], raw / ours, rtol=1e-12)
            np.testing.assert_allclose(w[f"{op}_ours_per_s"], 1e6 / ours, rtol=1e-12)
    c = doc["compare"]  # one repeat on paper.yaml cut to 1 s: gcs check, then gcs compare into a fresh folder
    assert (c["mission"], c["flown_s"], c["shortened"], c["repeats"], len(c["configurations"])) == (
        "paper.yaml", 1.0, True, 1, 5)
    assert [a[0] for a in commands] == ["check", "compare"] and commands[1][2] == "--out"
    assert (c["median_s"], c["check_median_s"], c["compare_over_check"]) == (2.0, 0.5, 4.0)
    [e] = doc["emulator"]  # 100 vehicles, 3 blocks of 200 steps
    assert (e["vehicles"], e["repeats"], e["steps_per_block"]) == (100, 3, 200)
    _positive(e["emulator_median_us"], e["dynamics_median_us"], e["packets_per_step"])
    assert e["emulator_min_us"] <= e["emulator_median_us"] <= e["emulator_max_us"]
    assert e["emulator_over_dynamics"] == pytest.approx(e["emulator_median_us"] / e["dynamics_median_us"])
    assert e["endpoints_and_telemetry_us"] == pytest.approx(e["emulator_median_us"] - e["dynamics_median_us"])

    from tools import performance_table

    text = performance_table.tables(doc)
    for part, heading in performance_table.SECTIONS.items():  # each measured part has its section, no other
        assert (heading in text) == (part in doc), part
    targets = text.split("### The targets", 1)[1].split("\n### ", 1)[0]
    rows = [line for line in targets.splitlines() if line.startswith("| ") and not line.startswith("| target")]
    assert len(rows) == 12  # every target, measured or not: the robust filter's at N = 1000 as one row here
    unmeasured = [r.split(" | ")[0] for r in rows if r.endswith("| not measured |")]
    # at N = 100 and 1000 and the growth to 1000 (the control step, the robust filter), lockstep, real time x 2,
    # the campaign, the emulator at N = 1000: the parts and sizes this document has not
    assert len(unmeasured) == 10, unmeasured
    assert any(r.startswith("| >= 10x the naive baseline") and "N = 4: " in r for r in rows)
    assert any(r.startswith("| `gcs compare") and "2.00 s" in r and r.endswith("| not judged: a shortened mission |")
               for r in rows)
    assert "| 100 | " in text.split("### The emulator", 1)[1]
    from rich.console import Console

    from gcs.bench.command import tables

    console = Console(width=100, record=True)
    for table in tables(doc):  # and gcs bench's own tables, without --json
        console.print(table)
    out = console.export_text()
    assert "gcs compare paper.yaml: 5 configurations, 1 s each" in out and "Emulator step at 1 kHz" in out


def test_compare_runs_gcs_in_a_fresh_interpreter_and_reports_its_failure(tmp_path):
    from gcs.bench import compare
    from gcs.bench.fleet import PAPER

    _positive(compare._gcs("check", str(PAPER)))
    with pytest.raises(RuntimeError, match=r"gcs check .*missing\.yaml exited with 1: .*missing\.yaml"):
        compare._gcs("check", str(tmp_path / "missing.yaml"))


def robust_step_rows_per_vehicle() -> int:
    from gcs.control.robust import INPUT_ROWS

    return INPUT_ROWS


def test_bench_prints_the_tables(capsys):
    out = _bench(capsys, "--vehicles", "4", "--obstacles", "5", "--only", "control", "--repeats", "3")
    assert "Machine" in out and "Control step" in out and "Robust filter on u beside the velocity filter" in out
    # N, M, ours ms, p10..p90, ..., naive / ours, naive / our filter: every number whole on an 80-column terminal
    assert re.search(r"^ +4 +5 +[0-9.]+ +[0-9.]+\.\.[0-9.]+ .* [0-9]+x +[0-9]+x *$", out, re.MULTILINE), out
    # N, M, vel, robust, ratio, cbf/robust steps, barrier/all rows, set-ups/updates: whole, no target at N = 4
    assert re.search(r"^ +4 +5 +[0-9.]+ +[0-9.]+ +[0-9.]+x +[0-9.]+/[0-9.]+ +[0-9]+/[0-9]+ +[0-9]+/[0-9]+ *$",
                     out, re.MULTILINE), out
    assert all(len(line) <= 80 for line in out.splitlines())
    assert "Wire throughput" not in out and "Real time" not in out
    assert not out.lstrip().startswith("{")


@pytest.mark.parametrize("args, message", [
    (["--vehicles", "0"], "the number of vehicles must be at least 1"),
    (["--vehicles", "x"], "'x' is not a whole number of vehicles"),
    (["--obstacles", "-1"], "the number of obstacles must be at least 0"),
    (["--only", "control,fast"], "expected a comma-separated list of control, lockstep, wire, realtime, campaign, "
                                 "compare, emulator"),
    (["--duration", "0"], "the duration must be more than 0"),
    (["--udp-vehicles", "300"], "the number of vehicles must be from 1 to 255"),
    (["--repeats", "1"], "the number of repeats must be at least 3"),
])
def test_bench_bad_arguments_are_usage_errors(args, message, capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main(["bench", *args])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert message in err and "usage: gcs bench" in err and "Traceback" not in err


def test_naive_baseline_satisfies_its_constraints_and_scales_a_sample():
    mission = fleet_mission(6, 5)
    step = naive.NaiveStep(mission)
    safe = naive.naive_safety(step.position, step.nominal, step.centers, step.radii, step.margin,
                              step.separation, step.alpha)
    for i in range(len(safe)):  # the obstacle rows of (the docstring's) CBF constraints hold at the solution
        diff = step.position[i] - step.centers
        h = np.einsum("ij,ij->i", diff, diff) - (step.radii + step.margin) ** 2
        assert np.all(2 * diff @ safe[i] >= -step.alpha * h - 1e-5)
    sampled = naive.NaiveStep(mission, sample=3)
    assert sampled.solved == 3 and sampled.scale == 2.0
    assert list(sampled.vehicles) == [0, 2, 5]  # spread over the fleet
    _positive(sampled.time_once())


def test_realtime_flight_records_tick_timing():
    """A 2-vehicle, 1-s flight over UDP: the tick figures are well formed (not a real-time target)."""
    d = realtime.measure(duration_s=1.0, vehicles=2, obstacles=0)
    assert d["complete"] and d["ticks"] > 0 and d["samples"] > 0
    assert 0.0 <= d["on_time_fraction"] <= 1.0
    lat = d["tick_latency_ms"]
    assert 0 <= lat["p50"] <= lat["p99"] <= lat["max"]
    _positive(d["gcs_cpu_ms_per_tick"], d["plant_sim_cpu_share"])
    assert d["plant_sim_error"] is None
    empty = d["empty_loop"]  # the baseline ran beside the flight, at the control rate
    assert empty is not None and 0.8 * (1.0 + 1.5) * 50 <= empty["wakes"] <= (1.0 + 1.5) * 50
    assert 0.0 <= empty["on_time_fraction"] <= 1.0 and 0 <= empty["late_ms"]["p50"] <= empty["late_ms"]["max"]


def test_empty_loop_wakes_at_its_deadlines_and_reports_lateness():
    from gcs.bench import empty_loop

    start = time.monotonic()
    d = empty_loop.run(0.5, 0.01)
    took = time.monotonic() - start
    assert d["wakes"] == 50 and 0.5 <= took < 2.0  # sleeps to deadlines: neither early nor free-running
    assert d["late_ms"]["p50"] >= 0 and 0.0 <= d["within_5ms_fraction"] <= 1.0
    assert d["cpu_s"] > 0  # the process's CPU, which the bench takes off plant-sim's share


def test_empty_loop_command_line_errors_are_one_line(capsys):
    from gcs.bench import empty_loop

    assert empty_loop.main(["1"]) == 2
    assert empty_loop.main(["x", "0.02"]) == 2 and "seconds" in capsys.readouterr().err
    assert empty_loop.main(["1", "-1"]) == 2 and "positive" in capsys.readouterr().err


def test_stop_ends_a_child_and_kills_one_that_ignores_sigterm():
    import subprocess
    import sys

    from gcs.bench.realtime import stop

    polite = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    stubborn = subprocess.Popen([sys.executable, "-c", "import signal, sys, time; "
                                 "signal.signal(signal.SIGTERM, signal.SIG_IGN); print(flush=True); time.sleep(60)"],
                                stdout=subprocess.PIPE)
    stubborn.stdout.readline()  # its handler is in place
    stop(polite)
    stop(stubborn, timeout_s=0.5)
    assert polite.returncode == -15 and stubborn.returncode == -9
    stop(polite)  # already ended: nothing to do


def test_lockstep_speed_and_where_its_tick_goes(tmp_path):
    """`gcs bench`'s lockstep part on a 4-s paper flight: the factors are flown time over the medians, the
    baseline ratio is theirs, and the profile's four parts add up to the tick."""
    from gcs.bench import lockstep
    from mission import load_mission
    from tests.conftest import mission_variant

    mission = load_mission(mission_variant(tmp_path, "paper.yaml", run={"duration_s": 4.0}))
    r = lockstep.realtime_factor(mission, 3)
    assert r["vehicles"] == 4 and r["repeats"] == 3 and r["flown_s"] == 4.0
    _positive(r["mavlink_median_s"], r["direct_median_s"])
    assert r["mavlink_realtime_factor"] == pytest.approx(4.0 / r["mavlink_median_s"])
    assert r["direct_realtime_factor"] == pytest.approx(4.0 / r["direct_median_s"])
    assert r["direct_over_mavlink"] == pytest.approx(r["direct_median_s"] / r["mavlink_median_s"])
    p = lockstep.profile(mission)
    parts = [p[f"{k}_ms_per_tick"] for k in ("ground_station_link", "emulator_mavlink", "plant_dynamics",
                                              "control_and_runner")]
    _positive(*parts)
    assert sum(parts) == pytest.approx(p["tick_ms"], rel=1e-9)
    assert p["mavlink_io_share"] == pytest.approx((parts[0] + parts[1]) / p["tick_ms"], rel=1e-9)


def test_lockstep_speed_on_jsbsim():
    """The JSBSim part: cruise-6dof on the JSBSim plant, the factor is flown time over the median wall time,
    the profile's plant is JSBSim's (a JSBSimPlant's advance), and the table shows it."""
    from rich.console import Console

    from gcs.bench import lockstep
    from gcs.bench.command import _jsbsim_table

    r = lockstep.jsbsim_factor(2, seconds=1.0)
    assert (r["plant"], r["vehicles"], r["repeats"], r["flown_s"], r["configuration"]) == ("jsbsim", 4, 2, 1.0,
                                                                                          "robust_ido")
    _positive(*r["wall_s"], r["profile"]["plant_dynamics_ms_per_tick"])
    assert r["realtime_factor"] == pytest.approx(1.0 / r["median_s"])
    assert r["median_s"] == pytest.approx(sorted(r["wall_s"])[0] / 2 + sorted(r["wall_s"])[1] / 2)
    console = Console(width=200, record=True)
    console.print(_jsbsim_table(r))
    assert f"{r['realtime_factor']:.1f}x" in console.export_text()


def test_robust_filter_reuses_its_osqp_problem_over_a_steady_flight():
    """The fixed sparsity pattern: after the first set-up, a steady flight updates OSQP instead of setting up."""
    flight = robust_step.PairedFlight(10, 5)
    flight.fly(1)
    assert (flight.solves.setups, flight.solves.updates) == (1, 0)  # the first solve sets up: the count sees it
    flight.fly(robust_step.WARMUP_STEPS)
    flight.clear()
    flight.fly(40)
    assert flight.status == {"solved": 40}
    assert flight.solves.setups <= 2 and flight.solves.updates >= 38, vars(flight.solves)
    assert len(flight.robust_filter.seconds) == len(flight.velocity_filter.seconds) == 40
    _positive(*flight.robust_filter.seconds, *flight.velocity_filter.seconds)


def test_robust_targets_are_checked_where_the_grid_has_them():
    row = {"robust_over_velocity_filter": 1.2, "robust_filter_median_ms": 20.0}
    out = robust_step.targets([{**row, "vehicles": 100, "obstacles": 20}, {**row, "vehicles": 100, "obstacles": 5},
                               {**row, "vehicles": 1000, "obstacles": 5},
                               {**row, "vehicles": 1000, "obstacles": 20, "robust_filter_median_ms": 9.0}])
    assert [(t["vehicles"], t["obstacles"], t["target"], t["measured"], t["met"]) for t in out] == [
        (100, 20, 1.5, 1.2, True), (1000, 5, 15.0, 20.0, False), (1000, 20, 15.0, 9.0, True)]


def test_fleet_under_way_starts_on_the_shifted_reference_with_obstacles_ahead():
    np.testing.assert_allclose(shifted_polynomial([[1.0, 2.0, 0.1]], 20.0), [[1.0 + 40.0 + 40.0, 2.0 + 4.0, 0.1]])
    paper = fleet_mission(9, 0)
    under_way = fleet_mission(9, 6, start_s=20.0, ahead_s=(1.2, 2.2))
    later, now = assemble.reference(paper)(20.0), assemble.reference(under_way)(0.0)
    np.testing.assert_allclose(now.position, later.position)
    np.testing.assert_allclose(now.velocity, later.velocity)
    start = np.array([v.position_m for v in under_way.vehicles])
    np.testing.assert_allclose(start - np.array([v.offset_m for v in under_way.vehicles]),
                               np.broadcast_to(later.position + [-1.0, 0.5, -0.5], (9, 3)))
    np.testing.assert_allclose([v.velocity_mps for v in under_way.vehicles], np.broadcast_to(later.velocity, (9, 3)))
    assert len(under_way.obstacles) == 6
    for o in under_way.obstacles:  # clear of every start, and on some vehicle's path 1.2-2.2 s ahead (2 m jitter)
        gaps = np.linalg.norm(start - o.center_m, axis=1)
        assert gaps.min() > o.radius_m + 4.0
        ahead = np.linalg.norm(start[:, None] + later.velocity * np.linspace(1.2, 2.2, 21)[:, None] - o.center_m,
                               axis=2)
        assert ahead.min() < 2.0 * 4
    assert fleet_mission(9, 3).obstacles == fleet_mission(9, 3, start_s=0.0).obstacles  # the default is unchanged


class _ReferenceFilter(assemble.RobustBarrierFilter):
    """The robust filter as it was before the bench's speed-ups: the matrix built at every use, and OSQP's
    matrix updated on every solve."""

    def _matrix(self, qp):
        import scipy.sparse as sp

        return sp.csc_matrix((qp["data"], qp["indices"], qp["indptr"]), shape=(qp["rows"], 3 * qp["n"]))

    def _solve(self, qp, nominal):
        import scipy.sparse as sp

        from gcs.control.cbf import new_solver

        q = -nominal.ravel()
        if self._solver is not None and qp["key"] == self._key:
            self._solver.update(q=q, Ax=qp["data"], l=qp["lower"], u=qp["upper"])
        else:
            self._solver = new_solver()
            self._solver.setup(sp.eye(3 * qp["n"], format="csc"), q, self._matrix(qp), qp["lower"], qp["upper"],
                               **self._settings())
            self._key = qp["key"]
            if self.previous is not None and self.previous.size == q.size:
                self._solver.warm_start(x=self.previous.ravel())
        res = self._solver.solve(raise_error=False)
        ok = res.info.status_val in (1, 2) and np.all(np.isfinite(res.x)) and self._feasible(qp, res.x)
        return (res.x.copy() if ok else None), res.info.run_time


def _random_scenes(count: int, seed: int = 3):
    """Arguments of robust filter calls on random scenes: those of a flight's controller, with a vehicle moved
    next to an obstacle and heading for it, and two vehicles a few metres apart and closing, so that barrier
    rows enter the QP."""
    flight = robust_step.PairedFlight(12, 6, start_s=20.0, ahead_s=(1.2, 2.2))
    flight.fly(5)  # past the observers' first, wide intervals
    calls = flight.filter_calls(count)
    rng = np.random.default_rng(seed)
    centers = np.array([o.center_m for o in flight.mission.obstacles])
    radii = np.array([o.radius_m for o in flight.mission.obstacles])
    for args, _ in calls:
        pos, vel = args[0], args[1]
        j = rng.integers(len(centers))
        away = rng.normal(size=3)
        pos[0] = centers[j] + away / np.linalg.norm(away) * (radii[j] + 1.0 + rng.uniform(1.5, 3.0))
        vel[0] += (centers[j] - pos[0]) / np.linalg.norm(centers[j] - pos[0]) * rng.uniform(1.0, 3.0)
        pos[2] = pos[1] + rng.normal(0, 0.3, 3) + [0.0, rng.uniform(3.3, 4.0), 0.0]
        vel[2] = vel[1] - [0.0, rng.uniform(1.0, 2.0), 0.0]
    return flight.mission, calls


def test_robust_filter_speed_ups_keep_its_answers():
    """The cached matrix and the skipped matrix update (same rows, same data) give the reference's answers on
    random scenes with barrier rows, each solved twice with a nudged nominal (the update path, data unchanged)."""
    import copy

    mission, calls = _random_scenes(6)
    fresh = assemble.robust_filter(mission)
    ours, ref = copy.deepcopy(fresh), _ReferenceFilter.__new__(_ReferenceFilter)
    ref.__dict__.update(copy.deepcopy(fresh.__dict__))
    rows, statuses = [], set()
    for args, kwargs in calls:
        for nudge in (0.0, 0.05):
            a = list(copy.deepcopy(args))
            a[2] = a[2] + nudge
            mine, theirs = ours.filter(*copy.deepcopy(a), **kwargs), ref.filter(*copy.deepcopy(a), **kwargs)
            assert mine.status == theirs.status and mine.rows == theirs.rows
            np.testing.assert_allclose(mine.input, theirs.input, atol=1e-6)
            assert (mine.barrier_margin is None) == (theirs.barrier_margin is None)  # None: a fallback
            if theirs.barrier_margin is not None:
                np.testing.assert_allclose(mine.barrier_margin, theirs.barrier_margin, atol=1e-5)
            rows.append(mine.rows)
            statuses.add(mine.status)
    assert sum(r > 0 for r in rows) >= len(rows) // 2, rows  # most scenes have barrier rows in their QP
    assert {"solved", "widened", "relaxed"} <= statuses  # and the three ways of solving are compared


def test_campaign_throughput_compares_a_batch_with_the_same_flights_alone(tmp_path):
    from gcs.bench import campaign
    from tests.campaign.support import write_campaign
    doc = campaign.measure(3, 1, 1, path=write_campaign(tmp_path, flights=8))
    assert doc["batch_flights"] == 3 and doc["alone_flights"] == 1 and doc["flight_s"] == 2.0
    assert doc["batch_flight_s_per_wall_s"] > 0 and doc["alone_flight_s_per_wall_s"] > 0
    assert doc["batch_over_alone"] == doc["batch_flight_s_per_wall_s"] / doc["alone_flight_s_per_wall_s"]
    from gcs.bench.command import _campaign_table
    assert "Campaign throughput" in str(_campaign_table(doc).title)


def test_time_calls_times_each_call_on_the_instance_only_and_when_it_raises():
    from gcs.bench.timing import over_grid, time_calls

    class Thing:
        def work(self, x):
            if x < 0:
                raise ValueError(x)
            return 2 * x

    thing, other, seconds = Thing(), Thing(), []
    time_calls(thing, "work", seconds.append)
    assert thing.work(3) == 6
    with pytest.raises(ValueError):
        thing.work(-1)
    assert other.work(1) == 2 and "work" not in vars(other)  # the class and other instances are untouched
    assert len(seconds) == 2 and all(s >= 0 for s in seconds)
    said = []
    rows = over_grid(lambda n, m, r: {"n": n, "m": m, "r": r}, "part", [4, 10], [5, 20], 3, said.append)
    assert rows == [{"n": 4, "m": 5, "r": 3}, {"n": 10, "m": 5, "r": 3}, {"n": 4, "m": 20, "r": 3},
                    {"n": 10, "m": 20, "r": 3}]
    assert said == ["part N=4 M=5", "part N=10 M=5", "part N=4 M=20", "part N=10 M=20"]
