"""Write mission/swarm-100.yaml: 100 fixed-wing aircraft through a field of obstacles.

    python mission/tools/make_swarm.py [--out mission/swarm-100.yaml] [--check]

The mission file is the product; this script only spares writing 100
vehicles, 180 edges and 45 obstacles by hand, and keeps them consistent with
the design rules below.  ``--check`` compares the file with what the script
would write and fails if they differ (the test suite runs it).

Design (all lengths in m, ENU, the leader flies along +x):

- The formation is a 10 x 10 grid in the y-z plane, SPACING apart, centred on
  the virtual leader, which cruises at SPEED.
- Graph: the four centre vehicles hear the leader (pinned); every other
  vehicle listens to its grid neighbour(s) one step nearer the centre, so
  there is a directed spanning tree from the leader and each vehicle talks to
  at most its four grid neighbours.
- Obstacles are spheres of radius RADII in the field x in FIELD_X.  Each one
  is placed (seeded rejection sampling) so that every track (a slot's line
  along x) it reaches lies at least MIN_OFFSET from its centre (there is a
  side to pass on) and needs at most MAX_DEVIATION of sidestep to clear its
  barrier (radius + margin); obstacles that reach the same or neighbouring
  vehicles are at least MIN_GAP_X apart along x, so each sidestep has room
  to finish before the next one starts.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
OUT = ROOT / "mission" / "swarm-100.yaml"

SIDE = 10
SPACING = 20.0
SPEED = 20.0
ALTITUDE = 150.0
MARGIN = 6.0
RADII = (3.0, 9.0)
FIELD_X = (200.0, 800.0)
MIN_OFFSET = 5.0
MAX_DEVIATION = 10.0
MIN_GAP_X = 100.0
OBSTACLES = 45
SEED = 7


def grid():
    """(column, row) of each vehicle, id = 1 + row * SIDE + column, and its offset from the leader."""
    cells = [(c, r) for r in range(SIDE) for c in range(SIDE)]
    half = (SIDE - 1) / 2
    offsets = [(0.0, SPACING * (c - half), SPACING * (r - half)) for c, r in cells]
    return cells, offsets


def edges_and_pinned(cells):
    """Each vehicle listens to its neighbour(s) one grid step nearer the centre; the centre is pinned."""
    ident = {cell: 1 + k for k, cell in enumerate(cells)}
    lo, hi = SIDE // 2 - 1, SIDE // 2
    inward = lambda x: x + 1 if x < lo else x - 1 if x > hi else None  # noqa: E731
    edges, pinned = [], []
    for c, r in cells:
        sources = [(inward(c), r)] if inward(c) is not None else []
        sources += [(c, inward(r))] if inward(r) is not None else []
        if not sources:
            pinned.append(ident[(c, r)])
        edges += [[ident[s], ident[(c, r)]] for s in sources]
    return edges, pinned


def reached(center, barrier, tracks):
    """Indices of the tracks (y, z) that pass within ``barrier`` of an obstacle centre, and their distances."""
    dist = np.hypot(tracks[:, 0] - center[1], tracks[:, 1] - center[2])
    near = np.flatnonzero(dist < barrier + SPACING)  # a neighbour of a sidestepping vehicle counts too
    return near, dist


def obstacles(offsets, rng):
    """Rejection-sample the field under the rules of the module docstring."""
    tracks = np.array([(o[1], o[2] + ALTITUDE) for o in offsets])
    extent = SPACING * (SIDE - 1) / 2
    placed = []  # (center, radius, reached tracks)
    for _ in range(200_000):
        if len(placed) == OBSTACLES:
            break
        radius = float(np.round(rng.uniform(*RADII), 1))
        center = np.round([rng.uniform(*FIELD_X), rng.uniform(-extent, extent),
                           ALTITUDE + rng.uniform(-extent, extent)], 1)
        barrier = radius + MARGIN
        near, dist = reached(center, barrier, tracks)
        blocked = dist[dist < barrier]
        if np.any(blocked < MIN_OFFSET) or np.any(barrier - blocked > MAX_DEVIATION):
            continue
        if any(abs(center[0] - c[0]) < MIN_GAP_X and np.intersect1d(near, n).size for c, _, n in placed):
            continue
        placed.append((center, radius, near))
    if len(placed) < OBSTACLES:
        raise SystemExit(f"only {len(placed)} of {OBSTACLES} obstacles fit the rules")
    placed.sort(key=lambda p: p[0][0])
    return [(c.tolist(), r) for c, r, _ in placed]


def _num(x: float) -> str:
    return f"{x:g}" if x != int(x) else f"{x:.1f}"


def _vec(v) -> str:
    return "[" + ", ".join(_num(float(x)) for x in v) + "]"


HEADER = """\
# 100 fixed-wing aircraft (3 kg, 20 m/s cruise) in a 10 x 10 grid formation
# through a field of {count} spherical obstacles.  Written by
# mission/tools/make_swarm.py (edit the script, not this file's lists, and
# rerun it; `--check` tells whether they still agree).
#
# Formation.  The grid stands in the y-z plane, {spacing:g} m between neighbours,
# centred on the virtual leader, which flies straight along +x at {speed:g} m/s
# ({altitude:g} m up).  The four centre vehicles hear the leader; every other
# vehicle listens to its grid neighbour(s) one step nearer the centre: a directed
# spanning tree from the leader, each vehicle talking to at most its four grid
# neighbours (`formation.edges`).  With gains equal for every vehicle the slot
# error obeys e'' + (lambda_l + lambda_zeta) e' + (1 + lambda_l lambda_zeta) e = 0:
# 1.5 and 3.5 make it critically damped at 2.5 rad/s (2 and 4: 3 rad/s
# vertically, where the aircraft has 2 g either way), softer than cruise.yaml's
# 4 rad/s, so a vehicle pushed aside comes back without riding its bank limit.
#
# Why it is flyable.  At 20 m/s a 45 deg bank turns on a radius
# V^2 / (g tan 45) = 41 m, and gives about 1 g sideways; a pull of n = 3 or a push
# of n = -1 gives 2 g up or down.  A sidestep of d metres on two such arcs
# takes about 2 sqrt(d R) along the track: 40 m (2 s) for the largest here, 10 m.
# Every obstacle (radius {r0:g}-{r1:g} m, barrier = radius + {margin:g} m margin) is placed
# so that any track it blocks passes at least {min_offset:g} m from its centre (never
# head-on: the QP then has a side to choose) and needs at most {max_dev:g} m of
# sidestep; {blocking} of the {count} stand across a track, the rest in the gaps between.
# Obstacles that reach the same or neighbouring vehicles are {gap_x:g} m (5 s)
# apart along x, so one sidestep ends before the next begins.  The field spans
# x = {f0:g}..{f1:g} m (t = {t0:g}..{t1:g} s), after the start-up transient has died
# out; the flight ends {tail:g} s after the formation has passed the last
# obstacle, to show it close up again.
#
# Safety.  The obstacle barrier leaks on a second-order plant (docs/scheme.md); 6 m of
# margin absorbs it at these limits (cruise.yaml found 3 m too little).  The
# pair barrier is min_separation + margin = {pair:g} m against the 20 m spacing.
# An aircraft cannot brake: it must turn away, on a 41 m radius.  A velocity
# barrier with class-K gain alpha (h = d^2 - D^2) starts bending an approach at
# speed V about 2 V / alpha from the barrier, 44 m at alpha 0.9, past that
# radius (at 1.0, 40 m, the robust filter finds no input on 19 steps at
# Obstacle5; at 0.5 the formation takes 10 s to close up after the field), and
# its forward-speed rows make it turn rather than slow below stall; the
# obstacle rows reach beyond that (activation_range_m, 70 m).  Neighbours
# close slowly (all fly at 20 m/s), so pair rows exist only within 8 m of the
# pair barrier, 17 m apart: none in formation, a few where a vehicle sidesteps,
# never the 4950 pairs (a 20 m pair range would put every neighbour in the QP).
# The disturbance is cruise.yaml's: gusts of about 0.1 g.
"""


def mission_yaml() -> str:
    """The whole mission file as text."""
    cells, offsets = grid()
    edges, pinned = edges_and_pinned(cells)
    rng = np.random.default_rng(SEED)
    field = obstacles(offsets, rng)
    f0, f1 = field[0][0][0], field[-1][0][0]
    tail = 12.0
    duration = math.ceil((f1 + SPACING) / SPEED + tail)
    tracks = np.array([(o[1], o[2] + ALTITUDE) for o in offsets])
    blocking = sum(bool((np.hypot(*(tracks - c[1:]).T) < r + MARGIN).any()) for c, r in field)
    text = HEADER.format(count=len(field), blocking=blocking,
                         spacing=SPACING, speed=SPEED, altitude=ALTITUDE, r0=RADII[0], r1=RADII[1], margin=MARGIN,
                         min_offset=MIN_OFFSET, max_dev=MAX_DEVIATION, gap_x=MIN_GAP_X, f0=f0, f1=f1,
                         t0=round(f0 / SPEED, 1), t1=round(f1 / SPEED, 1), tail=tail,
                         pair=PAIR_SEPARATION + MARGIN)
    lines = [text.rstrip("\n"), "name: swarm-100",
             f"description: 100 fixed-wing aircraft at 20 m/s in a 10 x 10 grid through {len(field)} obstacles, "
             "with bank, load-factor, thrust and stall limits.",
             "gravity_mps2: 9.81", ""]
    lines += BODY.format(duration=_num(duration), speed=_num(SPEED), altitude=_num(ALTITUDE), margin=_num(MARGIN),
                         separation=_num(PAIR_SEPARATION), **TUNING).splitlines()
    lines += ["", "# Slot offsets on the grid; each starts 1-3 m off its slot at cruise speed (seeded).", "vehicles:"]
    for k, off in enumerate(offsets):
        start = np.round(np.array(off) + [-rng.uniform(1, 3), *rng.normal(0, 1.0, 2)] + [0, 0, ALTITUDE], 2)
        lines.append(f"  - {{id: {k + 1}, name: UAV{k + 1}, offset_m: {_vec(off)}, position_m: {_vec(start)}, "
                     f"velocity_mps: [{_num(SPEED)}, 0.0, 0.0]}}")
    lines += ["", "formation:", "  # [from, to]: `to` listens to `from`, one step nearer the grid's centre",
              "  edges: ["]
    for a in range(0, len(edges), 10):
        lines.append("    " + ", ".join(f"[{i}, {j}]" for i, j in edges[a : a + 10]) + ",")
    lines[-1] = lines[-1].rstrip(",")
    lines += ["  ]", f"  pinned: {pinned}               # the four centre vehicles hear the leader",
              f"  position_gain: {TUNING['position_gain']}",
              f"  velocity_gain: {TUNING['velocity_gain']}",
              "  command_filter_s: 0.05", ""]
    lines += OBSERVER.splitlines()
    lines += ["", f"obstacles:                      # x from {_num(f0)} to {_num(f1)} m; radius {_num(RADII[0])}"
                  f"-{_num(RADII[1])} m"]
    for k, (center, radius) in enumerate(field):
        lines.append(f"  - {{name: Obstacle{k + 1}, center_m: {_vec(center)}, radius_m: {_num(radius)}}}")
    lines += ["", "metrics:", "  convergence_tolerance_m: 1.0", "  convergence_hold_s: 1.0",
              "  avoidance_range_m: 10.0", ""]
    return "\n".join(lines)


PAIR_SEPARATION = 3.0
TUNING = dict(position_gain="[1.5, 1.5, 2]", velocity_gain="[3.5, 3.5, 4]", alpha="0.9", obstacle_range="70.0",
              pair_range="8.0")

BODY = """\
run:
  duration_s: {duration}
  control_rate_hz: 50
  plant_substep_s: 0.01
  seed: 0

leader:
  reference:
    kind: straight
    start_m: [0.0, 0.0, {altitude}]
    velocity_mps: [{speed}, 0.0, 0.0]

vehicle_defaults:
  mass_kg: 3.0                  # cruise.yaml's aircraft
  limits:
    thrust_max_n: 20.0          # thrust to weight about 0.7
    reverse_thrust: false
    bank_max_deg: 45
    load_factor_min: -1.0
    load_factor_max: 3.0
    stall_speed_mps: 11.0
  v_floor_mps: 1.0
  drag_per_m: 0.0038            # D/m = k V^2: 1.5 m/s^2 at 20 m/s
  cruise_speed_mps: {speed}
  loiter_radius_m: 80.0

safety:
  margin_m: {margin}
  min_separation_m: {separation}
  cbf:
    class_k_gain_per_s: {alpha}
    activation_range_m: {obstacle_range}    # > 2 V / alpha: rows exist before they bend an approach
    pair_activation_range_m: {pair_range}  # pair rows within {pair_range} m of the pair barrier
  apf:
    obstacle_gain: 400.0
    vehicle_gain: 40.0
    influence_m: 20.0
    max_push_mps: 30.0"""

OBSERVER = """\
disturbance:                    # cruise.yaml's: gusts of about 0.1 g
  A: [[0, 1, 0], [-1, 0, 0], [0, -1, 0]]
  B: [[0], [0.5], [0]]
  C: [[1, 0, 0], [0, 1, 0], [0, 0, 1]]
  input: {kind: sine, amplitude: [1.0], frequency_hz: 0.25}
  input_bound: [2.0]
  initial_state: [0.2, -0.2, 0.1]
  initial_state_bound:
    lower: [-0.5, -0.5, -0.5]
    upper: [0.5, 0.5, 0.5]

observer:
  ido:
    Q: [[10, 3, 0], [1, 10, 0], [0, 1, 15]]   # the valid design of paper.yaml (Metzler H)
  eso:
    bandwidth_radps: 10"""


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, default=OUT)
    p.add_argument("--check", action="store_true", help="fail if the file differs from what would be written")
    args = p.parse_args(argv)
    text = mission_yaml()
    if args.check:
        if not args.out.exists() or args.out.read_text() != text:
            print(f"{args.out} is not what {Path(__file__).name} writes; rerun it", file=sys.stderr)
            return 1
        return 0
    args.out.write_text(text)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
