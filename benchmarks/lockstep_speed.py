"""Real-time factor of the lockstep paper mission for the cbf and apf configurations, with and without the wire.

    python benchmarks/lockstep_speed.py [--repeats 5]

Each figure is the median over the repeats.  Every flight goes over MAVLink;
the baseline, interleaved with it in this process, drives the same plant
directly (gcs.flight.embedded.DirectTransport; gcs.bench.lockstep), so the
difference is what the wire costs.  `gcs bench --only lockstep` measures the
default configuration; `gcs bench --only compare` times `gcs compare`.
"""

from __future__ import annotations

import argparse
import platform
import sys
from pathlib import Path

from gcs.bench.lockstep import realtime_factor
from gcs.flight import assemble
from mission import load_mission

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "mission" / "paper.yaml"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeats", type=int, default=5)
    args = p.parse_args(argv)
    mission = load_mission(PAPER)
    print(f"# {platform.machine()}, Python {platform.python_version()}; paper mission {mission.run.duration_s} s "
          f"at {mission.run.control_rate_hz:g} Hz")
    for cfg in (assemble.Configuration("cbf", "ido"), assemble.Configuration("apf", "ido")):
        r = realtime_factor(mission, args.repeats, cfg)
        print(f"{cfg.name}: {r['mavlink_median_s']:.3f} s wall, real-time factor {r['mavlink_realtime_factor']:.1f}x; "
              f"without the wire {r['direct_median_s']:.3f} s ({r['direct_realtime_factor']:.1f}x)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
