"""Measure the IDO's interval width and coverage at several control rates, against its continuous-time width.

    PYTHONPATH=. python benchmarks/ido_width.py [--mission cruise.yaml] [--duration 6] [--seeds 3]

Flies the mission (cbf + ido, lockstep) with w held at +w* and -w*, at 5, 10, 50 Hz and a 500 Hz
reference, without telemetry noise and with 0.05 m/s per axis (the observer told that bound; a
different noise draw per seed).  Prints the median width over t > 1 s (all vehicles and axes; the
median over seeds of those medians), the largest, the ratio to the continuous-time width
``|C| |W| 2 (-H)^-1 |W^-1 B| w*`` and the samples outside the interval.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np
import yaml
from rich.console import Console
from rich.progress import track
from rich.table import Table

from gcs.flight import assemble
from gcs.flight.flights import fly_all
from mission import load_mission

MISSIONS = Path(__file__).resolve().parents[1] / "mission"


def flight(tmp: Path, name: str, rate: float, w: float, noise: float, seed: int, duration: float):
    data = yaml.safe_load((MISSIONS / name).read_text())
    data["run"].update(duration_s=duration, control_rate_hz=rate, seed=seed,
                       plant_substep_s=min(data["run"]["plant_substep_s"], 1.0 / rate),
                       telemetry_noise={"velocity_mps": [noise] * 3})
    data["observer"]["ido"]["velocity_noise_mps"] = [noise] * 3
    data["disturbance"]["input"] = {"kind": "constant", "value": [w]}
    path = tmp / f"{rate}-{w}-{noise}-{seed}.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    mission = load_mission(path)
    return mission, fly_all(mission, [assemble.Configuration("cbf", "ido")])["cbf_ido"]


def continuous_width(mission) -> float:
    d = assemble.ido_design(mission)
    return float(np.median(np.abs(d.C) @ np.abs(d.W) @ (2.0 * np.linalg.solve(-d.H, d.input_gain))))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--mission", default="cruise.yaml")
    p.add_argument("--duration", type=float, default=6.0)
    p.add_argument("--seeds", type=int, default=3)
    args = p.parse_args()
    cases = [(rate, w, noise, seed) for rate in (5.0, 10.0, 50.0) for w in (2.0, -2.0) for noise in (0.0, 0.05)
             for seed in (range(args.seeds) if noise else [0])]
    cases.append((500.0, -2.0, 0.0, 0))
    results: dict[tuple, list] = {}
    reference = None
    with tempfile.TemporaryDirectory() as tmp:
        for rate, w, noise, seed in track(cases, description="flying"):
            duration = 1.5 if rate > 100 else args.duration
            mission, rec = flight(Path(tmp), args.mission, rate, w, noise, seed, duration)
            reference = continuous_width(mission)
            width = rec.ido_upper - rec.ido_lower
            late = width[rec.time > 1.0]
            out = int(np.count_nonzero((rec.disturbance < rec.ido_lower) | (rec.disturbance > rec.ido_upper)))
            results.setdefault((rate, w, noise), []).append((np.median(late), late.max(), out, rec.disturbance.size))
    table = Table(title=f"IDO width on {args.mission} (continuous-time width {reference:.3f} m/s^2)")
    for col in ("rate Hz", "w", "noise m/s", "runs", "median width", "x continuous", "largest", "outside"):
        table.add_column(col, justify="right")
    for (rate, w, noise), rows in results.items():
        med = float(np.median([r[0] for r in rows]))
        table.add_row(f"{rate:g}", f"{w:+g}", f"{noise:g}", str(len(rows)), f"{med:.3f}", f"{med / reference:.2f}",
                      f"{max(r[1] for r in rows):.3f}", f"{sum(r[2] for r in rows)}/{sum(r[3] for r in rows)}")
    Console().print(table)


if __name__ == "__main__":
    main()
