"""``gcs compare``'s wall time: the command run as a user runs it, in a subprocess, over repeats.

Each repeat runs, in a fresh interpreter, ``gcs compare MISSION --out DIR`` (every configuration flown in
lockstep, the figures, the tables, the report) and, interleaved with it, the baseline ``gcs check MISSION``
on the same file: the interpreter's start, the imports, the mission loaded and checked, no flight.  The
subprocesses import the ``gcs`` this process imports.  The figures are the median and the min..max of the
wall times; the ratio is compare / check of the medians.  ``duration_s`` flies a copy of the mission cut
to that length (``--quick``): a smoke test of the part, not the target's figure.
"""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import yaml

from mission import load_mission

from .fleet import PAPER

TARGET_S = 10.0
"""``gcs compare mission/paper.yaml`` should take at most this long, s."""
MAIN = "import sys; from gcs.cli import main; sys.exit(main(sys.argv[1:]))"
TIMEOUT_S = 1800.0
"""The longest one command may run before the part fails."""


def _gcs(*args: str) -> float:
    """Wall seconds of ``gcs ARGS...`` in a fresh interpreter; RuntimeError with its last line if it fails."""
    root = str(Path(__file__).resolve().parents[2])  # the folder that holds this gcs
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in (root, os.environ.get("PYTHONPATH")) if p),
           "MPLBACKEND": "Agg"}
    start = time.perf_counter()
    done = subprocess.run([sys.executable, "-c", MAIN, *args], env=env, stdout=subprocess.DEVNULL,
                          stderr=subprocess.PIPE, text=True, timeout=TIMEOUT_S, check=False)
    wall = time.perf_counter() - start
    if done.returncode != 0:
        last = (done.stderr.strip().splitlines() or ["no message"])[-1]
        raise RuntimeError(f"gcs {' '.join(args)} exited with {done.returncode}: {last}")
    return wall


def measure(repeats: int, path: Path = PAPER, duration_s: float | None = None,
            progress: Callable[[str], None] = lambda text: None) -> dict:
    """``gcs compare`` on ``path`` (cut to ``duration_s`` when given) ``repeats`` times beside ``gcs check``."""
    from ..flight.flights import COMPARISON  # the results' plotting only when this part runs

    mission = load_mission(path)
    with tempfile.TemporaryDirectory(prefix="gcs-bench-compare-") as tmp:
        flown = mission.run.duration_s
        if duration_s is not None:
            data = yaml.safe_load(Path(path).read_text(encoding="utf-8"))
            data["run"] = {**data["run"], "duration_s": duration_s}
            path = Path(tmp) / Path(path).name
            path.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
            flown = duration_s
        walls, checks = [], []
        for k in range(repeats):
            progress(f"gcs compare {Path(path).name} ({flown:g} s flown), repeat {k + 1} of {repeats}")
            checks.append(_gcs("check", str(path)))
            walls.append(_gcs("compare", str(path), "--out", str(Path(tmp) / f"run{k}")))
    med, base = statistics.median(walls), statistics.median(checks)
    return {"mission": Path(path).name, "flown_s": flown, "shortened": duration_s is not None,
            "configurations": [c.name for c in COMPARISON], "repeats": repeats, "wall_s": walls,
            "median_s": med, "min_s": min(walls), "max_s": max(walls), "check_wall_s": checks,
            "check_median_s": base, "compare_over_check": med / base, "target_s": TARGET_S}
