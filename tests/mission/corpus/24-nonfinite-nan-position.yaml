# BROKEN: a coordinate of .nan
# EXPECT: vehicles[0].position_m[0]
name: corpus
run: {duration_s: 2.0, control_rate_hz: 50, plant_substep_s: 0.01}
leader:
  reference: {kind: straight, start_m: [0, 0, 10], velocity_mps: [1, 0, 0]}
vehicles:
  - {id: 1, name: UAV1, position_m: [.nan, 3, 10], offset_m: [0, 3, 0]}
  - {id: 2, name: UAV2, position_m: [0, -3, 10], offset_m: [0, -3, 0]}
formation:
  edges: [[1, 2]]
  pinned: [1]
  position_gain: [3, 3, 8]
  velocity_gain: [5, 5, 7]
disturbance:
  A: [[0, 1, 0], [-1, 0, 0], [0, -1, 0]]
  B: [[0], [2], [0]]
  C: [[1, 0, 0], [0, 1, 0], [0, 0, 1]]
  input: {kind: sine, amplitude: [1.0], frequency_hz: 0.25}
  input_bound: [2.0]
  initial_state: [0.5, -0.5, 0.3]
  initial_state_bound: {lower: [-1, -1, -1], upper: [1, 1, 1]}
observer:
  ido: {Q: [[10, 3, 0], [1, 10, 0], [0, 1, 15]]}
  eso: {bandwidth_radps: 10}
obstacles:
  - {name: Rock, center_m: [30, 0, 10], radius_m: 5}
link_faults: {loss: 0.1, outages: [{vehicle: 2, start_s: 1.0, duration_s: 0.5}]}
