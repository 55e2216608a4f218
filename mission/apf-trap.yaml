# APF goal non-reachability, made real.  The paper claims it on its own
# scenario, but there every final slot is more than 20 m from obstacle 5
# (docs/scheme.md).  Here the leader comes to rest and UAV2's final slot lies
# 0.8 m outside an obstacle's barrier surface, inside APF's influence
# distance: the push balances the pull short of the slot, while the CBF
# constraint is inactive at the slot and lets UAV2 reach it.
# Idealised model as in paper.yaml (no input limits); same disturbance,
# observers, gains and APF tuning.
name: apf-trap
description: Leader glides to a stop; an obstacle sits beside UAV2's final slot.
gravity_mps2: 9.81

run:
  duration_s: 30.0
  control_rate_hz: 50
  plant_substep_s: 0.01
  seed: 0

leader:
  reference:                # rest to rest in 20 s, then hold: the slots stop next to the obstacle
    kind: min_jerk
    start_m: [0, 0, 20]
    goal_m: [60, 0, 20]
    duration_s: 20.0

vehicle_defaults:
  mass_kg: 1.0
  limits: null
  v_floor_mps: 1.0

vehicles:
  - {id: 1, name: UAV1, offset_m: [0, 6, 0],  position_m: [-1.0, 7.0, 20.5]}
  - {id: 2, name: UAV2, offset_m: [0, -6, 0], position_m: [-1.0, -5.0, 19.5]}
  - {id: 3, name: UAV3, offset_m: [-6, 0, 0], position_m: [-7.0, 1.0, 20.0]}

formation:
  edges: [[1, 2], [1, 3], [2, 3], [3, 2]]
  pinned: [1]
  position_gain: [3, 3, 8]
  velocity_gain: [5, 5, 7]
  command_filter_s: 0.05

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
    # The four printed designs (W, Q1..Q4) are all invalid: none gives a
    # Metzler H (`gcs check` rejects them).  Choice (docs/scheme.md): this Q gives
    # A - Q C real distinct eigenvalues {-8, -12, -15}; H = diag of them and
    # W follows from Lemma 2.
    Q: [[10, 3, 0], [1, 10, 0], [0, 1, 15]]
  eso:
    bandwidth_radps: 10         # choice: both ESO poles at -10 rad/s, between the IDO's -8 and -15

safety:
  margin_m: 1.0
  min_separation_m: 2.0
  cbf:
    class_k_gain_per_s: 1.0
    activation_range_m: 20.0
  robust:                       # choice: the robust filter on the input (the default of gcs run)
    position_gain_per_s: 4.0    # a2, a1: above the velocity CBF's alpha, so the filter leaves (41)'s
    velocity_gain_per_s: 8.0    # decisions alone and acts only where (41) and (43) would cross a barrier
  apf:                          # the same tuning as paper.yaml
    obstacle_gain: 60.0
    vehicle_gain: 5.0
    influence_m: 8.0
    max_push_mps: 30.0

obstacles:
  # UAV2's final slot is (60, -6, 20): 5.8 m from this centre, 0.8 m outside the
  # barrier (radius 4 + margin 1).
  - {name: Trap, center_m: [60, -11.8, 20], radius_m: 4}
  # On the way, beside UAV1's path, so that both methods also avoid something.
  - {name: Pillar, center_m: [30, 10.5, 20], radius_m: 3}

metrics:
  convergence_tolerance_m: 0.5
  convergence_hold_s: 1.0
  avoidance_range_m: 5.0
  trapped_vehicle: 2
