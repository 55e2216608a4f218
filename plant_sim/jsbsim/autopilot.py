"""PX4's fixed-wing attitude and rate controllers, and the rule that tunes them from the airframe.

What follows PX4 (v1.15, ``src/modules/fw_att_control`` and ``fw_rate_control``):

- **Attitude** (``FixedwingAttitudeControl::Run``): roll and pitch set-points
  clipped to FW_R_LIM and [FW_P_LIM_MIN, FW_P_LIM_MAX]; the roll, pitch and
  yaw controllers run in that order, the first two with the yaw controller's
  Euler rate of the previous step, the yaw controller with this step's pitch
  Euler rate.
- **Roll** (``RollController::control_roll``): Euler rate ``(phi_sp - phi) / FW_R_TC``,
  to a body rate ``phidot - sin(theta) psidot``, clipped to +-FW_R_RMAX.
- **Pitch** (``PitchController::control_pitch``): Euler rate ``(theta_sp - theta) / FW_P_TC``,
  body rate ``cos(phi) thetadot + cos(theta) sin(phi) psidot``, clipped to [-FW_P_RMAX_NEG, FW_P_RMAX_POS].
- **Yaw, turn coordination** (``YawController::control_yaw``): Euler yaw rate
  ``tan(phi_c) cos(theta) g / V`` with the roll clipped to +-|phi_sp| (and
  +-80 deg), body rate ``-sin(phi) thetadot + cos(phi) cos(theta) psidot``, clipped to +-FW_Y_RMAX.
- **Rates** (``FixedwingRateControl::Run`` with ``RateControl::update``): per
  axis ``u = (P e + I_int) s^2 + FF s omega_sp + trim``, clipped to [-1, 1],
  with the airspeed scaling ``s = FW_AIRSPD_TRIM / clip(V, FW_AIRSPD_STALL, FW_AIRSPD_MAX)``;
  the integrator ``I_int += I f e dt``, ``f = max(0, 1 - (e / 400 deg/s)^2)``,
  clipped to +-IMAX and frozen in the direction of a saturated output; the
  pitch trim scheduled over airspeed (TRIM_PITCH, FW_DTRIM_P_VMIN/VMAX).
- The throttle passes through.

What is ours: the gains.  :func:`identify_gains` computes them from the
aircraft's derivatives at the level trim at FW_AIRSPD_TRIM
(:meth:`~plant_sim.jsbsim.airframe.Airframe.derivatives`):

- roll and yaw (first-order rate plants ``omegadot = D omega + B u``):
  FF = -D / B (the command that holds a steady rate), and P places the
  closed-loop rate pole at ``omega_r = k / FW_R_TC`` (k = ``rate_speedup``,
  5 by default), with at least ``omega_r / 2`` of added damping:
  P = max(omega_r + D, omega_r / 2) / B;
- pitch (the short period, ``alphadot = -Z_a alpha + q``,
  ``qdot = M_a alpha + M_q q + M_u u``): FF = -(M_q + M_a / Z_a) / M_u, the
  elevator of a steady pull-up at that pitch rate; P gives the short period a
  damping ratio of 0.7;
- I = P / TC on every axis (the integrator's zero a factor k below the rate loop);
- the trims are the level-trim pitch commands at FW_AIRSPD_MIN, TRIM and MAX.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .airframe import Airframe, G

RATE_ERROR_FADE = math.radians(400.0)
"""RateControl's I-term fade: the gain falls as (e / 400 deg/s)^2."""


@dataclass(frozen=True)
class Px4Parameters:
    """The PX4 fixed-wing parameters the attitude and rate loops use (SI, radians)."""

    roll_time_constant: float = 0.4           # FW_R_TC
    pitch_time_constant: float = 0.4          # FW_P_TC
    roll_rate_max: float = math.radians(70)   # FW_R_RMAX
    pitch_rate_max_up: float = math.radians(60)    # FW_P_RMAX_POS
    pitch_rate_max_down: float = math.radians(60)  # FW_P_RMAX_NEG
    yaw_rate_max: float = math.radians(50)    # FW_Y_RMAX
    roll_limit: float = math.radians(50)      # FW_R_LIM
    pitch_limit_max: float = math.radians(30)  # FW_P_LIM_MAX
    pitch_limit_min: float = math.radians(-30)  # FW_P_LIM_MIN
    airspeed_stall: float = 15.0              # FW_AIRSPD_STALL
    airspeed_min: float = 19.0                # FW_AIRSPD_MIN
    airspeed_trim: float = 25.0               # FW_AIRSPD_TRIM
    airspeed_max: float = 30.0                # FW_AIRSPD_MAX
    roll_rate_p: float = 0.05                 # FW_RR_P
    roll_rate_i: float = 0.1                  # FW_RR_I
    roll_rate_ff: float = 0.5                 # FW_RR_FF
    roll_rate_imax: float = 0.2               # FW_RR_IMAX
    pitch_rate_p: float = 0.08                # FW_PR_P
    pitch_rate_i: float = 0.1                 # FW_PR_I
    pitch_rate_ff: float = 0.5                # FW_PR_FF
    pitch_rate_imax: float = 0.4              # FW_PR_IMAX
    yaw_rate_p: float = 0.05                  # FW_YR_P
    yaw_rate_i: float = 0.1                   # FW_YR_I
    yaw_rate_ff: float = 0.3                  # FW_YR_FF
    yaw_rate_imax: float = 0.2                # FW_YR_IMAX
    trim_pitch: float = 0.0                   # TRIM_PITCH
    pitch_trim_delta_min: float = 0.0         # FW_DTRIM_P_VMIN
    pitch_trim_delta_max: float = 0.0         # FW_DTRIM_P_VMAX


def identify_gains(airframe: Airframe | None = None, *, rate_speedup: float = 5.0,
                   roll_time_constant: float = 0.4, pitch_time_constant: float = 0.4) -> Px4Parameters:
    """PX4 parameters for the airframe, by the rule of the module docstring.

    The airspeeds: FW_AIRSPD_STALL is the wing's stall speed (C_L_max),
    FW_AIRSPD_MIN 1.2 times it, FW_AIRSPD_TRIM 25 m/s (cruise) and
    FW_AIRSPD_MAX 30 m/s (the level-flight maximum is 32 m/s).
    """
    airframe = airframe or Airframe()
    stall = airframe.stall_speed()
    speed_min, speed_trim, speed_max = 1.2 * stall, 25.0, 30.0
    trim = airframe.trim(speed_trim)
    d = airframe.derivatives(trim)
    rate_bandwidth = rate_speedup / roll_time_constant

    def first_order(damping, control):
        return -damping / control, max(rate_bandwidth + damping, rate_bandwidth / 2) / control

    roll_ff, roll_p = first_order(d["roll_damping"], d["roll_control"])
    yaw_ff, yaw_p = first_order(d["yaw_damping"], d["yaw_control"])
    m_a, m_q, m_u, z_a = d["pitch_stiffness"], d["pitch_damping"], d["pitch_control"], d["lift_slope"]
    pitch_ff = -(m_q + m_a / z_a) / m_u
    pitch_p = max(_short_period_damping(m_a, z_a, 0.7) + m_q, 0.0) / m_u
    trim_pitch = trim.pitch_command
    return Px4Parameters(
        roll_time_constant=roll_time_constant, pitch_time_constant=pitch_time_constant,
        airspeed_stall=stall, airspeed_min=speed_min, airspeed_trim=speed_trim, airspeed_max=speed_max,
        roll_rate_p=roll_p, roll_rate_i=roll_p / roll_time_constant, roll_rate_ff=roll_ff,
        pitch_rate_p=pitch_p, pitch_rate_i=pitch_p / pitch_time_constant, pitch_rate_ff=pitch_ff,
        yaw_rate_p=yaw_p, yaw_rate_i=yaw_p / roll_time_constant, yaw_rate_ff=yaw_ff,
        trim_pitch=trim_pitch,
        pitch_trim_delta_min=airframe.trim(speed_min).pitch_command - trim_pitch,
        pitch_trim_delta_max=airframe.trim(speed_max).pitch_command - trim_pitch,
    )


def _short_period_damping(stiffness: float, lift_slope: float, damping_ratio: float) -> float:
    """Effective pitch damping x = M_u P - M_q that gives the short period the damping ratio.

    Characteristic polynomial ``s^2 + (Z_a + x) s + (Z_a x - M_a)``; solve
    ``(Z_a + x)^2 = 4 zeta^2 (Z_a x - M_a)`` for its larger root.
    """
    z2 = 4 * damping_ratio ** 2
    b = 2 * lift_slope - z2 * lift_slope
    c = lift_slope ** 2 + z2 * stiffness
    discriminant = b * b - 4 * c
    return (-b + math.sqrt(max(discriminant, 0.0))) / 2


def _clip(value: float, low: float, high: float) -> float:
    # Plain comparisons: cheaper than min/max at the loop rate.
    return low if value < low else high if value > high else value  # noqa: FURB136


def _interpolate(x: float, x0: float, x1: float, y0: float, y1: float) -> float:
    """PX4's math::interpolate: linear between (x0, y0) and (x1, y1), held outside."""
    if x <= x0:
        return y0
    if x >= x1:
        return y1
    return y0 + (x - x0) / (x1 - x0) * (y1 - y0)


class AttitudeController:
    """One aircraft's PX4 fixed-wing attitude + rate loop (plain floats: this runs at the loop rate)."""

    def __init__(self, parameters: Px4Parameters):
        self.parameters = parameters
        p = parameters
        self._gains = ((p.roll_rate_p, p.roll_rate_i, p.roll_rate_ff, p.roll_rate_imax),
                       (p.pitch_rate_p, p.pitch_rate_i, p.pitch_rate_ff, p.pitch_rate_imax),
                       (p.yaw_rate_p, p.yaw_rate_i, p.yaw_rate_ff, p.yaw_rate_imax))
        self.reset()

    def reset(self) -> None:
        """Zero the integrators and the remembered Euler rates and saturations."""
        self.integrators = [0.0, 0.0, 0.0]
        self._saturated = [0, 0, 0]
        self._yaw_euler_rate = 0.0
        self.body_rate_setpoint = (0.0, 0.0, 0.0)

    def update(self, dt: float, roll_setpoint: float, pitch_setpoint: float, roll: float, pitch: float,
               rates: tuple[float, float, float], airspeed: float) -> tuple[float, float, float]:
        """Normalised (roll, pitch, yaw) surface commands in [-1, 1] for one loop step of ``dt`` seconds."""
        p = self.parameters
        roll_sp = _clip(roll_setpoint, -p.roll_limit, p.roll_limit)
        pitch_sp = _clip(pitch_setpoint, p.pitch_limit_min, p.pitch_limit_max)
        speed = _clip(airspeed, p.airspeed_stall, p.airspeed_max)
        scaling = p.airspeed_trim / speed
        sin_roll, cos_roll = math.sin(roll), math.cos(roll)
        sin_pitch, cos_pitch = math.sin(pitch), math.cos(pitch)

        roll_euler = (roll_sp - roll) / p.roll_time_constant
        roll_rate_sp = _clip(roll_euler - sin_pitch * self._yaw_euler_rate, -p.roll_rate_max, p.roll_rate_max)
        pitch_euler = (pitch_sp - pitch) / p.pitch_time_constant
        pitch_rate_sp = _clip(cos_roll * pitch_euler + cos_pitch * sin_roll * self._yaw_euler_rate,
                              -p.pitch_rate_max_down, p.pitch_rate_max_up)
        yaw_rate_sp = 0.0
        if abs(roll) < math.pi / 2:
            limit = min(abs(roll_sp), math.radians(80.0))
            self._yaw_euler_rate = math.tan(_clip(roll, -limit, limit)) * cos_pitch * G / speed
            yaw_rate_sp = _clip(-sin_roll * pitch_euler + cos_roll * cos_pitch * self._yaw_euler_rate,
                                -p.yaw_rate_max, p.yaw_rate_max)
        self.body_rate_setpoint = (roll_rate_sp, pitch_rate_sp, yaw_rate_sp)

        if airspeed < p.airspeed_trim:
            trims = (0.0, p.trim_pitch + _interpolate(airspeed, p.airspeed_min, p.airspeed_trim,
                                                      p.pitch_trim_delta_min, 0.0), 0.0)
        else:
            trims = (0.0, p.trim_pitch + _interpolate(airspeed, p.airspeed_trim, p.airspeed_max,
                                                      0.0, p.pitch_trim_delta_max), 0.0)
        outputs = []
        for axis in range(3):
            gain_p, gain_i, gain_ff, imax = self._gains[axis]
            error = self.body_rate_setpoint[axis] - rates[axis]
            torque = gain_p * error + self.integrators[axis]
            raw = torque * scaling * scaling + gain_ff * scaling * self.body_rate_setpoint[axis] + trims[axis]
            output = _clip(raw, -1.0, 1.0)
            # RateControl::updateIntegral, after the output (PX4 integrates after computing the torque).
            if self._saturated[axis] > 0:
                error = min(error, 0.0)
            elif self._saturated[axis] < 0:
                error = max(error, 0.0)
            fade = max(0.0, 1.0 - (error / RATE_ERROR_FADE) ** 2)
            self.integrators[axis] = _clip(self.integrators[axis] + fade * gain_i * error * dt, -imax, imax)
            self._saturated[axis] = 1 if raw > 1.0 else -1 if raw < -1.0 else 0
            outputs.append(output)
        return outputs[0], outputs[1], outputs[2]
