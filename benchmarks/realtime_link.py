"""A real-time flight over UDP: plant-sim in a subprocess, the ground station here.

    python benchmarks/realtime_link.py [--repeats 3] [--duration 10]

Per repeat: IDO coverage (worst axis of any follower), collisions, how many
vehicle samples the loop skipped, and the delay from a sample to the
set-point that answers it leaving the ground station (the lower bound the IDO
is told), p50 / p99 / max.  Medians over the repeats.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

import yaml

from gcs.bench.realtime import fly_over_udp
from gcs.results.metrics import run_metrics, samples_skipped

ROOT = Path(__file__).resolve().parents[1]


def one_flight(mission_path: Path) -> dict:
    rec, transport = fly_over_udp(mission_path)
    metrics = run_metrics(rec)
    delay = transport.timing()["setpoint_delay_ms"]
    return {"coverage": min(min(f["ido_coverage"]) for f in metrics["followers"].values()),
            "collisions": metrics["summary"]["collisions"], "skipped": samples_skipped(rec), "steps": len(rec.time),
            "delay_ms": [delay[k] for k in ("p50", "p99", "max")]}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--duration", type=float, default=10.0, help="seconds of the paper mission to fly")
    args = p.parse_args(argv)
    data = yaml.safe_load((ROOT / "mission" / "paper.yaml").read_text())
    data["run"]["duration_s"] = args.duration
    runs = []
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "paper-short.yaml"
        path.write_text(yaml.safe_dump(data))
        for k in range(args.repeats):
            start = time.perf_counter()
            r = one_flight(path)
            runs.append(r)
            p50, p99, top = r["delay_ms"]
            print(f"repeat {k}: coverage {r['coverage']:.2%}, collisions {r['collisions']}, skipped "
                  f"{r['skipped']} of {r['steps']} samples, delay p50 {p50:.2f} / p99 {p99:.2f} / max {top:.2f} ms, "
                  f"{time.perf_counter() - start:.1f} s wall")
    med = lambda key, i=None: statistics.median(r[key] if i is None else r[key][i] for r in runs)  # noqa: E731
    print(f"median: coverage {med('coverage'):.2%}, skipped {med('skipped')}, delay p50 {med('delay_ms', 0):.2f} / "
          f"p99 {med('delay_ms', 1):.2f} / max {med('delay_ms', 2):.2f} ms")
    return 0


if __name__ == "__main__":
    sys.exit(main())
