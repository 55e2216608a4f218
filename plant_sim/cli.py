"""The ``plant-sim`` command line.

This release validates a mission from the emulator's side and describes the
vehicles it would emulate: their MAVLink system ids, UDP ports, masses,
limits and initial states.  The real-time MAVLink endpoint arrives with the
MAVLink work (issue 3); until then the emulator is flown through ``gcs``.
"""

from __future__ import annotations

import argparse
import math
import sys

from mission import MissionError, load_mission


def describe(path: str, base_port: int) -> str:
    m = load_mission(path)
    lines = [f"{path}: {len(m.vehicles)} vehicles, {len(m.obstacles)} obstacles, home "
             f"{m.home.latitude_deg:.6f}, {m.home.longitude_deg:.6f}, {m.home.altitude_m:g} m"]
    for i, v in enumerate(m.vehicles):
        lim = m.limits(v)
        if lim is None:
            limits = "no input limits (idealised model)"
        else:
            parts = []
            if lim.thrust_max_n is not None:
                parts.append(f"T <= {lim.thrust_max_n:g} N" + (" (reverse)" if lim.reverse_thrust else ""))
            if lim.bank_max_deg is not None:
                parts.append(f"|bank| <= {lim.bank_max_deg:g} deg")
            lo = "-inf" if lim.load_factor_min is None else f"{lim.load_factor_min:g}"
            hi = "inf" if lim.load_factor_max is None else f"{lim.load_factor_max:g}"
            parts.append(f"n in [{lo}, {hi}]")
            if lim.stall_speed_mps:
                parts.append(f"stall {lim.stall_speed_mps:g} m/s")
            limits = ", ".join(parts)
        speed = math.hypot(*v.velocity_mps)
        lines.append(f"  sysid {v.id:3d}  {v.label:<8} udp 127.0.0.1:{base_port + i}  mass {m.mass(v):g} kg  "
                     f"start {v.position_m} m at {speed:g} m/s  {limits}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="plant-sim", description="PX4-flavoured fixed-wing emulator: describe the "
                                "vehicles a mission defines.")
    p.add_argument("mission", metavar="MISSION")
    p.add_argument("--base-port", type=int, default=14540, help="UDP port of vehicle 1 (vehicle i uses base + i)")
    args = p.parse_args(argv)
    if not 1 <= args.base_port <= 65535 - 255:
        print(f"plant-sim: --base-port {args.base_port} is outside 1..{65535 - 255}", file=sys.stderr)
        return 2
    try:
        print(describe(args.mission, args.base_port))
    except MissionError as exc:
        for problem in exc.problems:
            print(problem, file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
