"""Writing results so that nothing is ever half-written, and nothing flown is lost.

Every file is written to a temporary name and renamed into place.  A whole
output folder is built beside its destination and renamed over it at the
end, so an interrupted or failed run leaves no partial folder behind.

During a flight the live logs (the tlog and the live telemetry table) go to
a visible in-flight folder beside the destination, and are pushed out of the
process's buffers at least every :data:`FLUSH_INTERVAL_S` of wall time
(:class:`FlushPolicy`): the operating system keeps what a process has
written when the process is killed, so a SIGKILL loses at most that much.
"""

from __future__ import annotations

import json
import multiprocessing
import os
import shutil
import tempfile
import time
from collections.abc import Callable
from contextlib import contextmanager
from pathlib import Path

WORKERS = min(2, os.cpu_count() or 1)
"""Processes a series of flights or of figures uses at once: 2, the cores of the machine the targets are set on."""


def can_fork() -> bool:
    """Whether worker processes can be forked here (they inherit the work instead of having it pickled)."""
    return "fork" in multiprocessing.get_all_start_methods()

FLUSH_INTERVAL_S = 0.5
"""Live logs leave the process's buffers at least this often, s of wall time."""
INFLIGHT_SUFFIX = ".inflight"
"""``runs/paper`` flies with its live logs in ``runs/paper.inflight`` (``-2``, ``-3``... if that is taken)."""
MAX_INFLIGHT_FOLDERS = 1000


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def write_atomic(path: Path, text: str | bytes) -> None:
    """Write ``text`` to ``path`` through a temporary file in the same folder and a rename."""
    path = Path(path)
    mode = "wb" if isinstance(text, bytes) else "w"
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, mode, **({} if mode == "wb" else {"encoding": "utf-8", "newline": "\n"})) as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; results are ordinary files
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_json(path: Path, data) -> None:
    write_atomic(path, json.dumps(data, indent=2, allow_nan=False) + "\n")


class OutputError(OSError):
    """The output folder cannot be created or replaced."""


class FlushPolicy:
    """Says when buffered data is due to be written out: once ``interval_s`` of wall time has passed.

    A lockstep flight runs many times faster than real time, so the policy
    goes by the wall clock, never by mission time.  A call costs a clock read
    (about 0.15 us), cheap enough for every packet.

    Parameters
    ----------
    interval_s : float
        Wall time between flushes, s.
    clock : callable, optional
        Seconds, monotonic; ``time.monotonic`` by default (tests inject their own).
    """

    def __init__(self, interval_s: float = FLUSH_INTERVAL_S, clock: Callable[[], float] = time.monotonic):
        if not interval_s > 0:
            raise ValueError(f"flush interval must be positive, got {interval_s!r} s")
        self.interval_s = interval_s
        self._clock = clock
        self._last = clock()

    def due(self) -> bool:
        """True at most once per interval; the interval restarts then."""
        now = self._clock()
        if now - self._last < self.interval_s:
            return False
        self._last = now
        return True


def inflight_directory(final: Path) -> Path:
    """Create and return the visible folder beside ``final`` that holds a flight's live logs.

    It is never one a previous run left behind (that one holds what a killed
    run flew): ``NAME.inflight``, else ``NAME.inflight-2``, ``-3``, ...
    """
    final = Path(final).resolve()
    try:
        final.parent.mkdir(parents=True, exist_ok=True)
        for k in range(1, MAX_INFLIGHT_FOLDERS + 1):
            path = final.with_name(final.name + INFLIGHT_SUFFIX + (f"-{k}" if k > 1 else ""))
            try:
                path.mkdir()
                return path
            except FileExistsError:
                continue
    except OSError as exc:
        raise OutputError(f"cannot write beside {final}: {exc.strerror}") from None
    raise OutputError(f"cannot write beside {final}: {MAX_INFLIGHT_FOLDERS} in-flight folders "
                      f"{final.name}{INFLIGHT_SUFFIX}* already exist; remove the old ones")


def destination_problem(final: Path) -> str | None:
    """Why ``final`` cannot become a results folder, or None: it is a file, the nearest folder on its way
    is a file, or that folder is not writable."""
    final = Path(final)
    if final.exists() and not final.is_dir():
        return "exists and is not a folder"
    base = next(p for p in final.absolute().parents if p.exists())
    if not base.is_dir():
        return f"{base} is a file, not a folder"
    if not os.access(base, os.W_OK):
        return f"the folder {base} is not writable"
    return None


@contextmanager
def staged_directory(final: Path):
    """Yield a fresh staging folder; on success it replaces ``final``, on failure it is removed."""
    final = Path(final).resolve()
    problem = destination_problem(final)
    if problem is not None:
        raise OutputError(f"{final}: {problem}")
    try:
        final.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"cannot create the output folder {final.parent}: {exc.strerror}") from None
    stage = Path(tempfile.mkdtemp(prefix=f".{final.name}.", suffix=".partial", dir=final.parent))
    os.chmod(stage, 0o777 & ~_umask())
    try:
        yield stage
    except BaseException:
        shutil.rmtree(stage, ignore_errors=True)
        raise
    old = None
    if final.exists():
        old = final.with_name(f".{final.name}.old-{os.getpid()}")
        os.replace(final, old)
    os.replace(stage, final)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)
