"""Pydantic schema of a mission file.

Units are in the key names: ``_m``, ``_mps``, ``_s``, ``_hz``, ``_kg``, ``_n``
(newtons), ``_deg``.  Angles are degrees in the file and radians in the
code; the conversion happens in the ``*_rad`` properties here, at the edge.
Positions are in the local ENU frame (x east, y north, z up) in metres.
Every number must be finite and unknown keys are errors.

This module checks what a file says.  Whether the ground station can fly it
(spanning tree, IDO design) is checked by ``gcs check``, which owns that math.
"""

from __future__ import annotations

import math
from typing import Annotated, Literal

from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, field_validator, model_validator


def _not_bool(value):
    """YAML reads yes/no/on/off/true/false as booleans; pydantic would take them as 1 and 0."""
    if isinstance(value, bool):
        raise ValueError(f"must be a number, got the boolean {str(value).lower()} "
                         "(YAML reads yes/no/on/off/true/false as booleans)")
    return value


Number = Annotated[float, BeforeValidator(_not_bool)]
Integer = Annotated[int, BeforeValidator(_not_bool)]
Vec3 = Annotated[list[Number], Field(min_length=3, max_length=3)]
Matrix = list[list[Number]]
Positive = Annotated[Number, Field(gt=0)]
NonNegative = Annotated[Number, Field(ge=0)]
NonNegativeVec3 = Annotated[list[NonNegative], Field(min_length=3, max_length=3)]


class Strict(BaseModel):
    # The attribute docstrings become the fields' descriptions: the mission reference of the docs lists them.
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, frozen=True, use_attribute_docstrings=True)


# -- vehicles --------------------------------------------------------------------
class Limits(Strict):
    """Input limits of a real fixed-wing aircraft.  Omit a key for 'no limit'."""

    thrust_max_n: Positive | None = None
    """Largest thrust, N; omitted: no limit."""
    reverse_thrust: bool = False
    """Whether the thrust may be negative, down to -thrust_max_n (the paper's model asks for it)."""
    bank_max_deg: Annotated[Number, Field(gt=0, le=180)] | None = None
    """Largest bank angle |mu|, deg; omitted: no limit."""
    load_factor_min: Number | None = None
    """Smallest load factor n = L / (m g); omitted: no limit."""
    load_factor_max: Positive | None = None
    """Largest load factor n = L / (m g); omitted: no limit."""
    stall_speed_mps: NonNegative = 0.0
    """Stall speed, m/s; 0: none.  The robust filter keeps the speed above it plus safety.robust.stall_margin_mps."""

    @model_validator(mode="after")
    def _order(self):
        if self.load_factor_min is not None and self.load_factor_max is not None:
            if self.load_factor_min >= self.load_factor_max:
                raise ValueError("load_factor_min must be below load_factor_max")
        return self

    @property
    def bank_max_rad(self) -> float:
        return math.inf if self.bank_max_deg is None else math.radians(self.bank_max_deg)

    def si(self) -> dict:
        """The limits in SI units and radians, ``inf`` for 'no limit': the keyword arguments of
        both sides' limit types (``gcs.control.model.InputLimits``, ``plant_sim.dynamics.VehicleLimits``)."""
        inf = math.inf
        return {
            "thrust_max_n": inf if self.thrust_max_n is None else self.thrust_max_n,
            "reverse_thrust": self.reverse_thrust,
            "bank_max_rad": self.bank_max_rad,
            "load_factor_min": -inf if self.load_factor_min is None else self.load_factor_min,
            "load_factor_max": inf if self.load_factor_max is None else self.load_factor_max,
            "stall_speed_mps": self.stall_speed_mps,
        }


class Aircraft(Strict):
    """Aerodynamic, thrust and autopilot model of one aircraft: what the px4 set-point profile flies.

    Lift ``L = 0.5 rho V^2 S C_L(alpha)`` with ``C_L = C_L0 + C_L_alpha alpha``, limited to
    ``[-C_L_max, C_L_max]`` (stall); drag ``D = 0.5 rho V^2 S (C_D0 + k C_L^2)``; maximum thrust
    ``T_max(V) = T_static max(0, 1 - V / V_prop)`` reached through a first-order motor lag.  The attitude
    fields are PX4's fixed-wing attitude controller parameters, named in each description.
    """

    wing_area_m2: Positive
    """Reference wing area S, m^2."""
    lift_coefficient_zero: Number
    """C_L0, the lift coefficient at zero angle of attack."""
    lift_curve_slope_per_rad: Positive
    """C_L_alpha, dC_L/dalpha, 1/rad."""
    lift_coefficient_max: Positive
    """C_L_max: the stall; with the wing area, mass and density it gives the stall speed."""
    drag_coefficient_zero: NonNegative
    """C_D0 of the drag polar C_D = C_D0 + k C_L^2."""
    induced_drag_factor: NonNegative
    """k of the drag polar."""
    static_thrust_n: Positive
    """T_static: the thrust at full throttle at rest, N."""
    propeller_speed_mps: Positive
    """V_prop: the airspeed at which full-throttle thrust falls to zero, m/s."""
    motor_time_constant_s: Positive = 0.1
    """Time constant of the thrust's first-order response to the throttle, s."""
    air_density_kgpm3: Positive = 1.225
    """Air density rho, kg/m^3 (ISA sea level by default)."""
    roll_time_constant_s: Annotated[Number, Field(ge=0.2, le=1.0)] = 0.4
    """FW_R_TC: time constant of the roll response, s (PX4's range 0.2-1)."""
    pitch_time_constant_s: Annotated[Number, Field(ge=0.2, le=1.0)] = 0.4
    """FW_P_TC: time constant of the pitch response, s (PX4's range 0.2-1)."""
    roll_limit_deg: Annotated[Number, Field(gt=0, lt=90)] = 50.0
    """FW_R_LIM: the largest roll set-point PX4 flies, deg."""
    pitch_limit_max_deg: Annotated[Number, Field(gt=0, lt=90)] = 30.0
    """FW_P_LIM_MAX: the largest pitch set-point, deg."""
    pitch_limit_min_deg: Annotated[Number, Field(gt=-90, lt=0)] = -30.0
    """FW_P_LIM_MIN: the smallest (most nose-down) pitch set-point, deg."""
    roll_rate_max_degps: Positive = 70.0
    """FW_R_RMAX: the largest roll rate, deg/s."""
    pitch_rate_max_up_degps: Positive = 60.0
    """FW_P_RMAX_POS: the largest nose-up pitch rate, deg/s."""
    pitch_rate_max_down_degps: Positive = 60.0
    """FW_P_RMAX_NEG: the largest nose-down pitch rate, deg/s."""

    @model_validator(mode="after")
    def _lift(self):
        if self.lift_coefficient_max <= self.lift_coefficient_zero:
            raise ValueError(f"lift_coefficient_max ({self.lift_coefficient_max:g}) must exceed "
                             f"lift_coefficient_zero ({self.lift_coefficient_zero:g}): the wing must stall "
                             "at a positive angle of attack")
        return self

    def stall_speed(self, mass_kg: float, g: float) -> float:
        """V_s = sqrt(2 m g / (rho S C_L_max)), m/s: the slowest level flight at 1 g."""
        return math.sqrt(2 * mass_kg * g / (self.air_density_kgpm3 * self.wing_area_m2 * self.lift_coefficient_max))

    def max_thrust(self, speed_mps: float) -> float:
        """T_max(V) = T_static max(0, 1 - V / V_prop), N."""
        return self.static_thrust_n * max(0.0, 1.0 - speed_mps / self.propeller_speed_mps)

    def max_load_factor(self, mass_kg: float, g: float, speed_mps: float) -> float:
        """The largest load factor the wing gives at ``speed_mps``: 0.5 rho V^2 S C_L_max / (m g)."""
        return (0.5 * self.air_density_kgpm3 * speed_mps ** 2 * self.wing_area_m2 * self.lift_coefficient_max
                / (mass_kg * g))

    def si(self) -> dict:
        """The model in SI units and radians, keyword arguments of both sides' aircraft types."""
        r = math.radians
        return {
            "wing_area_m2": self.wing_area_m2, "lift_coefficient_zero": self.lift_coefficient_zero,
            "lift_curve_slope_per_rad": self.lift_curve_slope_per_rad,
            "lift_coefficient_max": self.lift_coefficient_max, "drag_coefficient_zero": self.drag_coefficient_zero,
            "induced_drag_factor": self.induced_drag_factor, "static_thrust_n": self.static_thrust_n,
            "propeller_speed_mps": self.propeller_speed_mps, "motor_time_constant_s": self.motor_time_constant_s,
            "air_density_kgpm3": self.air_density_kgpm3, "roll_time_constant_s": self.roll_time_constant_s,
            "pitch_time_constant_s": self.pitch_time_constant_s, "roll_limit_rad": r(self.roll_limit_deg),
            "pitch_limit_max_rad": r(self.pitch_limit_max_deg), "pitch_limit_min_rad": r(self.pitch_limit_min_deg),
            "roll_rate_max_radps": r(self.roll_rate_max_degps),
            "pitch_rate_max_up_radps": r(self.pitch_rate_max_up_degps),
            "pitch_rate_max_down_radps": r(self.pitch_rate_max_down_degps),
        }


class Vehicle(Strict):
    """One follower aircraft."""

    id: Annotated[Integer, Field(ge=1)]
    """How edges name the vehicle; also its MAVLink system id (which the MAVLink link limits to 1..255)."""
    name: str | None = None
    """Label in tables, figures and messages; defaults to UAV<id>."""
    mass_kg: Positive | None = None
    """Defaults to ``vehicle_defaults.mass_kg``."""
    limits: Limits | None = None
    """Defaults to ``vehicle_defaults.limits``; ``null`` there means the paper's idealised model."""
    position_m: Vec3
    """Initial ENU position."""
    velocity_mps: Vec3 = [0.0, 0.0, 0.0]
    """Initial ENU velocity."""
    offset_m: Vec3
    """Desired offset kappa_i from the leader (Table 1)."""
    disturbance_initial_state: list[Number] | None = None
    """True delta_i(0); defaults to ``disturbance.initial_state``."""
    aircraft: Aircraft | None = None
    """Defaults to ``vehicle_defaults.aircraft``."""

    @property
    def label(self) -> str:
        return self.name or f"UAV{self.id}"


class VehicleDefaults(Strict):
    mass_kg: Positive = 1.0
    """Mass of every vehicle that does not set its own, kg."""
    limits: Limits | None = None
    setpoint_profile: Literal["ideal", "px4"] = "ideal"
    """How (T, L, mu) become SET_ATTITUDE_TARGET.  ``ideal``: the lift as a body pitch-rate feed-forward, for
    the paper's idealised point mass; PX4 drops that field, so no PX4 aircraft flies it.  ``px4``: the lift in
    the quaternion's pitch through the aircraft's lift model, the thrust as a throttle through its thrust
    model (docs/setpoint-contract.md).  Every mission with an aircraft model flies ``px4``."""
    aircraft: Aircraft | None = None
    """The aircraft model of every vehicle that does not set its own; required by the px4 profile."""
    v_floor_mps: Positive = 1.0
    """Below this speed the velocity direction is replaced by the commanded one."""
    drag_per_m: NonNegative = 0.0
    """Quadratic drag k, D/m = k V^2 (1/m); 0 is the paper's drag-free model."""
    thrust_scale_n: Positive | None = None
    """The thrust that MAVLink's normalised thrust 1.0 stands for, N.  Defaults to the limit
    ``thrust_max_n``, or to 10 m g for a vehicle without a thrust limit (the idealised model)."""
    cruise_speed_mps: Positive = 15.0
    """Speed of the HOLD loiter, the vehicle's failsafe."""
    loiter_radius_m: Positive = 60.0
    """Radius of the HOLD loiter circle."""
    offboard_loss_timeout_s: Positive = 1.0
    """Set-points missing this long in OFFBOARD send the vehicle to HOLD (PX4's COM_OF_LOSS_T)."""


# -- leader reference ------------------------------------------------------------------
class PolynomialRef(Strict):
    kind: Literal["polynomial"]
    coefficients: Annotated[list[list[Number]], Field(min_length=3, max_length=3, json_schema_extra={"unit": "m/sᵏ"})]
    """Per axis (x, y, z), the coefficients c0, c1, c2, ... of l_d(t) = sum c_k t^k, m/s^k."""


class StraightRef(Strict):
    kind: Literal["straight"]
    start_m: Vec3
    """The leader's position at t = 0."""
    velocity_mps: Vec3
    """The leader's constant velocity."""


class MinimumJerkRef(Strict):
    kind: Literal["min_jerk"]
    start_m: Vec3
    """The leader's position at t = 0."""
    goal_m: Vec3
    """Where the leader comes to rest."""
    duration_s: Positive
    """Time to reach the goal on a minimum-jerk path; the leader holds the goal after."""


class Leader(Strict):
    reference: Annotated[PolynomialRef | StraightRef | MinimumJerkRef, Field(discriminator="kind")]

    def initial_heading(self) -> tuple[float, float]:
        """Course and flight-path angle (rad) of the first leg of the leader's path.

        Aircraft at rest point this way, on both sides of the link: the emulator
        before its first command, the ground station before the first velocity.
        """
        ref = self.reference
        if ref.kind == "straight":
            direction = list(ref.velocity_mps)
        elif ref.kind == "min_jerk":
            direction = [g - s for g, s in zip(ref.goal_m, ref.start_m)]
        else:  # the lowest power of t above 0 that moves the leader
            rows = ref.coefficients
            moving = [k for k in range(1, max(len(r) for r in rows))
                      if any(k < len(r) and r[k] for r in rows)]
            direction = [r[moving[0]] if moving[0] < len(r) else 0.0 for r in rows] if moving else [0.0] * 3
        if math.hypot(*direction) < 1e-12:
            return 0.0, 0.0
        return math.atan2(direction[1], direction[0]), math.atan2(direction[2], math.hypot(*direction[:2]))


# -- formation ------------------------------------------------------------------------
class Formation(Strict):
    edges: list[Annotated[list[Integer], Field(min_length=2, max_length=2)]]
    """Directed edges [from, to] by vehicle id: 'to' uses the state of 'from'."""
    pinned: Annotated[list[Integer], Field(min_length=1)]
    """Ids of the followers that receive the leader's state (S)."""
    position_gain: Annotated[list[Positive], Field(min_length=3, max_length=3, json_schema_extra={"unit": "1/s"})]
    """Diagonal of lambda_l, per axis, 1/s."""
    velocity_gain: Annotated[list[Positive], Field(min_length=3, max_length=3, json_schema_extra={"unit": "1/s"})]
    """Diagonal of lambda_zeta, per axis, 1/s."""
    command_filter_s: Positive = 0.05
    """Time constant of the first-order filter that differentiates s_c."""
    repin_lost: bool = True
    """A follower whose only path from the leader ran through a lost vehicle is pinned to the leader
    (weight 1); false: the flight stops, since it cannot continue safely."""


# -- disturbance and observers ----------------------------------------------------------
class SineInputSpec(Strict):
    kind: Literal["sine"]
    amplitude: list[Number]
    """Amplitude per input of w(t) = amplitude sin(2 pi f t + phase), one entry per column of B."""
    frequency_hz: NonNegative
    """Frequency f."""
    phase_deg: Number = 0.0
    """Phase."""


class RandomInputSpec(Strict):
    kind: Literal["random"]
    hold_s: Positive
    """Each draw, uniform within the bound, is held this long."""
    seed: Integer | None = None
    """Defaults to ``run.seed``."""


class ConstantInputSpec(Strict):
    kind: Literal["constant"]
    value: list[Number]
    """w, one entry per column of B."""


class StateBound(Strict):
    lower: list[Number]
    """Lower bound on each entry of delta(0)."""
    upper: list[Number]
    """Upper bound on each entry of delta(0)."""


class Disturbance(Strict):
    """Exosystem (8): d(delta)/dt = A delta + B w, d = C delta, |w| <= input_bound."""

    A: Matrix
    """Exosystem matrix A, p x p."""
    B: Matrix
    """Input matrix B, p rows."""
    C: Matrix
    """Output matrix C, 3 x p: d = C delta."""
    input: Annotated[SineInputSpec | RandomInputSpec | ConstantInputSpec, Field(discriminator="kind")]
    input_bound: list[NonNegative]
    """w*, known to the ground station."""
    initial_state: list[Number]
    """True delta(0) of every vehicle that does not set its own; unknown to the ground station."""
    initial_state_bound: StateBound
    """What the ground station knows of delta(0)."""

    def problems(self) -> list[tuple[str, str]]:
        """Shape and bound problems as (key path below ``disturbance``, message)."""
        out: list[tuple[str, str]] = []
        p = len(self.A)
        if p == 0 or any(len(row) != p for row in self.A):
            return [("A", f"must be a non-empty square matrix, got {p} rows of lengths {[len(r) for r in self.A]}")]
        widths = {len(r) for r in self.B}
        if len(self.B) != p or len(widths) != 1 or 0 in widths:
            return [("B", f"must have {p} rows (one per row of A) of equal, non-zero length, got {len(self.B)} rows")]
        q = len(self.B[0])
        if len(self.C) != 3 or any(len(row) != p for row in self.C):
            out.append(("C", f"must be 3 rows of {p} entries (d = C delta is a 3-vector), got {len(self.C)} rows"))
        if len(self.input_bound) != q:
            out.append(("input_bound", f"must have {q} entries, one per column of B, got {len(self.input_bound)}"))
        bound = self.initial_state_bound
        for key, vec in (("initial_state", self.initial_state), ("initial_state_bound.lower", bound.lower),
                         ("initial_state_bound.upper", bound.upper)):
            if len(vec) != p:
                out.append((key, f"must have {p} entries, one per row of A, got {len(vec)}"))
        if len(bound.lower) == len(bound.upper) == p:
            bad = [k for k, (lo, hi) in enumerate(zip(bound.lower, bound.upper)) if lo > hi]
            if bad:
                out.append(("initial_state_bound.lower", f"entries {bad} exceed initial_state_bound.upper"))
        spec = self.input
        values = spec.amplitude if spec.kind == "sine" else spec.value if spec.kind == "constant" else None
        key = "input.amplitude" if spec.kind == "sine" else "input.value"
        if values is not None and len(self.input_bound) == q:
            if len(values) != q:
                out.append((key, f"has {len(values)} entries, B has {q} columns"))
            else:
                for k, (x, b) in enumerate(zip(values, self.input_bound)):
                    if abs(x) > b:
                        out.append((key, f"entry {k} is {x:g}, beyond input_bound {b:g}: no observer bound can hold"))
        return out

    def check_state(self, state: list[float]) -> str | None:
        """Why a true delta(0) is unusable, or None."""
        if len(state) != len(self.A):
            return f"must have {len(self.A)} entries, one per row of A"
        lo, hi = self.initial_state_bound.lower, self.initial_state_bound.upper
        if any(not (a <= x <= b) for x, a, b in zip(state, lo, hi)):
            return "lies outside disturbance.initial_state_bound, so no observer bound can hold"
        return None


class IDOSpec(Strict):
    Q: Matrix
    """Observer gain of (13), p x 3."""
    W: Matrix | None = None
    """Coordinate change of (9); omit it to compute W by Lemma 2 with H = diag(eig(A - Q C))."""
    H: Matrix | None = None
    """Target Metzler Hurwitz H for Lemma 2 (with W omitted)."""
    input_hold_s: Positive | None = None
    """Under link_faults, how long a set-point may stay in effect after its latest arrival, s: the IDO
    bounds the applied input by the hull of the set-points within it.  Omitted: with loss, bursts or
    outages the vehicle's offboard_loss_timeout_s (it cannot hold one longer); otherwise three control
    periods plus the jitter (reordered or duplicated set-points)."""
    velocity_noise_mps: NonNegativeVec3 = [0.0, 0.0, 0.0]
    """Bound e on the error of the measured velocity per ENU axis, m/s: the interval widens by |Q| e on
    delta and |theta_v| e on Theta (docs/ido.md).  The float32 rounding of MAVLink is added on top."""
    input_rate_bound_mps3: Positive | None = None
    """A stated bound on |d/dt (F + G u)| while an input is held, m/s^3; with input_curvature_bound_mps4.
    Omitted (the default): derived every step from the point-mass model, the speed and the interval."""
    input_curvature_bound_mps4: Positive | None = None
    """A stated bound on |d^2/dt^2 (F + G u)| while an input is held, m/s^4; with input_rate_bound_mps3."""
    model_error_mps2: NonNegativeVec3 = [0.0, 0.0, 0.0]
    """A stated bound per ENU axis on the plant's departure from the point-mass model, |dv/dt - (F + G u) - d|,
    m/s^2 (for the px4 profile: what the attitude lag's prediction leaves, docs/setpoint-contract.md).  The
    IDO's interval widens by it, and the robust filter counts it as more disturbance."""

    @model_validator(mode="after")
    def _both_stated(self):
        if (self.input_rate_bound_mps3 is None) != (self.input_curvature_bound_mps4 is None):
            raise ValueError("input_rate_bound_mps3 and input_curvature_bound_mps4 go together: give both "
                             "or neither (neither: derived from the point-mass model)")
        return self


class ESOSpec(Strict):
    bandwidth_radps: Positive
    """Both ESO poles sit at -bandwidth."""


class TrackingSpec(Strict):
    """Constant-acceleration Kalman filter that predicts each vehicle to the control instant."""

    enabled: bool = False
    """Off by default: the paper's results are those of the raw states."""
    predict_commands: bool = True
    """Under link_faults: carry each state to the instant the coming command takes effect, through the
    set-points already sent (a Smith predictor, ``gcs.control.prediction``), whether or not the filter runs."""
    jerk_noise_density_m2ps5: Positive = 20.0
    """Spectral density q of the white jerk of the model, m^2/s^5."""
    position_noise_m: Positive = 0.05
    """Standard deviation of the telemetry's position, m."""
    velocity_noise_mps: Positive = 0.05
    """Standard deviation of the telemetry's velocity, m/s."""
    initial_acceleration_std_mps2: Positive = 10.0
    """Standard deviation of the initial acceleration estimate, m/s^2."""


class Observer(Strict):
    ido: IDOSpec
    eso: ESOSpec
    tracking: TrackingSpec = TrackingSpec()


# -- safety ---------------------------------------------------------------------------
class CBFSpec(Strict):
    class_k_gain_per_s: Positive = 1.0
    """alpha of the barrier condition h' >= -alpha h of (41)."""
    activation_range_m: Positive = 20.0
    """Obstacle rows exist within this distance of an obstacle's barrier."""
    pair_activation_range_m: Positive = 5.0
    """Vehicle-pair rows exist within this distance of the pair barrier."""


class RobustSpec(Strict):
    """The robust barrier filter on the command (gcs/control/robust.py)."""

    position_gain_per_s: Positive = 2.0
    """a2 of the high-order barrier: psi1 = h' + a2 h >= 0 caps the closing speed at about a2 times the gap.
    Above the velocity CBF's class_k_gain_per_s, so that the filter leaves (41)'s decisions alone."""
    velocity_gain_per_s: Positive = 4.0
    """a1: psi = psi1' + a1 psi1 >= 0."""
    speed_gain_per_s: Positive = 1.0
    """Class-K gain of the speed barrier V^2 - V_min^2 >= 0."""
    stall_margin_mps: NonNegative = 1.0
    """V_min = the stall speed plus this, for vehicles with a stall speed."""
    max_speed_mps: Positive | None = None
    """Keep V at or below this; omitted: no maximum speed."""
    nominal_box_g: Positive = 0.5
    """The first try keeps u within this of (43)'s input, per axis, g; where that is infeasible the box opens
    to the limits.  The smaller it is, the tighter the sampled-data bound and the more often it opens."""
    ideal_input_bound_g: Positive = 10.0
    """|u| per axis for vehicles without limits (the paper's idealised model), which the sampled-data bound
    needs: the filter keeps the input within it."""
    disturbance_bound_mps2: Vec3 = [5.0, 5.0, 5.0]
    """|d| per axis that the filter assumes when no IDO feeds (43) (the ESO, or no observer), m/s^2; with the
    IDO its guaranteed interval is used instead.  The report says which."""
    disturbance_rate_bound_mps3: NonNegative = 10.0
    """|d'| the filter assumes without an IDO, m/s^3."""
    position_noise_m: NonNegative = 0.0
    """Bound on the telemetry's position error per axis, m; the velocity's is observer.ido.velocity_noise_mps."""
    autopilot_lag: bool = False
    """px4 profile: keep each answer within what the autopilot's attitude lag reaches in one period, and keep
    the barriers for the ramp it flies from the attitude reached to the answer (docs/robust-filter.md, "An
    autopilot's lag").  False: the answer is taken as applied from its arrival, which the lag breaks."""
    lag_tolerance_g: Positive = 0.05
    """With autopilot_lag: how far the applied input may stray from that ramp, g (the lag prediction's misses;
    summary.departure_steps counts the steps beyond it)."""


class APFSpec(Strict):
    obstacle_gain: NonNegative = 50.0
    """Gain k of the repulsive potential of obstacles."""
    vehicle_gain: NonNegative = 5.0
    """Gain k of the repulsive potential of other vehicles."""
    influence_m: Positive = 10.0
    """Distance rho0 from an obstacle's barrier surface within which it repels."""
    max_push_mps: Positive = 30.0
    """Largest repulsive velocity; a larger push is scaled down to it."""


class Safety(Strict):
    margin_m: NonNegative = 1.0
    """Added to every obstacle radius and to the separation to give the barrier surface."""
    min_separation_m: Positive = 2.0
    """Vehicles closer than this count as a collision."""
    stale_after_s: Positive = 0.2
    """A vehicle whose freshest state is older than this (or that is lost) is held out of the CBF-QP's
    trusted set: the others keep clear of where it may be (gcs/control/faults.py)."""
    stale_speed_bound_mps: Positive | None = None
    """Speed bound of an untrusted vehicle, for the growth of its barrier; omitted: max(its last speed,
    vehicle_defaults.cruise_speed_mps)."""
    stale_grow_max_m: Positive = 20.0
    """Cap on how far an untrusted vehicle's barrier radius grows, m."""
    cbf: CBFSpec = CBFSpec()
    apf: APFSpec = APFSpec()
    robust: RobustSpec = RobustSpec()


class Obstacle(Strict):
    name: str | None = None
    """Label in tables, figures and messages."""
    center_m: Vec3
    """Centre of the sphere (ENU)."""
    radius_m: Positive
    """Radius of the sphere; the barrier adds safety.margin_m."""


# -- run and metrics -------------------------------------------------------------------
class TelemetryNoise(Strict):
    """Bounded noise the emulator adds to the telemetry it sends (never to the plant's state): uniform in
    [-e, e] on each ENU axis, a new draw per message instant, seeded from ``run.seed``."""

    velocity_mps: NonNegativeVec3 = [0.0, 0.0, 0.0]
    """Bound e on the velocity's noise per ENU axis."""
    position_m: NonNegativeVec3 = [0.0, 0.0, 0.0]
    """Bound e on the position's noise per ENU axis."""


class Run(Strict):
    duration_s: Positive
    """Mission time flown."""
    control_rate_hz: Positive
    """Control rate: one step of the ground station per period."""
    plant_substep_s: Positive
    """RK4 step of the emulated plant; at most the control period."""
    seed: Integer = 0
    """Seed of every random draw (disturbance, noise, link faults) not given its own."""
    telemetry_noise: TelemetryNoise = TelemetryNoise()
    """What the emulator (plant-sim and the embedded one) adds to the telemetry it sends."""

    def problems(self) -> list[tuple[str, str]]:
        period = 1.0 / self.control_rate_hz
        if self.plant_substep_s > period + 1e-12:
            return [("plant_substep_s", f"{self.plant_substep_s:g} s exceeds the control period "
                                        f"1/control_rate_hz = {period:g} s")]
        return []


class Metrics(Strict):
    convergence_tolerance_m: Positive = 0.5
    """A follower has converged once its slot error stays below this."""
    convergence_hold_s: Positive = 1.0
    """... for at least this long."""
    avoidance_window_s: Annotated[list[Number], Field(min_length=2, max_length=2)] | None = None
    """Window of Tables 3/4; omitted: every time a slot comes within avoidance_range_m of an obstacle's barrier."""
    avoidance_range_m: Positive = 5.0
    """Distance from an obstacle's barrier within which a slot counts for the avoidance window."""
    trapped_vehicle: Integer | None = None
    """Id of a follower whose slot sits next to an obstacle (APF goal non-reachability)."""


Probability = Annotated[Number, Field(ge=0, lt=1)]


class Outage(Strict):
    """A timed cut of one vehicle's link (or every vehicle's), in one direction or both."""

    vehicle: Integer | None = None
    """Vehicle id; omitted: every vehicle's link."""
    start_s: NonNegative
    """Mission time the outage begins, s."""
    duration_s: Positive
    """How long the outage lasts, s."""
    direction: Literal["both", "uplink", "downlink"] = "both"
    """uplink: ground station to vehicle; downlink: vehicle to ground station."""


class LinkFaults(Strict):
    """Faults injected into every packet between the ground station and each vehicle, per direction.

    Applied on the ground station's side of every transport (the lockstep
    pipes and real links alike), reproducible by seed.
    """

    seed: Integer | None = None
    """Defaults to ``run.seed``."""
    loss: Probability = 0.0
    """Chance that a packet is dropped, independently."""
    burst_probability: Probability = 0.0
    """Chance, per packet, that a burst of losses begins (Gilbert model)."""
    burst_length: Annotated[Number, Field(ge=1)] = 5.0
    """Mean packets lost in a burst (geometric)."""
    latency_ms: NonNegative = 0.0
    """Added one-way delay, ms."""
    jitter_ms: NonNegative = 0.0
    """Extra delay, uniform in [0, jitter_ms], per packet, ms; packets may overtake each other."""
    duplicate: Probability = 0.0
    """Chance that a packet is delivered twice."""
    reorder: Probability = 0.0
    """Chance that a packet is held back behind the next one on its link."""
    outages: list[Outage] = []

    @property
    def active(self) -> bool:
        return bool(self.loss or self.burst_probability or self.latency_ms or self.jitter_ms or self.duplicate
                    or self.reorder or self.outages)

    def unknown_outage_vehicles(self, ids) -> list[tuple[int, int]]:
        """(index, vehicle) of each outage naming a vehicle not among ``ids``."""
        return [(k, o.vehicle) for k, o in enumerate(self.outages) if o.vehicle is not None and o.vehicle not in ids]


class Home(Strict):
    latitude_deg: Annotated[Number, Field(ge=-90, le=90)] = 47.397742
    """Latitude of the local frame's origin (WGS84)."""
    longitude_deg: Annotated[Number, Field(ge=-180, le=180)] = 8.545594
    """Longitude of the local frame's origin (WGS84)."""
    altitude_m: Number = 488.0
    """Altitude of the origin above mean sea level."""


class Mission(Strict):
    name: str
    """The mission's name: the default results folder is runs/<name>."""
    description: str = ""
    """Free text about the mission."""
    gravity_mps2: Positive = 9.81
    """Gravity g."""
    home: Home = Home()
    run: Run
    leader: Leader
    vehicle_defaults: VehicleDefaults = VehicleDefaults()
    vehicles: Annotated[list[Vehicle], Field(min_length=1)]
    formation: Formation
    disturbance: Disturbance
    observer: Observer
    safety: Safety = Safety()
    obstacles: list[Obstacle] = []
    metrics: Metrics = Metrics()
    link_faults: LinkFaults = LinkFaults()

    @field_validator("vehicles")
    @classmethod
    def _unique_ids(cls, vehicles):
        ids = [v.id for v in vehicles]
        dup = sorted({i for i in ids if ids.count(i) > 1})
        if dup:
            raise ValueError(f"vehicle ids must be unique; repeated: {dup}")
        return vehicles

    @property
    def ids(self) -> list[int]:
        return [v.id for v in self.vehicles]

    def index_of(self, vehicle_id: int) -> int:
        return self.ids.index(vehicle_id)

    def mass(self, v: Vehicle) -> float:
        return v.mass_kg if v.mass_kg is not None else self.vehicle_defaults.mass_kg

    def limits(self, v: Vehicle) -> Limits | None:
        return v.limits if v.limits is not None else self.vehicle_defaults.limits

    def limits_si(self, v: Vehicle) -> dict:
        """:meth:`Limits.si` of a vehicle; the paper's idealised model (no limits) where none are set."""
        lim = self.limits(v)
        return (lim if lim is not None else Limits(reverse_thrust=True)).si()

    def thrust_scale(self, v: Vehicle) -> float:
        """The thrust (N) that MAVLink's normalised thrust 1.0 stands for, for this vehicle."""
        d = self.vehicle_defaults
        if d.thrust_scale_n is not None:
            return d.thrust_scale_n
        t_max = self.limits_si(v)["thrust_max_n"]
        return t_max if math.isfinite(t_max) else 10.0 * self.mass(v) * self.gravity_mps2

    def aircraft(self, v: Vehicle) -> Aircraft | None:
        return v.aircraft if v.aircraft is not None else self.vehicle_defaults.aircraft

    @property
    def px4_profile(self) -> bool:
        """Whether the set-points follow the px4 profile (else the ideal one)."""
        return self.vehicle_defaults.setpoint_profile == "px4"

    def delta0(self, v: Vehicle) -> list[float]:
        return v.disturbance_initial_state or self.disturbance.initial_state

    def _start_collisions(self) -> list[tuple[str, str]]:
        """Vehicles that start inside their pair barrier (closer than ``safety.min_separation_m`` plus
        ``safety.margin_m``), as a start inside an obstacle's safety radius: no filter can keep a barrier
        that is crossed before the first step; closer than the separation alone, they collided."""
        out = []
        limit, barrier = self.safety.min_separation_m, self.safety.min_separation_m + self.safety.margin_m
        for k, v in enumerate(self.vehicles):
            for j, other in enumerate(self.vehicles[:k]):
                gap = math.dist(v.position_m, other.position_m)
                if gap < limit:
                    out.append((f"vehicles[{k}].position_m",
                                f"{v.label} starts {gap:.2f} m from {other.label} (vehicles[{j}]), closer than "
                                f"safety.min_separation_m {limit:.2f} m: a collision at t = 0"))
                elif gap < barrier:
                    out.append((f"vehicles[{k}].position_m",
                                f"{v.label} starts {gap:.2f} m from {other.label} (vehicles[{j}]), inside their "
                                f"pair barrier {barrier:.2f} m (safety.min_separation_m + safety.margin_m)"))
        return out

    def _aircraft_problems(self) -> list[tuple[str, str]]:
        """The profile against the aircraft models, and each model against the vehicle's limits."""
        d = self.vehicle_defaults
        if not self.px4_profile:
            key = "vehicle_defaults.aircraft" if d.aircraft is not None else next(
                (f"vehicles[{k}].aircraft" for k, v in enumerate(self.vehicles) if v.aircraft is not None), None)
            out = [] if key is None else [(key, "an aircraft model is flown by the px4 set-point profile; set "
                                                "vehicle_defaults.setpoint_profile: px4")]
            if self.safety.robust.autopilot_lag:
                out.append(("safety.robust.autopilot_lag", "the autopilot's lag is the px4 set-point profile's; "
                                                           "set vehicle_defaults.setpoint_profile: px4"))
            return out
        out = []
        for k, v in enumerate(self.vehicles):
            model = self.aircraft(v)
            if model is None:
                out.append((f"vehicles[{k}]", f"{v.label} has no aircraft model, which the px4 set-point profile "
                                              "needs: set vehicle_defaults.aircraft or vehicles[k].aircraft"))
                continue
            where = f"vehicles[{k}].aircraft" if v.aircraft is not None else "vehicle_defaults.aircraft"
            for key, m in self._model_vs_limits(k, v, model):
                problem = (where if key is None else key, m if key and key.startswith("vehicle_defaults") and where
                           == "vehicle_defaults.aircraft" and v.mass_kg is None else f"{v.label}: {m}")
                if problem not in out:  # the defaults' problems once, not once per vehicle
                    out.append(problem)
        return out

    def _model_vs_limits(self, k: int, v: Vehicle, model: Aircraft) -> list[tuple[str | None, str]]:
        """What the flight's limits ask beyond what the aircraft model can fly (key None: the model's own)."""
        lim = self.limits(v)
        lkey = f"vehicles[{k}].limits" if v.limits is not None else "vehicle_defaults.limits"
        if lim is None:
            return [(lkey, "the px4 set-point profile needs limits (thrust_max_n, bank_max_deg, load_factor_min, "
                           "load_factor_max, stall_speed_mps) that the aircraft can fly")]
        m, g, cruise = self.mass(v), self.gravity_mps2, self.vehicle_defaults.cruise_speed_mps
        stall = model.stall_speed(m, g)
        out: list[tuple[str | None, str]] = []
        if lim.stall_speed_mps < stall:
            out.append((f"{lkey}.stall_speed_mps", f"{lim.stall_speed_mps:g} m/s is below the model's stall speed "
                                                   f"sqrt(2 m g / (rho S C_L_max)) = {stall:.2f} m/s"))
        if lim.reverse_thrust:
            out.append((f"{lkey}.reverse_thrust", "a propeller aircraft (the px4 profile) has no reverse thrust"))
        if lim.thrust_max_n is None or lim.thrust_max_n > model.max_thrust(cruise) + 1e-9:
            got = "no limit" if lim.thrust_max_n is None else f"{lim.thrust_max_n:g} N"
            out.append((f"{lkey}.thrust_max_n", f"{got} exceeds the model's full-throttle thrust "
                                                f"{model.max_thrust(cruise):.2f} N at the cruise speed {cruise:g} m/s"))
        if lim.bank_max_deg is None or lim.bank_max_deg > model.roll_limit_deg:
            out.append((f"{lkey}.bank_max_deg", f"must be set and at most the model's roll_limit_deg (FW_R_LIM) "
                                                f"{model.roll_limit_deg:g}"))
        n_max = model.max_load_factor(m, g, cruise)
        if lim.load_factor_max is None or lim.load_factor_max > n_max + 1e-9:
            out.append((f"{lkey}.load_factor_max", f"must be set and at most {n_max:.2f}, the load factor of C_L_max "
                                                   f"at the cruise speed {cruise:g} m/s"))
        n_min = -n_max  # the stall of the inverted wing, taken at -C_L_max
        if lim.load_factor_min is None or lim.load_factor_min < n_min:
            out.append((f"{lkey}.load_factor_min", f"must be set and at least {n_min:.2f}, the load factor of "
                                                   f"-C_L_max at the cruise speed {cruise:g} m/s"))
        if cruise <= stall:
            out.append(("vehicle_defaults.cruise_speed_mps", f"{cruise:g} m/s is not above the stall speed "
                                                             f"{stall:.2f} m/s"))
        return out

    def problems(self) -> list[tuple[str, str]]:
        """Cross-field problems as (key path, message); empty when the file is consistent."""
        out: list[tuple[str, str]] = [(f"run.{k}", m) for k, m in self.run.problems()]
        shape_problems = [(f"disturbance.{k}", m) for k, m in self.disturbance.problems()]
        out += shape_problems
        ids = set(self.ids)
        for k, (a, b) in enumerate(self.formation.edges):
            for which, vid in (("from", a), ("to", b)):
                if vid not in ids:
                    out.append((f"formation.edges[{k}]", f"{which} vehicle {vid} is not in vehicles"))
            if a == b:
                out.append((f"formation.edges[{k}]", f"self-loop on vehicle {a}"))
        for k, vid in enumerate(self.formation.pinned):
            if vid not in ids:
                out.append((f"formation.pinned[{k}]", f"vehicle {vid} is not in vehicles"))
        for k, v in enumerate(self.vehicles):
            if v.disturbance_initial_state is not None and not shape_problems:
                why = self.disturbance.check_state(v.disturbance_initial_state)
                if why:
                    out.append((f"vehicles[{k}].disturbance_initial_state", why))
            margin = self.safety.margin_m
            for j, ob in enumerate(self.obstacles):
                dist = math.dist(v.position_m, ob.center_m)
                if dist < ob.radius_m + margin:
                    label = f"obstacles[{j}]" + (f" ({ob.name})" if ob.name else "")
                    out.append((f"vehicles[{k}].position_m",
                                f"{v.label} starts {dist:.2f} m from the centre of {label}, inside its "
                                f"safety radius {ob.radius_m + margin:.2f} m (radius + safety.margin_m)"))
            lim = self.limits(v)
            if lim is not None and lim.reverse_thrust and lim.thrust_max_n is None:
                out.append((f"vehicles[{k}].limits", "reverse_thrust needs thrust_max_n"))
        out += self._start_collisions()
        out += self._aircraft_problems()
        why = None if shape_problems else self.disturbance.check_state(self.disturbance.initial_state)
        if why:
            out.append(("disturbance.initial_state", why))
        ido = self.observer.ido
        p = len(self.disturbance.A)
        if not shape_problems:  # the observer's shapes follow the exosystem's
            if len(ido.Q) != p or any(len(r) != 3 for r in ido.Q):
                out.append(("observer.ido.Q", f"must be {p} rows of 3"))
            for key, m in (("W", ido.W), ("H", ido.H)):
                if m is not None and (len(m) != p or any(len(r) != p for r in m)):
                    out.append((f"observer.ido.{key}", f"must be {p} x {p}"))
        for k, vehicle in self.link_faults.unknown_outage_vehicles(ids):
            out.append((f"link_faults.outages[{k}].vehicle", f"vehicle {vehicle} is not in vehicles"))
        tv = self.metrics.trapped_vehicle
        if tv is not None and tv not in ids:
            out.append(("metrics.trapped_vehicle", f"vehicle {tv} is not in vehicles"))
        win = self.metrics.avoidance_window_s
        if win is not None and not 0 <= win[0] < win[1]:
            out.append(("metrics.avoidance_window_s", "must be [start, end] with 0 <= start < end"))
        return out
