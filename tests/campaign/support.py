"""Tiny campaigns for the tests: short paper-mission flights."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[2]
PAPER = ROOT / "mission" / "paper.yaml"

TINY = {
    "name": "tiny",
    "mission": str(PAPER),
    "flights": 4,
    "seed": 7,
    "fixed": {"run.duration_s": 2.0},
    "parameters": [
        # beyond input_bound 2.0 the sample fails gcs check: some flights are not flown
        {"path": "disturbance.input.amplitude[0]", "distribution": {"kind": "uniform", "low": 0.0, "high": 2.6}},
        {"path": "vehicles[*].position_m", "mode": "add",
         "distribution": {"kind": "normal", "mean": 0.0, "std": 1.0, "clip": [-3.0, 3.0]}},
    ],
}


def write_campaign(folder: Path, **changes) -> Path:
    path = Path(folder) / "campaign.yaml"
    path.write_text(yaml.safe_dump({**TINY, **changes}, sort_keys=False))
    return path


def env() -> dict:
    """The environment of a subprocess that runs this checkout's code (and Dask workers that import it)."""
    return {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}


def gcs(*args: str) -> list[str]:
    return [sys.executable, "-m", "gcs.cli", *args]


def rows(folder: Path) -> list[dict]:
    import pyarrow.parquet as pq
    return pq.read_table(Path(folder) / "flights.parquet").to_pylist()


def same_rows(a: list[dict], b: list[dict]) -> bool:
    """Equal rows, value for value (NaN equal to NaN, floats to the last bit)."""
    import json
    return json.dumps(a, sort_keys=True) == json.dumps(b, sort_keys=True)
