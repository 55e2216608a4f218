# The falsifier on the cruise mission's obstacle field: each obstacle centre
# moves by up to 25 m east and north and 5 m up or down (mission/cruise.yaml's
# obstacles are 10-24 m in radius), and the cross-entropy method searches
# for the placement with the smallest barrier value.
name: falsify-cruise
description: >
  Cross-entropy search over cruise's obstacle positions for the smallest barrier value.
mission: ../mission/cruise.yaml
flights: 36
seed: 3
sampler: {kind: falsifier, population: 6, elite_fraction: 0.34, smoothing: 0.7}
parameters:
  - path: obstacles[*].center_m[0]
    mode: add
    distribution: {kind: uniform, low: -25.0, high: 25.0}
  - path: obstacles[*].center_m[1]
    mode: add
    distribution: {kind: uniform, low: -25.0, high: 25.0}
  - path: obstacles[*].center_m[2]
    mode: add
    distribution: {kind: uniform, low: -5.0, high: 5.0}
