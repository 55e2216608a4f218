# The cruise mission (mission/cruise.yaml) over a lossy, late link: every
# packet in each direction is dropped with probability 0-30 % and delayed by
# 0-100 ms.  Each flight's loss pattern follows its own seed (run.seed, which
# link_faults.seed defaults to).
name: cruise-faults
description: >
  Cruise under 0-30 % packet loss and 0-100 ms one-way latency, the robust filter with the IDO.
mission: ../mission/cruise.yaml
flights: 30
seed: 2
sampler: {kind: sobol}
parameters:
  - path: link_faults.loss
    distribution: {kind: uniform, low: 0.0, high: 0.3}
  - path: link_faults.latency_ms
    distribution: {kind: uniform, low: 0.0, high: 100.0}
