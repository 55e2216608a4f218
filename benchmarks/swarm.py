"""Real-time factor of the 100-vehicle swarm mission in lockstep, and what its results cost to write.

    python benchmarks/swarm.py [--repeats 3] [--duration S] [--mission mission/swarm-100.yaml]

Each flight goes over MAVLink against the embedded emulator (``fly_all``);
the baseline, interleaved with it in this process, drives the same plant
directly (``gcs.flight.embedded.DirectTransport``), so the difference is what the
wire costs at N = 100.  Figures are medians over the repeats with min..max.
Then, once, from the last MAVLink flight: the time to compute the metrics,
draw the figures and format telemetry.csv and report.md, and each file's
size.  ``--duration`` shortens the flight (the field starts at t = 15 s).
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path

from gcs.flight import assemble
from gcs.flight.embedded import DirectTransport
from gcs.flight.flights import fly_all, metrics_document
from gcs.flight.runner import fly
from gcs.results import report
from mission import load_mission

ROOT = Path(__file__).resolve().parents[1]


def _spread(xs: list[float]) -> str:
    return f"{statistics.median(xs):.2f} s (min {min(xs):.2f}, max {max(xs):.2f})"


def _timed(fn):
    start = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - start


def flights(mission, repeats: int):
    """Interleaved MAVLink and direct flights: (wall times over the wire, direct wall times, last record)."""
    cfg = assemble.Configuration("cbf", "ido")
    wire, direct, rec = [], [], None
    for _ in range(repeats):
        records, t = _timed(lambda: fly_all(mission, [cfg]))
        wire.append(t)
        rec = records[cfg.name]
        direct.append(_timed(lambda: fly(mission, cfg, DirectTransport(mission)))[1])
    return wire, direct, rec


def outputs(mission, rec) -> list[tuple[str, float, int]]:
    """(file, seconds to produce, bytes) of each result file."""
    records = {rec.config.name: rec}
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        doc, t_metrics = _timed(lambda: metrics_document(mission, records))
        text = json.dumps(doc, indent=2, allow_nan=False)
        figs, t_figs = _timed(lambda: report.figures(records, folder / "figures"))
        csv, t_csv = _timed(lambda: report.telemetry_csv(records))
        tables = report.tables_md(doc)
        md, t_md = _timed(lambda: report.report_md(doc, figs, tables, str(mission.name)))
        rows = [("metrics.json", t_metrics, len(text)), ("figures/ (all)", t_figs, sum(p.stat().st_size for p in figs)),
                ("telemetry.csv", t_csv, len(csv)), ("report.md", t_md, len(md))]
        rows += [(f"  {p.name}", float("nan"), p.stat().st_size) for p in figs]
    return rows


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--duration", type=float, default=None, help="override run.duration_s")
    p.add_argument("--mission", type=Path, default=ROOT / "mission" / "swarm-100.yaml")
    args = p.parse_args(argv)
    mission = load_mission(args.mission)
    if args.duration is not None:
        mission = mission.model_copy(update={"run": mission.run.model_copy(update={"duration_s": args.duration})})
    sim = mission.run.duration_s
    print(f"# {platform.machine()}, Python {platform.python_version()}; {mission.name}: {len(mission.vehicles)} "
          f"followers, {len(mission.obstacles)} obstacles, {sim:g} s at {mission.run.control_rate_hz:g} Hz")
    wire, direct, rec = flights(mission, args.repeats)
    print(f"over MAVLink (lockstep): {_spread(wire)}, real-time factor {sim / statistics.median(wire):.2f}x")
    print(f"without the wire:        {_spread(direct)}, real-time factor {sim / statistics.median(direct):.2f}x")
    print(f"the wire costs {statistics.median(wire) / statistics.median(direct):.1f}x the direct flight")
    for name, seconds, size in outputs(mission, rec):
        when = "" if seconds != seconds else f"{seconds:6.2f} s"
        print(f"{name:<28} {when:>9} {size / 1e6:8.2f} MB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
