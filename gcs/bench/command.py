"""``gcs bench``: the control step (the velocity filter and the robust filter on u), lockstep speed, wire throughput, real time over UDP, campaign throughput, ``gcs compare``'s wall time and the emulator's 1 kHz step, measured.

Each figure is a median over repeats, and each comparison a ratio of
medians against a baseline measured in the same process, interleaved with
ours.  The table goes to stdout (rich), or JSON with ``--json``; progress
goes to stderr when it is a terminal.  Units are in the JSON key names.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
from collections.abc import Callable
from contextlib import contextmanager

import numpy as np
import osqp
import pymavlink
import scipy
from rich import box
from rich.console import Console
from rich.table import Table

from mission import load_mission

from ..flight.batch import BATCH_SIZE
from . import campaign, compare, control_step, emulator, lockstep, realtime, robust_step, wire
from .fleet import PAPER, fleet_mission

PARTS = ("control", "lockstep", "wire", "realtime", "campaign", "compare", "emulator")
DEFAULT_VEHICLES = (4, 10, 100, 1000)
DEFAULT_OBSTACLES = (5, 20, 100)
UDP_VEHICLES = 50
MAX_SYSID = 255


def _count(minimum: int, what: str, maximum: int | None = None):
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a whole number of {what}") from None
        if value < minimum or (maximum is not None and value > maximum):
            bound = f"from {minimum} to {maximum}" if maximum is not None else f"at least {minimum}"
            raise argparse.ArgumentTypeError(f"{text!r}: the number of {what} must be {bound}")
        return value
    return parse


def _parts(text: str) -> tuple[str, ...]:
    names = tuple(p.strip() for p in text.split(",") if p.strip())
    bad = [p for p in names if p not in PARTS]
    if bad or not names:
        raise argparse.ArgumentTypeError(f"{text!r}: expected a comma-separated list of {', '.join(PARTS)}")
    return names


def _seconds(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number of seconds") from None
    if not 0 < value <= 3600:
        raise argparse.ArgumentTypeError(f"{text!r}: the duration must be more than 0 and at most 3600 s")
    return value


def add_parser(sub) -> argparse.ArgumentParser:
    """The ``bench`` subcommand of ``gcs``."""
    b = sub.add_parser("bench", help="measure the control step, lockstep speed, wire throughput, real time, "
                                     "campaign throughput, gcs compare's wall time and the emulator's step",
                       description=__doc__.splitlines()[0])
    b.add_argument("--vehicles", type=_count(1, "vehicles"), nargs="+", default=list(DEFAULT_VEHICLES), metavar="N",
                   help="control step: fleet sizes (default 4 10 100 1000)")
    b.add_argument("--obstacles", type=_count(0, "obstacles"), nargs="+", default=list(DEFAULT_OBSTACLES),
                   metavar="M", help="control step: obstacle counts (default 5 20 100)")
    b.add_argument("--only", type=_parts, default=PARTS, metavar="PART[,PART]",
                   help=f"measure only these of {', '.join(PARTS)} (default all)")
    b.add_argument("--quick", action="store_true",
                   help="fewer repeats, a 10 s real-time flight, gcs compare on a 1 s paper mission and the emulator "
                        "at 100 vehicles: a smoke test, not figures to quote")
    b.add_argument("--repeats", type=_count(3, "repeats"), default=None, metavar="R",
                   help="control steps timed per (N, M) (default 40; 10 with --quick)")
    b.add_argument("--duration", type=_seconds, default=None, metavar="S",
                   help="real time: seconds to fly (default 60; 10 with --quick)")
    b.add_argument("--udp-vehicles", type=_count(1, "vehicles", MAX_SYSID), default=UDP_VEHICLES, metavar="N",
                   help=f"real time: vehicles plant-sim serves (default {UDP_VEHICLES})")
    b.add_argument("--batch", type=_count(1, "flights"), default=None, metavar="B",
                   help=f"campaign: flights in the batch (default {BATCH_SIZE}; 8 with --quick)")
    b.add_argument("--json", action="store_true", help="print JSON instead of the table")
    b.set_defaults(func=run)
    return b


def machine() -> dict:
    """What the figures were measured on."""
    model = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as fh:
            model = next((line.split(":", 1)[1].strip() for line in fh if line.startswith("model name")), model)
    except OSError:
        pass
    return {"cpu": model, "cpus": os.cpu_count(), "python": platform.python_version(), "numpy": np.__version__,
            "scipy": scipy.__version__, "osqp": osqp.__version__,
            "pymavlink": getattr(pymavlink, "__version__", "unknown"),
            "load_average_1min": os.getloadavg()[0] if hasattr(os, "getloadavg") else None}


@contextmanager
def _status(err: Console):
    """``say(text)`` shows what is being measured, on stderr when it is a terminal."""
    if not err.is_terminal:
        yield lambda text: None
        return
    with err.status("gcs bench") as status:
        yield lambda text: status.update(f"gcs bench: {text}")


def measure(args, say: Callable[[str], None]) -> dict:
    """Every part asked for; the JSON document."""
    quick = args.quick
    doc = {"machine": machine(), "quick": quick}
    if "control" in args.only:
        repeats = args.repeats or (10 if quick else 40)
        doc["control_step"] = control_step.measure_all(args.vehicles, args.obstacles, repeats, say)
        doc["robust_filter"] = robust_step.measure_all(args.vehicles, args.obstacles, repeats, say)
        doc["robust_targets"] = robust_step.targets(doc["robust_filter"])
    if "lockstep" in args.only:
        doc["lockstep"] = lockstep.measure(1 if quick else 5, 1 if quick else 3, say)  # one swarm flight varies by 25 %
        say(f"lockstep on JSBSim: {lockstep.SIX_DOF.name}, {lockstep.JSBSIM_SECONDS:g} s")
        doc["lockstep_jsbsim"] = lockstep.jsbsim_factor(1 if quick else 3, 5.0 if quick else lockstep.JSBSIM_SECONDS)
    if "wire" in args.only:
        say("wire throughput")
        doc["wire"] = {"paper": wire.measure(load_mission(PAPER), 5 if quick else 15),
                       f"fleet_{args.udp_vehicles}": wire.measure(fleet_mission(args.udp_vehicles, 5),
                                                                  5 if quick else 15)}
    if "realtime" in args.only:
        duration = args.duration or (10.0 if quick else 60.0)
        say(f"real time over UDP: {args.udp_vehicles} vehicles for {duration:g} s")
        doc["realtime"] = realtime.measure(duration, args.udp_vehicles)
    if "campaign" in args.only:
        doc["campaign"] = campaign.measure(args.batch or (8 if quick else BATCH_SIZE), 1 if quick else 2, 1 if quick else 3,
                                           say)
    if "compare" in args.only:
        doc["compare"] = compare.measure(1 if quick else 3, duration_s=1.0 if quick else None, progress=say)
    if "emulator" in args.only:
        doc["emulator"] = emulator.measure_all((100,) if quick else emulator.SIZES, 3 if quick else 5,
                                               0.2 if quick else 1.0, say)
    return doc


def run(args, out: Console, err: Console) -> int:
    with _status(err) as say:
        doc = measure(args, say)
    if args.json:
        print(_json(doc), flush=True)
    else:
        for table in tables(doc):
            out.print(table)
    return 0


def _json(doc: dict) -> str:
    return json.dumps(doc, indent=2, allow_nan=False)


def _table(title: str, columns: list[str], rows: list[list[str]], caption: str | None = None,
           compact: bool = False) -> Table:
    """A rich table; ``compact``: without vertical rules, so that many numeric columns fit 80 characters."""
    t = Table(title=title, caption=caption, box=box.SIMPLE_HEAD if compact else box.HEAVY_HEAD)
    for k, col in enumerate(columns):
        first = max((len(row[0]) for row in rows), default=0) if compact and k == 0 else None
        t.add_column(col, justify="left" if k == 0 else "right", min_width=first)  # names whole; headers wrap
    for row in rows:
        t.add_row(*row)
    return t


def _control_table(rows: list[dict]) -> Table:
    sampled = any(r["naive_scaled_by"] != 1 for r in rows)
    caption = ("median of each; naive: a fresh OSQP problem per vehicle per step, every obstacle and vehicle a row"
               + ("; * naive solved on a sample of vehicles and scaled by N / sample" if sampled else "")
               + "; vs ours: naive / ours; vs QP: naive / our safety filter alone, timed inside the same steps; "
               "times in ms, per vehicle in us")
    return _table("Control step (observer, formation law, CBF-QP, allocation)",
                  ["N", "M", "ours", "p10..p90", "us/veh", "rows", "naive", "vs ours", "vs QP"],
                  [[str(r["vehicles"]), str(r["obstacles"]), f"{r['ours_median_ms']:.3f}",
                    f"{r['ours_p10_ms']:.2f}..{r['ours_p90_ms']:.2f}", f"{r['ours_per_vehicle_us']:.1f}",
                    f"{r['qp_rows_median']:g}",
                    f"{r['naive_median_ms']:.{1 if r['naive_median_ms'] < 1000 else 0}f}"
                    + ("*" if r["naive_scaled_by"] != 1 else ""),
                    f"{r['naive_over_ours']:.0f}x", f"{r['naive_over_ours_safety']:.0f}x"] for r in rows], caption,
                  compact=True)


def _robust_table(rows: list[dict], targets: list[dict]) -> Table:
    met = {(t["vehicles"], t["obstacles"]): "met" if t["met"] else "MISSED" for t in targets}
    caption = ("one closed-loop flight per (N, M): the plant flies the robust controller, the cbf controller steps "
               "on the same telemetry; medians; vel: the velocity filter (CBFSafetyFilter.filter), robust: "
               "RobustBarrierFilter.filter (its rows and every solve), ratio: robust / vel; steps: the whole "
               "controller step, cbf / robust; rows: barrier rows / all QP rows; OSQP: solves that set up a new "
               f"problem / updated the last; target: robust <= {robust_step.TARGET_RATIO:g}x vel at N = 100, "
               f"M = 20, robust <= {robust_step.TARGET_MS_AT_1000:g} ms at N = 1000; times in ms")
    return _table("Robust filter on u beside the velocity filter",
                  ["N", "M", "vel", "robust", "ratio", "steps", "rows", "OSQP", "target"],
                  [[str(r["vehicles"]), str(r["obstacles"]), f"{r['velocity_filter_median_ms']:.2f}",
                    f"{r['robust_filter_median_ms']:.2f}", f"{r['robust_over_velocity_filter']:.2f}x",
                    f"{r['cbf_step_median_ms']:.1f}/{r['robust_step_median_ms']:.1f}",
                    f"{r['robust_barrier_rows_median']:g}/{r['robust_qp_rows_median']:g}",
                    f"{r['robust_osqp_setups']}/{r['robust_osqp_updates']}",
                    met.get((r["vehicles"], r["obstacles"]), "")] for r in rows], caption, compact=True)


def _lockstep_tables(doc: dict) -> list[Table]:
    speed = _table("Lockstep simulation speed", ["mission", "N", "flown s", "wire s", "factor",
                                                 "no wire s", "factor", "ratio"],
                   [[d["mission"], str(d["vehicles"]), f"{d['flown_s']:g}", f"{d['mavlink_median_s']:.2f}",
                     f"{d['mavlink_realtime_factor']:.1f}x", f"{d['direct_median_s']:.2f}",
                     f"{d['direct_realtime_factor']:.1f}x", f"{d['direct_over_mavlink']:.2f}"] for d in doc.values()],
                   "medians over repeats, interleaved; wire: over the in-memory MAVLink path; no wire: the same "
                   "plant driven directly; factor: real-time factor; ratio: no wire / wire", compact=True)
    keys = ("ground_station_link", "emulator_mavlink", "plant_dynamics", "control_and_runner")
    share = _table("Where a lockstep tick goes (ms per tick, one profiled flight)",
                   ["mission", "tick", "GCS link", "emulator", "plant", "control", "I/O share"],
                   [[d["mission"], f"{d['profile']['tick_ms']:.2f}",
                     *[f"{d['profile'][k + '_ms_per_tick']:.2f}" for k in keys],
                     f"{d['profile']['mavlink_io_share']:.0%}"] for d in doc.values()],
                   "GCS link: the ground station's MAVLink; emulator: the emulated vehicles' MAVLink; plant: the "
                   "dynamics; control: the controller and the runner; I/O share: the two links' share", compact=True)
    return [speed, share]


def _jsbsim_table(d: dict) -> Table:
    p = d["profile"]
    return _table("Lockstep on the JSBSim plant", ["mission", "N", "flown s", "wire s", "factor", "runs s",
                                                   "tick ms", "plant ms", "control ms", "load"],
                  [[d["mission"], str(d["vehicles"]), f"{d['flown_s']:g}", f"{d['median_s']:.2f}",
                    f"{d['realtime_factor']:.1f}x", ", ".join(f"{w:.2f}" for w in d["wall_s"]),
                    f"{p['tick_ms']:.2f}", f"{p['plant_dynamics_ms_per_tick']:.2f}",
                    f"{p['control_and_runner_ms_per_tick']:.2f}", f"{d['load_average_1min']:.2f}"]],
                  f"{d['configuration']} over the in-memory MAVLink path; wire s: median wall time; plant: JSBSim "
                  "and its autopilot; control: the controller and the runner; load: 1-min load average after",
                  compact=True)


def _wire_table(doc: dict) -> Table:
    rows = []
    for d in doc.values():
        for op in ("encode", "decode"):
            rows.append([f"{op}, N = {d['vehicles']}", f"{d[f'{op}_ours_us']:.1f}",
                         f"{d[f'{op}_ours_per_s']:,.0f}", f"{d[f'{op}_pymavlink_us']:.1f}",
                         f"{d[f'{op}_pymavlink_per_s']:,.0f}", f"{d[f'{op}_pymavlink_over_ours']:.2f}"])
    return _table("Wire throughput (SET_ATTITUDE_TARGET)", ["", "ours us", "ours /s", "raw us",
                                                             "raw /s", "raw / ours"], rows,
                  "encode: set-point fields + message + pack; decode: the vehicle's parser and decoder; "
                  "raw: pymavlink alone on the same messages", compact=True)


def _realtime_table(d: dict) -> Table:
    lat, delay = d["tick_latency_ms"] or {}, d["setpoint_delay_ms"] or {}
    empty = d.get("empty_loop") or {}
    fmt = lambda p: " / ".join(f"{p[k]:.2f}" for k in ("p50", "p99", "max")) if p else "-"  # noqa: E731
    load = d.get("load_average_1min")
    rows = [["flown s", f"{d['flown_s']:.1f}", ""],
            ["ticks / wakes", str(d["ticks"]), str(empty.get("wakes", "failed"))],
            ["samples skipped", str(d["samples_skipped"]), ""],
            ["on time", f"{d['on_time_fraction']:.1%}", f"{empty['on_time_fraction']:.1%}" if empty else "-"],
            ["tick latency / wake lateness, p50 / p99 / max ms", fmt(lat), fmt(empty.get("late_ms"))],
            ["set-point delay, p50 / p99 / max ms", fmt(delay), ""],
            ["CPU", f"{d['gcs_cpu_ms_per_tick']:.2f} ms per tick; plant-sim {d['plant_sim_cpu_share']:.0%} of a core",
             ""],
            ["load average at the start", f"{load:.1f}" if load is not None else "-", ""]]
    return _table(f"Real time over UDP: plant-sim with {d['vehicles']} vehicles, {d['rate_hz']:g} Hz",
                  ["", "ground station", "empty loop (baseline)"], rows,
                  "tick latency: last sample message read -> last set-point sent; on time: set-points for "
                  "sample k sent before sample k+1 is due.  The empty loop sleeps to each period's deadline "
                  "in a third process during the flight; on time: woken less than a period late")


def _campaign_table(d: dict) -> Table:
    lo, hi = d["batch_spread"]
    a_lo, a_hi = d["alone_spread"]
    rows = [[f"{d['batch_flights']} flights in one batch", f"{d['batch_flight_s_per_wall_s']:.1f}", f"{lo:.1f}..{hi:.1f}"],
            [f"{d['alone_flights']} flights one at a time, gcs run's path", f"{d['alone_flight_s_per_wall_s']:.1f}",
             f"{a_lo:.1f}..{a_hi:.1f}"],
            ["batch / alone", f"{d['batch_over_alone']:.1f}x", ""],
            ["two cores, at most (2 x batch)", f"{d['two_cores_flight_s_per_wall_s_at_most']:.0f}",
             f"target {d['target_flight_s_per_wall_s_two_cores']:g}"]]
    return _table(f"Campaign throughput: {d['campaign']}, {d['flight_s']:g} s flights, {d['avoidance']} / "
                  f"{d['observer']}", ["", "flight-s per wall-s", "min..max"], rows,
                  f"one core, medians of {d['repeats']} interleaved repeats; a sweep runs one worker per core "
                  "(benchmarks/campaign.py times whole sweeps)")


def _compare_table(d: dict) -> Table:
    rows = [["gcs compare", f"{d['median_s']:.2f}", f"{d['min_s']:.2f}..{d['max_s']:.2f}"],
            ["gcs check (baseline)", f"{d['check_median_s']:.2f}", f"{min(d['check_wall_s']):.2f}.."
                                                                   f"{max(d['check_wall_s']):.2f}"],
            ["compare / check", f"{d['compare_over_check']:.1f}x", f"target <= {d['target_s']:g} s"]]
    return _table(f"gcs compare {d['mission']}: {len(d['configurations'])} configurations, {d['flown_s']:g} s each",
                  ["", "wall s, median", "min..max"], rows,
                  f"{d['repeats']} interleaved repeats, each command in a fresh interpreter; check: start-up, "
                  "imports and the mission checked, no flight" + ("; a shortened mission" if d["shortened"] else ""))


def _emulator_table(rows: list[dict]) -> Table:
    return _table("Emulator step at 1 kHz (all vehicles in OFFBOARD, telemetry at default rates)",
                  ["N", "step us", "min..max", "dynamics us", "rest us", "ratio", "packets"],
                  [[str(r["vehicles"]), f"{r['emulator_median_us']:.0f}",
                    f"{r['emulator_min_us']:.0f}..{r['emulator_max_us']:.0f}", f"{r['dynamics_median_us']:.0f}",
                    f"{r['endpoints_and_telemetry_us']:.0f}", f"{r['emulator_over_dynamics']:.1f}x",
                    f"{r['packets_per_step']:.1f}"] for r in rows],
                  "medians over blocks of 1 ms steps; dynamics: FixedWingFleet.advance alone, interleaved; rest: "
                  "the MAVLink endpoints, failsafe and telemetry; ratio: step / dynamics; packets per step; "
                  f"target: a step within {emulator.STEP_S * 1e6:.0f} us at N = {emulator.TARGET_VEHICLES}",
                  compact=True)


def tables(doc: dict) -> list[Table]:
    """The rich tables of a ``gcs bench`` document."""
    m = doc["machine"]
    out = [_table("Machine", ["cpu", "cpus", "python", "numpy", "scipy", "osqp", "pymavlink"],
                  [[m["cpu"], str(m["cpus"]), m["python"], m["numpy"], m["scipy"], m["osqp"], m["pymavlink"]]])]
    if "control_step" in doc:
        out.append(_control_table(doc["control_step"]))
    if "robust_filter" in doc:
        out.append(_robust_table(doc["robust_filter"], doc["robust_targets"]))
    if "lockstep" in doc:
        out += _lockstep_tables(doc["lockstep"])
    if "lockstep_jsbsim" in doc:
        out.append(_jsbsim_table(doc["lockstep_jsbsim"]))
    if "wire" in doc:
        out.append(_wire_table(doc["wire"]))
    if "realtime" in doc:
        out.append(_realtime_table(doc["realtime"]))
    if "campaign" in doc:
        out.append(_campaign_table(doc["campaign"]))
    if "compare" in doc:
        out.append(_compare_table(doc["compare"]))
    if "emulator" in doc:
        out.append(_emulator_table(doc["emulator"]))
    return out
