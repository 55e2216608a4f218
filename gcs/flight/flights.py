"""Fly one or more configurations of a mission and write the results folder.

The folder holds ``metrics.json``, ``tables.md``, ``report.md``, ``report.html``,
``telemetry.csv``, ``figures/`` and one ``<run>.tlog`` of every MAVLink
packet per run.  It is built beside its destination and renamed into place
only when everything is written.  While a run flies, its tlog and its live
telemetry table (:mod:`gcs.results.live`) are written into ``tlog_dir``, the
in-flight folder.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import queue as queue_module
import shutil
import signal
import time
from collections.abc import Callable
from pathlib import Path

from mission import Mission

from .. import __version__
from ..link.transport import connect
from ..results import report
from ..results.live import SUFFIX as LIVE_SUFFIX
from ..results.live import LiveTable
from ..results.metrics import DEFINITIONS, run_metrics
from ..results.output import WORKERS, can_fork, staged_directory, write_atomic, write_json
from ..ui import report_html
from . import assemble
from .embedded import DEFAULT_PLANT, lockstep_transport
from .runner import Record, fly

COMPARISON = (
    assemble.Configuration("robust", "ido"),
    assemble.Configuration("cbf", "ido"),
    assemble.Configuration("apf", "ido"),
    assemble.Configuration("cbf", "eso"),
    assemble.Configuration("cbf", "none"),
)
"""The configurations of ``gcs compare``: the robust filter (the default of ``gcs run``), and the paper's four
runs, its proposed scheme and one change each."""


def _fly_one(mission: Mission, cfg, transport, tlog: Path | None, progress, watch=None) -> Record:
    live = None
    try:
        live = LiveTable(tlog.with_name(cfg.name + LIVE_SUFFIX), cfg.name) if tlog is not None else None
        view = watch(cfg.name, transport) if watch is not None else None  # the page (gcs.ui)
        rec = fly(mission, cfg, transport, progress=(lambda f: progress(cfg.name, f)) if progress else None,
                  sink=_both(live, view), on_start=view.attach if view is not None else None)
    finally:
        try:
            transport.close()  # HOLD first: the live table's last rows can wait a moment
        finally:
            if live is not None:
                live.close()
    rec.tlog = tlog
    rec.telemetry = live.path if live is not None and live.written == len(rec.time) else None
    account = view.account() if view is not None else None
    if account is not None and rec.link is not None:
        rec.link = {**rec.link, "ui": account}  # the page's part: the loop's work per tick, page open and closed
    return rec


def _both(*sinks):
    """One runner sink calling each of ``sinks`` that is not None."""
    sinks = [s for s in sinks if s is not None]
    if len(sinks) < 2:
        return sinks[0] if sinks else None

    def each(ticks, flown):
        for sink in sinks:
            sink(ticks, flown)
    return each


def _tlog(tlog_dir: Path | None, cfg) -> Path | None:
    return None if tlog_dir is None else Path(tlog_dir) / f"{cfg.name}.tlog"


FLIGHT_WORKERS = WORKERS
"""Lockstep flights of a series flown at once, each in a forked process of its own."""
WORKER_WAIT_S = 60.0
"""After Ctrl-C, how long the flights still running get to send their records back."""


def fly_all(mission: Mission, configs, progress: Callable[[str, float], None] | None = None,
            tlog_dir: Path | None = None, signing_key: bytes | None = None,
            workers: int | None = None, watch=None, plant: str = DEFAULT_PLANT) -> dict[str, Record]:
    """Fly each configuration in lockstep against the embedded emulator, over MAVLink.

    With ``tlog_dir``, each run's packets go to ``tlog_dir/<run>.tlog`` (``Record.tlog``), and its
    live telemetry table to ``tlog_dir/<run>.telemetry.csv``.  Up to ``workers`` (default
    FLIGHT_WORKERS) flights run at once, each in a forked process; each is deterministic, so the
    records are those of flying them one after another.
    An interrupted run ends the series: the records so far are returned, the last incomplete.
    ``watch(run, transport)``, if given, returns a second sink for each flight (the page, :mod:`gcs.ui`),
    whose ``account()``, unless None, becomes the run's ``link["ui"]``; the flights then fly in this process, one
    after another.  ``plant`` is the emulator's dynamics
    (:data:`gcs.flight.embedded.PLANTS`).
    """
    workers = 1 if watch is not None else FLIGHT_WORKERS if workers is None else workers
    configs = list(configs)
    if workers > 1 and len(configs) > 1 and can_fork():
        return _fly_forked(mission, configs, progress, tlog_dir, signing_key, workers, plant)
    records = {}
    for cfg in configs:
        tlog = _tlog(tlog_dir, cfg)
        transport = lockstep_transport(mission, tlog, signing_key=signing_key, plant=plant)
        records[cfg.name] = rec = _fly_one(mission, cfg, transport, tlog, progress, watch)
        if not rec.complete:
            break
    return records


def _flight_process(mission: Mission, cfg, tlog: Path | None, signing_key, queue, plant: str = DEFAULT_PLANT) -> None:
    """In a forked child: fly one configuration and send back its progress and its record (or what stopped it).

    The first Ctrl-C ends the flight (the record comes back incomplete); later ones, from the terminal
    and from the parent both, must not break off the HOLD that follows.
    """
    def interrupt_once(signum, frame):
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        raise KeyboardInterrupt
    signal.signal(signal.SIGINT, interrupt_once)
    try:
        rec = _fly_one(mission, cfg, lockstep_transport(mission, tlog, signing_key=signing_key, plant=plant), tlog,
                       lambda name, f: queue.put(("progress", name, f)))
        queue.put(("record", cfg.name, rec))
    except KeyboardInterrupt:
        queue.put(("interrupted", cfg.name, None))
    except BaseException as exc:  # sent to the parent, which raises it
        queue.put(("error", cfg.name, exc))


def _fly_forked(mission: Mission, configs, progress, tlog_dir, signing_key, workers: int,
                plant: str = DEFAULT_PLANT) -> dict[str, Record]:
    """:func:`fly_all` with the flights in forked processes, ``workers`` at a time, in order.

    Ctrl-C reaches the parent; it passes it on to the flights running, starts no more, and waits
    (at most WORKER_WAIT_S) for their records, which come back marked incomplete.
    """
    ctx = mp.get_context("fork")
    queue = ctx.Queue()
    pending, running, results = list(configs), {}, {}
    interrupted = False

    def start_next():
        cfg = pending.pop(0)
        proc = ctx.Process(target=_flight_process, args=(mission, cfg, _tlog(tlog_dir, cfg), signing_key, queue, plant),
                           daemon=True)
        proc.start()
        running[cfg.name] = proc

    def take(timeout):
        kind, name, value = queue.get(timeout=timeout)
        if kind == "progress":
            if progress is not None:
                progress(name, value)
            return
        running.pop(name).join(timeout=WORKER_WAIT_S)
        results[name] = (kind, value)
        if kind != "record" or not value.complete:
            pending.clear()  # the series ends here

    try:
        while pending or running:
            while pending and len(running) < workers:
                start_next()
            try:
                take(timeout=1.0)
            except queue_module.Empty:
                if not any(p.is_alive() for p in running.values()):
                    raise RuntimeError("a flight process ended without sending its record") from None
            if any(k == "error" for k, _ in results.values()):
                break
    except KeyboardInterrupt:
        interrupted = True
        pending.clear()
        for proc in running.values():
            if proc.is_alive():
                os.kill(proc.pid, signal.SIGINT)
        deadline = time.monotonic() + WORKER_WAIT_S
        while running and time.monotonic() < deadline:
            try:
                take(timeout=max(0.0, deadline - time.monotonic()))
            except queue_module.Empty:
                break
    finally:
        for proc in running.values():
            proc.kill()
            proc.join(timeout=5.0)
    for kind, value in results.values():
        if kind == "error":
            raise value
    records = {}
    for cfg in configs:  # in order, up to the first run that did not finish
        kind, value = results.get(cfg.name, ("not flown", None))
        if kind != "record":
            if not records and (interrupted or kind == "interrupted"):
                raise KeyboardInterrupt  # before anything was flown, as in one process
            break
        records[cfg.name] = value
        if not value.complete:
            break
    return records


def fly_connected(mission: Mission, cfg, urls: list[str], connect_timeout_s: float,
                  progress: Callable[[str, float], None] | None = None, tlog_dir: Path | None = None,
                  on_event: Callable[[str], None] | None = None, signing_key: bytes | None = None,
                  watch=None) -> dict[str, Record]:
    """Fly one configuration in real time against external vehicles on ``urls``; HOLD on the way out.

    With ``signing_key`` every packet is signed and only packets signed with it are accepted."""
    tlog = _tlog(tlog_dir, cfg)
    transport = connect(mission, urls, tlog, on_event=on_event, connect_timeout_s=connect_timeout_s,
                        signing_key=signing_key)
    if on_event is not None:
        on_event("all vehicles heard; streaming set-points, then OFFBOARD and arm")
    return {cfg.name: _fly_one(mission, cfg, transport, tlog, progress, watch)}


def metrics_document(mission: Mission, records: dict[str, Record], mission_file: str | None = None) -> dict:
    doc = {
        "mission": mission.name,
        "generated_by": __version__,
        "complete": all(r.complete for r in records.values()),
        "definitions": DEFINITIONS,
        "safety": {"margin_m": mission.safety.margin_m, "min_separation_m": mission.safety.min_separation_m},
        "slot_warnings": [str(w) if w.file else f"{w.key}: {w.message}"
                          for w in assemble.slot_warnings(mission, mission_file)],
        "runs": {name: run_metrics(rec) for name, rec in records.items()},
    }
    tv = mission.metrics.trapped_vehicle
    if tv is not None:
        v = mission.vehicles[mission.index_of(tv)]
        doc["trapped_vehicle"] = {
            "id": tv, "name": v.label,
            "final_slot_error_m": {name: run["followers"][v.label]["final_slot_error_m"] for name, run in doc["runs"].items()},
        }
    return doc


def write_results(out: Path, mission: Mission, mission_file: str, records: dict[str, Record]) -> dict:
    """Write every result file into ``out`` (atomically, as one folder); return the metrics."""
    doc = metrics_document(mission, records, mission_file)
    with staged_directory(out) as stage:
        figs = report.figures(records, stage / "figures")
        tables = report.tables_md(doc)
        write_json(stage / "metrics.json", doc)
        write_atomic(stage / "tables.md", tables)
        write_atomic(stage / "telemetry.csv", _telemetry_csv(records))
        markdown = report.report_md(doc, figs, tables, mission_file)
        write_atomic(stage / "report.md", markdown)
        write_atomic(stage / "report.html", report_html.document(markdown, stage, f"{mission.name}: report",
                                                                 report_html.trajectories(records, mission)))
        for name, rec in records.items():
            if rec.tlog is not None and rec.tlog.exists():
                _link_or_copy(rec.tlog, stage / f"{name}.tlog")
    return doc


def _telemetry_csv(records: dict[str, Record]) -> bytes:
    """``report.telemetry_csv(records)``, taking each run's rows from its live table where it holds them all:
    the same bytes, which the flight has formatted already (9 s of the swarm's 102 MB)."""
    header = report.telemetry_header().encode()
    parts = [header]
    for name, rec in records.items():
        table = rec.telemetry.read_bytes() if rec.telemetry is not None and rec.telemetry.exists() else b""
        parts.append(table[len(header):] if table.startswith(header) else report.telemetry_rows(name, rec).encode())
    return b"".join(parts)


def _link_or_copy(source: Path, target: Path) -> None:
    """Put a tlog into the staged folder and leave it in the in-flight folder too, until the results are in place.

    A move would leave the log only in the hidden staging folder, should the
    process die before the rename; a hard link costs nothing.
    """
    try:
        os.link(source, target)
    except OSError:  # a file system without hard links
        shutil.copyfile(source, target)
