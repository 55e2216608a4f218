# The paper's formation and obstacle field, scaled to a real small fixed-wing
# aircraft with its limits on.  Horizontal distances are x4 and heights x0.4
# (the paper's 35-degree climb becomes a 4-degree cruise climb), obstacle
# radii x2, and the rectangle of Table 1 becomes 24 m x 12 m.  The leader
# flies a straight cruise path at 18 m/s instead of starting from rest.
# Unlike the paper's point mass this aircraft has drag: with thrust limited
# to [0, T_max] drag is what lets it slow down at all.  Decelerations beyond
# drag, turns beyond 45 deg of bank and pull-ups beyond 3 g saturate; the
# report shows what that costs in clearance and tracking.
# It flies the px4 set-point profile (docs/setpoint-contract.md): the lift in the
# quaternion's pitch through the aircraft's lift curve, the thrust as a throttle,
# through PX4's attitude lag (FW_R_TC = FW_P_TC = 0.4 s).  The formation gains
# are about half the ideal point mass's: at the paper's gains the lag and the
# rate limits make the followers' commands chatter between their limits, and
# the robust flight hits an obstacle (12.6 m deep).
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
    load_factor_min: 0.0         # no push-over: the filter switching between +3 g and -1 g is not flown through the lag
    load_factor_max: 3.0
    stall_speed_mps: 11.0
  v_floor_mps: 1.0
  drag_per_m: 0.0038            # D/m = k V^2: 1.2 m/s^2 at 18 m/s, L/D about 8; the ground station models it too
  cruise_speed_mps: 18.0        # the HOLD loiter's speed, and where the load-factor limit is checked
  setpoint_profile: px4         # flown as PX4 flies SET_ATTITUDE_TARGET: lift in the pitch, thrust as a throttle
  aircraft:
    # The Aerosonde's lift curve (Beard and McLain, Small Unmanned Aircraft, 2012, App. E: C_L0 0.28,
    # C_L_alpha 3.45 /rad, e 0.9 at aspect ratio 15.2, so k = 1/(pi e AR) = 0.023) on a wing sized for 3 kg:
    # S = 0.33 m^2 gives a stall speed of 10.2 m/s at C_L_max 1.4, below the limit of 11 m/s, and 3.1 g at 18 m/s.
    wing_area_m2: 0.33
    lift_coefficient_zero: 0.28
    lift_curve_slope_per_rad: 3.45
    lift_coefficient_max: 1.4
    drag_coefficient_zero: 0.056  # the parasite drag of drag_per_m: 2 m k / (rho S); the Aerosonde's C_D_p is 0.044
    induced_drag_factor: 0.023
    static_thrust_n: 30.0         # T_max(V) = 30 (1 - V / 60): 21 N at 18 m/s, above thrust_max_n
    propeller_speed_mps: 60.0
    motor_time_constant_s: 0.1
    roll_time_constant_s: 0.4     # FW_R_TC (PX4's default)
    pitch_time_constant_s: 0.4    # FW_P_TC (PX4's default)
    roll_limit_deg: 50            # FW_R_LIM
    pitch_limit_max_deg: 30       # FW_P_LIM_MAX
    pitch_limit_min_deg: -30      # FW_P_LIM_MIN
    roll_rate_max_degps: 70       # FW_R_RMAX
    pitch_rate_max_up_degps: 60   # FW_P_RMAX_POS
    pitch_rate_max_down_degps: 60 # FW_P_RMAX_NEG

# In formation at cruise speed, 1.5-2.5 m off each slot.
vehicles:
  - {id: 1, name: UAV1, offset_m: [0, 12, 6], position_m: [-42.0, -27.0, 3.0], velocity_mps: [12.696, 12.696, 1.270]}
  - {id: 2, name: UAV2, offset_m: [0, -12, 6], position_m: [-39.0, -53.5, 1.0], velocity_mps: [12.696, 12.696, 1.270]}
  - {id: 3, name: UAV3, offset_m: [0, 12, -6], position_m: [-41.0, -29.0, -8.5], velocity_mps: [12.696, 12.696, 1.270]}
  - {id: 4, name: UAV4, offset_m: [0, -12, -6], position_m: [-38.5, -51.0, -11.0], velocity_mps: [12.696, 12.696, 1.270]}

formation:
  edges: [[2, 1], [3, 1], [1, 2], [4, 2], [1, 3], [4, 3], [2, 4], [3, 4]]
  pinned: [1]
  position_gain: [1.5, 1.5, 3]   # lower than an ideal point mass takes: the attitude lags by 0.4 s
  velocity_gain: [3, 3, 4]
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
    # Metzler H (`gcs check` rejects them).  Choice (docs/scheme.md): this Q gives
    # A - Q C real distinct eigenvalues {-8, -12, -15}; H = diag of them and
    # W follows from Lemma 2.
    Q: [[10, 3, 0], [1, 10, 0], [0, 1, 15]]
    # What the attitude lag's prediction leaves of the acceleration, stated: measured at most 0.044 m/s^2
    # (docs/setpoint-contract.md); the IDO widens by it and the robust filter counts it as disturbance.
    model_error_mps2: [0.05, 0.05, 0.05]
  eso:
    bandwidth_radps: 10         # choice: both ESO poles at -10 rad/s, between the IDO's -8 and -15

safety:
  margin_m: 1.5                 # a margin for the task: GPS-grade position error plus the wingspan
  min_separation_m: 5.0
  cbf:
    # An aircraft that cannot brake must turn or climb away, and it needs room: at 18 m/s a 45-degree turn
    # has a 33 m radius and the attitude lag adds 7 m.  With h = d^2 - D^2 the row h' >= -alpha h binds
    # about 2 V / alpha ahead, 72 m at alpha 0.5 (28 m at 1.0: the robust filter then finds no input on
    # 64 steps at obstacle 5).  Its forward-speed row keeps the safe velocity at V_min or more along the flight
    # direction, so it turns instead of slowing below stall.
    class_k_gain_per_s: 0.5
    activation_range_m: 80.0    # beyond the 62 m gap at which a row starts to bind
  robust:
    # Gains for an aircraft that cannot brake: psi1 = h' + a2 h >= 0 becomes active about 2 V / a2 from an
    # obstacle it flies at (36 m at 18 m/s), farther than its 33 m turn radius at 45 degrees of bank needs to
    # turn away.  At the defaults (2, 4) it is active at 18 m: UAV1 crosses obstacle 5's barrier by 2.6 m and
    # touches the obstacle (every step that gave is reported, but it is not safe).
    position_gain_per_s: 1.0
    velocity_gain_per_s: 2.0
    speed_gain_per_s: 3.0         # V_min approached at 3/s: the sampled-data tightening eps_v then lifts the
                                  # floor the filter keeps to sqrt(V_min^2 + eps_v / a_v), less than at 1/s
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
