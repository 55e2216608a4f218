"""The real-time baseline: an empty loop at the control rate, in a process of its own, beside the flight.

It does nothing but sleep to each period's deadline and note how late it
woke.  Run during a real-time flight, it measures what the machine itself
allows any loop at that rate at that moment: a wake that comes a period
late is a tick that no ground station, however fast, sends on time.
:func:`gcs.bench.realtime.measure` reports it beside the flight's figures.

    python -m gcs.bench.empty_loop DURATION_S PERIOD_S    # prints JSON
"""

from __future__ import annotations

import json
import sys
import time

import numpy as np

MAX_WAKES = 1_000_000


def run(duration_s: float, period_s: float) -> dict:
    """Sleep to ``period_s`` deadlines for ``duration_s``; how late each wake came, ms, and the share on time.

    On time: woken less than one period late (its next deadline not yet due), as a ground station's tick
    must answer sample k before sample k + 1; ``within_5ms``: woken less than 5 ms late; ``cpu_s``: this
    process's CPU seconds, imports included.
    """
    start = time.monotonic()
    late = []
    for k in range(1, min(MAX_WAKES, int(duration_s / period_s)) + 1):
        deadline = start + k * period_s
        for _ in range(1000):  # time.sleep may return early on a signal
            left = deadline - time.monotonic()
            if left <= 0:
                break
            time.sleep(left)
        late.append(time.monotonic() - deadline)
    ms = np.array(late) * 1e3 if late else np.zeros(1)
    p50, p99, top = (float(x) for x in np.percentile(ms, [50, 99, 100]))
    return {"wakes": len(late), "late_ms": {"p50": p50, "p99": p99, "max": top},
            "on_time_fraction": float(np.mean(ms < period_s * 1e3)), "within_5ms_fraction": float(np.mean(ms < 5.0)),
            "cpu_s": time.process_time()}


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) != 2:
        print("usage: python -m gcs.bench.empty_loop DURATION_S PERIOD_S", file=sys.stderr)
        return 2
    try:
        duration, period = float(argv[0]), float(argv[1])
    except ValueError:
        print(f"gcs.bench.empty_loop: DURATION_S and PERIOD_S are seconds, not {argv[0]!r} {argv[1]!r}",
              file=sys.stderr)
        return 2
    if not (duration > 0 and period > 0):
        print("gcs.bench.empty_loop: DURATION_S and PERIOD_S must be positive", file=sys.stderr)
        return 2
    print(json.dumps(run(duration, period)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
