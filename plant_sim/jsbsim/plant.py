"""The JSBSim fleet behind the emulator: the face of :class:`plant_sim.aircraft.Px4Fleet` on a 6-DOF Aerosonde.

:class:`JSBSimPlant` is what :class:`plant_sim.emulator.Emulator` flies with
``plant="jsbsim"``: the same attributes and methods the emulator uses of the
point-mass px4 fleet (``position``, ``velocity``, ``delta``, ``size``,
``mass``, ``drag``, ``limits``, ``g``, ``v_floor``, ``time``, ``trace``,
:meth:`~JSBSimPlant.flight_path`, :meth:`~JSBSimPlant.disturbance`,
``throttle``, ``bank``, :meth:`~JSBSimPlant.body_euler`,
:meth:`~JSBSimPlant.attitude_of`, :meth:`~JSBSimPlant.set_attitude_setpoint`,
:meth:`~JSBSimPlant.advance`), with every state read from JSBSim.

- **The airframe is JSBSim's Aerosonde** (:mod:`plant_sim.jsbsim.airframe`),
  so the mission must fly the px4 profile and its aircraft must describe the
  Aerosonde: :func:`mission_problems` checks the mass, the wing area and
  the air density against JSBSim's own.  The aerodynamic coefficients of the
  mission's aircraft block (the lift curve, C_L_max, the drag polar, the
  thrust law) are what the ground station believes (``cruise-6dof.yaml``
  states the Aerosonde's trimmed lift curve and polar, fitted to JSBSim's
  level trims); where they differ from JSBSim the difference is model error,
  which the mission states (``observer.ido.model_error_mps2``).
- **The autopilot** is PX4's (:mod:`plant_sim.jsbsim.autopilot`) with the
  mission's FW_R_TC, FW_P_TC, attitude limits and rate limits; its rate
  gains are identified from the airframe.
- **The throttle** of a set-point is the mission's: the thrust it stands for
  is ``delta_t T_static max(0, 1 - V / V_prop)`` with the aircraft block's
  T_static and V_prop, after the motor lag (``motor_time_constant_s``).  The
  vehicle's motor controller turns it into the JSBSim throttle that gives
  this thrust from the propeller law of the airframe file at the current
  airspeed (a thrust-linearising motor controller, as PX4's THR_MDL_FAC
  linearises a motor's static thrust), capped at full throttle.
- **The disturbance** of the mission's exosystem, ``d = C delta`` with
  ``delta' = A delta + B w(t)`` as in :class:`plant_sim.dynamics.FixedWingFleet`,
  acts as an external force ``m d`` at each centre of gravity, through
  JSBSim's external reactions.  It is integrated by RK4 over each autopilot
  period and the force held at the period's mean (trapezoid) value.
  :meth:`disturbance` is that ``C delta`` (what DEBUG_VECT "DIST" carries).
- **Time**: JSBSim runs at 200 Hz and the autopilot at 100 Hz, so that a
  control period of 10, 20, 50 or 100 Hz is a whole number of steps; an
  advance of any other length ends at the JSBSim step nearest its end.
  ``trace``, when a list, gets the positions at every autopilot step.
- **Frozen aircraft**: ``advance(dt, substep, frozen=mask)`` leaves the
  masked aircraft where they are (JSBSim, autopilot and exosystem stand
  still), as the emulator keeps its disarmed vehicles.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from mission import Mission, Problem, locate

from ..aircraft import AircraftModel, AttitudeSetPoints, wind_bank
from ..dynamics import VehicleLimits
from .airframe import Airframe, TrimError
from .autopilot import identify_gains
from .fleet import JSBSimFleet
from .frames import FT

JSBSIM_RATE_HZ = 200.0
LOOP_RATE_HZ = 100.0
TOLERANCE = 0.02
"""Relative tolerance of the checks of the mission's aircraft against the airframe's."""


def _aircraft_key(mission: Mission, k: int, field: str) -> str:
    v = mission.vehicles[k]
    where = f"vehicles[{k}].aircraft" if v.aircraft is not None else "vehicle_defaults.aircraft"
    return f"{where}.{field}"


def _mass_key(mission: Mission, k: int) -> str:
    return f"vehicles[{k}].mass_kg" if mission.vehicles[k].mass_kg is not None else "vehicle_defaults.mass_kg"


def mission_problems(mission: Mission, file: str) -> list[Problem]:
    """Why the mission cannot fly on the JSBSim Aerosonde, one :class:`mission.Problem` each (empty: it can)."""
    if not mission.px4_profile:
        key = "vehicle_defaults.setpoint_profile"
        return [Problem(file, key, f"{mission.vehicle_defaults.setpoint_profile!r}: the JSBSim plant flies only the "
                                   "px4 set-point profile (the Aerosonde under PX4's attitude loop); set px4 and "
                                   "an aircraft block that describes the Aerosonde (docs/jsbsim.md)", locate(file, key))]
    airframe = Airframe(altitude=mission.home.altitude_m + float(np.mean([v.position_m[2] for v in mission.vehicles])))
    rho = airframe.air_density()
    problems: list[Problem] = []

    def off(value: float, truth: float) -> bool:
        return abs(value - truth) > TOLERANCE * abs(truth)

    blocks = [mission.aircraft(v).si() for v in mission.vehicles]
    if any(b != blocks[0] for b in blocks):
        key = "vehicles"
        problems.append(Problem(file, key, "the JSBSim plant flies every vehicle with one autopilot tuning: give "
                                           "them all the same aircraft block", locate(file, key)))
    seen: set[str] = set()
    for k, v in enumerate(mission.vehicles):
        a = mission.aircraft(v)
        checks = [(_mass_key(mission, k), mission.mass(v), airframe.mass, "kg", "mass"),
                  (_aircraft_key(mission, k, "wing_area_m2"), a.wing_area_m2, airframe.wing_area, "m^2", "wing area"),
                  (_aircraft_key(mission, k, "air_density_kgpm3"), a.air_density_kgpm3, rho, "kg/m^3",
                   f"air density at the start altitude ({airframe.altitude:.0f} m)")]
        for key, value, truth, unit, what in checks:
            if key not in seen and off(value, truth):
                seen.add(key)
                problems.append(Problem(file, key, f"{value:g} {unit}".strip() + f", but the JSBSim Aerosonde's "
                                        f"{what} is {truth:.4g} {unit}".rstrip() + f" (within {TOLERANCE:.0%}): the "
                                        "mission's aircraft must describe the airframe JSBSim flies", locate(file, key)))
        speed = math.hypot(*v.velocity_mps)
        try:
            airframe.trim(speed)
        except TrimError as exc:
            key = f"vehicles[{k}].velocity_mps"
            problems.append(Problem(file, key, f"{speed:.2f} m/s: the JSBSim Aerosonde starts in level trim at its "
                                               f"speed, and {' '.join(str(exc).split())}", locate(file, key)))
    return problems


class JSBSimPlant(AttitudeSetPoints):
    """A mission's vehicles as JSBSim Aerosondes under PX4's attitude loop (module docstring).

    Raises ValueError for a mission that :func:`mission_problems` rejects.
    """

    flies_attitude = True
    """It flies attitude set-points (roll, pitch, throttle), as :class:`plant_sim.aircraft.Px4Fleet` does."""
    keeps_frozen = True
    """``advance(..., frozen=mask)`` keeps the masked aircraft still itself."""

    def __init__(self, mission: Mission):
        problems = mission_problems(mission, "mission")
        if problems:
            raise ValueError("; ".join(f"{p.key}: {p.message}" for p in problems))
        vehicles = mission.vehicles
        n = len(vehicles)
        self.model = AircraftModel.of([mission.aircraft(v).si() for v in vehicles])
        self.limits = [VehicleLimits(**mission.limits_si(v)) for v in vehicles]
        self.mass = np.array([mission.mass(v) for v in vehicles], dtype=float)
        self.g = float(mission.gravity_mps2)
        self.v_floor = float(mission.vehicle_defaults.v_floor_mps)
        self.drag = np.full(n, float(mission.vehicle_defaults.drag_per_m))
        d = mission.disturbance
        self.A, self.B, self.C = (np.atleast_2d(np.asarray(x, dtype=float)) for x in (d.A, d.B, d.C))
        from ..scenario import disturbance_input
        self.w = disturbance_input(mission)
        self.delta = np.array([mission.delta0(v) for v in vehicles], dtype=float).reshape(n, self.A.shape[0])
        a, m = mission.aircraft(vehicles[0]), self.model
        home = (mission.home.latitude_deg, mission.home.longitude_deg, mission.home.altitude_m)
        positions = np.array([v.position_m for v in vehicles], dtype=float)
        airframe = Airframe(altitude=home[2] + float(np.mean(positions[:, 2])))
        parameters = dataclasses.replace(
            identify_gains(airframe, roll_time_constant=a.roll_time_constant_s,
                           pitch_time_constant=a.pitch_time_constant_s),
            roll_limit=float(m.roll_limit_rad[0]), pitch_limit_max=float(m.pitch_limit_max_rad[0]),
            pitch_limit_min=float(m.pitch_limit_min_rad[0]), roll_rate_max=float(m.roll_rate_max_radps[0]),
            pitch_rate_max_up=float(m.pitch_rate_max_up_radps[0]),
            pitch_rate_max_down=float(m.pitch_rate_max_down_radps[0]))
        fdm = airframe.fdm
        self._prop = 0.5 * fdm["aero/coef/S_prop_m2"] * fdm["aero/coef/C_prop"]  # times rho: N per (m/s)^2
        self._k_motor = fdm["aero/coef/k_motor_mps"]
        self._static, self._v_prop = float(m.static_thrust_n[0]), float(m.propeller_speed_mps[0])
        self.jsbsim = JSBSimFleet(positions, [v.velocity_mps for v in vehicles], home, parameters=parameters,
                                  jsbsim_rate=JSBSIM_RATE_HZ, loop_rate=LOOP_RATE_HZ,
                                  motor_time_constant=float(m.motor_time_constant_s[0]),
                                  motor_command=self._motor_command)
        """The JSBSim aircraft themselves."""
        self._rho = [fdm_["atmosphere/rho-slugs_ft3"] * 515.378818 for fdm_ in self.jsbsim._fdms]
        for i, trim in enumerate(self.jsbsim.trims):  # the trim's thrust as the mission's throttle
            speed = trim.airspeed
            thrust = self._rho[i] * self._prop * max(0.0, (self._k_motor * trim.throttle) ** 2 - speed ** 2)
            throttle = min(1.0, thrust / (self._static * max(1e-9, 1.0 - speed / self._v_prop)))
            self.jsbsim._setpoints[i][2] = self.jsbsim._throttle[i] = throttle
        self._force_mass = self.jsbsim.mass
        self.time = 0.0
        self._steps = 0
        self._elapsed = 0.0
        self.trace: list[tuple[float, np.ndarray]] | None = None
        self.saturated = np.zeros(n, dtype=bool)
        self.roll_set, self.pitch_set, self.throttle_set = (np.array(x) for x in zip(*self.jsbsim._setpoints))
        self._force_of(self.delta)
        self._refresh()

    # -- the vehicle's motor controller -----------------------------------------------------------
    def _motor_command(self, throttle: float, airspeed: float) -> float:
        """JSBSim's throttle for the thrust ``throttle T_static max(0, 1 - V / V_prop)`` at airspeed ``V``."""
        thrust = throttle * self._static * max(0.0, 1.0 - airspeed / self._v_prop)
        rho = self._rho[0]  # the start altitude's: the motor controller does not follow the climb
        return min(1.0, math.sqrt(thrust / (rho * self._prop) + airspeed * airspeed) / self._k_motor) if thrust > 0 \
            else 0.0

    # -- state ------------------------------------------------------------------------------------
    def _refresh(self) -> None:
        t = self.jsbsim._table()
        self.position = self.jsbsim.frame.enu_of(t[:, 0], t[:, 1], t[:, 2])
        self.velocity = np.stack([t[:, 4], t[:, 3], -t[:, 5]], axis=-1) * FT
        self._euler = t[:, 6:9].copy()
        self._euler[:, 2] = (self._euler[:, 2] + np.pi) % (2 * np.pi) - np.pi
        self.bank = self._wind_bank()

    def _wind_bank(self) -> np.ndarray:
        """Bank mu (ENU, + left turn) of the lift direction: body -z, less its part along the velocity."""
        roll, pitch, yaw = self._euler.T
        cr, sr, cp, sp, cy, sy = np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch), np.cos(yaw), np.sin(yaw)
        z_ned = np.stack([cy * sp * cr + sy * sr, sy * sp * cr - cy * sr, cp * cr], -1)
        up = -np.stack([z_ned[:, 1], z_ned[:, 0], -z_ned[:, 2]], -1)  # body -z in ENU
        v = self.velocity
        speed2 = np.maximum(np.einsum("ij,ij->i", v, v), 1e-12)
        lift = up - (np.einsum("ij,ij->i", up, v) / speed2)[:, None] * v
        return wind_bank(lift, v)

    @property
    def size(self) -> int:
        return len(self.mass)

    @property
    def throttle(self) -> np.ndarray:
        """The throttle after the motor lag (the mission's throttle, before the motor controller), (N,)."""
        return self.jsbsim.throttle

    def flight_path(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Speed, ENU course and flight-path angle of each aircraft's ground velocity."""
        v = self.velocity
        return (np.linalg.norm(v, axis=1), np.arctan2(v[:, 1], v[:, 0]),
                np.arctan2(v[:, 2], np.hypot(v[:, 0], v[:, 1])))

    def disturbance(self) -> np.ndarray:
        """The exosystem's ``d = C delta`` (N, 3), m/s^2: the external force per unit mass."""
        return self.delta @ self.C.T

    def stalled(self) -> np.ndarray:
        """Per aircraft: is the speed below its stall limit?"""
        return np.linalg.norm(self.velocity, axis=1) < np.array([lim.stall_speed_mps for lim in self.limits])

    def body_euler(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """FRD/NED Euler (roll, pitch, yaw) of each body, JSBSim's own."""
        return self._euler[:, 0], self._euler[:, 1], self._euler[:, 2]

    # -- inputs -----------------------------------------------------------------------------------
    def _hold(self) -> None:
        """The held set-point goes to each aircraft's PX4 attitude loop."""
        self.jsbsim.set_attitude_setpoint(self.roll_set, self.pitch_set, self.throttle_set)

    # -- time -------------------------------------------------------------------------------------
    def _force_of(self, delta: np.ndarray, rows=None) -> None:
        force = self._force_mass * (delta @ self.C.T)
        nodes = self.jsbsim._force
        for i in range(self.size) if rows is None else rows:
            east, north, up = force[i].tolist()
            n_north, n_east, n_down = nodes[i]
            n_north.set_double_value(north / 4.4482216152605)
            n_east.set_double_value(east / 4.4482216152605)
            n_down.set_double_value(-up / 4.4482216152605)

    def _delta_rate(self, t: float, delta: np.ndarray) -> np.ndarray:
        return delta @ self.A.T + self.w(t) @ self.B.T

    def _exosystem(self, h: float, rows: np.ndarray | None) -> None:
        """RK4 of delta over one autopilot period (rows: the moving aircraft), and the force of its mean."""
        t, y = self.time, self.delta
        k1 = self._delta_rate(t, y)
        k2 = self._delta_rate(t + h / 2, y + h / 2 * k1)
        k3 = self._delta_rate(t + h / 2, y + h / 2 * k2)
        k4 = self._delta_rate(t + h, y + h * k3)
        new = y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        if rows is None:
            self._force_of((y + new) / 2)
            self.delta = new
        else:
            self._force_of((y + new) / 2, rows.tolist())
            self.delta[rows] = new[rows]

    def advance(self, duration: float, substep: float | None = None, frozen: np.ndarray | None = None) -> None:
        """Fly ``duration`` seconds, to the JSBSim step nearest its end; ``frozen`` aircraft stand still.

        ``substep`` (the point mass's integration step) is not used: JSBSim keeps its own rates.
        """
        jsb = self.jsbsim
        self._elapsed += duration
        steps = round(self._elapsed / jsb.jsbsim_dt) - self._steps
        moving = None if frozen is None or not np.any(frozen) else np.flatnonzero(~np.asarray(frozen))
        active = None if moving is None else moving.tolist()
        for _ in range(max(0, steps)):
            if jsb.loop_due:
                self._exosystem(jsb.loop_dt, moving)
            jsb.step(active)
            self._steps += 1
            self.time = self._steps * jsb.jsbsim_dt
            if self.trace is not None and jsb.loop_due:
                t = np.array([[node.get_double_value() for node in nodes[:3]] for nodes in jsb._state])
                self.trace.append((self.time, jsb.frame.enu_of(t[:, 0], t[:, 1], t[:, 2])))
        self._refresh()
