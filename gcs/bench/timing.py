"""What the benchmarks share: a method's calls timed on one instance, and a measurement over the (N, M) grid."""

from __future__ import annotations

import time
from collections.abc import Callable


def time_calls(owner, method: str, record: Callable[[float], None]) -> None:
    """Wrap ``owner.method`` so that each call passes its wall seconds to ``record``, even when it raises.

    The wrapper is set on the instance: the class and its other instances are untouched.
    """
    inner = getattr(owner, method)

    def timed(*args, **kwargs):
        start = time.perf_counter()
        try:
            return inner(*args, **kwargs)
        finally:
            record(time.perf_counter() - start)
    setattr(owner, method, timed)


def over_grid(measure: Callable[[int, int, int], dict], label: str, vehicles, obstacles, repeats: int,
              progress: Callable[[str], None] | None = None) -> list[dict]:
    """``measure(n, m, repeats)`` for every obstacle count m and, within it, every fleet size n, in that order;
    ``progress`` is told ``"{label} N={n} M={m}"`` before each."""
    out = []
    for m in obstacles:
        for n in vehicles:
            if progress is not None:
                progress(f"{label} N={n} M={m}")
            out.append(measure(n, m, repeats))
    return out
