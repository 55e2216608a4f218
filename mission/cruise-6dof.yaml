# cruise.yaml's formation and obstacle field for the Aerosonde (13.5 kg, 2.9 m span) at 25 m/s, the
# airframe of the JSBSim plant (docs/jsbsim.md): every length x25/18 (the speed's ratio), so that the
# field comes at the same times.  Fly it on JSBSim with `gcs run mission/cruise-6dof.yaml --plant jsbsim`;
# without --plant it flies on the point-mass px4 profile of the same aircraft block.
name: cruise-6dof
description: cruise.yaml's formation and obstacles for four Aerosondes at 25 m/s, with gusts; flies on JSBSim (--plant jsbsim) or the point mass.
gravity_mps2: 9.81

run:
  duration_s: 45.0          # 11 s after obstacle 5, to show the re-convergence
  control_rate_hz: 50
  plant_substep_s: 0.01
  seed: 0

leader:
  reference:
    kind: straight
    start_m: [-55.6, -55.6, -5.6]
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
    # S, C_L0, C_L_alpha and rho against JSBSim's.
    wing_area_m2: 0.55
    lift_coefficient_zero: 0.28
    lift_curve_slope_per_rad: 3.45
    lift_coefficient_max: 1.6     # JSBSim's 1.632 at 23.6 deg
    drag_coefficient_zero: 0.0437 # C_D_p
    induced_drag_factor: 0.0232   # 1 / (pi e AR), e = 0.9, AR = b^2 / S = 15.2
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
  - {id: 1, name: UAV1, offset_m: [0, 15, 7.5], position_m: [-58.3, -37.5, 4.2], velocity_mps: [17.633, 17.633, 1.764]}
  - {id: 2, name: UAV2, offset_m: [0, -15, 7.5], position_m: [-54.2, -74.3, 1.4], velocity_mps: [17.633, 17.633, 1.764]}
  - {id: 3, name: UAV3, offset_m: [0, 15, -7.5], position_m: [-56.9, -40.3, -11.8], velocity_mps: [17.633, 17.633, 1.764]}
  - {id: 4, name: UAV4, offset_m: [0, -15, -7.5], position_m: [-53.5, -70.8, -15.3], velocity_mps: [17.633, 17.633, 1.764]}

formation:
  edges: [[2, 1], [3, 1], [1, 2], [4, 2], [1, 3], [4, 3], [2, 4], [3, 4]]
  pinned: [1]
  position_gain: [1.5, 1.5, 3]
  velocity_gain: [3, 3, 4]
  command_filter_s: 0.05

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
    Q: [[10, 3, 0], [1, 10, 0], [0, 1, 15]]
    model_error_mps2: [0.05, 0.05, 0.05]
  eso:
    bandwidth_radps: 10

safety:
  margin_m: 8.0
  min_separation_m: 5.0
  cbf:
    class_k_gain_per_s: 1.0
    activation_range_m: 55.0
  apf:
    obstacle_gain: 1070.0
    vehicle_gain: 107.0
    influence_m: 28.0
    max_push_mps: 40.0

obstacles:                      # cruise.yaml's, x25/18
  - {name: Obstacle1, center_m: [166.7, 277.8, 22.8], radius_m: 19.4}
  - {name: Obstacle2, center_m: [250.0, 166.7, 19.4], radius_m: 25.0}
  - {name: Obstacle3, center_m: [277.8, 333.3, 25.0], radius_m: 22.2}
  - {name: Obstacle4, center_m: [388.9, 305.6, 41.7], radius_m: 33.3}
  - {name: Obstacle5, center_m: [444.4, 461.1, 47.2], radius_m: 13.9}

metrics:
  convergence_tolerance_m: 1.0
  convergence_hold_s: 1.0
  avoidance_range_m: 14.0
