# The scenario of Wang et al. (2026), Section "Simulation results", flown on the
# paper's idealised point-mass model.  Every value the paper prints is here;
# every value it leaves open is a choice, written down with its reason.
# Units are in the key names; angles in degrees; positions in local ENU
# (x east, y north, z up).
name: paper
description: >
  One virtual leader and four followers in a rectangle (Table 1), five
  obstacles (Table 2), the exosystem disturbance of (8), gains of the paper.
gravity_mps2: 9.81

run:
  duration_s: 31.6          # the reference reaches (100, 100, 100) at t = sqrt(1000) = 31.6 s
  control_rate_hz: 50       # choice: a 20 ms ground-station period, as over a real link
  plant_substep_s: 0.01     # choice: RK4 at 10 ms, two substeps per period (agrees with 1 ms to 0.5 mm)
  seed: 0

leader:
  reference:                # l_d = [0.1 t^2, 0.1 t^2, 0.1 t^2] (printed); the leader is virtual
    kind: polynomial
    coefficients: [[0, 0, 0.1], [0, 0, 0.1], [0, 0, 0.1]]

vehicle_defaults:
  mass_kg: 1.0              # choice: not printed; the equivalent input u = T/(mg) does not depend on it
  limits: null              # the paper sets no input limits; the report shows the envelope it demands
  v_floor_mps: 1.0          # choice: the wind axes follow the commanded direction below 1 m/s (start from rest)

# Initial states are not printed.  Choice: at rest, 1-2 m off each slot, so
# that the convergence within 5 s the paper reports is visible.
vehicles:
  - {id: 1, name: UAV1, offset_m: [0, 3, 5],   position_m: [-2.0, 4.0, 4.0]}
  - {id: 2, name: UAV2, offset_m: [0, -3, 5],  position_m: [-1.0, -5.0, 6.0]}
  - {id: 3, name: UAV3, offset_m: [0, 3, -5],  position_m: [-2.0, 2.0, -3.5]}
  - {id: 4, name: UAV4, offset_m: [0, -3, -5], position_m: [1.0, -4.0, -6.0]}

formation:
  # A_r of the paper: 1<->2, 1<->3, 2<->4, 3<->4 (so D_r = 2 I and L_r = D_r - A_r as printed);
  # S = diag(1, 0, 0, 0)
  edges: [[2, 1], [3, 1], [1, 2], [4, 2], [1, 3], [4, 3], [2, 4], [3, 4]]
  pinned: [1]
  position_gain: [3, 3, 8]      # lambda_l (printed)
  velocity_gain: [5, 5, 7]      # lambda_zeta (printed)
  command_filter_s: 0.05        # choice: first-order filter that differentiates s_c, 50 ms

disturbance:
  A: [[0, 1, 0], [-1, 0, 0], [0, -1, 0]]   # printed
  B: [[0], [2], [0]]                       # printed
  C: [[1, 0, 0], [0, 1, 0], [0, 0, 1]]     # printed
  input: {kind: sine, amplitude: [1.0], frequency_hz: 0.25}   # w = sin(0.5 pi t) (printed)
  input_bound: [2.0]                       # w* = 2 (printed)
  initial_state: [0.5, -0.5, 0.3]          # choice: delta(0) is not printed
  initial_state_bound:                     # choice: what the ground station is told about delta(0)
    lower: [-1, -1, -1]
    upper: [1, 1, 1]

observer:
  ido:
    # The four printed designs are all invalid: none gives a Metzler H, so
    # none guarantees the interval (`gcs check` rejects each of them):
    #   W  = [[30, 4, 0], [-20, 12, 0], [0, -12, 50]]
    #   Q1 = [[30, 4, 0], [-20, 12, 0], [0, -12, 50]]   (printed equal to W)
    #   Q2 = [[14, 3, 0], [-18, 3, 0], [0, -10, 10]]    (A - Q C has complex rightmost eigenvalues)
    #   Q3 = [[40, 3, 0], [-1, 9, 0], [0, -10, 20]]
    #   Q4 = [[7, 3, 0], [-9, 9, 0], [0, -10, 25]]      (A - Q C has complex rightmost eigenvalues)
    # Choice (docs/scheme.md): this Q gives A - Q C real distinct eigenvalues
    # {-8, -12, -15}; H = diag of them and W follows from Lemma 2.
    Q: [[10, 3, 0], [1, 10, 0], [0, 1, 15]]
  eso:
    bandwidth_radps: 10         # choice: both ESO poles at -10 rad/s, between the IDO's -8 and -15

safety:
  margin_m: 1.0                 # choice: d_safe = obstacle radius + 1 m
  min_separation_m: 2.0         # choice: vehicles closer than 2 m collide
  stale_grow_max_m: 3.0         # choice: a stale or lost vehicle's barrier grows by at most half the 6 m spacing,
                                # so the others hold their slots (only matters under link faults)
  cbf:
    class_k_gain_per_s: 1.0     # choice: alpha(h) = 1.0 h in h_dot >= -alpha(h); (41) printed without it
    activation_range_m: 20.0    # choice: rows only within 20 m of a barrier
  robust:                       # choice: the robust filter on the input (the default of gcs run)
    position_gain_per_s: 4.0    # a2, a1: above the velocity CBF's alpha, so the filter leaves (41)'s
    velocity_gain_per_s: 8.0    # decisions alone and acts only where (41) and (43) would cross a barrier
  apf:
    obstacle_gain: 60.0         # choice: strong enough that APF clears every obstacle here
    vehicle_gain: 5.0
    influence_m: 8.0
    max_push_mps: 30.0

obstacles:                      # Table 2 (printed)
  - {name: Obstacle1, center_m: [30, 50, 41], radius_m: 7}
  - {name: Obstacle2, center_m: [45, 30, 35], radius_m: 9}
  - {name: Obstacle3, center_m: [50, 60, 45], radius_m: 8}
  - {name: Obstacle4, center_m: [70, 55, 75], radius_m: 12}
  - {name: Obstacle5, center_m: [80, 83, 85], radius_m: 5}

metrics:
  convergence_tolerance_m: 0.5
  convergence_hold_s: 1.0
  avoidance_range_m: 5.0        # choice: Tables 3/4 are over the time any slot is within 5 m of a barrier
