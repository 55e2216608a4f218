"""The ``gcs`` command line: check a mission, fly it, compare methods.

Every flight goes over MAVLink: by default against the embedded emulator in
lockstep, with ``gcs run --connect URL`` in real time against external
vehicles (``plant-sim``, PX4 SITL or aircraft).

Exit status: 0 success, 1 a problem with the mission, the output folder, the
link or the flight (one clear message each, no traceback), 2 a usage error,
130 interrupted (the vehicles are sent to HOLD, and what was flown is
written with ``"complete": false``).

While a flight runs, its live log (each run's tlog and live telemetry table,
:mod:`gcs.results.live`) is in a visible in-flight folder beside the results folder.
It is removed once the results are written, and stays if gcs dies first.
"""

from __future__ import annotations

import argparse
import shutil
import sys
import time
from contextlib import contextmanager
from pathlib import Path

from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from mission import Mission, MissionError, load_mission
from mission.signing import SigningKeyError, load_signing_key

from . import __version__
from .bench import command as bench
from .campaign import command as sweep
from .control.controller import OBSERVERS
from .flight import assemble, embedded
from .link import faults
from .link.errors import LinkError
from .link.urls import check_url
from .results.output import OutputError, destination_problem, inflight_directory
from .ui import command as ui
from .ui.bind import ServerError

EXIT_PROBLEM, EXIT_INTERRUPTED = 1, 130


def _say(text: str) -> None:
    """One message line on stderr, never wrapped (so each problem stays one line)."""
    print(text, file=sys.stderr, flush=True)


def _load(path: str) -> Mission:
    mission = load_mission(path)
    assemble.check(mission, path)
    return mission


@contextmanager
def _progress(console: Console, total: int):
    """Per-run progress bars on a terminal; silence otherwise."""
    if not console.is_terminal:
        yield None
        return
    with Progress(TextColumn("{task.description:<10}"), BarColumn(), TextColumn("{task.percentage:>5.1f}%"),
                  TimeElapsedColumn(), console=console, transient=False) as bar:
        tasks: dict[str, int] = {}

        def update(name: str, fraction: float) -> None:
            if name not in tasks:
                tasks[name] = bar.add_task(name, total=1.0)
            bar.update(tasks[name], completed=fraction)

        yield update


def _summary(console: Console, doc: dict, out: Path, wall: float) -> None:
    table = Table(title=f"{doc['mission']}: results in {out}  ({wall:.1f} s)",
                  caption="clear.: closest to an obstacle surface; sep.: closest between vehicles; "
                          "conv.: formation converged; slot err: final")
    for col in ("run", "collisions", "clear. m", "sep. m", "IDO cov.", "conv. s", "slot err m"):
        table.add_column(col, justify="right" if col != "run" else "left")
    for name, run in doc["runs"].items():
        s = run["summary"]
        table.add_row(name, str(s["collisions"]), f"{s['min_clearance_m']:.3f}" if s["min_clearance_m"] is not None else "-",
                      f"{s['min_separation_m']:.3f}",
                      "n/a" if s["ido_coverage_min"] is None else f"{s['ido_coverage_min']:.1%}",
                      f"{s['formation_converged_s']:.2f}" if s["formation_converged_s"] is not None else "never",
                      f"{s['final_slot_error_max_m']:.3f}")
    console.print(table)


def cmd_check(args, out: Console, err: Console) -> int:
    status = 0
    for path in args.missions:
        try:
            if sweep.is_campaign(path):
                print(sweep.check(path), flush=True)
                continue
            m = _load(path)
        except MissionError as exc:
            for p in exc.problems:
                _say(str(p))
            status = EXIT_PROBLEM
            continue
        warnings = assemble.slot_warnings(m, path)
        for w in warnings:  # the filter holds the vehicles outside, so these do not fail the check
            _say(str(w))
        counted = f"; {len(warnings)} warning{'s' if len(warnings) != 1 else ''}" if warnings else ""
        print(f"{path}: ok ({len(m.vehicles)} followers, {len(m.obstacles)} obstacles, "
              f"{m.run.duration_s:g} s at {m.run.control_rate_hz:g} Hz){counted}", flush=True)
    return status


def _end_inflight(folder: Path, written: bool) -> None:
    """Remove the in-flight folder once the results hold its logs, or if nothing was flown; else keep it."""
    from .results.live import holds_flight
    if written or not holds_flight(folder):
        shutil.rmtree(folder, ignore_errors=True)
    else:
        _say(f"gcs: the live log of the flight stays in {folder}")


def _check_out(dest: Path) -> None:
    """OutputError now, not after the flight, for an ``--out`` that cannot become a results folder."""
    problem = destination_problem(dest)
    if problem is not None:
        raise OutputError(f"--out {dest}: {problem}")


def _with_faults(mission: Mission, args) -> Mission:
    """The mission with ``--link-faults`` / ``--outage`` over its ``link_faults``."""
    if args.link_faults is None and not args.outage:
        return mission
    spec = faults.from_cli(mission.link_faults, args.link_faults, args.outage or [])
    unknown = spec.unknown_outage_vehicles(set(mission.ids))
    if unknown:
        raise faults.FaultSpecError(f"--outage: vehicle {unknown[0][1]} is not in the mission")
    return mission.model_copy(update={"link_faults": spec})


def _fly(args, configs, out: Console, err: Console) -> int:
    from .flight.flights import fly_all, fly_connected, write_results  # with matplotlib: only for the commands that fly
    mission = _with_faults(_load(args.mission), args)
    dest = Path(args.out) if args.out else Path("runs") / mission.name
    _check_out(dest)
    for url in getattr(args, "connect", None) or ():
        check_url(url)  # before anything is printed or created
    if not getattr(args, "connect", None):
        embedded.check_plant(mission, args.mission, args.plant)
    key = load_signing_key(args.signing_key_file) if args.signing_key_file is not None else None
    start = time.perf_counter()
    scratch = inflight_directory(dest)  # the live logs; kept if gcs dies before the results are written
    _say(f"gcs: live log in {scratch}")
    written = False
    try:
        with _progress(err, len(configs)) as progress, \
                ui.live_page(mission, configs[0].name, getattr(args, "ui", None), getattr(args, "pace", None),
                             getattr(args, "ui_control", False)) as watch:
            if getattr(args, "connect", None):
                _say(f"gcs: waiting for {len(mission.vehicles)} vehicle(s) on {', '.join(args.connect)}")
                records = fly_connected(mission, configs[0], args.connect, args.connect_timeout, progress, scratch,
                                        on_event=lambda text: _say(f"gcs: {text}"), signing_key=key, watch=watch)
            else:
                records = fly_all(mission, configs, progress, tlog_dir=scratch, signing_key=key, watch=watch,
                                  plant=args.plant)
        complete = all(r.complete for r in records.values())
        if not complete:
            _say(f"gcs: interrupted; writing what was flown to {dest} (\"complete\": false)")
        if err.is_terminal:
            with err.status(f"writing metrics, figures and report to {dest}"):
                doc = write_results(dest, mission, args.mission, records)
        else:
            doc = write_results(dest, mission, args.mission, records)
        written = True
    finally:
        _end_inflight(scratch, written)
    _summary(out, doc, dest, time.perf_counter() - start)
    return 0 if complete else EXIT_INTERRUPTED


def cmd_run(args, out: Console, err: Console) -> int:
    return _fly(args, [assemble.Configuration(args.avoidance, args.observer)], out, err)


def cmd_compare(args, out: Console, err: Console) -> int:
    from .flight.flights import COMPARISON
    return _fly(args, list(COMPARISON), out, err)


def _positive(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not value > 0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"{text!r} must be a positive number of seconds")
    return value


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="gcs", description="Ground control for fixed-wing UAV formations "
                                "(IDO + consensus + CBF-QP) over MAVLink.  Flies the embedded emulator in lockstep unless "
                                "`gcs run --connect` names external vehicles.")
    p.add_argument("--version", action="version", version=f"formation-gcs {__version__}")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")
    c = sub.add_parser("check", help="validate mission files", description="Validate mission files: schema, units, "
                       "graph (spanning tree from the leader), IDO design (Metzler and Hurwitz), start positions.  "
                       "Warns (on stderr, exit status 0) where a follower's slot, at the end or along the leader's "
                       "path, lies inside a barrier, so that the safety filter will keep the vehicle from it.")
    c.add_argument("missions", nargs="+", metavar="MISSION", help="mission YAML files (or campaign files)")
    c.set_defaults(func=cmd_check)
    for name, helptext, func in (("run", "fly one configuration", cmd_run),
                                 ("compare", "fly robust_ido beside the paper's cbf_ido, apf_ido, cbf_eso and cbf_none and write the report", cmd_compare)):
        r = sub.add_parser(name, help=helptext, description=helptext[0].upper() + helptext[1:] + ".")
        r.add_argument("mission", metavar="MISSION", help="mission YAML file")
        r.add_argument("--out", metavar="DIR", help="results folder (default runs/<mission name>); replaced whole")
        r.add_argument("--link-faults", metavar="KEY=VALUE,...",
                       help="inject link faults, over the mission's link_faults: loss, burst_probability, "
                            "burst_length, latency_ms, jitter_ms, duplicate, reorder, seed "
                            "(e.g. loss=0.2,latency_ms=50,jitter_ms=20)")
        r.add_argument("--outage", action="append", metavar="VEHICLE:START_S:DURATION_S[:DIRECTION]",
                       help="cut a vehicle's link (id or 'all') for a while, both ways or uplink/downlink; "
                            "repeat for several")
        r.add_argument("--signing-key-file", metavar="PATH",
                       help="MAVLink 2 signing: a 32-byte key (raw, or 64 hex characters); sign everything sent and "
                            "accept only packets signed with it")
        r.add_argument("--plant", choices=embedded.PLANTS, default=embedded.DEFAULT_PLANT,
                       help="the embedded emulator's dynamics: point-mass (default; the mission's point mass, or its "
                            "aircraft block under PX4's attitude lag for the px4 profile) or jsbsim (6-DOF JSBSim "
                            "Aerosondes under PX4's attitude loop; px4-profile missions whose aircraft describes the "
                            "Aerosonde, docs/jsbsim.md)")
        if name == "run":
            r.add_argument("--avoidance", choices=assemble.AVOIDANCE, default="robust",
                           help="robust: the paper's chain and the robust barrier filter on the input (default); "
                                "cbf: the paper's chain alone; apf: potential fields")
            r.add_argument("--observer", choices=OBSERVERS, default="ido",
                           help="the disturbance estimate (43) compensates: ido: the interval observer, whose guaranteed "
                                "interval the robust filter also takes (default); eso: the extended-state observer; "
                                "none: no estimate (d = 0).  Without the IDO the robust filter takes the mission's "
                                "stated disturbance bounds")
            r.add_argument("--connect", action="append", metavar="URL",
                           help="fly external vehicles in real time over this pymavlink URL (udpin:0.0.0.0:14540, "
                                "udpout:HOST:PORT, tcp:HOST:PORT, serial:/dev/ttyUSB0:57600); repeat for several "
                                "links.  Default: the embedded emulator in lockstep")
            ui.add_run_arguments(r)
            r.add_argument("--connect-timeout", type=_positive, default=10.0, metavar="S",
                           help="with --connect: how long to wait for every vehicle's heartbeat and position "
                                "(default 10 s)")
        r.set_defaults(func=func)
    ui.add_replay_parser(sub)
    bench.add_parser(sub)
    sweep.add_parser(sub)
    return p


def main(argv: list[str] | None = None) -> int:
    p = parser()
    args = p.parse_args(argv)
    if args.command == "run":
        ui.check_run_arguments(p, args)
        if args.connect and args.plant != embedded.DEFAULT_PLANT:
            p.error("--plant is for the embedded emulator; with --connect the vehicles are what answers (for JSBSim "
                    "vehicles over UDP: plant-sim MISSION --plant jsbsim)")
    out, err = Console(), Console(stderr=True)
    try:
        return args.func(args, out, err)
    except MissionError as exc:
        for problem in exc.problems:
            _say(str(problem))
        return EXIT_PROBLEM
    except (OutputError, LinkError, SigningKeyError, faults.FaultSpecError, ServerError) as exc:
        _say(f"gcs: {exc}")
        return EXIT_PROBLEM
    except KeyboardInterrupt:
        _say("gcs: interrupted; no results were written")
        return EXIT_INTERRUPTED


if __name__ == "__main__":
    sys.exit(main())
