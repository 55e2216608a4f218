# The paper's formation and obstacle field, scaled to a real small fixed-wing
# aircraft with its limits on.  Horizontal distances are x4 and heights x0.4
# (the paper's 35-degree climb becomes a 4-degree cruise climb), obstacle
# radii x2, and the rectangle of Table 1 becomes 24 m x 12 m.  The leader
# flies a straight cruise path at 18 m/s instead of starting from rest.
# Unlike the paper's point mass this aircraft has drag: with thrust limited
# to [0, T_max] drag is what lets it slow down at all.  Decelerations beyond
# drag, turns beyond 45 deg of bank and pull-ups beyond 3 g saturate; the
# report shows what that costs in clearance and tracking.
name: cruise
description: Paper formation and obstacles scaled to an 18 m/s, 3 kg fixed-wing with bank, load-factor, thrust and stall limits.
gravity_mps2: 9.81

run:
  duration_s: 45.0          # 11 s after obstacle 5, to show the re-convergence
  control_rate_hz: 50
  plant_substep_s: 0.01
  seed: 0

leader:
  reference:
    kind: straight
    start_m: [-40.0, -40.0, -4.0]
    velocity_mps: [12.696, 12.696, 1.270]    # 18 m/s along (4, 4, 0.4)

vehicle_defaults:
  mass_kg: 3.0                  # a small fixed-wing of about 3 kg
  limits:
    thrust_max_n: 20.0          # thrust to weight about 0.7
    reverse_thrust: false       # 0 <= T <= T_max
    bank_max_deg: 45
    load_factor_min: -1.0
    load_factor_max: 3.0
    stall_speed_mps: 11.0
  v_floor_mps: 1.0
  drag_per_m: 0.0038            # D/m = k V^2: 1.2 m/s^2 at 18 m/s, L/D about 8; the ground station models it too

# In formation at cruise speed, 1.5-2.5 m off each slot.
vehicles:
  - {id: 1, name: UAV1, offset_m: [0, 12, 6], position_m: [-42.0, -27.0, 3.0], velocity_mps: [12.696, 12.696, 1.270]}
  - {id: 2, name: UAV2, offset_m: [0, -12, 6], position_m: [-39.0, -53.5, 1.0], velocity_mps: [12.696, 12.696, 1.270]}
  - {id: 3, name: UAV3, offset_m: [0, 12, -6], position_m: [-41.0, -29.0, -8.5], velocity_mps: [12.696, 12.696, 1.270]}
  - {id: 4, name: UAV4, offset_m: [0, -12, -6], position_m: [-38.5, -51.0, -11.0], velocity_mps: [12.696, 12.696, 1.270]}

formation:
  edges: [[2, 1], [3, 1], [1, 2], [4, 2], [1, 3], [4, 3], [2, 4], [3, 4]]
  pinned: [1]
  position_gain: [3, 3, 8]
  velocity_gain: [5, 5, 7]
  command_filter_s: 0.05

disturbance:
  A: [[0, 1, 0], [-1, 0, 0], [0, -1, 0]]   # printed
  B: [[0], [0.5], [0]]                     # the paper's B / 4: gusts of about 0.1 g for a 3 kg aircraft, not 0.35 g
  C: [[1, 0, 0], [0, 1, 0], [0, 0, 1]]     # printed
  input: {kind: sine, amplitude: [1.0], frequency_hz: 0.25}   # w = sin(0.5 pi t) (printed)
  input_bound: [2.0]                       # w* = 2 (printed)
  initial_state: [0.2, -0.2, 0.1]          # choice, scaled with B
  initial_state_bound:                     # choice: what the ground station is told about delta(0)
    lower: [-0.5, -0.5, -0.5]
    upper: [0.5, 0.5, 0.5]

observer:
  ido:
    # The four printed designs (W, Q1..Q4) are all invalid: none gives a
    # Metzler H (`gcs check` rejects them).  Choice (NOTES.md): this Q gives
    # A - Q C real distinct eigenvalues {-8, -12, -15}; H = diag of them and
    # W follows from Lemma 2.
    Q: [[10, 3, 0], [1, 10, 0], [0, 1, 15]]
  eso:
    bandwidth_radps: 10         # choice: both ESO poles at -10 rad/s, between the IDO's -8 and -15

safety:
  margin_m: 6.0                 # 3 m is not enough with these limits (the barrier leaks ~3 m: collisions); 6 m is
  min_separation_m: 5.0
  cbf:
    class_k_gain_per_s: 1.0
    activation_range_m: 40.0
  apf:
    obstacle_gain: 400.0        # scaled with the field (k ~ length^3 / time)
    vehicle_gain: 40.0
    influence_m: 20.0
    max_push_mps: 30.0

obstacles:                      # Table 2, positions x(4, 4, 0.4), radii x2
  - {name: Obstacle1, center_m: [120, 200, 16.4], radius_m: 14}
  - {name: Obstacle2, center_m: [180, 120, 14.0], radius_m: 18}
  - {name: Obstacle3, center_m: [200, 240, 18.0], radius_m: 16}
  - {name: Obstacle4, center_m: [280, 220, 30.0], radius_m: 24}
  - {name: Obstacle5, center_m: [320, 332, 34.0], radius_m: 10}

metrics:
  convergence_tolerance_m: 1.0
  convergence_hold_s: 1.0
  avoidance_range_m: 10.0
