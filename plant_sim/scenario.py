"""Build the emulated fleet from a mission file: the plant's side of the mission."""

from __future__ import annotations

import math
from functools import partial

from mission import Mission

from .aircraft import AircraftModel, Px4Fleet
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


def aircraft_model(mission: Mission) -> AircraftModel | None:
    """The vehicles' aircraft models (the px4 profile), or None for the ideal profile's point mass."""
    if not mission.px4_profile:
        return None
    return AircraftModel.of([mission.aircraft(v).si() for v in mission.vehicles])


PLANTS = ("point-mass", "jsbsim")
"""The emulator's dynamics: point-mass (plant_sim.dynamics, plant_sim.aircraft) or jsbsim (plant_sim.jsbsim.plant)."""


def fleet_from_mission(mission: Mission, plant: str = "point-mass"):
    """The point mass of (5) for the ideal profile; for the px4 profile, :class:`Px4Fleet` flying its attitude.

    ``plant="jsbsim"``: :class:`plant_sim.jsbsim.plant.JSBSimPlant`, the mission's vehicles as JSBSim
    Aerosondes (px4 profile only; ValueError for a mission it cannot fly).
    """
    if plant == "jsbsim":
        from .jsbsim.plant import JSBSimPlant  # JSBSim loads only when it flies
        return JSBSimPlant(mission)
    if plant != "point-mass":
        raise ValueError(f"plant must be one of {', '.join(PLANTS)}, got {plant!r}")
    d = mission.disturbance
    model = aircraft_model(mission)
    return (FixedWingFleet if model is None else partial(Px4Fleet, model))(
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
