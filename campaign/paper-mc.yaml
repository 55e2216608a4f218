# Monte Carlo of the paper mission (mission/paper.yaml): the disturbance's
# input amplitude up to w* = 2 and its phase, its initial state within the
# bound the ground station is told, and start errors of up to 3 m per axis.
name: paper-mc
description: >
  The paper mission over its disturbance (amplitude up to w*, phase, initial
  state) and start errors of up to 3 m per axis, the robust filter with the IDO.
mission: ../mission/paper.yaml
flights: 50
seed: 1
sampler: {kind: random}
parameters:
  - path: disturbance.input.amplitude[0]
    distribution: {kind: uniform, low: 0.0, high: 2.0}     # up to w* = input_bound
  - path: disturbance.input.phase_deg
    distribution: {kind: uniform, low: 0.0, high: 360.0}
  - path: disturbance.initial_state
    distribution: {kind: uniform, low: -1.0, high: 1.0}    # within initial_state_bound
  - path: vehicles[*].position_m
    mode: add
    distribution: {kind: uniform, low: -3.0, high: 3.0}    # start error, per vehicle and axis
