"""The ``plant-sim`` command line: a mission's vehicles as PX4-flavoured MAVLink endpoints over UDP, in real time.

::

    plant-sim MISSION [--plant point-mass|jsbsim] [--base-port 14540] [--gcs-url udpout:HOST:PORT]
              [--rate NAME=HZ ...] [--duration S] [--signing-key-file PATH] [-v]

Vehicle i (MAVLink system id = its mission id) sends to UDP
127.0.0.1:(base_port + i) like PX4 SITL instance i, and answers whoever
talks to it.  ``--plant jsbsim`` flies them as JSBSim Aerosondes (6-DOF, PX4's
attitude loop; :mod:`plant_sim.jsbsim.plant`) instead of the point mass; a
mission that cannot fly on it prints why, naming the file and key (exit 1).
At start-up the vehicles are described on stderr.  SIGINT and
SIGTERM stop it cleanly (exit 0).  A broken mission prints its problems one
per line (exit 1), and so does an unusable signing key file (one line naming
the file, never the key); a bad port, URL or rate prints one line (exit 2).
With a key the vehicles sign what they send and reject every packet that is
unsigned, signed with another key or replayed; what they rejected is listed
when plant-sim stops.
"""

from __future__ import annotations

import argparse
import logging
import math
import signal
import sys
import threading

import threadpoolctl

from mission import Mission, MissionError, Problem, load_mission, locate
from mission.signing import SigningKeyError, load_signing_key

from .emulator import Emulator
from .scenario import PLANTS
from .telemetry import DEFAULT_RATES_HZ
from .udp import UdpVehicles, resolve_udpout

log = logging.getLogger("plant_sim")


class UsageError(Exception):
    """A bad command-line value; exit status 2."""


def describe(path: str, m: Mission, base_port: int, plant: str = "point-mass") -> str:
    """The vehicles a mission defines: system ids, UDP ports, masses, limits and initial states."""
    lines = [f"{path}: {len(m.vehicles)} vehicles, {len(m.obstacles)} obstacles, home "
             f"{m.home.latitude_deg:.6f}, {m.home.longitude_deg:.6f}, {m.home.altitude_m:g} m"
             + (", plant jsbsim (JSBSim Aerosondes, PX4's attitude loop)" if plant == "jsbsim" else "")]
    for i, v in enumerate(m.vehicles):
        speed = math.hypot(*v.velocity_mps)
        lines.append(f"  sysid {v.id:3d}  {v.label:<8} udp 127.0.0.1:{base_port + i}  mass {m.mass(v):g} kg  "
                     f"start {v.position_m} m at {speed:g} m/s  {_limits(m, v)}")
    noise = m.run.telemetry_noise
    if any(noise.velocity_mps) or any(noise.position_m):
        lines.append(f"  telemetry noise (uniform, per ENU axis, seed {m.run.seed}): velocity +-{noise.velocity_mps} m/s, "
                     f"position +-{noise.position_m} m")
    return "\n".join(lines)


def _limits(m: Mission, v) -> str:
    lim = m.limits(v)
    if lim is None:
        return "no input limits (idealised model)"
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
    return ", ".join(parts)


def parse_rates(items: list[str]) -> dict[str, float]:
    """``["NAME=HZ", ...]`` -> {NAME: HZ}; UsageError naming the bad item."""
    rates = {}
    for item in items:
        name, sep, value = item.partition("=")
        name = name.strip().upper()
        if not sep or name not in DEFAULT_RATES_HZ:
            raise UsageError(f"--rate {item!r}: expected NAME=HZ with NAME one of {', '.join(DEFAULT_RATES_HZ)}")
        try:
            hz = float(value)
        except ValueError:
            hz = float("nan")
        if not math.isfinite(hz) or hz < 0:
            raise UsageError(f"--rate {item!r}: the rate must be a number >= 0 (Hz; 0 disables the stream)")
        rates[name] = hz
    return rates


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="plant-sim", description="PX4-flavoured fixed-wing emulator: serve a "
                                "mission's vehicles over MAVLink/UDP in real time, like PX4 SITL.")
    p.add_argument("mission", metavar="MISSION", help="mission YAML file: its vehicles are served")
    p.add_argument("--plant", choices=PLANTS, default="point-mass",
                   help="the dynamics: point-mass (default; the mission's point mass, or its aircraft block under "
                        "PX4's attitude lag for the px4 profile) or jsbsim (6-DOF JSBSim Aerosondes under PX4's "
                        "attitude loop; px4-profile missions whose aircraft describes the Aerosonde)")
    p.add_argument("--base-port", type=int, default=14540,
                   help="vehicle i sends to UDP 127.0.0.1:(base + i) until someone talks to it (default 14540)")
    p.add_argument("--gcs-url", metavar="udpout:HOST:PORT",
                   help="a second link per vehicle, e.g. udpout:127.0.0.1:14550 for QGroundControl")
    p.add_argument("--rate", action="append", default=[], metavar="NAME=HZ",
                   help=f"telemetry rate of a stream (repeatable); streams: {', '.join(DEFAULT_RATES_HZ)}")
    p.add_argument("--duration", type=float, metavar="S", help="stop after S seconds of real time")
    p.add_argument("--signing-key-file", metavar="PATH",
                   help="MAVLink 2 signing: a 32-byte key (raw, or 64 hex characters); the vehicles then sign "
                        "everything and accept only packets signed with it")
    p.add_argument("-v", "--verbose", action="store_true", help="log debug detail")
    return p


def _check(args) -> dict[str, float]:
    """The telemetry rates; UsageError for any bad value."""
    if not 1 <= args.base_port <= 65535 - 255:
        raise UsageError(f"--base-port {args.base_port} is outside 1..{65535 - 255}")
    if args.gcs_url is not None:
        try:
            resolve_udpout(args.gcs_url)
        except ValueError as exc:
            raise UsageError(f"--gcs-url {exc}") from None
    if args.duration is not None and not (math.isfinite(args.duration) and args.duration >= 0):
        raise UsageError(f"--duration {args.duration} must be a number of seconds >= 0")
    return parse_rates(args.rate)


def _check_system_ids(path: str, mission: Mission) -> None:
    """MissionError, in the loader's ``FILE:LINE: key: what`` shape, for ids that cannot be MAVLink system ids."""
    problems = [Problem(path, key, f"{v.id} is not a MAVLink system id (1..255), and plant-sim serves each "
                                   "vehicle over MAVLink", locate(path, key))
                for key, v in ((f"vehicles[{k}].id", v) for k, v in enumerate(mission.vehicles)) if v.id > 255]
    if problems:
        raise MissionError(problems)


def _log_to_stderr(verbose: bool) -> logging.Handler:
    handler = logging.StreamHandler(sys.stderr)  # the stderr of this call, so in-process runs capture it
    handler.setFormatter(logging.Formatter("%(message)s"))
    log.addHandler(handler)
    log.setLevel(logging.DEBUG if verbose else logging.INFO)
    log.propagate = False
    return handler


def _on_signals(callback) -> dict:
    """Call ``callback`` on SIGINT and SIGTERM; the previous handlers (none off the main thread)."""
    if threading.current_thread() is not threading.main_thread():
        return {}
    return {sig: signal.signal(sig, lambda *_: callback()) for sig in (signal.SIGINT, signal.SIGTERM)}


def serve(path: str, mission: Mission, args, rates: dict[str, float], signing_key: bytes | None = None) -> int:
    """Run the vehicles until a signal or the duration; the exit status."""
    try:
        emulator = Emulator(mission, rates, signing_key, plant=getattr(args, "plant", "point-mass"))
    except ValueError as exc:
        print(f"{path}: {exc}", file=sys.stderr)
        return 1
    stop = threading.Event()
    previous = _on_signals(stop.set)
    threadpoolctl.threadpool_limits(1, user_api="blas")  # small arrays: spinning BLAS threads only steal the CPU
    try:
        with UdpVehicles(emulator, args.base_port, args.gcs_url) as server:
            log.info(describe(path, mission, args.base_port, getattr(args, "plant", "point-mass")))
            for i, sysid in enumerate(emulator.sysids):
                log.debug("sysid %d sends from udp 127.0.0.1:%s", sysid, server.ports(i))
            ran = server.serve(stop, args.duration)
    except OSError as exc:
        print(f"plant-sim: cannot open the vehicles' UDP sockets on 127.0.0.1: {exc}", file=sys.stderr)
        return 2
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    log.info("plant-sim: stopped after %.1f s (%s)", ran, "signal" if stop.is_set() else "duration")
    for sysid, vehicle in zip(emulator.sysids, emulator.vehicles):
        if vehicle.rejected:
            log.info("plant-sim: sysid %d rejected %s", sysid,
                     ", ".join(f"{n} {reason}" for reason, n in sorted(vehicle.rejected.items())))
    return 0


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    handler = _log_to_stderr(args.verbose)
    try:
        rates = _check(args)
        mission = load_mission(args.mission)
        _check_system_ids(args.mission, mission)
        if args.plant == "jsbsim":
            from .jsbsim.plant import mission_problems  # JSBSim loads only when it flies
            problems = mission_problems(mission, args.mission)
            if problems:
                raise MissionError(problems)
        key = load_signing_key(args.signing_key_file) if args.signing_key_file is not None else None
        return serve(args.mission, mission, args, rates, key)
    except SigningKeyError as exc:
        print(f"plant-sim: {exc}", file=sys.stderr)
        return 1
    except UsageError as exc:
        print(f"plant-sim: {exc}", file=sys.stderr)
        return 2
    except MissionError as exc:
        for problem in exc.problems:
            print(problem, file=sys.stderr)
        return 1
    finally:
        log.removeHandler(handler)


if __name__ == "__main__":
    sys.exit(main())
