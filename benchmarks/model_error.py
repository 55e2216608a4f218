"""The plant's departure from the IDO's model in a lockstep flight: what ``observer.ido.model_error_mps2`` must cover.

Flies a px4-profile mission in lockstep over MAVLink (``--plant point-mass`` or
``jsbsim``) with the default configuration (robust filter, IDO) and, every
control period [t_k, t_k + T], compares the plant's true mean acceleration
``(v(t_k + T) - v(t_k)) / T`` with what the IDO integrates: ``F + G u`` along the
ramp of the input applied (``Allocation`` and its ``ramp_to``, the trapezoid of
its two ends at the velocities of the two ends) plus the true exosystem
disturbance ``C delta`` (its mean over the period).  The difference is the
effective model error; the script prints its largest absolute value and
percentiles per ENU axis, the largest |C delta|, and the flight's IDO coverage
and smallest barrier value::

    python benchmarks/model_error.py mission/cruise-6dof.yaml --plant jsbsim
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from gcs.control import model  # noqa: E402
from gcs.flight import assemble  # noqa: E402
from gcs.flight.embedded import lockstep_pair  # noqa: E402
from gcs.flight.runner import fly  # noqa: E402
from gcs.results.metrics import run_metrics  # noqa: E402
from mission import load_mission  # noqa: E402


def measure(path: str, plant: str, model_error=None, duration=None, save=None, observer: str = "ido") -> dict:
    mission = load_mission(path)
    update = {}
    if model_error is not None:
        ido = mission.observer.ido.model_copy(update={"model_error_mps2": list(model_error)})
        update["observer"] = mission.observer.model_copy(update={"ido": ido})
    if duration is not None:
        update["run"] = mission.run.model_copy(update={"duration_s": duration})
    if update:
        mission = mission.model_copy(update=update)
    transport, emulator = lockstep_pair(mission, plant=plant)
    fleet = emulator.fleet
    rows = []
    send = transport.send_commands

    def recording(command, chi, gamma, disturbance=None):
        applied = send(command, chi, gamma, disturbance)
        rows.append((fleet.time, fleet.velocity.copy(), fleet.disturbance().copy(), applied))
        return applied

    transport.send_commands = recording
    rec = fly(mission, assemble.Configuration(observer=observer), transport)
    transport.close()
    mass = np.array([mission.mass(v) for v in mission.vehicles])
    g, k, floor = mission.gravity_mps2, mission.vehicle_defaults.drag_per_m, mission.vehicle_defaults.v_floor_mps
    residual = []
    for (t0, v0, d0, applied), (t1, v1, d1, _) in zip(rows, rows[1:]):
        if t1 - t0 <= 0:
            continue
        ends = []
        for u_alloc, v in ((applied, v0), (applied.ramp_to if applied.ramp_to is not None else applied, v1)):
            _, chi, gamma = model.flight_path(v, 0.0, 0.0, floor)
            ends.append(model.acceleration(model.deallocate(u_alloc, mass, g), chi, gamma, g, model.drift(v, g, k)))
        known = 0.5 * (ends[0] + ends[1]) + 0.5 * (d0 + d1)
        residual.append((v1 - v0) / (t1 - t0) - known)
    r = np.abs(np.array(residual))  # (periods, N, 3)
    if save:
        np.savez(save, time=np.array([row[0] for row in rows[:-1]]), residual=np.array(residual),
                 disturbance=np.array([row[2] for row in rows]), speed=rec.speed, record_time=rec.time,
                 lift=rec.lift, bank=rec.bank)
    metrics = run_metrics(rec)
    d = np.abs(np.array([row[2] for row in rows]))
    return {
        "plant": plant, "periods": len(r),
        "model_error_max_mps2": r.max(axis=(0, 1)).round(4).tolist(),
        "model_error_p99_mps2": np.percentile(r, 99, axis=(0, 1)).round(4).tolist(),
        "model_error_median_mps2": np.median(r, axis=(0, 1)).round(4).tolist(),
        "disturbance_max_mps2": d.max(axis=(0, 1)).round(3).tolist(),
        "stated_model_error_mps2": list(mission.observer.ido.model_error_mps2),
        "ido_coverage_min": metrics["summary"]["ido_coverage_min"],
        "min_barrier_m": metrics["summary"].get("min_barrier_m"),
        "collisions": metrics["summary"].get("collisions"),
        "min_separation_m": metrics["summary"].get("min_separation_m"),
        "formation_converged_s": metrics["summary"].get("formation_converged_s"),
        "final_slot_error_max_m": metrics["summary"].get("final_slot_error_max_m"),
        "min_speed_mps": float(np.min(rec.speed)),
    }


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("mission")
    p.add_argument("--plant", default="jsbsim")
    p.add_argument("--model-error", type=float, nargs=3, metavar=("E", "N", "U"),
                   help="fly with this observer.ido.model_error_mps2 instead of the mission's")
    p.add_argument("--duration", type=float)
    p.add_argument("--save", metavar="NPZ", help="also write the residual of every period to this file")
    args = p.parse_args(argv)
    print(json.dumps(measure(args.mission, args.plant, args.model_error, args.duration, args.save), indent=1))


if __name__ == "__main__":
    main()
