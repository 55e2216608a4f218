"""Time this checkout's robust barrier filter against an earlier commit's, on the same recorded calls.

One closed-loop flight (:class:`gcs.bench.robust_step.PairedFlight`)
records every ``RobustBarrierFilter.filter`` call's arguments after its
warm-up.  Two fresh filters, this checkout's and the one of
``gcs/control/robust.py`` at REV, then replay those calls in order, turn by
turn (who goes first alternates), so both see the same machine; each keeps
its own OSQP problem and warm start, as in flight.  Printed: the medians,
their ratio, and the largest difference between the two answers.

    python benchmarks/robust_ab.py REV [--vehicles 100] [--obstacles 20] [--steps 40] [--rounds 3]
"""

from __future__ import annotations

import argparse
import copy
import importlib.util
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from gcs.bench import robust_step
from gcs.flight import assemble

ROOT = Path(__file__).resolve().parent.parent


def base_module(rev: str):
    """``gcs/control/robust.py`` of commit ``rev``, imported inside ``gcs.control`` as ``robust_base``."""
    run = subprocess.run(["git", "-C", str(ROOT), "show", f"{rev}:gcs/control/robust.py"], capture_output=True)
    if run.returncode != 0:
        raise SystemExit(f"benchmarks/robust_ab.py: git show {rev}: {run.stderr.decode(errors='replace').strip()}")
    spec = importlib.util.spec_from_loader("gcs.control.robust_base", loader=None)
    module = importlib.util.module_from_spec(spec)
    module.__package__ = "gcs.control"
    sys.modules[spec.name] = module
    exec(compile(run.stdout, f"{rev}:gcs/control/robust.py", "exec"), module.__dict__)  # noqa: S102
    return module


def record(n: int, m: int, steps: int, warmup: int = robust_step.WARMUP_STEPS):
    """The mission and the arguments of ``steps`` filter calls of a flight, after ``warmup`` periods."""
    flight = robust_step.PairedFlight(n, m)
    flight.fly(warmup)
    return flight.mission, flight.filter_calls(steps)


def twin(mission, cls):
    """A fresh robust filter of the mission, of class ``cls`` (this checkout's or the base's)."""
    fresh = assemble.robust_filter(mission)
    out = cls.__new__(cls)
    out.__dict__.update(copy.deepcopy(fresh.__dict__))
    return out


def replay(mission, calls, base_cls, rounds: int):
    ours_s, base_s, diff, statuses = [], [], 0.0, set()
    for r in range(rounds):
        ours, base = twin(mission, assemble.RobustBarrierFilter), twin(mission, base_cls)
        for k, (args, kwargs) in enumerate(calls):
            order = [(ours, ours_s), (base, base_s)] if (k + r) % 2 else [(base, base_s), (ours, ours_s)]
            results = {}
            for f, sink in order:
                start = time.perf_counter()
                results[id(f)] = f.filter(*copy.deepcopy(args), **copy.deepcopy(kwargs))
                sink.append(time.perf_counter() - start)
            a, b = results[id(ours)], results[id(base)]
            statuses.add((a.status, b.status))
            diff = max(diff, float(np.max(np.abs(a.input - b.input))))
    return ours_s, base_s, diff, statuses


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("rev")
    p.add_argument("--vehicles", type=int, default=100)
    p.add_argument("--obstacles", type=int, default=20)
    p.add_argument("--steps", type=int, default=40)
    p.add_argument("--rounds", type=int, default=3)
    args = p.parse_args(argv)
    base = base_module(args.rev)
    mission, calls = record(args.vehicles, args.obstacles, args.steps)
    ours_s, base_s, diff, statuses = replay(mission, calls, base.RobustBarrierFilter, args.rounds)
    med, med_base = statistics.median(ours_s), statistics.median(base_s)
    print(f"N = {args.vehicles}, M = {args.obstacles}, {len(calls)} calls x {args.rounds} rounds: "
          f"this checkout {med * 1e3:.2f} ms (p10..p90 {np.percentile(ours_s, 10) * 1e3:.2f}.."
          f"{np.percentile(ours_s, 90) * 1e3:.2f}), {args.rev} {med_base * 1e3:.2f} ms "
          f"({np.percentile(base_s, 10) * 1e3:.2f}..{np.percentile(base_s, 90) * 1e3:.2f}); "
          f"base / this {med_base / med:.3f}; largest |u - u_base| {diff:.2e} g; statuses {sorted(statuses)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
