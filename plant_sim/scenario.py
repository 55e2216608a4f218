"""Build the emulated fleet from a mission file: the plant's side of the mission."""

from __future__ import annotations

import math

from mission import Mission

from .dynamics import ConstantInput, FixedWingFleet, RandomInput, SineInput, VehicleLimits


def vehicle_limits(mission: Mission) -> list[VehicleLimits]:
    return [VehicleLimits(**mission.limits_si(v)) for v in mission.vehicles]


def disturbance_input(mission: Mission):
    """The true w(t) of the exosystem, which only the plant knows."""
    n = len(mission.vehicles)
    d = mission.disturbance
    spec = d.input
    if spec.kind == "sine":
        return SineInput(n, spec.amplitude, 2 * math.pi * spec.frequency_hz, math.radians(spec.phase_deg))
    if spec.kind == "constant":
        return ConstantInput(n, spec.value)
    seed = mission.run.seed if spec.seed is None else spec.seed
    return RandomInput(n, d.input_bound, spec.hold_s, seed, period_s=mission.run.duration_s + 60.0)


def fleet_from_mission(mission: Mission) -> FixedWingFleet:
    d = mission.disturbance
    return FixedWingFleet(
        mass=[mission.mass(v) for v in mission.vehicles],
        limits=vehicle_limits(mission),
        position=[v.position_m for v in mission.vehicles],
        velocity=[v.velocity_mps for v in mission.vehicles],
        A=d.A, B=d.B, C=d.C,
        delta0=[mission.delta0(v) for v in mission.vehicles],
        disturbance_input=disturbance_input(mission),
        g=mission.gravity_mps2,
        v_floor=mission.vehicle_defaults.v_floor_mps,
        heading=mission.leader.initial_heading(),
        drag_per_m=mission.vehicle_defaults.drag_per_m,
    )
