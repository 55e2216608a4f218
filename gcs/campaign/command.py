"""``gcs sweep CAMPAIGN --out DIR``: fly a campaign of randomised flights on Dask and write its results.

Ctrl-C (or SIGTERM) stops the sweep: the flights in progress are dropped, and
``flights.parquet``, ``summary.json`` and ``report.md`` are written for the
flights finished (``"complete": false``); ``--resume`` flies the rest.
"""

from __future__ import annotations

import argparse
import signal
import sys
from pathlib import Path

from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)

EXIT_INTERRUPTED = 130
BATCH_SIZE = 128
"""Default of ``--batch``: :data:`gcs.flight.batch.BATCH_SIZE` (kept here so that ``gcs --help`` does not import
the flight code; a test holds the two equal)."""


def _count(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"{text!r} must be at least 1")
    return value


def add_parser(sub) -> argparse.ArgumentParser:
    s = sub.add_parser("sweep", help="fly a campaign of randomised flights (Dask) and report failure rates",
                       description="Fly a campaign: many flights of one mission with sampled parameters, on an "
                                   "embedded Dask cluster (one worker per core) or an existing one.")
    s.add_argument("campaign", metavar="CAMPAIGN", help="campaign YAML file")
    s.add_argument("--out", metavar="DIR", required=True, help="results folder (flights.parquet, summary.json, "
                   "report.md, figures/, worst/, parts/)")
    s.add_argument("--scheduler", metavar="ADDRESS", help="an existing Dask scheduler, e.g. tcp://HOST:8786 "
                   "(its workers need formation-gcs installed); default: an embedded LocalCluster")
    s.add_argument("--workers", type=_count, metavar="N", help="worker processes of the embedded cluster "
                   "(default: one per core)")
    s.add_argument("--flights", type=_count, metavar="N", help="number of flights (overrides the file's)")
    s.add_argument("--resume", action="store_true", help="continue the campaign in DIR: fly only the flights "
                   "without results")
    s.add_argument("--batch", type=_count, metavar="N", help="most flights flown together as one vectorised "
                   f"fleet in a task (default {BATCH_SIZE}; 1: each flight alone, as gcs run flies it). A batch's "
                   "results are the same as alone; a killed worker loses the batch it was flying")
    s.set_defaults(func=run)
    return s


class _Bar:
    """Flights done, failures so far and time left, on a terminal; nothing otherwise."""

    def __init__(self, console: Console, total: int):
        self.failures = self.done = 0
        self.progress = None
        if console.is_terminal:
            self.progress = Progress(TextColumn("flights"), BarColumn(), MofNCompleteColumn(),
                                     TextColumn("{task.fields[failures]} failed"), TimeElapsedColumn(),
                                     TextColumn("left"), TimeRemainingColumn(), console=console)
            self.task = self.progress.add_task("sweep", total=total, failures=0)

    def __enter__(self):
        if self.progress is not None:
            self.progress.start()
        return self

    def __exit__(self, *exc):
        if self.progress is not None:
            self.progress.stop()

    def row(self, row: dict, new: bool) -> None:
        self.done += 1
        self.failures += bool(row.get("failed"))
        if self.progress is not None:
            self.progress.update(self.task, completed=self.done, failures=self.failures)
            if not new:  # resumed rows do not count towards the rate of progress
                self.progress.reset(self.task, total=self.progress.tasks[0].total, completed=self.done,
                                    failures=self.failures)


def _stop(signum, frame):
    raise KeyboardInterrupt


def is_campaign(path: str) -> bool:
    """Whether a file given to ``gcs check`` is a campaign (its top level has ``parameters`` and ``mission``)."""
    import yaml
    try:
        data = yaml.safe_load(Path(path).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, yaml.YAMLError):
        return False  # the mission loader reports what is wrong with it
    return isinstance(data, dict) and "parameters" in data and "mission" in data


def check(path: str) -> str:
    """``gcs check`` of a campaign file: the file, its base mission, and the first flights' samples.

    Raises MissionError for the file; a sample that fails ``gcs check`` is reported, as in a sweep.
    """
    from mission.campaign import load_campaign

    from .engine import sample
    from .sampling import falsifier_for, points_for

    campaign = load_campaign(path)
    spec = campaign.spec
    if spec.sampler.kind == "falsifier":
        points = falsifier_for(campaign).points()[: spec.flights]
    else:
        gen = points_for(campaign)
        points = [gen.point(i) for i in range(min(spec.flights, CHECKED_SAMPLES))]
    shown = len(points)
    invalid = sum(sample(campaign, i, u)[0].get("status") == "invalid" for i, u in enumerate(points))
    return (f"{path}: ok (campaign of {spec.flights} flights of {campaign.mission_file}, {len(campaign.dimensions)} "
            f"draws per flight; {invalid} of the first {shown} samples fail gcs check and would not be flown)")


CHECKED_SAMPLES = 20
"""Samples ``gcs check`` draws from a campaign (the first generation's for a falsifier, which is uniform)."""


def run(args, out: Console, err: Console) -> int:
    from mission.campaign import load_campaign

    from .engine import EngineError, Sweep, dask_client
    from .report import write_all
    from .results import Store

    campaign = load_campaign(args.campaign)
    flights = args.flights or campaign.spec.flights
    signal.signal(signal.SIGTERM, _stop)  # a polite kill stops the sweep as Ctrl-C does
    store = Store(Path(args.out), campaign, args.resume)
    outcome = sweep = None
    interrupted = False
    try:
        with _Bar(err, flights) as bar:
            with dask_client(args.scheduler, args.workers) as client:
                sweep = Sweep(campaign, store, flights, client, on_row=bar.row, batch=args.batch)
                try:
                    outcome = sweep.run()
                except KeyboardInterrupt:
                    interrupted = True
    except EngineError as exc:
        print(f"gcs: {exc}", file=sys.stderr, flush=True)
        return 1
    except KeyboardInterrupt:  # while the cluster shut down
        interrupted = True
    if outcome is None:
        from .engine import Outcome
        rows = store.done()
        outcome = Outcome(rows, complete=False, planned=flights)
    store.assemble(outcome.rows)
    doc = write_all(store.out, campaign, outcome, sweep.data if sweep is not None else {})
    f = doc["flights"]
    print(f"{campaign.spec.name}: {f['flown']} flown, {f['invalid']} invalid, {f['error']} errors; "
          f"{doc['failure']['statement']}.  Results in {store.out}", flush=True)
    if outcome.lost_tasks and not interrupted:
        print(f"gcs: {len(outcome.lost_tasks)} flight(s) lost with their workers (Dask gave up on them); "
              "--resume flies them", file=sys.stderr, flush=True)
        return 1
    if interrupted or not outcome.complete:
        print(f"gcs: interrupted; {len(outcome.rows)} of {flights} flights written to {store.out} "
              "(\"complete\": false); --resume flies the rest", file=sys.stderr, flush=True)
        return EXIT_INTERRUPTED
    return 0
