"""Time one control step (observer, formation law, safety QP, allocation) against a naive baseline.

The baseline is what a first implementation does: for every vehicle, every
step, set up and solve a fresh OSQP problem with one row per obstacle and
one per other vehicle (the others' velocities held at their nominal values).
Both run in this process on the same states; the ratio is baseline / ours.

    python benchmarks/control_step.py [--vehicles 4 100 1000] [--obstacles 20] [--repeats 30]
"""

from __future__ import annotations

import argparse
import platform
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import osqp
import scipy.sparse as sp

sys.path.insert(0, str(Path(__file__).resolve().parent))
from fleet import fleet_mission, scatter_state  # noqa: E402

from gcs import assemble  # noqa: E402


def naive_safety(position, nominal, centers, radii, margin, separation, alpha):
    """One fresh OSQP problem per vehicle, all obstacles and all other vehicles as rows."""
    n = len(position)
    out = np.empty_like(nominal)
    for i in range(n):
        diff_o = position[i] - centers
        h_o = np.einsum("ij,ij->i", diff_o, diff_o) - (radii + margin) ** 2
        others = np.delete(np.arange(n), i)
        diff_p = position[i] - position[others]
        h_p = np.einsum("ij,ij->i", diff_p, diff_p) - separation**2
        a = sp.csc_matrix(np.vstack([2 * diff_o, 2 * diff_p]))
        lower = np.concatenate([-alpha * h_o, -alpha * h_p + 2 * np.einsum("ij,ij->i", diff_p, nominal[others])])
        prob = osqp.OSQP()
        prob.setup(sp.eye(3, format="csc"), -nominal[i], a, lower, np.full(len(lower), np.inf), verbose=False,
                   eps_abs=1e-7, eps_rel=1e-7, polishing=False)
        res = prob.solve(raise_error=False)
        out[i] = res.x if res.info.status_val in (1, 2) else nominal[i]
    return out


def time_ours(mission, repeats: int) -> list[float]:
    ctrl = assemble.controller(mission, assemble.Configuration("cbf", "ido"))
    dt = 1.0 / mission.run.control_rate_hz
    t0 = 20.0
    pos, vel = scatter_state(mission, t0)
    reference = assemble.reference(mission)
    b = mission.disturbance.initial_state_bound
    ctrl.reset(t0, vel, (np.asarray(b.lower), np.asarray(b.upper)))
    ctrl.step(t0, pos, vel)  # warm up: first factorisations and OSQP setup
    times = []
    for k in range(1, repeats + 1):
        t = t0 + k * dt
        moved = pos + reference(t).position - reference(t0).position  # the formation moves with the leader
        start = time.perf_counter()
        out = ctrl.step(t, moved, vel)
        times.append(time.perf_counter() - start)
        ctrl.commit(out.command)
    return times


def time_naive(mission, repeats: int) -> list[float]:
    ctrl = assemble.controller(mission, assemble.Configuration("cbf", "ido"))
    t0 = 20.0
    pos, vel = scatter_state(mission, t0)
    ref = assemble.reference(mission)(t0)
    nominal = ctrl.law.virtual_velocity(pos, ref.position, ref.velocity)
    centers = np.array([o.center_m for o in mission.obstacles])
    radii = np.array([o.radius_m for o in mission.obstacles])
    s = mission.safety
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        naive_safety(pos, nominal, centers, radii, s.margin_m, s.min_separation_m + s.margin_m,
                     s.cbf.class_k_gain_per_s)
        times.append(time.perf_counter() - start)
    return times


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--vehicles", type=int, nargs="+", default=[4, 100, 1000])
    p.add_argument("--obstacles", type=int, nargs="+", default=[20])
    p.add_argument("--repeats", type=int, default=30)
    args = p.parse_args(argv)
    print(f"# {platform.processor() or platform.machine()}, Python {platform.python_version()}, "
          f"numpy {np.__version__}, osqp {osqp.__version__}")
    print(f"{'N':>5} {'M':>4} {'ours ms (median)':>17} {'p10..p90':>14} {'per vehicle us':>15} "
          f"{'naive ms':>10} {'naive/ours':>10}")
    for m in args.obstacles:
        for n in args.vehicles:
            mission = fleet_mission(n, m)
            ours = time_ours(mission, args.repeats)
            naive = time_naive(mission, max(3, args.repeats // (10 if n >= 1000 else 3)))
            med, med_naive = statistics.median(ours), statistics.median(naive)
            p10, p90 = np.percentile(ours, [10, 90])
            print(f"{n:5d} {m:4d} {med * 1e3:17.3f} {p10 * 1e3:6.3f}..{p90 * 1e3:6.3f} {med / n * 1e6:15.1f} "
                  f"{med_naive * 1e3:10.2f} {med_naive / med:10.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
