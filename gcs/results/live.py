"""The live telemetry table: a flight's rows on disk while it flies, readable after a crash.

During a flight each run writes ``<run>.telemetry.csv`` into the visible
in-flight folder beside the destination (``runs/paper.inflight/``), next to
its ``<run>.tlog``.  It has the columns and the row text of the final
``telemetry.csv``.  The runner hands every control tick to a
:class:`LiveTable` (``runner.fly(..., sink=table)``); the table keeps only a
clock check in the loop and, once per flush interval of wall time
(:class:`gcs.results.output.FlushPolicy`), formats the ticks since the last flush
and appends them in one write.  A killed run leaves a CSV whose every
complete line parses and which lacks at most the last interval.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from ..flight.runner import Record
from . import report
from .output import FlushPolicy

SUFFIX = ".telemetry.csv"
"""A run's live table is ``<run>.telemetry.csv`` in the in-flight folder."""


class LiveTable:
    """The live telemetry table of one run, appended as the flight goes.

    Parameters
    ----------
    path : Path
        The CSV to create (replaced if it exists).
    run : str
        The run's name, the first column of every row.
    flush_policy : FlushPolicy, optional
        When to write; every :data:`gcs.results.output.FLUSH_INTERVAL_S` of wall time by default.
    """

    def __init__(self, path: Path, run: str, flush_policy: FlushPolicy | None = None):
        self.path = Path(path)
        self.run = run
        self._due = (flush_policy or FlushPolicy()).due
        self.written = 0
        """Ticks on disk."""
        self._ticks, self._flown = 0, None
        self._fh = open(self.path, "wb")
        self._write(report.telemetry_header())

    def __call__(self, ticks: int, flown: Callable[[int], Record]) -> None:
        """The runner's per-tick call: ``ticks`` recorded so far, ``flown(start)`` the Record of ticks start.."""
        self._ticks, self._flown = ticks, flown
        if self._due():
            self.flush()

    def flush(self) -> None:
        """Append the ticks not yet on disk."""
        if self._flown is None or self._ticks <= self.written or self._fh.closed:
            return
        text = report.telemetry_rows(self.run, self._flown(self.written))
        self.written = self._ticks
        self._write(text)

    def _write(self, text: str) -> None:
        """Append ``text`` and hand it to the operating system (where it survives the process)."""
        self._fh.write(text.encode())
        self._fh.flush()

    def close(self) -> None:
        """Write what is left, then close (the end of the flight)."""
        if self._fh.closed:
            return
        try:
            self.flush()
        finally:
            self._fh.close()


def holds_flight(folder: Path) -> bool:
    """Whether an in-flight folder holds any flown tick (a live table with a row)."""
    header = len(report.telemetry_header().encode())
    return any(p.stat().st_size > header for p in Path(folder).glob(f"*{SUFFIX}"))
