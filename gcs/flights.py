"""Fly one or more configurations of a mission and write the results folder.

The folder holds ``metrics.json``, ``tables.md``, ``report.md``,
``telemetry.csv``, ``figures/`` and one ``<run>.tlog`` of every MAVLink
packet per run.  It is built beside its destination and renamed into place
only when everything is written.  While a run flies, its tlog and its live
telemetry table (:mod:`gcs.live`) are written into ``tlog_dir``, the
in-flight folder.
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Callable
from pathlib import Path

from mission import Mission

from . import __version__, assemble, report
from .embedded import lockstep_transport
from .link.transport import connect
from .live import SUFFIX as LIVE_SUFFIX
from .live import LiveTable
from .metrics import DEFINITIONS, run_metrics
from .output import staged_directory, write_atomic, write_json
from .runner import Record, fly

COMPARISON = (
    assemble.Configuration("cbf", "ido"),
    assemble.Configuration("apf", "ido"),
    assemble.Configuration("cbf", "eso"),
    assemble.Configuration("cbf", "none"),
)
"""The four configurations of ``gcs compare``: the proposed scheme and one change each."""


def _fly_one(mission: Mission, cfg, transport, tlog: Path | None, progress) -> Record:
    live = None
    try:
        live = LiveTable(tlog.with_name(cfg.name + LIVE_SUFFIX), cfg.name) if tlog is not None else None
        rec = fly(mission, cfg, transport, progress=(lambda f: progress(cfg.name, f)) if progress else None,
                  sink=live)
    finally:
        try:
            transport.close()  # HOLD first: the live table's last rows can wait a moment
        finally:
            if live is not None:
                live.close()
    rec.tlog = tlog
    return rec


def _tlog(tlog_dir: Path | None, cfg) -> Path | None:
    return None if tlog_dir is None else Path(tlog_dir) / f"{cfg.name}.tlog"


def fly_all(mission: Mission, configs, progress: Callable[[str, float], None] | None = None,
            tlog_dir: Path | None = None, signing_key: bytes | None = None) -> dict[str, Record]:
    """Fly each configuration in lockstep against the embedded emulator, over MAVLink.

    With ``tlog_dir``, each run's packets go to ``tlog_dir/<run>.tlog`` (``Record.tlog``), and its
    live telemetry table to ``tlog_dir/<run>.telemetry.csv``.
    An interrupted run ends the series: the records so far are returned, the last incomplete.
    """
    records = {}
    for cfg in configs:
        tlog = _tlog(tlog_dir, cfg)
        records[cfg.name] = rec = _fly_one(mission, cfg, lockstep_transport(mission, tlog, signing_key=signing_key),
                                                 tlog, progress)
        if not rec.complete:
            break
    return records


def fly_connected(mission: Mission, cfg, urls: list[str], connect_timeout_s: float,
                  progress: Callable[[str, float], None] | None = None, tlog_dir: Path | None = None,
                  on_event: Callable[[str], None] | None = None, signing_key: bytes | None = None) -> dict[str, Record]:
    """Fly one configuration in real time against external vehicles on ``urls``; HOLD on the way out.

    With ``signing_key`` every packet is signed and only packets signed with it are accepted."""
    tlog = _tlog(tlog_dir, cfg)
    transport = connect(mission, urls, tlog, on_event=on_event, connect_timeout_s=connect_timeout_s,
                        signing_key=signing_key)
    if on_event is not None:
        on_event("all vehicles heard; streaming set-points, then OFFBOARD and arm")
    return {cfg.name: _fly_one(mission, cfg, transport, tlog, progress)}


def metrics_document(mission: Mission, records: dict[str, Record]) -> dict:
    doc = {
        "mission": mission.name,
        "generated_by": __version__,
        "complete": all(r.complete for r in records.values()),
        "definitions": DEFINITIONS,
        "safety": {"margin_m": mission.safety.margin_m, "min_separation_m": mission.safety.min_separation_m},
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
    doc = metrics_document(mission, records)
    with staged_directory(out) as stage:
        figs = report.figures(records, stage / "figures")
        tables = report.tables_md(doc)
        write_json(stage / "metrics.json", doc)
        write_atomic(stage / "tables.md", tables)
        write_atomic(stage / "telemetry.csv", report.telemetry_csv(records))
        write_atomic(stage / "report.md", report.report_md(doc, figs, tables, mission_file))
        for name, rec in records.items():
            if rec.tlog is not None and rec.tlog.exists():
                _link_or_copy(rec.tlog, stage / f"{name}.tlog")
    return doc


def _link_or_copy(source: Path, target: Path) -> None:
    """Put a tlog into the staged folder and leave it in the in-flight folder too, until the results are in place.

    A move would leave the log only in the hidden staging folder, should the
    process die before the rename; a hard link costs nothing.
    """
    try:
        os.link(source, target)
    except OSError:  # a file system without hard links
        shutil.copyfile(source, target)
