"""Profile the robust barrier filter on a closed-loop flight of the bench fleet: where its step goes.

Flies :class:`gcs.bench.robust_step.PairedFlight` (the robust controller
flying the plant, the cbf controller beside it) for a warm-up, then profiles
``--steps`` control periods with cProfile and prints the functions under
``RobustBarrierFilter.filter`` by cumulative time, per call of the filter.

    python benchmarks/robust_profile.py --vehicles 100 --obstacles 20 [--steps 40] [--top 25]
"""

from __future__ import annotations

import argparse
import cProfile
import io
import pstats

from gcs.bench import robust_step


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--vehicles", type=int, default=100)
    p.add_argument("--obstacles", type=int, default=20)
    p.add_argument("--steps", type=int, default=40)
    p.add_argument("--warmup", type=int, default=robust_step.WARMUP_STEPS)
    p.add_argument("--top", type=int, default=25)
    args = p.parse_args(argv)
    flight = robust_step.PairedFlight(args.vehicles, args.obstacles)
    flight.fly(args.warmup)
    flight.clear()
    profile = cProfile.Profile()
    guard = flight.robust.guard
    inner = guard.filter

    def profiled(*a, **k):
        profile.enable()
        try:
            return inner(*a, **k)
        finally:
            profile.disable()
    guard.filter = profiled
    flight.fly(args.steps)
    out = io.StringIO()
    stats = pstats.Stats(profile, stream=out)
    stats.sort_stats("cumulative").print_stats(args.top)
    calls = len(flight.robust_filter.seconds)
    total = sum(flight.robust_filter.seconds)
    print(f"N = {args.vehicles}, M = {args.obstacles}: {calls} filter calls, {total / calls * 1e3:.2f} ms per call "
          f"(profiled), barrier rows median {sorted(flight.rows)[len(flight.rows) // 2]}, "
          f"OSQP set-ups {flight.solves.setups}, updates {flight.solves.updates}, "
          f"relaxed {flight.solves.relaxed}, status {dict(flight.status)}")
    print(out.getvalue())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
