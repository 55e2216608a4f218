"""Time this checkout's ground station against an earlier commit's, in one process, turn by turn.

On a noisy machine two processes a minute apart can differ by 30% with the
same code; two versions interleaved in one process see the same machine.
The commit's ``gcs`` package is extracted with ``git archive`` into a
temporary folder as ``gcs_base`` (its imports within ``gcs`` are relative),
and both versions share this checkout's ``mission``, ``plant_sim`` and
``mavwire``.

- ``control``: :class:`gcs.bench.control_step.OurStep` of each version on
  the same fleet, ``--chunk`` steps of one, then of the other, until each
  has taken ``--repeats``; the medians and their ratio.
- ``lockstep``: the paper mission over the in-memory MAVLink path and
  without the wire, each version in turn, ``--repeats`` flights each.

    python benchmarks/ab.py REV [--part control|lockstep] [--vehicles 4 100 1000] [--repeats 1200]
"""

from __future__ import annotations

import argparse
import importlib
import io
import statistics
import subprocess
import sys
import tarfile
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def import_base(rev: str, folder: Path):
    """The ``gcs`` package of commit ``rev``, importable as ``gcs_base``; SystemExit with git's words if not."""
    run = subprocess.run(["git", "-C", str(ROOT), "archive", rev, "gcs"], capture_output=True)
    if run.returncode != 0:
        raise SystemExit(f"benchmarks/ab.py: git archive {rev}: {run.stderr.decode(errors='replace').strip()}")
    with tarfile.open(fileobj=io.BytesIO(run.stdout)) as tar:
        tar.extractall(folder, filter="data")
    (folder / "gcs").rename(folder / "gcs_base")
    sys.path.insert(0, str(folder))
    return importlib.import_module("gcs_base")


def control(vehicles: list[int], obstacles: int, repeats: int, chunk: int) -> None:
    from gcs.bench import control_step as ours
    from gcs.bench.fleet import fleet_mission
    base = importlib.import_module("gcs_base.bench.control_step")
    for n in vehicles:
        mission = fleet_mission(n, obstacles)
        a, b = ours.OurStep(mission), base.OurStep(mission)
        ta, tb = [], []
        for _ in range(max(1, repeats // chunk)):
            ta += [a.time_once() for _ in range(chunk)]
            tb += [b.time_once() for _ in range(chunk)]
        ma, mb = statistics.median(ta), statistics.median(tb)
        print(f"control step N={n} M={obstacles}: this checkout {ma * 1e3:.3f} ms, base {mb * 1e3:.3f} ms "
              f"(medians of {len(ta)} each); this / base {ma / mb:.3f}", flush=True)


def _base_embedded():
    """The base commit's embedded emulator: ``gcs.flight.embedded``, or ``gcs.embedded`` in commits before
    the flight's modules had their own package."""
    try:
        return importlib.import_module("gcs_base.flight.embedded")
    except ModuleNotFoundError as e:
        if e.name not in ("gcs_base.flight", "gcs_base.flight.embedded"):
            raise
        return importlib.import_module("gcs_base.embedded")


def lockstep(repeats: int) -> None:
    from gcs.bench import lockstep as ours_bench
    from gcs.flight import embedded as ours
    from mission import load_mission
    base, base_bench = _base_embedded(), importlib.import_module("gcs_base.bench.lockstep")
    mission = load_mission(ours_bench.PAPER)
    times: dict[str, list[float]] = {k: [] for k in ("this wire", "base wire", "this direct", "base direct")}
    for _ in range(repeats):
        times["this wire"].append(ours_bench._flight_seconds(mission, ours.lockstep_transport(mission)))
        times["base wire"].append(base_bench._flight_seconds(mission, base.lockstep_transport(mission)))
        times["this direct"].append(ours_bench._flight_seconds(mission, ours.DirectTransport(mission)))
        times["base direct"].append(base_bench._flight_seconds(mission, base.DirectTransport(mission)))
    med = {k: statistics.median(v) for k, v in times.items()}
    for k, v in times.items():
        print(f"paper mission, {k}: median {med[k]:.3f} s of {' '.join(f'{x:.2f}' for x in v)}")
    print(f"this / base: over MAVLink {med['this wire'] / med['base wire']:.3f}, "
          f"without the wire {med['this direct'] / med['base direct']:.3f}")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("rev", help="the commit to compare against (anything git archive takes)")
    p.add_argument("--part", choices=("control", "lockstep"), default="control")
    p.add_argument("--vehicles", type=int, nargs="+", default=[4, 100, 1000])
    p.add_argument("--obstacles", type=int, default=20)
    p.add_argument("--repeats", type=int, default=None, help="control: steps each (1200); lockstep: flights (4)")
    p.add_argument("--chunk", type=int, default=20, help="control: steps of one version before the other's")
    args = p.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="gcs-ab-") as tmp:
        import_base(args.rev, Path(tmp))
        if args.part == "control":
            control(args.vehicles, args.obstacles, args.repeats or 1200, max(1, args.chunk))
        else:
            lockstep(args.repeats or 4)
    return 0


if __name__ == "__main__":
    sys.exit(main())
