"""The Aerosonde airframe in JSBSim: loading, level trim, stall and the derivatives the autopilot is tuned from.

The aircraft file ``aircraft/aerosonde/aerosonde.xml`` ships inside this
package (Beard and McLain 2012, appendix E; the file cites each coefficient).
Everything here asks the JSBSim model itself, through ``FGFDMExec.run_ic``
(all models evaluated once, no integration): the trim solves
``udot = wdot = qdot = 0`` with JSBSim's own forces and moments, and the
derivatives are central differences of JSBSim's accelerations.  Nothing here
repeats a coefficient of the file.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import jsbsim
import numpy as np
from scipy.optimize import brentq, fsolve

from .frames import FT, LBF

ROOT = Path(__file__).resolve().parent
"""JSBSim root directory of this package: ``aircraft/<name>/<name>.xml``."""
AIRCRAFT = "aerosonde"
G = 9.80665
"""Standard gravity, m/s^2 (PX4's CONSTANTS_ONE_G)."""

TRIM_STATES = ("accelerations/udot-ft_sec2", "accelerations/wdot-ft_sec2", "accelerations/qdot-rad_sec2")


class TrimError(ValueError):
    """No steady level flight exists at the asked airspeed."""


def new_fdm(dt: float = 1.0 / 240.0) -> jsbsim.FGFDMExec:
    """A silent FGFDMExec with the Aerosonde loaded and the JSBSim time step ``dt`` (s)."""
    jsbsim.FGJSBBase().debug_lvl = 0
    fdm = jsbsim.FGFDMExec(str(ROOT), None)
    fdm.set_debug_level(0)
    fdm.disable_output()
    if not fdm.load_model(AIRCRAFT):
        raise RuntimeError(f"JSBSim could not load {ROOT / 'aircraft' / AIRCRAFT}")
    fdm.set_dt(dt)
    return fdm


@dataclass(frozen=True)
class LevelTrim:
    """Steady, wings-level, constant-altitude flight at one airspeed (gamma = 0, so pitch = alpha)."""

    airspeed: float
    """True airspeed V_a, m/s."""
    alpha: float
    """Angle of attack = pitch attitude, rad."""
    pitch_command: float
    """Normalised pitch command (PX4's actuator control, + nose up) that holds it, in [-1, 1]."""
    throttle: float
    """Throttle delta_t in [0, 1]."""


class Airframe:
    """One JSBSim instance used to interrogate the aircraft at an altitude (m above sea level)."""

    def __init__(self, altitude: float = 500.0):
        self.fdm = new_fdm()
        self.altitude = altitude
        self.mass = self.fdm["inertia/mass-slugs"] * 14.593902937
        self.weight = self.mass * G
        self.wing_area = self.fdm["metrics/Sw-sqft"] * FT * FT
        self.surface_max = self.fdm["fcs/surface-max-rad"]

    # -- one evaluation ------------------------------------------------------------------------------
    def evaluate(self, airspeed, alpha, *, flight_path=0.0, roll=0.0, rates=(0.0, 0.0, 0.0),
                 commands=(0.0, 0.0, 0.0), throttle=0.0) -> jsbsim.FGFDMExec:
        """Set a state and controls, run every model once (no time passes) and return the FDM to read."""
        fdm = self.fdm
        fdm["ic/h-sl-ft"] = self.altitude / FT
        fdm["ic/vt-fps"] = airspeed / FT
        fdm["ic/alpha-rad"] = alpha
        fdm["ic/beta-rad"] = 0.0
        fdm["ic/gamma-rad"] = flight_path
        fdm["ic/phi-rad"] = roll
        fdm["ic/psi-true-rad"] = 0.0
        fdm["ic/p-rad_sec"], fdm["ic/q-rad_sec"], fdm["ic/r-rad_sec"] = rates
        fdm["fcs/roll-cmd-norm"], fdm["fcs/pitch-cmd-norm"], fdm["fcs/yaw-cmd-norm"] = commands
        fdm["fcs/throttle-pos-norm"] = throttle
        fdm.run_ic()
        return fdm

    def air_density(self) -> float:
        """Air density at the altitude, kg/m^3."""
        self.evaluate(20.0, 0.0)
        return self.fdm["atmosphere/rho-slugs_ft3"] * 515.378818

    def thrust(self, airspeed: float, throttle: float) -> float:
        """Propeller thrust, N, at an airspeed and a throttle (the file's eq. (4.18) as JSBSim evaluates it)."""
        return self.evaluate(airspeed, 0.0, throttle=throttle)["forces/fbx-external-lbs"] * LBF

    def lift_coefficient(self, alpha: float) -> float:
        """The wing's C_L(alpha) (stall blending included), from the file."""
        return self.evaluate(20.0, alpha)["aero/lift-coefficient-alpha"]

    # -- stall ---------------------------------------------------------------------------------------
    def max_lift(self) -> tuple[float, float]:
        """(C_L_max, alpha at C_L_max): the peak of C_L(alpha) below 45 deg, to 1e-4 rad."""
        grid = np.linspace(0.0, math.radians(45.0), 91)
        values = [self.lift_coefficient(a) for a in grid]
        i = int(np.argmax(values))
        lo, hi = grid[max(i - 1, 0)], grid[min(i + 1, len(grid) - 1)]
        golden = (math.sqrt(5) - 1) / 2
        while hi - lo > 1e-4:
            a, b = hi - golden * (hi - lo), lo + golden * (hi - lo)
            if self.lift_coefficient(a) > self.lift_coefficient(b):
                hi = b
            else:
                lo = a
        alpha = (lo + hi) / 2
        return self.lift_coefficient(alpha), alpha

    def stall_speed(self) -> float:
        """V_s = sqrt(2 m g / (rho S C_L_max)), m/s: the slowest speed at which the wing can carry the weight."""
        return math.sqrt(2 * self.weight / (self.air_density() * self.wing_area * self.max_lift()[0]))

    # -- trim ----------------------------------------------------------------------------------------
    def trim(self, airspeed: float) -> LevelTrim:
        """Level trim at ``airspeed``; :class:`TrimError` if none exists below the stall angle within the controls."""
        rho = self.air_density()
        q_s = 0.5 * rho * airspeed ** 2 * self.wing_area
        cl_max, alpha_stall = self.max_lift()
        guess_alpha = min(self.weight / q_s / cl_max * alpha_stall, alpha_stall)

        def residual(x):
            fdm = self.evaluate(airspeed, x[0], commands=(0.0, x[1], 0.0), throttle=x[2])
            return [fdm[name] for name in TRIM_STATES]

        # Start with the propeller's exit speed above the airspeed: below it the thrust is held at zero, flat.
        guess_throttle = min(1.0, 1.1 * airspeed / self.fdm["aero/coef/k_motor_mps"])
        solution, _, status, message = fsolve(residual, [guess_alpha, 0.0, guess_throttle], full_output=True,
                                                 xtol=1e-10)
        alpha, pitch_command, throttle = (float(v) for v in solution)
        worst = max(abs(r) for r in residual(solution))
        if status != 1 or worst > 1e-6:
            raise TrimError(f"no level trim at {airspeed:.2f} m/s: {message.strip()}")
        if alpha > alpha_stall:
            raise TrimError(f"no level trim at {airspeed:.2f} m/s: alpha {math.degrees(alpha):.1f} deg is past the stall")
        if not (0.0 <= throttle <= 1.0):
            raise TrimError(f"no level trim at {airspeed:.2f} m/s: it needs throttle {throttle:.3f}")
        if abs(pitch_command) > 1.0:
            raise TrimError(f"no level trim at {airspeed:.2f} m/s: it needs pitch command {pitch_command:.3f}")
        return LevelTrim(airspeed, alpha, pitch_command, throttle)

    def min_level_speed(self, low: float, high: float) -> float:
        """Slowest level-trim airspeed in [low, high], m/s, to 1 cm/s (``high`` must trim, ``low`` must not)."""
        def trims(v):
            try:
                self.trim(v)
                return 1.0
            except TrimError:
                return -1.0
        return brentq(trims, low, high, xtol=0.01)

    # -- derivatives ---------------------------------------------------------------------------------
    def derivatives(self, trim: LevelTrim) -> dict[str, float]:
        """Dimensional derivatives at a level trim, by central differences of JSBSim's accelerations.

        Returns (1/s, 1/s^2 per rad, rad/s^2 per unit command)::

            roll_damping     L_p = d pdot / d p        roll_control    L_u = d pdot / d u_roll
            pitch_damping    M_q = d qdot / d q        pitch_stiffness M_a = d qdot / d alpha
            pitch_control    M_u = d qdot / d u_pitch  lift_slope      Z_a = d gammadot / d alpha
            yaw_damping      N_r = d rdot / d r        yaw_control     N_u = d rdot / d u_yaw
        """
        v, a, u, t = trim.airspeed, trim.alpha, trim.pitch_command, trim.throttle
        h_rate, h_angle, h_cmd = 0.01, 0.002, 0.01

        def accel(name, **kw):
            kw.setdefault("commands", (0.0, u, 0.0))
            kw.setdefault("alpha", a)
            return self.evaluate(v, throttle=t, **kw)[name]

        def diff(name, plus, minus, step):
            return (accel(name, **plus) - accel(name, **minus)) / (2 * step)

        pdot, qdot, rdot = "accelerations/pdot-rad_sec2", "accelerations/qdot-rad_sec2", "accelerations/rdot-rad_sec2"
        # gamma-dot = (wdot-free) lift change / (m V): the body normal acceleration per alpha at fixed attitude rates.
        wdot = "accelerations/wdot-ft_sec2"
        lift_slope = -diff(wdot, {"alpha": a + h_angle}, {"alpha": a - h_angle}, h_angle) * FT / v
        return {
            "roll_damping": diff(pdot, {"rates": (h_rate, 0, 0)}, {"rates": (-h_rate, 0, 0)}, h_rate),
            "roll_control": diff(pdot, {"commands": (h_cmd, u, 0)}, {"commands": (-h_cmd, u, 0)}, h_cmd),
            "pitch_damping": diff(qdot, {"rates": (0, h_rate, 0)}, {"rates": (0, -h_rate, 0)}, h_rate),
            "pitch_stiffness": diff(qdot, {"alpha": a + h_angle}, {"alpha": a - h_angle}, h_angle),
            "pitch_control": diff(qdot, {"commands": (0, u + h_cmd, 0)}, {"commands": (0, u - h_cmd, 0)}, h_cmd),
            "lift_slope": lift_slope,
            "yaw_damping": diff(rdot, {"rates": (0, 0, h_rate)}, {"rates": (0, 0, -h_rate)}, h_rate),
            "yaw_control": diff(rdot, {"commands": (0, u, h_cmd)}, {"commands": (0, u, -h_cmd)}, h_cmd),
        }
