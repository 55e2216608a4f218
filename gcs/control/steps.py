"""Matrices of a step length, computed once per length: the observers' and the tracker's discretisations."""

from __future__ import annotations

from collections.abc import Callable, Iterator

import numpy as np

STEP_CACHE_SIZE = 4_096
"""Step lengths whose matrices a :class:`StepCache` keeps."""


class StepCache:
    """``compute(dt)`` once per step length to the nanosecond, for at most ``size`` lengths at a time.

    The matrices are those of the first ``dt`` seen of a length.  A real
    link's per-vehicle periods differ by microseconds from step to step, so
    the cache is emptied when full rather than left to grow all flight.
    """

    def __init__(self, compute: Callable[[float], tuple], size: int = STEP_CACHE_SIZE):
        self.compute, self.size = compute, size
        self._by_ns: dict[int, tuple] = {}

    def __call__(self, dt: float) -> tuple:
        key = round(dt * 1e9)
        hit = self._by_ns.get(key)
        if hit is None:
            if len(self._by_ns) >= self.size:
                self._by_ns.clear()
            hit = self._by_ns[key] = self.compute(dt)
        return hit

    def groups(self, dt) -> Iterator[tuple[np.ndarray, tuple]]:
        """Per-vehicle step lengths grouped by length, with the matrices of each length.

        Lengths equal to the nanosecond form one group; the matrices are those of
        the first ``dt`` of the group: for the IDO those of docs/ido.md (I3) (and
        of its comparison system for the reach of d), for the ESO docs/scheme.md
        (S4), for the tracker docs/link-faults.md (F5).

        Parameters
        ----------
        dt : array_like, shape (M,)
            Step length of each vehicle, s.

        Yields
        ------
        selection : ndarray of bool, shape (M,)
            The vehicles of one length.
        matrices : tuple
            ``compute(dt)`` for that length.
        """
        dt = np.asarray(dt, dtype=float)
        keys = np.round(dt * 1e9).astype(np.int64)
        for key in np.unique(keys).tolist():
            sel = keys == key
            yield sel, self(float(dt[sel][0]))
