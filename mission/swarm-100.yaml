# 100 fixed-wing aircraft (3 kg, 20 m/s cruise) in a 10 x 10 grid formation
# through a field of 45 spherical obstacles.  Written by
# mission/tools/make_swarm.py (edit the script, not this file's lists, and
# rerun it; `--check` tells whether they still agree).
#
# Formation.  The grid stands in the y-z plane, 20 m between neighbours,
# centred on the virtual leader, which flies straight along +x at 20 m/s
# (150 m up).  The four centre vehicles hear the leader; every other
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
# Every obstacle (radius 3-9 m, barrier = radius + 6 m margin) is placed
# so that any track it blocks passes at least 5 m from its centre (never
# head-on: the QP then has a side to choose) and needs at most 10 m of
# sidestep; 41 of the 45 stand across a track, the rest in the gaps between.
# Obstacles that reach the same or neighbouring vehicles are 100 m (5 s)
# apart along x, so one sidestep ends before the next begins.  The field spans
# x = 200.5..791.7 m (t = 10..39.6 s), after the start-up transient has died
# out; the flight ends 12 s after the formation has passed the last
# obstacle, to show it close up again.
#
# Safety.  The obstacle barrier leaks on a second-order plant (docs/scheme.md); 6 m of
# margin absorbs it at these limits (cruise.yaml found 3 m too little).  The
# pair barrier is min_separation + margin = 9 m against the 20 m spacing.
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
name: swarm-100
description: 100 fixed-wing aircraft at 20 m/s in a 10 x 10 grid through 45 obstacles, with bank, load-factor, thrust and stall limits.
gravity_mps2: 9.81

run:
  duration_s: 53.0
  control_rate_hz: 50
  plant_substep_s: 0.01
  seed: 0

leader:
  reference:
    kind: straight
    start_m: [0.0, 0.0, 150.0]
    velocity_mps: [20.0, 0.0, 0.0]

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
  cruise_speed_mps: 20.0
  loiter_radius_m: 80.0

safety:
  margin_m: 6.0
  min_separation_m: 3.0
  cbf:
    class_k_gain_per_s: 0.9
    activation_range_m: 70.0    # > 2 V / alpha: rows exist before they bend an approach
    pair_activation_range_m: 8.0  # pair rows within 8.0 m of the pair barrier
  apf:
    obstacle_gain: 400.0
    vehicle_gain: 40.0
    influence_m: 20.0
    max_push_mps: 30.0

# Slot offsets on the grid; each starts 1-3 m off its slot at cruise speed (seeded).
vehicles:
  - {id: 1, name: UAV1, offset_m: [0.0, -90.0, -90.0], position_m: [-2.45, -89.68, 59.7], velocity_mps: [20.0, 0.0, 0.0]}
  - {id: 2, name: UAV2, offset_m: [0.0, -70.0, -90.0], position_m: [-2.84, -68.35, 59.8], velocity_mps: [20.0, 0.0, 0.0]}
  - {id: 3, name: UAV3, offset_m: [0.0, -50.0, -90.0], position_m: [-1.39, -49.51, 61.84], velocity_mps: [20.0, 0.0, 0.0]}
  - {id: 4, name: UAV4, offset_m: [0.0, -30.0, -90.0], position_m: [-2.79, -28.77, 59.56], velocity_mps: [20.0, 0.0, 0.0]}
  - {id: 5, name: UAV5, offset_m: [0.0, -10.0, -90.0], position_m: [-2.06, -10.69, 59.86], velocity_mps: [20.0, 0.0, 0.0]}
  - {id: 6, name: UAV6, offset_m: [0.0, 10.0, -90.0], position_m: [-2.15, 10.83, 61.84], velocity_mps: [20.0, 0.0, 0.0]}
  - {id: 7, name: UAV7, offset_m: [0.0, 30.0, -90.0], position_m: [-1.2, 31.64, 58.99], velocity_mps: [20.0, 0.0, 0.0]}
  - {id: 8, name: UAV8, offset_m: [0.0, 50.0, -90.0], position_m: [-2.82, 50.84, 60.63], velocity_mps: [20.0, 0.0, 0.0]}
  - {id: 9, name: UAV9, offset_m: [0.0, 70.0, -90.0], position_m: [-1.57, 68.35, 60.36], velocity_mps: [20.0, 0.0, 0.0]}
  - {id: 10, name: UAV10, offset_m: [0.0, 90.0, -90.0], position_m: [-1.69, 92.57, 59.79], velocity_mps: [20.0, 0.0, 0.0]}
  - {id: 11, name: UAV11, offset_m: [0.0, -90.0, -70.0], position_m: [-2.79, -91.15, 79.52], velocity_mps: [20.0, 0.0, 0.0]}
  - {id: 12, name: UAV12, offset_m: [0.0, -70.0, -70.0], position_m: [-2.14, -69.02, 79.74], velocity_mps: [20.0, 0.0, 0.0]}
  - {id: 13, name: UAV13, offset_m: [0.0, -50.0, -70.0], position_m: [-2.06, -50.68, 79.5], velocity_mps: [20.0, 0.0, 0.0]}
  - {id: 14, name: UAV14, offset_m: [0.0, -30.0, -70.0], position_m: [-1.65, -30.97, 78.2], velocity_mps: [20.0, 0.0, 0.0]}
  - {id: 15, name: UAV15, offset_m: [0.0, -10.0, -70.0], position_m: [-2.08, -11.14, 79.56], velocity_mps: [20.0, 0.0, 0.0]}
  - {id: 16, name: UAV16, offset_m: [0.0, 10.0, -70.0], position_m: [-2.86, 9.18, 80.88], velocity_mps: [20.0, 0.0, 0.0]}
  - {id: 17, name: UAV17, offset_m: [0.0, 30.0, -70.0], position_m: [-2.39, 31.49, 81.33], velocity_mps: [20.0, 0.0, 0.0]}
  - {id: 18, name: UAV18, offset_m: [0.0, 50.0, -70.0], position_m: [-1.31, 49.79, 79.17], velocity_mps: [20.0, 0.0, 0.0]}
  - {id: 19, name: UAV19, offset_m: [0.0, 70.0, -70.0], position_m: [-1.78, 71.15, 78.55], velocity_mps: [20.0, 0.0, 0.0]}
  - {id: 20, name: UAV20, offset_m: [0.0, 90.0, -70.0], position_m: [-1.48, 88.68, 79.14], velocity_mps: [20.0, 0.0, 0.0]}
  - {id: 21, name: UAV21, offset_m: [0.0, -90.0, -50.0], position_m: [-1.22, -87.9, 100.06], velocity_mps: [20.0, 0.0, 0.0]}
  - {id: 22, name: UAV22, offset_m: [0.0, -70.0, -50.0], position_m: [-1.53, -70.68, 101.07], velocity_mps: [20.0, 0.0, 0.0]}
  - {id: 23, name: UAV23, offset_m: [0.0, -50.0, -50.0], position_m: [-2.22, -49.97, 102.21], velocity_mps: [20.0, 0.0, 0.0]}
  - {id: 24, name: UAV24, offset_m: [0.0, -30.0, -50.0], position_m: [-1.6, -29.98, 100.67], velocity_mps: [20.0, 0.0, 0.0]}
  - {id: 25, name: UAV25, offset_m: [0.0, -10.0, -50.0], position_m: [-1.4, -9.98, 100.96], velocity_mps: [20.0, 0.0, 0.0]}
  - {id: 26, name: UAV26, offset_m: [0.0, 10.0, -50.0], position_m: [-1.28, 10.37, 99.65], velocity_mps: [20.0, 0.0, 0.0]}
  - {id: 27, name: UAV27, offset_m: [0.0, 30.0, -50.0], position_m: [-1.09, 30.06, 101.46], velocity_mps: [20.0, 0.0, 0.0]}
  - {id: 28, name: UAV28, offset_m: [0.0, 50.0, -50.0], position_m: [-1.89, 49.76, 97.55], velocity_mps: [20.0, 0.0, 0.0]}
  - {id: 29, name: UAV29, offset_m: [0.0, 70.0, -50.0], position_m: [-2.83, 70.76, 99.08], velocity_mps: [20.0, 0.0, 0.0]}
  - {id: 30, name: UAV30, offset_m: [0.0, 90.0, -50.0], position_m: [-2.22, 88.86, 100.93], velocity_mps: [20.0, 0.0, 0.0]}
  - {id: 31, name: UAV31, offset_m: [0.0, -90.0, -30.0], position_m: [-1.4, -90.46, 120.22], velocity_mps: [20.0, 0.0, 0.0]}
  - {id: 32, name: UAV32, offset_m: [0.0, -70.0, -30.0], position_m: [-2.66, -70.02, 119.9], velocity_mps: [20.0, 0.0, 0.0]}
  - {id: 33, name: UAV33, offset_m: [0.0, -50.0, -30.0], position_m: [-2.17, -48.37, 121.07], velocity_mps: [20.0, 0.0, 0.0]}
  - {id: 34, name: UAV34, offset_m: [0.0, -30.0, -30.0], position_m: [-1.32, -31.4, 119.21], velocity_mps: [20.0, 0.0, 0.0]}
  - {id: 35, name: UAV35, offset_m: [0.0, -10.0, -30.0], position_m: [-1.91, -10.72, 120.89], velocity_mps: [20.0, 0.0, 0.0]}
  - {id: 36, name: UAV36, offset_m: [0.0, 10.0, -30.0], position_m: [-2.33, 10.29, 120.65], velocity_mps: [20.0, 0.0, 0.0]}
  - {id: 37, name: UAV37, offset_m: [0.0, 30.0, -30.0], position_m: [-2.81, 29.14, 119.67], velocity_mps: [20.0, 0.0, 0.0]}
  - {id: 38, name: UAV38, offset_m: [0.0, 50.0, -30.0], position_m: [-2.97, 48.79, 119.53], velocity_mps: [20.0, 0.0, 0.0]}
  - {id: 39, name: UAV39, offset_m: [0.0, 70.0, -30.0], position_m: [-1.9, 69.84, 119.19], velocity_mps: [20.0, 0.0, 0.0]}
  - {id: 40, name: UAV40, offset_m: [0.0, 90.0, -30.0], position_m: [-1.89, 90.54, 121.02], velocity_mps: [20.0, 0.0, 0.0]}
  - {id: 41, name: UAV41, offset_m: [0.0, -90.0, -10.0], position_m: [-1.45, -89.95, 141.04], velocity_mps: [20.0, 0.0, 0.0]}
  - {id: 42, name: UAV42, offset_m: [0.0, -70.0, -10.0], position_m: [-1.59, -69.83, 139.32], velocity_mps: [20.0, 0.0, 0.0]}
  - {id: 43, name: UAV43, offset_m: [0.0, -50.0, -10.0], position_m: [-2.2, -50.13, 140.75], velocity_mps: [20.0, 0.0, 0.0]}
  - {id: 44, name: UAV44, offset_m: [0.0, -30.0, -10.0], position_m: [-2.17, -30.99, 141.27], velocity_mps: [20.0, 0.0, 0.0]}
  - {id: 45, name: UAV45, offset_m: [0.0, -10.0, -10.0], position_m: [-1.85, -11.03, 139.83], velocity_mps: [20.0, 0.0, 0.0]}
  - {id: 46, name: UAV46, offset_m: [0.0, 10.0, -10.0], position_m: [-1.75, 9.41, 140.0], velocity_mps: [20.0, 0.0, 0.0]}
  - {id: 47, name: UAV47, offset_m: [0.0, 30.0, -10.0], position_m: [-1.03, 29.8, 140.54], velocity_mps: [20.0, 0.0, 0.0]}
  - {id: 48, name: UAV48, offset_m: [0.0, 50.0, -10.0], position_m: [-1.83, 50.0, 138.56], velocity_mps: [20.0, 0.0, 0.0]}
  - {id: 49, name: UAV49, offset_m: [0.0, 70.0, -10.0], position_m: [-1.5, 69.15, 139.55], velocity_mps: [20.0, 0.0, 0.0]}
  - {id: 50, name: UAV50, offset_m: [0.0, 90.0, -10.0], position_m: [-1.06, 90.19, 138.35], velocity_mps: [20.0, 0.0, 0.0]}
  - {id: 51, name: UAV51, offset_m: [0.0, -90.0, 10.0], position_m: [-1.92, -90.3, 160.47], velocity_mps: [20.0, 0.0, 0.0]}
  - {id: 52, name: UAV52, offset_m: [0.0, -70.0, 10.0], position_m: [-1.32, -69.11, 161.3], velocity_mps: [20.0, 0.0, 0.0]}
  - {id: 53, name: UAV53, offset_m: [0.0, -50.0, 10.0], position_m: [-1.59, -50.02, 158.97], velocity_mps: [20.0, 0.0, 0.0]}
  - {id: 54, name: UAV54, offset_m: [0.0, -30.0, 10.0], position_m: [-2.9, -30.47, 160.27], velocity_mps: [20.0, 0.0, 0.0]}
  - {id: 55, name: UAV55, offset_m: [0.0, -10.0, 10.0], position_m: [-2.08, -10.0, 159.85], velocity_mps: [20.0, 0.0, 0.0]}
  - {id: 56, name: UAV56, offset_m: [0.0, 10.0, 10.0], position_m: [-1.09, 10.21, 160.3], velocity_mps: [20.0, 0.0, 0.0]}
  - {id: 57, name: UAV57, offset_m: [0.0, 30.0, 10.0], position_m: [-1.1, 29.45, 158.97], velocity_mps: [20.0, 0.0, 0.0]}
  - {id: 58, name: UAV58, offset_m: [0.0, 50.0, 10.0], position_m: [-1.81, 50.42, 159.78], velocity_mps: [20.0, 0.0, 0.0]}
  - {id: 59, name: UAV59, offset_m: [0.0, 70.0, 10.0], position_m: [-2.31, 72.28, 159.24], velocity_mps: [20.0, 0.0, 0.0]}
  - {id: 60, name: UAV60, offset_m: [0.0, 90.0, 10.0], position_m: [-1.54, 90.27, 158.85], velocity_mps: [20.0, 0.0, 0.0]}
  - {id: 61, name: UAV61, offset_m: [0.0, -90.0, 30.0], position_m: [-1.54, -88.2, 180.93], velocity_mps: [20.0, 0.0, 0.0]}
  - {id: 62, name: UAV62, offset_m: [0.0, -70.0, 30.0], position_m: [-2.38, -69.41, 180.11], velocity_mps: [20.0, 0.0, 0.0]}
  - {id: 63, name: UAV63, offset_m: [0.0, -50.0, 30.0], position_m: [-1.93, -50.16, 179.58], velocity_mps: [20.0, 0.0, 0.0]}
  - {id: 64, name: UAV64, offset_m: [0.0, -30.0, 30.0], position_m: [-1.03, -29.09, 180.33], velocity_mps: [20.0, 0.0, 0.0]}
  - {id: 65, name: UAV65, offset_m: [0.0, -10.0, 30.0], position_m: [-1.36, -12.02, 181.19], velocity_mps: [20.0, 0.0, 0.0]}
  - {id: 66, name: UAV66, offset_m: [0.0, 10.0, 30.0], position_m: [-1.74, 11.33, 179.68], velocity_mps: [20.0, 0.0, 0.0]}
  - {id: 67, name: UAV67, offset_m: [0.0, 30.0, 30.0], position_m: [-2.18, 30.28, 179.01], velocity_mps: [20.0, 0.0, 0.0]}
  - {id: 68, name: UAV68, offset_m: [0.0, 50.0, 30.0], position_m: [-2.16, 49.47, 180.96], velocity_mps: [20.0, 0.0, 0.0]}
  - {id: 69, name: UAV69, offset_m: [0.0, 70.0, 30.0], position_m: [-2.38, 67.97, 180.29], velocity_mps: [20.0, 0.0, 0.0]}
  - {id: 70, name: UAV70, offset_m: [0.0, 90.0, 30.0], position_m: [-2.62, 88.59, 179.38], velocity_mps: [20.0, 0.0, 0.0]}
  - {id: 71, name: UAV71, offset_m: [0.0, -90.0, 50.0], position_m: [-1.52, -88.97, 198.48], velocity_mps: [20.0, 0.0, 0.0]}
  - {id: 72, name: UAV72, offset_m: [0.0, -70.0, 50.0], position_m: [-1.22, -67.98, 200.6], velocity_mps: [20.0, 0.0, 0.0]}
  - {id: 73, name: UAV73, offset_m: [0.0, -50.0, 50.0], position_m: [-2.35, -50.01, 198.82], velocity_mps: [20.0, 0.0, 0.0]}
  - {id: 74, name: UAV74, offset_m: [0.0, -30.0, 50.0], position_m: [-1.84, -29.62, 200.73], velocity_mps: [20.0, 0.0, 0.0]}
  - {id: 75, name: UAV75, offset_m: [0.0, -10.0, 50.0], position_m: [-1.44, -9.27, 200.43], velocity_mps: [20.0, 0.0, 0.0]}
  - {id: 76, name: UAV76, offset_m: [0.0, 10.0, 50.0], position_m: [-1.96, 8.65, 198.86], velocity_mps: [20.0, 0.0, 0.0]}
  - {id: 77, name: UAV77, offset_m: [0.0, 30.0, 50.0], position_m: [-2.05, 29.35, 200.69], velocity_mps: [20.0, 0.0, 0.0]}
  - {id: 78, name: UAV78, offset_m: [0.0, 50.0, 50.0], position_m: [-1.04, 51.74, 201.52], velocity_mps: [20.0, 0.0, 0.0]}
  - {id: 79, name: UAV79, offset_m: [0.0, 70.0, 50.0], position_m: [-2.37, 69.61, 200.62], velocity_mps: [20.0, 0.0, 0.0]}
  - {id: 80, name: UAV80, offset_m: [0.0, 90.0, 50.0], position_m: [-1.39, 88.93, 200.35], velocity_mps: [20.0, 0.0, 0.0]}
  - {id: 81, name: UAV81, offset_m: [0.0, -90.0, 70.0], position_m: [-2.59, -89.78, 221.57], velocity_mps: [20.0, 0.0, 0.0]}
  - {id: 82, name: UAV82, offset_m: [0.0, -70.0, 70.0], position_m: [-1.95, -70.83, 220.12], velocity_mps: [20.0, 0.0, 0.0]}
  - {id: 83, name: UAV83, offset_m: [0.0, -50.0, 70.0], position_m: [-2.09, -49.42, 219.13], velocity_mps: [20.0, 0.0, 0.0]}
  - {id: 84, name: UAV84, offset_m: [0.0, -30.0, 70.0], position_m: [-1.45, -29.61, 220.97], velocity_mps: [20.0, 0.0, 0.0]}
  - {id: 85, name: UAV85, offset_m: [0.0, -10.0, 70.0], position_m: [-1.78, -11.46, 221.77], velocity_mps: [20.0, 0.0, 0.0]}
  - {id: 86, name: UAV86, offset_m: [0.0, 10.0, 70.0], position_m: [-1.03, 11.38, 220.43], velocity_mps: [20.0, 0.0, 0.0]}
  - {id: 87, name: UAV87, offset_m: [0.0, 30.0, 70.0], position_m: [-1.16, 31.83, 220.34], velocity_mps: [20.0, 0.0, 0.0]}
  - {id: 88, name: UAV88, offset_m: [0.0, 50.0, 70.0], position_m: [-2.72, 48.52, 220.87], velocity_mps: [20.0, 0.0, 0.0]}
  - {id: 89, name: UAV89, offset_m: [0.0, 70.0, 70.0], position_m: [-1.78, 69.87, 220.01], velocity_mps: [20.0, 0.0, 0.0]}
  - {id: 90, name: UAV90, offset_m: [0.0, 90.0, 70.0], position_m: [-2.8, 91.66, 218.15], velocity_mps: [20.0, 0.0, 0.0]}
  - {id: 91, name: UAV91, offset_m: [0.0, -90.0, 90.0], position_m: [-1.0, -90.72, 241.17], velocity_mps: [20.0, 0.0, 0.0]}
  - {id: 92, name: UAV92, offset_m: [0.0, -70.0, 90.0], position_m: [-2.82, -69.54, 239.6], velocity_mps: [20.0, 0.0, 0.0]}
  - {id: 93, name: UAV93, offset_m: [0.0, -50.0, 90.0], position_m: [-1.13, -48.99, 239.6], velocity_mps: [20.0, 0.0, 0.0]}
  - {id: 94, name: UAV94, offset_m: [0.0, -30.0, 90.0], position_m: [-1.01, -31.42, 240.31], velocity_mps: [20.0, 0.0, 0.0]}
  - {id: 95, name: UAV95, offset_m: [0.0, -10.0, 90.0], position_m: [-1.12, -10.56, 241.12], velocity_mps: [20.0, 0.0, 0.0]}
  - {id: 96, name: UAV96, offset_m: [0.0, 10.0, 90.0], position_m: [-1.42, 8.15, 238.61], velocity_mps: [20.0, 0.0, 0.0]}
  - {id: 97, name: UAV97, offset_m: [0.0, 30.0, 90.0], position_m: [-1.87, 30.02, 239.92], velocity_mps: [20.0, 0.0, 0.0]}
  - {id: 98, name: UAV98, offset_m: [0.0, 50.0, 90.0], position_m: [-1.26, 50.72, 239.53], velocity_mps: [20.0, 0.0, 0.0]}
  - {id: 99, name: UAV99, offset_m: [0.0, 70.0, 90.0], position_m: [-1.12, 68.76, 242.11], velocity_mps: [20.0, 0.0, 0.0]}
  - {id: 100, name: UAV100, offset_m: [0.0, 90.0, 90.0], position_m: [-2.2, 89.82, 241.46], velocity_mps: [20.0, 0.0, 0.0]}

formation:
  # [from, to]: `to` listens to `from`, one step nearer the grid's centre
  edges: [
    [2, 1], [11, 1], [3, 2], [12, 2], [4, 3], [13, 3], [5, 4], [14, 4], [15, 5], [16, 6],
    [6, 7], [17, 7], [7, 8], [18, 8], [8, 9], [19, 9], [9, 10], [20, 10], [12, 11], [21, 11],
    [13, 12], [22, 12], [14, 13], [23, 13], [15, 14], [24, 14], [25, 15], [26, 16], [16, 17], [27, 17],
    [17, 18], [28, 18], [18, 19], [29, 19], [19, 20], [30, 20], [22, 21], [31, 21], [23, 22], [32, 22],
    [24, 23], [33, 23], [25, 24], [34, 24], [35, 25], [36, 26], [26, 27], [37, 27], [27, 28], [38, 28],
    [28, 29], [39, 29], [29, 30], [40, 30], [32, 31], [41, 31], [33, 32], [42, 32], [34, 33], [43, 33],
    [35, 34], [44, 34], [45, 35], [46, 36], [36, 37], [47, 37], [37, 38], [48, 38], [38, 39], [49, 39],
    [39, 40], [50, 40], [42, 41], [43, 42], [44, 43], [45, 44], [46, 47], [47, 48], [48, 49], [49, 50],
    [52, 51], [53, 52], [54, 53], [55, 54], [56, 57], [57, 58], [58, 59], [59, 60], [62, 61], [51, 61],
    [63, 62], [52, 62], [64, 63], [53, 63], [65, 64], [54, 64], [55, 65], [56, 66], [66, 67], [57, 67],
    [67, 68], [58, 68], [68, 69], [59, 69], [69, 70], [60, 70], [72, 71], [61, 71], [73, 72], [62, 72],
    [74, 73], [63, 73], [75, 74], [64, 74], [65, 75], [66, 76], [76, 77], [67, 77], [77, 78], [68, 78],
    [78, 79], [69, 79], [79, 80], [70, 80], [82, 81], [71, 81], [83, 82], [72, 82], [84, 83], [73, 83],
    [85, 84], [74, 84], [75, 85], [76, 86], [86, 87], [77, 87], [87, 88], [78, 88], [88, 89], [79, 89],
    [89, 90], [80, 90], [92, 91], [81, 91], [93, 92], [82, 92], [94, 93], [83, 93], [95, 94], [84, 94],
    [85, 95], [86, 96], [96, 97], [87, 97], [97, 98], [88, 98], [98, 99], [89, 99], [99, 100], [90, 100]
  ]
  pinned: [45, 46, 55, 56]               # the four centre vehicles hear the leader
  position_gain: [1.5, 1.5, 2]
  velocity_gain: [3.5, 3.5, 4]
  command_filter_s: 0.05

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
    bandwidth_radps: 10

obstacles:                      # x from 200.5 to 791.7 m; radius 3.0-9.0 m
  - {name: Obstacle1, center_m: [200.5, 4.3, 150.8], radius_m: 3.6}
  - {name: Obstacle2, center_m: [202.6, -83.7, 159.0], radius_m: 5.0}
  - {name: Obstacle3, center_m: [203.1, -79.8, 238.9], radius_m: 7.6}
  - {name: Obstacle4, center_m: [223.8, 54.3, 232.8], radius_m: 6.4}
  - {name: Obstacle5, center_m: [228.0, -84.5, 63.6], radius_m: 8.5}
  - {name: Obstacle6, center_m: [239.7, -21.1, 94.5], radius_m: 7.6}
  - {name: Obstacle7, center_m: [248.8, 73.2, 108.5], radius_m: 3.8}
  - {name: Obstacle8, center_m: [282.1, -14.6, 206.7], radius_m: 7.9}
  - {name: Obstacle9, center_m: [296.1, 20.3, 67.9], radius_m: 4.3}
  - {name: Obstacle10, center_m: [299.5, 75.5, 167.4], radius_m: 7.5}
  - {name: Obstacle11, center_m: [310.3, -78.9, 134.1], radius_m: 6.8}
  - {name: Obstacle12, center_m: [318.9, 14.9, 148.4], radius_m: 6.3}
  - {name: Obstacle13, center_m: [328.6, 43.0, 226.1], radius_m: 5.8}
  - {name: Obstacle14, center_m: [343.7, -83.1, 217.7], radius_m: 5.5}
  - {name: Obstacle15, center_m: [372.8, -35.0, 73.9], radius_m: 5.7}
  - {name: Obstacle16, center_m: [394.5, -7.8, 228.3], radius_m: 7.0}
  - {name: Obstacle17, center_m: [423.3, -84.5, 82.1], radius_m: 3.2}
  - {name: Obstacle18, center_m: [427.7, 86.2, 166.2], radius_m: 7.9}
  - {name: Obstacle19, center_m: [444.0, 69.7, 225.3], radius_m: 7.5}
  - {name: Obstacle20, center_m: [450.6, 57.0, 89.0], radius_m: 5.4}
  - {name: Obstacle21, center_m: [467.0, 0.8, 159.6], radius_m: 4.5}
  - {name: Obstacle22, center_m: [480.8, -35.5, 110.1], radius_m: 7.8}
  - {name: Obstacle23, center_m: [485.3, -66.3, 235.1], radius_m: 7.3}
  - {name: Obstacle24, center_m: [490.5, -56.9, 180.6], radius_m: 8.2}
  - {name: Obstacle25, center_m: [508.9, -6.1, 225.1], radius_m: 3.2}
  - {name: Obstacle26, center_m: [556.9, 65.8, 216.1], radius_m: 3.4}
  - {name: Obstacle27, center_m: [556.9, 86.9, 109.8], radius_m: 3.5}
  - {name: Obstacle28, center_m: [576.7, 77.7, 62.3], radius_m: 6.5}
  - {name: Obstacle29, center_m: [577.1, 52.7, 152.3], radius_m: 3.1}
  - {name: Obstacle30, center_m: [581.8, -56.4, 79.2], radius_m: 4.9}
  - {name: Obstacle31, center_m: [582.8, 31.8, 87.1], radius_m: 6.6}
  - {name: Obstacle32, center_m: [594.7, -12.9, 154.3], radius_m: 8.8}
  - {name: Obstacle33, center_m: [597.3, -66.3, 212.1], radius_m: 8.2}
  - {name: Obstacle34, center_m: [627.7, -83.8, 130.2], radius_m: 5.7}
  - {name: Obstacle35, center_m: [675.6, 22.0, 238.0], radius_m: 9.0}
  - {name: Obstacle36, center_m: [681.2, 68.0, 154.2], radius_m: 8.5}
  - {name: Obstacle37, center_m: [712.9, 84.4, 219.2], radius_m: 8.3}
  - {name: Obstacle38, center_m: [722.8, -25.0, 167.7], radius_m: 6.0}
  - {name: Obstacle39, center_m: [724.1, -89.1, 207.8], radius_m: 4.8}
  - {name: Obstacle40, center_m: [735.8, -60.9, 64.8], radius_m: 8.2}
  - {name: Obstacle41, center_m: [742.4, 12.5, 86.2], radius_m: 8.7}
  - {name: Obstacle42, center_m: [749.3, 61.2, 80.2], radius_m: 4.3}
  - {name: Obstacle43, center_m: [753.7, -77.6, 137.4], radius_m: 5.5}
  - {name: Obstacle44, center_m: [779.3, 13.6, 204.7], radius_m: 3.5}
  - {name: Obstacle45, center_m: [791.7, 53.8, 150.8], radius_m: 4.7}

metrics:
  convergence_tolerance_m: 1.0
  convergence_hold_s: 1.0
  avoidance_range_m: 10.0
