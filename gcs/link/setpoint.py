"""Encoding (T, L, mu) as SET_ATTITUDE_TARGET: the ground station's half of the set-point contract.

Each vehicle gets, at the control rate, addressed to its own system id and
component 1 (README, "The set-point contract"):

* the attitude quaternion of (mu, chi, gamma), see :mod:`.frames`;
* the lift as a body pitch-rate feed-forward
  ``q = (g / V_f) (n - cos(gamma) cos(mu))`` with load factor
  ``n = L / (m g)`` and ``V_f = max(V, v_floor)``, so the mapping stays
  invertible from rest.  The vehicle decodes it with its own speed, once on
  receipt, and holds the load factor until the next set-point;
* the thrust normalised by the vehicle's thrust scale, in [0, 1], or in
  [-1, 1] for a vehicle that declares reverse thrust;
* ``type_mask`` marking roll rate and yaw rate as ignored.

pymavlink 2.4.50's ``common`` dialect has no ``thrust_body`` field, so it is
not used.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from mission import Mission

from ..control.model import Allocation
from . import frames

TYPE_MASK = (mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE
             | mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE)
"""Roll and yaw rate ignored; the pitch rate carries the lift."""


@dataclass(frozen=True)
class SetpointScales:
    """Per-vehicle constants of the encoding, arrays of shape (N,)."""

    mass: np.ndarray
    thrust_scale: np.ndarray
    """N per unit of MAVLink's normalised thrust."""
    reverse_thrust: np.ndarray
    v_floor: float
    g: float

    @classmethod
    def of(cls, mission: Mission) -> SetpointScales:
        vs = mission.vehicles
        return cls(mass=np.array([mission.mass(v) for v in vs]),
                   thrust_scale=np.array([mission.thrust_scale(v) for v in vs]),
                   reverse_thrust=np.array([mission.limits_si(v)["reverse_thrust"] for v in vs]),
                   v_floor=mission.vehicle_defaults.v_floor_mps, g=mission.gravity_mps2)


@dataclass
class Setpoints:
    """The wire fields of N SET_ATTITUDE_TARGET messages, float32 as MAVLink carries them."""

    quaternion: np.ndarray
    """(N, 4) [w, x, y, z]."""
    body_pitch_rate: np.ndarray
    """(N,) rad/s."""
    thrust: np.ndarray
    """(N,) normalised."""


def encode(command: Allocation, course, flight_path_angle, speed, scales: SetpointScales) -> Setpoints:
    """The set-point fields of (T, L, mu) flown in the direction (chi, gamma) at speed V, for N vehicles."""
    gamma = np.asarray(flight_path_angle, dtype=float)
    mu = np.asarray(command.bank, dtype=float)
    load = np.asarray(command.lift, dtype=float) / (scales.mass * scales.g)
    v_f = np.maximum(np.asarray(speed, dtype=float), scales.v_floor)
    rate = scales.g / v_f * (load - np.cos(gamma) * np.cos(mu))
    low = np.where(scales.reverse_thrust, -1.0, 0.0)
    thrust = np.clip(np.asarray(command.thrust, dtype=float) / scales.thrust_scale, low, 1.0)
    f32 = np.float32
    return Setpoints(quaternion=frames.quaternion_from_wind(mu, course, gamma).astype(f32),
                     body_pitch_rate=rate.astype(f32), thrust=thrust.astype(f32))


def held(sp: Setpoints, speed, scales: SetpointScales) -> Allocation:
    """What the vehicles will hold after decoding ``sp`` at speed V: the wire's rounding and thrust range included."""
    mu, _, gamma = frames.wind_from_quaternion(sp.quaternion)
    v_f = np.maximum(np.asarray(speed, dtype=float), scales.v_floor)
    load = sp.body_pitch_rate.astype(float) * v_f / scales.g + np.cos(gamma) * np.cos(mu)
    return Allocation(thrust=sp.thrust.astype(float) * scales.thrust_scale,
                      lift=load * scales.mass * scales.g, bank=mu)


def message(sp: Setpoints, i: int, target_system: int,
            time_boot_ms: int) -> mavlink.MAVLink_set_attitude_target_message:
    """The SET_ATTITUDE_TARGET of vehicle ``i`` addressed to ``target_system``, component 1."""
    return mavlink.MAVLink_set_attitude_target_message(
        time_boot_ms & 0xFFFFFFFF, target_system, 1, TYPE_MASK, sp.quaternion[i].tolist(),
        0.0, float(sp.body_pitch_rate[i]), 0.0, float(sp.thrust[i]))
