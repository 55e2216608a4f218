"""What a compiled plant would buy: the emulator's RK4 step as a numba kernel, against the numpy one.

    pip install numba   # not a dependency of formation-gcs: this script is how we decided it need not be
    python benchmarks/compiled_plant.py [--repeats 5]

The performance target is the lockstep paper mission at 30x real time over MAVLink;
the plant (``FixedWingFleet.advance``) is about a sixth of a lockstep tick.
This script compiles the same integration -- every vehicle, RK4 with the
mission's substep, the held command, the direction fallback below v_floor,
drag, the exosystem -- with numba, checks that it gives the numpy
version's states (to 1e-9 after 30 s of flight), and then measures, in this
process, turn by turn:

- one control period of the plant, numpy against compiled, at N = 4 (the
  paper mission) and N = 1000;
- the lockstep paper flight over MAVLink, with the numpy plant against the
  compiled plant (the class's ``advance`` swapped for the flights that use it);
- what numba costs a process: its import, and the kernel's first call with
  and without numba's on-disk cache.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

try:
    import numba
except ImportError:
    raise SystemExit("benchmarks/compiled_plant.py: needs numba (pip install numba); formation-gcs does not "
                     "depend on it") from None

from gcs.bench.fleet import PAPER, fleet_mission
from gcs.bench.lockstep import _flight_seconds
from gcs.flight.embedded import lockstep_transport
from mission import load_mission
from plant_sim.dynamics import FixedWingFleet
from plant_sim.scenario import fleet_from_mission


@numba.njit(cache=True)
def _derivative(v, delta, linear, gux, guy, guz, g, v_floor, cmd, drag, wb, out):
    """``FixedWingFleet._derivative`` written out per vehicle; ``out`` is (N, 3 + p), ``cmd`` (N, 4) cosines."""
    n, p = delta.shape
    for i in range(n):
        vx, vy, vz = v[i, 0], v[i, 1], v[i, 2]
        vh = np.sqrt(vx * vx + vy * vy)
        speed = np.sqrt(vh * vh + vz * vz)
        if speed >= v_floor:
            cc, sc = (vx / vh, vy / vh) if vh > 1e-12 else (1.0, 0.0)
            cg, sg = vh / speed, vz / speed
        else:
            cc, sc, cg, sg = cmd[i, 0], cmd[i, 1], cmd[i, 2], cmd[i, 3]
        for j in range(3 + p):  # [v | delta] @ linear: [C delta | A delta]
            acc = 0.0
            for k in range(p):
                acc += delta[i, k] * linear[3 + k, j]
            out[i, j] = acc
        out[i, 0] += gux[i] * cg * cc - guy[i] * sc - guz[i] * sg * cc - drag[i] * speed * vx
        out[i, 1] += gux[i] * cg * sc + guy[i] * cc - guz[i] * sg * sc - drag[i] * speed * vy
        out[i, 2] += gux[i] * sg + guz[i] * cg - g - drag[i] * speed * vz
        for k in range(p):
            out[i, 3 + k] += wb[i, k]


@numba.njit(cache=True)
def _rk4_steps(position, velocity, delta, linear, gux, guy, guz, g, v_floor, cmd, drag, wb, h):
    """``steps`` RK4 steps in place; ``wb`` is (steps, 3, N, p): B w at t, t + h/2 and t + h of each step."""
    n, p = delta.shape
    k1, k2, k3, k4 = np.empty((n, 3 + p)), np.empty((n, 3 + p)), np.empty((n, 3 + p)), np.empty((n, 3 + p))
    v2, v3, v4 = np.empty((n, 3)), np.empty((n, 3)), np.empty((n, 3))
    d2, d3, d4 = np.empty((n, p)), np.empty((n, p)), np.empty((n, p))
    for s in range(wb.shape[0]):
        _derivative(velocity, delta, linear, gux, guy, guz, g, v_floor, cmd, drag, wb[s, 0], k1)
        v2[:] = velocity + 0.5 * h * k1[:, :3]
        d2[:] = delta + 0.5 * h * k1[:, 3:]
        _derivative(v2, d2, linear, gux, guy, guz, g, v_floor, cmd, drag, wb[s, 1], k2)
        v3[:] = velocity + 0.5 * h * k2[:, :3]
        d3[:] = delta + 0.5 * h * k2[:, 3:]
        _derivative(v3, d3, linear, gux, guy, guz, g, v_floor, cmd, drag, wb[s, 1], k3)
        v4[:] = velocity + h * k3[:, :3]
        d4[:] = delta + h * k3[:, 3:]
        _derivative(v4, d4, linear, gux, guy, guz, g, v_floor, cmd, drag, wb[s, 2], k4)
        position += h / 6.0 * (velocity + 2 * v2 + 2 * v3 + v4)
        velocity += h / 6.0 * (k1[:, :3] + 2 * k2[:, :3] + 2 * k3[:, :3] + k4[:, :3])
        delta += h / 6.0 * (k1[:, 3:] + 2 * k2[:, 3:] + 2 * k3[:, 3:] + k4[:, 3:])


def compiled_advance(self: FixedWingFleet, duration: float, substep: float) -> None:
    """A drop-in for ``FixedWingFleet.advance``: the same steps, the kernel doing the arithmetic."""
    steps = max(1, int(np.ceil(duration / substep - 1e-9)))
    h = duration / steps
    n, p = self.delta.shape
    stage = self.time + h * np.arange(steps)[:, None] + h * np.array([0.0, 0.5, 1.0])
    wb = np.empty((steps, 3, n, p))
    for s in range(steps):
        for j in range(3):
            wb[s, j] = np.broadcast_to(self.w(stage[s, j]), (n, self.B.shape[1])) @ self.B.T
    cmd = np.column_stack([self._cmd_cos_chi, self._cmd_sin_chi, self._cmd_cos_gamma, self._cmd_sin_gamma])
    position, velocity, delta = self.position.copy(), self.velocity.copy(), self.delta.copy()
    _rk4_steps(position, velocity, delta, self._linear, *self._gu, self.g, self.v_floor, cmd, self.drag, wb, h)
    self.position, self.velocity, self.delta = position, velocity, delta
    self.time += h * steps


def check(mission, seconds: float = 30.0, period: float = 0.02) -> float:
    """Largest state difference between the two plants over ``seconds`` under the same varying commands,
    relative to the largest value of that state."""
    a, b = fleet_from_mission(mission), fleet_from_mission(mission)
    rng = np.random.default_rng(0)
    for _ in range(round(seconds / period)):
        thrust, bank = rng.uniform(0, 40, a.size), rng.uniform(-0.5, 0.5, a.size)
        for f in (a, b):
            f.set_command(thrust, f.mass * f.g * 1.05, bank)
        a.advance(period, mission.run.plant_substep_s)
        compiled_advance(b, period, mission.run.plant_substep_s)
    return max(float(np.abs(x - y).max() / np.abs(x).max()) for x, y in ((a.position, b.position),
                                                                       (a.velocity, b.velocity), (a.delta, b.delta)))


def plant_period(mission, repeats: int, blocks: int = 200) -> tuple[float, float]:
    """Median wall time of one control period of the plant, numpy and compiled, interleaved; s."""
    period, substep = 1.0 / mission.run.control_rate_hz, mission.run.plant_substep_s
    fleets = fleet_from_mission(mission), fleet_from_mission(mission)
    steps = (lambda: fleets[0].advance(period, substep)), (lambda: compiled_advance(fleets[1], period, substep))
    times: tuple[list, list] = ([], [])
    for _ in range(repeats):
        for step, out in zip(steps, times):
            start = time.perf_counter()
            for _ in range(blocks):
                step()
            out.append((time.perf_counter() - start) / blocks)
    return statistics.median(times[0]), statistics.median(times[1])


def flights(mission, repeats: int) -> tuple[float, float]:
    """Median wall time of the lockstep MAVLink flight, numpy plant and compiled plant, interleaved; s."""
    numpy_advance = FixedWingFleet.advance
    walls: tuple[list, list] = ([], [])
    try:
        for _ in range(repeats):
            for advance, out in zip((numpy_advance, compiled_advance), walls):
                FixedWingFleet.advance = advance
                out.append(_flight_seconds(mission, lockstep_transport(mission)))
    finally:
        FixedWingFleet.advance = numpy_advance
    return statistics.median(walls[0]), statistics.median(walls[1])


def process_costs() -> dict[str, float]:
    """numba's import, and the kernel's first call, in fresh processes (the cache is warm after the first)."""
    def seconds(code: str) -> float:
        out = subprocess.run([sys.executable, "-c", f"import time; t = time.perf_counter(); {code}; "
                              "print(time.perf_counter() - t)"], capture_output=True, text=True, check=True)
        return float(out.stdout.split()[-1])
    first = (f"import sys; sys.path.insert(0, {str(Path(__file__).resolve().parent)!r}); import compiled_plant as c; "
             "from gcs.bench.fleet import PAPER; from mission import load_mission; m = load_mission(PAPER); "
             "t = time.perf_counter(); c.check(m, 0.02)")
    return {"import_numba_s": seconds("import numba"), "first_call_cached_s": seconds(first)}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeats", type=int, default=5)
    args = p.parse_args(argv)
    paper = load_mission(PAPER)
    start = time.perf_counter()
    check(paper, 0.02)
    print(f"numba {numba.__version__}; the kernel's first call (compiled, or loaded from numba's cache): "
          f"{time.perf_counter() - start:.2f} s")
    err = check(paper)
    print(f"30 s of the paper fleet under varying commands: largest state difference {err:.1e} of the state's size")
    if err > 1e-10:
        print("the compiled plant differs from the numpy plant: no timing")
        return 1
    for mission in (paper, fleet_mission(1000, 20)):
        a, b = plant_period(mission, args.repeats)
        print(f"plant, one {1e3 / mission.run.control_rate_hz:g} ms period, N = {len(mission.vehicles)}: numpy "
              f"{a * 1e3:.3f} ms, compiled {b * 1e3:.3f} ms ({a / b:.1f}x)")
    a, b = flights(paper, args.repeats)
    flown = paper.run.duration_s
    print(f"lockstep paper flight over MAVLink: numpy plant {a:.3f} s ({flown / a:.1f}x real time), compiled plant "
          f"{b:.3f} s ({flown / b:.1f}x); medians of {args.repeats}")
    costs = process_costs()
    print(f"per process: import numba {costs['import_numba_s']:.2f} s; the kernel's first call from numba's cache "
          f"{costs['first_call_cached_s']:.2f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
