"""N Aerosonde aircraft on JSBSim, each flown by PX4's fixed-wing attitude loop from an attitude set-point.

Input per aircraft, as PX4 fixed-wing takes it from SET_ATTITUDE_TARGET:
roll and pitch (rad, FRD body in NED, ZYX Euler) and a throttle in [0, 1]
(the yaw is ignored in the air).  Output: the state in our ENU frame
(:mod:`plant_sim.jsbsim.frames`).  One ``FGFDMExec`` per aircraft, stepped
at ``jsbsim_rate`` (240 Hz by default); the autopilot
(:mod:`plant_sim.jsbsim.autopilot`) and the motor lag run every
``jsbsim_rate / loop_rate`` JSBSim steps (120 Hz by default, within PX4's
100-250 Hz).  An external force at each centre of gravity (ENU, N), held
until changed, enters through JSBSim's external reactions.
"""

from __future__ import annotations

import math

import numpy as np

from .airframe import Airframe, LevelTrim, new_fdm
from .autopilot import AttitudeController, Px4Parameters, identify_gains
from .frames import (
    FT,
    LBF,
    LocalFrame,
    course_of_yaw,
    enu_of_ned,
    ned_of_enu,
    yaw_of_course,
)

MOTOR_TIME_CONSTANT = 0.1
"""First-order motor lag of the throttle, s."""

_READ = ("attitude/phi-rad", "attitude/theta-rad", "attitude/psi-rad",
         "velocities/p-rad_sec", "velocities/q-rad_sec", "velocities/r-rad_sec", "velocities/vt-fps")
_STATE = ("position/lat-geod-rad", "position/long-gc-rad", "position/h-sl-meters",
          "velocities/v-north-fps", "velocities/v-east-fps", "velocities/v-down-fps",
          "attitude/phi-rad", "attitude/theta-rad", "attitude/psi-rad", "velocities/vt-fps",
          "forces/fbz-aero-lbs", "inertia/weight-lbs")
_WRITE = ("fcs/roll-cmd-norm", "fcs/pitch-cmd-norm", "fcs/yaw-cmd-norm", "fcs/throttle-pos-norm")
_FORCE = ("external_reactions/disturbance-north/magnitude", "external_reactions/disturbance-east/magnitude",
          "external_reactions/disturbance-down/magnitude")


class JSBSimFleet:
    """N aircraft started in trimmed level flight at the given ENU positions and velocities.

    Parameters
    ----------
    positions, velocities : array_like, (N, 3)
        ENU, m and m/s, relative to ``home``.  Each aircraft starts at the
        level trim of its speed, heading along its velocity, wings level,
        climbing at the velocity's flight-path angle.
    home : (latitude_deg, longitude_deg, altitude_m)
        Geodetic origin of the ENU frame.
    parameters : Px4Parameters, optional
        The autopilot's; identified from the airframe when omitted.
    jsbsim_rate, loop_rate : float
        JSBSim's and the autopilot's rates, Hz (``jsbsim_rate`` a multiple of ``loop_rate``).
    motor_command : callable, optional
        ``motor_command(throttle, airspeed)``: the JSBSim throttle that the lagged throttle set-point
        stands for at a true airspeed (m/s); omitted, the throttle is JSBSim's own.
    """

    def __init__(self, positions, velocities, home=(47.397742, 8.545594, 488.0), *,
                 parameters: Px4Parameters | None = None, jsbsim_rate: float = 240.0, loop_rate: float = 120.0,
                 motor_time_constant: float = MOTOR_TIME_CONSTANT, motor_command=None):
        positions = np.atleast_2d(np.asarray(positions, dtype=float))
        velocities = np.atleast_2d(np.asarray(velocities, dtype=float))
        if positions.shape != velocities.shape or positions.shape[1:] != (3,):
            raise ValueError(f"positions {positions.shape} and velocities {velocities.shape} must both be (N, 3)")
        decimation = jsbsim_rate / loop_rate
        if abs(decimation - round(decimation)) > 1e-9 or decimation < 1:
            raise ValueError(f"jsbsim_rate {jsbsim_rate} Hz must be a whole multiple of loop_rate {loop_rate} Hz")
        self.count = len(positions)
        self.frame = LocalFrame(*home)
        self.jsbsim_dt = 1.0 / jsbsim_rate
        self.loop_dt = 1.0 / loop_rate
        self._decimation = round(decimation)
        self._motor_factor = 1.0 - math.exp(-self.loop_dt / motor_time_constant)
        self._motor_command = motor_command
        airframe = Airframe(altitude=self.frame.altitude + float(np.mean(positions[:, 2])))
        self.parameters = parameters or identify_gains(airframe)
        self.trims: list[LevelTrim] = []
        self._fdms, self._read, self._state, self._write, self._force = [], [], [], [], []
        self._controllers = [AttitudeController(self.parameters) for _ in range(self.count)]
        # Plain lists, not arrays: the loop reads them per aircraft at 120 Hz, where numpy scalars cost more.
        self._setpoints = [[0.0, 0.0, 0.0] for _ in range(self.count)]
        self._throttle = [0.0] * self.count
        self._steps = 0
        for i in range(self.count):
            self._start(i, airframe, positions[i], velocities[i])

    def _start(self, i, airframe, position, velocity):
        speed = float(np.linalg.norm(velocity))
        trim = airframe.trim(speed)
        self.trims.append(trim)
        flight_path = math.asin(velocity[2] / speed)
        fdm = new_fdm(self.jsbsim_dt)
        lat, lon, alt = self.frame.geodetic_of(position)
        fdm["ic/lat-geod-rad"], fdm["ic/long-gc-rad"], fdm["ic/h-sl-ft"] = lat, lon, alt / FT
        fdm["ic/vt-fps"] = speed / FT
        fdm["ic/alpha-rad"], fdm["ic/beta-rad"], fdm["ic/gamma-rad"] = trim.alpha, 0.0, flight_path
        fdm["ic/phi-rad"] = 0.0
        fdm["ic/psi-true-rad"] = float(yaw_of_course(math.atan2(velocity[1], velocity[0])))
        fdm["fcs/pitch-cmd-norm"], fdm["fcs/throttle-pos-norm"] = trim.pitch_command, trim.throttle
        if not fdm.run_ic():
            raise RuntimeError("JSBSim refused the initial conditions")
        manager = fdm.get_property_manager()
        self._fdms.append(fdm)
        self._read.append([manager.get_node(name, False) for name in _READ])
        self._state.append([manager.get_node(name, False) for name in _STATE])
        self._write.append([manager.get_node(name, False) for name in _WRITE])
        self._force.append([manager.get_node(name, False) for name in _FORCE])
        # PX4 starts from its airspeed-scheduled trim; the integrator takes the rest of this speed's trim.
        controller = self._controllers[i]
        controller.update(self.loop_dt, 0.0, trim.alpha + flight_path, 0.0, trim.alpha + flight_path,
                          (0.0, 0.0, 0.0), speed)
        controller.reset()
        scheduled = controller_trim(self.parameters, speed)
        scaling = self.parameters.airspeed_trim / min(max(speed, self.parameters.airspeed_stall),
                                                      self.parameters.airspeed_max)
        imax = self.parameters.pitch_rate_imax
        controller.integrators[1] = min(max((trim.pitch_command - scheduled) / scaling ** 2, -imax), imax)
        self._setpoints[i] = [0.0, trim.alpha + flight_path, trim.throttle]
        self._throttle[i] = trim.throttle

    # -- inputs --------------------------------------------------------------------------------------
    def set_attitude_setpoint(self, roll, pitch, throttle) -> None:
        """Held set-points: roll and pitch (rad, FRD in NED) and throttle (clipped to [0, 1]), scalars or (N,)."""
        rolls, pitches = np.broadcast_to(roll, self.count), np.broadcast_to(pitch, self.count)
        throttles = np.clip(np.broadcast_to(throttle, self.count), 0.0, 1.0)
        self._setpoints = [[float(r), float(p), float(t)] for r, p, t in zip(rolls, pitches, throttles)]

    def set_external_force(self, force_enu) -> None:
        """Held external force at each centre of gravity, ENU, N: (3,) for all or (N, 3)."""
        force_ned = np.broadcast_to(ned_of_enu(force_enu), (self.count, 3)) / LBF
        for nodes, f in zip(self._force, force_ned):
            for node, component in zip(nodes, f):
                node.set_double_value(float(component))

    # -- time ----------------------------------------------------------------------------------------
    def advance(self, duration: float) -> None:
        """Fly ``duration`` seconds (rounded to whole JSBSim steps)."""
        steps = round(duration / self.jsbsim_dt)
        for _ in range(steps):
            self.step()

    def step(self, active: list[int] | None = None) -> None:
        """One JSBSim step of the aircraft ``active`` (indices; default all), the autopilot first when it is due.

        The others stand still: neither JSBSim nor their autopilot runs.
        """
        if self._steps % self._decimation == 0:
            self._control(range(self.count) if active is None else active)
        for fdm in self._fdms if active is None else [self._fdms[i] for i in active]:
            fdm.run()
        self._steps += 1

    @property
    def loop_due(self) -> bool:
        """Whether the next :meth:`step` starts with an autopilot update."""
        return self._steps % self._decimation == 0

    def _control(self, rows) -> None:
        dt, factor, motor = self.loop_dt, self._motor_factor, self._motor_command
        for i in rows:
            phi, theta, _, p, q, r, vt = (node.get_double_value() for node in self._read[i])
            roll_sp, pitch_sp, throttle_sp = self._setpoints[i]
            commands = self._controllers[i].update(dt, roll_sp, pitch_sp, phi, theta, (p, q, r), vt * FT)
            throttle = self._throttle[i] = self._throttle[i] + factor * (throttle_sp - self._throttle[i])
            write = self._write[i]
            write[0].set_double_value(commands[0])
            write[1].set_double_value(commands[1])
            write[2].set_double_value(commands[2])
            write[3].set_double_value(throttle if motor is None else motor(throttle, vt * FT))

    # -- state ---------------------------------------------------------------------------------------
    def _table(self) -> np.ndarray:
        return np.array([[node.get_double_value() for node in nodes] for nodes in self._state])

    @property
    def time(self) -> float:
        """Simulated time since the start, s."""
        return self._steps * self.jsbsim_dt

    @property
    def position(self) -> np.ndarray:
        """ENU positions relative to home, (N, 3), m."""
        t = self._table()
        return self.frame.enu_of(t[:, 0], t[:, 1], t[:, 2])

    @property
    def velocity(self) -> np.ndarray:
        """ENU ground velocities, (N, 3), m/s."""
        return enu_of_ned(self._table()[:, 3:6] * FT)

    @property
    def attitude(self) -> np.ndarray:
        """(roll, pitch, yaw) of the FRD body in NED, ZYX Euler, (N, 3), rad; yaw in [-pi, pi)."""
        angles = self._table()[:, 6:9]
        angles[:, 2] = (angles[:, 2] + np.pi) % (2 * np.pi) - np.pi
        return angles

    @property
    def course(self) -> np.ndarray:
        """ENU course chi of the ground velocity (from east towards north), (N,), rad."""
        v = self.velocity
        return np.arctan2(v[:, 1], v[:, 0])

    @property
    def heading(self) -> np.ndarray:
        """ENU course of the nose, chi = pi/2 - psi, (N,), rad."""
        return course_of_yaw(self.attitude[:, 2])

    @property
    def airspeed(self) -> np.ndarray:
        """True airspeed, (N,), m/s."""
        return self._table()[:, 9] * FT

    @property
    def load_factor(self) -> np.ndarray:
        """Aerodynamic load factor n = -F_z,aero / (m g) along body z, (N,)."""
        t = self._table()
        return -t[:, 10] / t[:, 11]

    @property
    def throttle(self) -> np.ndarray:
        """Throttle after the motor lag, (N,)."""
        return np.array(self._throttle)

    @property
    def mass(self) -> float:
        """Aircraft mass, kg."""
        return self._fdms[0]["inertia/mass-slugs"] * 14.593902937

    def property(self, name: str) -> np.ndarray:
        """Any JSBSim property of every aircraft, (N,), in JSBSim's units."""
        return np.array([fdm[name] for fdm in self._fdms])


def controller_trim(parameters: Px4Parameters, airspeed: float) -> float:
    """PX4's airspeed-scheduled pitch trim at an airspeed (FixedwingRateControl's bi-linear interpolation)."""
    p = parameters
    if airspeed < p.airspeed_trim:
        x0, x1, y0, y1 = p.airspeed_min, p.airspeed_trim, p.pitch_trim_delta_min, 0.0
    else:
        x0, x1, y0, y1 = p.airspeed_trim, p.airspeed_max, 0.0, p.pitch_trim_delta_max
    fraction = min(max((airspeed - x0) / (x1 - x0), 0.0), 1.0)
    return p.trim_pitch + y0 + fraction * (y1 - y0)
