# cruise.yaml's formation and obstacle field for the Aerosonde (13.5 kg, 2.9 m span) at 25 m/s, the
# airframe of the JSBSim plant (docs/jsbsim.md).  The field's distances are x(25/18)^2, as the turn
# radius grows with the square of the speed, so the avoidance asks as much of the turn as cruise.yaml's
# does; the radii are x25/18 and the formation's offsets x1.25; times are x25/18.  Fly it on JSBSim with
# `gcs run mission/cruise-6dof.yaml --plant jsbsim`; without --plant it flies on the point-mass px4
# profile of the same aircraft block.
name: cruise-6dof
description: cruise.yaml's formation and obstacles for four Aerosondes at 25 m/s, with gusts; flies on JSBSim (--plant jsbsim) or the point mass.
gravity_mps2: 9.81

run:
  duration_s: 55.0          # 15 s after obstacle 5, to show the re-convergence
  control_rate_hz: 50
  plant_substep_s: 0.01
  seed: 0

leader:
  reference:
    kind: straight
    start_m: [-77.2, -77.2, -7.7]
    velocity_mps: [17.633, 17.633, 1.764]    # 25 m/s along (4, 4, 0.4)

vehicle_defaults:
  mass_kg: 13.5                 # the Aerosonde (Beard and McLain 2012, table E.2), as JSBSim flies it
  limits:
    thrust_max_n: 30.0          # below T_max(V) of the aircraft block up to 28 m/s
    reverse_thrust: false
    bank_max_deg: 45
    load_factor_min: 0.0
    load_factor_max: 2.0        # C_L_max 1.6 carries 2.4 g at 25 m/s
    stall_speed_mps: 17.0       # JSBSim's wing stalls at 15.9 m/s (C_L_max 1.632)
  v_floor_mps: 1.0
  drag_per_m: 0.00104           # the parasite drag C_D_p rho S / (2 m): 0.65 m/s^2 at 25 m/s
  cruise_speed_mps: 25.0
  setpoint_profile: px4
  aircraft:
    # The Aerosonde of plant_sim/jsbsim/aircraft/aerosonde/aerosonde.xml; --plant jsbsim checks the mass,
    # S and rho against JSBSim's.  The lift curve and the polar are the trimmed aircraft's, fitted to
    # JSBSim's level trims at 18-30 m/s (the elevator's lift, C_L_delta_e = -0.36, and the thrust's
    # included): C_L = 0.2955 + 3.814 alpha within 0.0016, C_D = 0.0435 + 0.021 C_L^2 within 0.0002.
    # The file's own C_L0 = 0.28, C_L_alpha = 3.45 leave 0.7 m/s^2 of lift unexplained in cruise.
    wing_area_m2: 0.55
    lift_coefficient_zero: 0.2955
    lift_curve_slope_per_rad: 3.814
    lift_coefficient_max: 1.6     # JSBSim's wing: 1.632 at 23.6 deg
    drag_coefficient_zero: 0.0435
    induced_drag_factor: 0.021
    # T_max(V) = 180 (1 - V / 34): 48 N at 25 m/s, below the propeller's full-throttle thrust
    # (63 N at 25 m/s, 0 at 34 m/s); the vehicle's motor controller realises it on JSBSim.
    static_thrust_n: 180.0
    propeller_speed_mps: 34.0
    motor_time_constant_s: 0.1
    air_density_kgpm3: 1.168      # JSBSim's standard atmosphere at 488 m
    roll_time_constant_s: 0.4     # FW_R_TC
    pitch_time_constant_s: 0.4    # FW_P_TC
    roll_limit_deg: 50
    pitch_limit_max_deg: 30
    pitch_limit_min_deg: -30
    roll_rate_max_degps: 70
    pitch_rate_max_up_degps: 60
    pitch_rate_max_down_degps: 60

vehicles:
  - {id: 1, name: UAV1, offset_m: [0, 15, 7.5], position_m: [-79.9, -59.1, 2.1], velocity_mps: [17.633, 17.633, 1.764]}
  - {id: 2, name: UAV2, offset_m: [0, -15, 7.5], position_m: [-75.8, -95.9, -0.7], velocity_mps: [17.633, 17.633, 1.764]}
  - {id: 3, name: UAV3, offset_m: [0, 15, -7.5], position_m: [-78.5, -61.9, -13.9], velocity_mps: [17.633, 17.633, 1.764]}
  - {id: 4, name: UAV4, offset_m: [0, -15, -7.5], position_m: [-75.1, -92.4, -17.4], velocity_mps: [17.633, 17.633, 1.764]}

formation:
  edges: [[2, 1], [3, 1], [1, 2], [4, 2], [1, 3], [4, 3], [2, 4], [3, 4]]
  pinned: [1]
  position_gain: [0.5, 0.5, 1]    # a third of cruise.yaml's: the Aerosonde turns and climbs less readily
  velocity_gain: [1, 1, 1.5]
  command_filter_s: 0.2

disturbance:                    # cruise.yaml's gusts: up to about 0.1 g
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
    # A - Q C = diag(-3, -4, -5) (H, Metzler).  Slower than cruise.yaml's -8, -12, -15: on JSBSim that
    # faster IDO, its estimate fed back through (43), drives a 2.5 Hz lateral oscillation of about 1 m/s^2.
    Q: [[3, 1, 0], [-1, 4, 0], [0, -1, 5]]
    # The plant's departure from F + G u along the ramp (benchmarks/model_error.py, per control period).
    # On JSBSim in formation cruise and around obstacles 1-4: at most 0.09, 0.09, 0.34 m/s^2 (the stated
    # bound covers it).  Not covered: the first second (up to 1.3, 1.3, 2.1) and the avoidance of
    # obstacle 5 (up to 2.3, 1.8, 4.1); stating those ([2.5, 2, 4.5]) makes the robust filter lose the
    # formation on both plants.  On the point mass: at most 0.02 m/s^2.
    model_error_mps2: [0.1, 0.1, 0.35]
  eso:
    bandwidth_radps: 10

safety:
  margin_m: 8.0
  min_separation_m: 5.0
  cbf:
    class_k_gain_per_s: 1.0
    activation_range_m: 75.0
  apf:
    obstacle_gain: 1070.0
    vehicle_gain: 107.0
    influence_m: 28.0
    max_push_mps: 40.0
  robust:
    # the filter keeps each answer within what PX4's attitude lag reaches in a period and its barriers for the
    # ramp flown to it, so the guarantee covers the input applied, not the command (docs/robust-filter.md)
    autopilot_lag: true

obstacles:                      # cruise.yaml's: centres x(25/18)^2, radii x25/18
  - {name: Obstacle1, center_m: [231.5, 385.8, 31.6], radius_m: 19.4}
  - {name: Obstacle2, center_m: [347.2, 231.5, 27.0], radius_m: 25.0}
  - {name: Obstacle3, center_m: [385.8, 463.0, 34.7], radius_m: 22.2}
  - {name: Obstacle4, center_m: [540.1, 424.4, 57.9], radius_m: 33.3}
  - {name: Obstacle5, center_m: [610.2, 647.5, 65.6], radius_m: 13.9}   # 10 m further left of the path than scaled
