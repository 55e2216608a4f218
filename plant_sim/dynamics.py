"""Point-mass fixed-wing dynamics (5) for N vehicles, with the disturbance exosystem (8).

The aircraft is integrated in Cartesian form, which is regular at V = 0 and
identical to (5) for V > 0 (docs/scheme.md, "The model (5)-(7)")::

    dl/dt = v
    dv/dt = [0, 0, -g] - k |v| v + g (u_x e_V + u_y e_chi + u_z e_gamma) + C delta
    d(delta)/dt = A delta + B w(t)

with ``u = (T, L sin mu, L cos mu) / (m g)``, an optional quadratic drag
``k`` (0 in the paper's model) and the wind axes e_V, e_chi,
e_gamma of the velocity direction (ENU, chi from +x towards +y, gamma up).
Below ``v_floor`` the velocity direction is undefined, and the vehicle uses
the direction it was commanded (the attitude of its set-point) instead.  Which
of the two it uses is decided when a command arrives, and holds with it: a
vehicle below ``v_floor`` then keeps the commanded axes until the next command
even if it speeds up past ``v_floor``, and one at or above it follows its
velocity until the speed falls to ``v_floor``, where the axes freeze in the
velocity's direction of that instant (found within the integration substep).
So the wind axes never jump while a command is held, only when one arrives.
(No rule of the velocity alone can do that: a direction field continuous on a
ball that equals the velocity's direction on its boundary does not exist.)

Inputs (T, L, mu) are held between commands, as a zero-order hold, and are
saturated to the vehicle's limits before use.  RK4 advances every vehicle at
once with a fixed substep.  This module knows nothing of the ground station.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

GRAVITY = 9.81


# gcs.control.model.InputLimits has the same fields: plant_sim may not import gcs, nor gcs.control mission
# (docs/development.md, "The import rules"), so the vehicle's limits and the controller's are each defined here.
@dataclass(frozen=True)
class VehicleLimits:
    """Actuator limits of one aircraft; ``inf`` means unlimited (SI, radians)."""

    thrust_max_n: float = np.inf
    reverse_thrust: bool = True
    bank_max_rad: float = np.inf
    load_factor_min: float = -np.inf
    load_factor_max: float = np.inf
    stall_speed_mps: float = 0.0


class SineInput:
    """``w(t) = amplitude sin(rate t + phase)``, the same for every vehicle; the paper's w."""

    def __init__(self, n: int, amplitude, angular_rate_radps: float, phase_rad: float = 0.0):
        self.n = n
        self.amplitude = np.atleast_1d(np.asarray(amplitude, dtype=float))
        self.rate = float(angular_rate_radps)
        self.phase = float(phase_rad)

    def __call__(self, t: float) -> np.ndarray:
        return self.amplitude * np.sin(self.rate * t + self.phase)  # broadcasts over vehicles


class ConstantInput:
    """A constant w for every vehicle."""

    def __init__(self, n: int, value):
        self.value = np.broadcast_to(np.atleast_1d(np.asarray(value, dtype=float)), (n, np.size(value)))

    def __call__(self, t: float) -> np.ndarray:
        return self.value


class RandomInput:
    """Seeded random w, uniform in [-bound, bound], held for ``hold_s``; a different draw per vehicle.

    It is a deterministic function of t (the same t gives the same value),
    so RK4's stages see a consistent signal.  It repeats after ``period_s``.
    """

    def __init__(self, n: int, bound, hold_s: float, seed: int, period_s: float = 600.0):
        bound = np.atleast_1d(np.asarray(bound, dtype=float))
        self.hold = float(hold_s)
        count = max(1, int(np.ceil(period_s / hold_s)))
        rng = np.random.default_rng(seed)
        self.values = rng.uniform(-1.0, 1.0, size=(count, n, len(bound))) * bound

    def __call__(self, t: float) -> np.ndarray:
        return self.values[int(np.floor(t / self.hold + 1e-9)) % len(self.values)]


class FixedWingFleet:
    """N point-mass fixed-wing aircraft under disturbance.

    Parameters
    ----------
    mass : array_like, shape (N,)
    limits : list of VehicleLimits
    position, velocity : array_like, shape (N, 3)
        Initial ENU state.
    A, B, C : array_like
        Exosystem (8), shared by all vehicles: (p, p), (p, q), (3, p).
    delta0 : array_like, shape (N, p)
        True initial exosystem state.
    disturbance_input : callable
        ``w(t)`` -> array broadcastable to (N, q).
    heading : (chi, gamma)
        Direction the aircraft point at rest before the first command, rad.
    drag_per_m : float or array_like, shape (N,)
        Quadratic drag: ``-k |v| v`` is added to the acceleration (0: the paper's drag-free model).
    """

    def __init__(self, mass, limits: list[VehicleLimits], position, velocity, A, B, C, delta0,
                 disturbance_input, g: float = GRAVITY, v_floor: float = 1.0, heading=(0.0, 0.0),
                 drag_per_m=0.0):
        self.mass = np.asarray(mass, dtype=float)
        n = len(self.mass)
        self.limits = list(limits)
        self.g = float(g)
        self.v_floor = float(v_floor)
        self.A, self.B, self.C = (np.atleast_2d(np.asarray(x, dtype=float)) for x in (A, B, C))
        p = self.A.shape[0]
        self._linear = np.zeros((3 + p, 3 + p))  # y @ _linear = [C delta | A delta] for y = [v | delta]
        self._linear[3:, :3] = self.C.T
        self._linear[3:, 3:] = self.A.T
        self.w = disturbance_input
        self.drag = np.broadcast_to(np.asarray(drag_per_m, dtype=float), (n,)).copy()
        self._has_drag = bool(np.any(self.drag))
        self.time = 0.0
        self.position = np.array(position, dtype=float).reshape(n, 3)
        self.velocity = np.array(velocity, dtype=float).reshape(n, 3)
        self.delta = np.array(delta0, dtype=float).reshape(n, self.A.shape[0])
        self._t_max = np.array([lim.thrust_max_n for lim in limits])
        self._t_min = np.array([-lim.thrust_max_n if lim.reverse_thrust else 0.0 for lim in limits])
        self._mu_max = np.array([lim.bank_max_rad for lim in limits])
        self._n_min = np.array([lim.load_factor_min for lim in limits])
        self._n_max = np.array([lim.load_factor_max for lim in limits])
        self._stall = np.array([lim.stall_speed_mps for lim in limits])
        self.thrust = np.zeros(n)
        self.lift = self.mass * self.g  # wings level, 1 g until commanded
        self.bank = np.zeros(n)
        self.command_chi = np.full(n, float(heading[0]))
        self.command_gamma = np.full(n, float(heading[1]))
        self.fixed = np.zeros(n, dtype=bool)
        """Per vehicle: are its wind axes the commanded direction (held until the next command)?"""
        self.saturated = np.zeros(n, dtype=bool)
        """Whether the last command was clipped by a limit, per vehicle."""
        self.trace: list[tuple[float, np.ndarray]] | None = None
        """If a list: (time, positions (N, 3)) appended after every integration substep, for evaluation."""
        self._hold()
        self._latch()

    @property
    def size(self) -> int:
        return len(self.mass)

    def set_command(self, thrust, lift, bank, chi=None, gamma=None) -> np.ndarray:
        """Hold (T, L, mu) from now on, after the limits; returns the per-vehicle saturation flags.

        ``chi``/``gamma`` are the commanded direction, used while V < v_floor.
        Non-finite entries keep that vehicle's previous command.
        """
        thrust, lift, bank = (np.asarray(x, dtype=float) for x in (thrust, lift, bank))
        ok = np.isfinite(thrust) & np.isfinite(lift) & np.isfinite(bank)
        thrust, lift, bank = (np.where(ok, x, 0.0) for x in (thrust, lift, bank))  # no inf - inf below
        mg = self.mass * self.g
        t_sat = np.clip(thrust, self._t_min, self._t_max)
        mu_sat = np.clip(bank, -self._mu_max, self._mu_max)
        l_sat = np.clip(lift / mg, self._n_min, self._n_max) * mg
        clipped = (np.abs(t_sat - thrust) > 1e-5 * np.maximum(1.0, np.abs(thrust)))
        clipped |= np.abs(mu_sat - bank) > 1e-5
        clipped |= np.abs(l_sat - lift) > 1e-5 * np.maximum(1.0, np.abs(lift))
        self.thrust = np.where(ok, t_sat, self.thrust)
        self.lift = np.where(ok, l_sat, self.lift)
        self.bank = np.where(ok, mu_sat, self.bank)
        if chi is not None:
            good = ok & np.isfinite(chi) & np.isfinite(gamma)
            self.command_chi = np.where(good, chi, self.command_chi)
            self.command_gamma = np.where(good, gamma, self.command_gamma)
        self.saturated = clipped & ok
        self._hold()
        self._latch()
        return self.saturated

    def disturbance(self) -> np.ndarray:
        """True disturbance ``d = C delta``, shape (N, 3); for evaluation only."""
        return self.delta @ self.C.T

    def flight_path(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Speed, course and flight-path angle of each aircraft (commanded direction below v_floor)."""
        return self._angles(self.velocity)

    def stalled(self) -> np.ndarray:
        """Per vehicle: is the speed below the stall speed?"""
        return np.linalg.norm(self.velocity, axis=1) < self._stall

    def _angles(self, velocity):
        speed = np.linalg.norm(velocity, axis=1)
        chi = np.where(self.fixed, self.command_chi, np.arctan2(velocity[:, 1], velocity[:, 0]))
        gamma = np.where(self.fixed, self.command_gamma,
                         np.arctan2(velocity[:, 2], np.hypot(velocity[:, 0], velocity[:, 1])))
        return speed, chi, gamma

    def _latch(self) -> None:
        """A command arrived: below v_floor the vehicle takes its commanded axes until the next one."""
        self.fixed = np.linalg.norm(self.velocity, axis=1) < self.v_floor

    def _freeze(self, rows: np.ndarray, v: np.ndarray) -> None:
        """Vehicles ``rows`` reached v_floor from above at velocities v (K, 3): their axes stay v's direction."""
        self.command_chi[rows] = np.arctan2(v[:, 1], v[:, 0])
        self.command_gamma[rows] = np.arctan2(v[:, 2], np.hypot(v[:, 0], v[:, 1]))
        self.fixed[rows] = True
        self._hold()

    def _derivative(self, t, y, rows=None):
        """Rate of the stacked state ``y = [v | delta]``, shape (N, 3 + p), or of vehicles ``rows`` only.

        The wind axes come from direction cosines of v, not from angles.
        """
        vx, vy, vz = y[:, 0], y[:, 1], y[:, 2]
        vh = np.sqrt(vx * vx + vy * vy)
        speed = np.sqrt(vh * vh + vz * vz)
        pick = (lambda x: x) if rows is None else (lambda x: x[rows])
        fixed = pick(self.fixed)
        if not fixed.any() and vh.min() > 1e-12:
            cc, sc, cg, sg = vx / vh, vy / vh, vh / speed, vz / speed
        else:
            moving = ~fixed & (speed > 0.0)
            level = vh > 1e-12
            safe_vh, safe_v = np.where(level, vh, 1.0), np.where(moving, speed, 1.0)
            cc = np.where(moving, np.where(level, vx / safe_vh, 1.0), pick(self._cmd_cos_chi))
            sc = np.where(moving, np.where(level, vy / safe_vh, 0.0), pick(self._cmd_sin_chi))
            cg = np.where(moving, vh / safe_v, pick(self._cmd_cos_gamma))
            sg = np.where(moving, vz / safe_v, pick(self._cmd_sin_gamma))
        gux, guy, guz = (pick(x) for x in self._gu)
        rate = y @ self._linear  # [C delta | A delta]
        rate[:, 0] += gux * cg * cc - guy * sc - guz * sg * cc
        rate[:, 1] += gux * cg * sc + guy * cc - guz * sg * sc
        rate[:, 2] += gux * sg + guz * cg - self.g
        if self._has_drag:
            rate[:, :3] -= (pick(self.drag) * speed)[:, None] * y[:, :3]
        w = self.w(t)
        rate[:, 3:] += (w if rows is None else np.broadcast_to(w, (self.size, w.shape[-1]))[rows]) @ self.B.T
        return rate

    def _hold(self) -> None:
        """Cache what the held command means for the derivative: u and the commanded direction."""
        # g u = (T, L sin mu, L cos mu) / m
        self._gu = (self.thrust / self.mass, self.lift * np.sin(self.bank) / self.mass,
                    self.lift * np.cos(self.bank) / self.mass)
        self._cmd_cos_chi, self._cmd_sin_chi = np.cos(self.command_chi), np.sin(self.command_chi)
        self._cmd_cos_gamma, self._cmd_sin_gamma = np.cos(self.command_gamma), np.sin(self.command_gamma)

    def advance(self, duration: float, substep: float) -> None:
        """Integrate for ``duration`` seconds with RK4 steps no longer than ``substep``."""
        steps = max(1, int(np.ceil(duration / substep - 1e-9)))
        h = duration / steps
        for _ in range(steps):
            self._rk4(h)

    def _step(self, t: float, p: np.ndarray, y: np.ndarray, h, rows=None) -> tuple[np.ndarray, np.ndarray]:
        """One RK4 step of length h (float, or one per row) from (p, y) at t: the new (p, y)."""
        k1 = self._derivative(t, y, rows)
        y2 = y + 0.5 * h * k1
        k2 = self._derivative(t + 0.5 * h, y2, rows)
        y3 = y + 0.5 * h * k2
        k3 = self._derivative(t + 0.5 * h, y3, rows)
        y4 = y + h * k3
        k4 = self._derivative(t + h, y4, rows)
        return p + h / 6.0 * (y[:, :3] + 2 * y2[:, :3] + 2 * y3[:, :3] + y4[:, :3]), y + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)

    def _rk4(self, h: float) -> None:
        t, p = self.time, self.position
        y = np.hstack([self.velocity, self.delta])
        p1, y1 = self._step(t, p, y, h)
        down = ~self.fixed & (np.linalg.norm(y1[:, :3], axis=1) < self.v_floor)
        for r in np.flatnonzero(down):  # it reached v_floor in the substep: again, split where it did
            s0, s1 = np.linalg.norm(y[r, :3]), np.linalg.norm(y1[r, :3])
            part = h * min(max((s0 - self.v_floor) / max(s0 - s1, 1e-300), 0.0), 1.0)
            rows = np.array([r])
            pa, ya = self._step(t, p[rows], y[rows], part, rows)
            self._freeze(rows, ya[:, :3])
            p1[r], y1[r] = (x[0] for x in self._step(t + part, pa, ya, h - part, rows))
        self.position = p1
        self.velocity, self.delta = y1[:, :3], y1[:, 3:]
        self.time = t + h
        if self.trace is not None:
            self.trace.append((self.time, self.position.copy()))
