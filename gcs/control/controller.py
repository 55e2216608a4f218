"""The obstacle-avoidance formation controller (43), composed from the parts.

One call of :meth:`FormationController.step` is one control period on the
data path of ARCHITECTURE.md::

    vehicle state -> observer (IDO/ESO) -> formation law (33) -> safety filter
    (CBF-QP or APF) -> command filter -> acceleration law (43) -> allocation
    (47) with limits

Acceleration law (43), with s_f the command-filtered safe velocity::

    a = ds_f/dt + L_l^-1 (-z_l - lambda_z z_z) - d_hat,   z_z = L_l (v - s_f)
    u = G^-1 (a - F)

Derivative of the safe velocity.  s_c of (41) is the solution of a QP and
has no analytic derivative.  It passes through a first-order command filter
``tau ds_f/dt = s_c - s_f``, discretised exactly for s_c held over the
control period h.  The feed-forward is the exact mean of ds_f/dt over the
period the command is held, ``(1 - exp(-h/tau)) / h (s_c - s_f)``: the
instantaneous ``(s_c - s_f) / tau`` overshoots a ramp by 21% at h = 20 ms,
tau = 50 ms.  The filter starts at s_c, so it adds no start-up transient.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from . import model
from .apf import PotentialFieldFilter
from .cbf import SafetyResult
from .eso import ExtendedStateObserver
from .formation import FormationLaw
from .ido import IntervalObserver, LateInput
from .model import Allocation, InputLimits

OBSERVERS = ("ido", "eso", "none")


@dataclass
class ControlOutput:
    """Everything one control step decided, per vehicle (leading axis N)."""

    command: Allocation
    """(T, L, mu) after the limits: what is sent."""
    frame_chi: np.ndarray
    """Course of the wind axes the command was computed in, rad (N,)."""
    frame_gamma: np.ndarray
    """Flight-path angle of those axes, rad (N,)."""
    requested_input: np.ndarray
    """Equivalent input u of (43) before the limits, (N, 3)."""
    saturation: model.Saturation
    virtual_velocity: np.ndarray
    """Virtual formation velocity s'_d of (33), (N, 3)."""
    safe_velocity: np.ndarray
    """Safe virtual velocity s_c of (41), (N, 3)."""
    filtered_velocity: np.ndarray
    """Command-filtered safe velocity s_f that the vehicles track, (N, 3)."""
    disturbance_estimate: np.ndarray
    """d_hat used by (43), (N, 3); zero without an observer."""
    ido_bounds: tuple[np.ndarray, np.ndarray] | None
    """IDO lower and upper bounds, each (N, 3), if an IDO is run."""
    eso_estimate: np.ndarray | None
    """ESO estimate (N, 3), if an ESO is run."""
    safety: SafetyResult | None
    """CBF-QP diagnostics (None with APF)."""


class FormationController:
    """Controller (43) for N followers.

    Parameters
    ----------
    law : FormationLaw
        Graph, offsets and the position gain lambda_l.
    velocity_gain : array_like, shape (3,) or (N, 3)
        Diagonal of lambda_z, 1/s.
    safety : CBFSafetyFilter or PotentialFieldFilter
    reference : callable
        ``reference(t)`` -> ReferenceSample of the virtual leader.
    mass : array_like, shape (N,)
    limits : list of InputLimits
    observer : {'ido', 'eso', 'none'}
        Which estimate feeds (43).  Every observer that is given is run, so
        the others can be evaluated on the same flight.
    ido, eso : IntervalObserver, ExtendedStateObserver, optional
    command_filter_s : float
        Time constant tau of the command filter, s.
    v_floor : float
        Below this speed the wind axes follow the commanded direction, m/s.
    drag_per_m : float or array_like, shape (N,)
        Quadratic drag ``k`` of the drift F, 1/m (0 in the paper's model).
    """

    def __init__(self, law: FormationLaw, velocity_gain, safety, reference, mass, limits: list[InputLimits],
                 observer: str = "ido", ido: IntervalObserver | None = None,
                 eso: ExtendedStateObserver | None = None, command_filter_s: float = 0.05,
                 v_floor: float = 1.0, g: float = model.GRAVITY, drag_per_m=0.0):
        if observer not in OBSERVERS:
            raise ValueError(f"observer must be one of {OBSERVERS}, got {observer!r}")
        if observer == "ido" and ido is None or observer == "eso" and eso is None:
            raise ValueError(f"observer {observer!r} selected but not given")
        n = law.graph.size
        self.law = law
        self.velocity_gain = np.broadcast_to(np.asarray(velocity_gain, float), (n, 3)).copy()
        self.safety = safety
        self.reference = reference
        self.mass = np.asarray(mass, dtype=float)
        self.limits = model.FleetLimits.of(list(limits))
        self.negative_lift = self.limits.load_factor_min < 0
        self.observer = observer
        self.ido, self.eso = ido, eso
        self.tau = float(command_filter_s)
        self.v_floor = float(v_floor)
        self.g = float(g)
        self.drag = np.broadcast_to(np.asarray(drag_per_m, dtype=float), (n,)).copy()
        self.uniform = law.uniform and bool(np.all(self.velocity_gain == self.velocity_gain[0]))

    def reset(self, t: float, velocity: np.ndarray, delta_bounds: tuple[np.ndarray, np.ndarray] | None = None,
              heading: tuple[float, float] = (0.0, 0.0),
              held: tuple[Allocation, tuple[np.ndarray, np.ndarray]] | None = None) -> None:
        """Start the observers and filters at time t from the measured velocity.

        ``held`` is what the vehicles fly until the first command takes
        effect, with its commanded (chi, gamma), where known; otherwise the
        first command is taken to hold from t.
        """
        n = len(velocity)
        if self.ido is not None:
            if delta_bounds is None:
                raise ValueError("the IDO needs the bound on the exosystem's initial state")
            self.ido.reset(velocity, *delta_bounds)
        if self.eso is not None:
            self.eso.reset(velocity)
        self._t = t
        self._velocity = np.array(velocity, dtype=float)
        self._filtered = None
        self._period = None
        self._frame = (np.full(n, heading[0]), np.full(n, heading[1]))
        # (u, its frame) surely in effect at self._t, and those committed since: (u, frame, earliest, latest
        # time it takes effect).  Below v_floor a vehicle's wind axes are its command's, so each keeps its frame.
        self._held = None if held is None else (model.deallocate(held[0], self.mass, self.g), held[1])
        self._pending: list[tuple[np.ndarray, tuple, float, float]] = []
        self._uncommitted = None  # the last command, until commit() says what the vehicle applies

    # -- observers ------------------------------------------------------------
    def _drift(self, velocity: np.ndarray) -> np.ndarray:
        return model.drift(velocity, self.g, self.drag)

    def _control_accel(self, u: np.ndarray, chi: np.ndarray, gamma: np.ndarray, velocity: np.ndarray) -> np.ndarray:
        """Known part ``F + G u`` of the acceleration for an applied u."""
        return model.acceleration(u, chi, gamma, self.g, self._drift(velocity))

    def _update_observers(self, t: float, velocity: np.ndarray) -> None:
        """Advance the observers over [self._t, t] with the inputs the vehicles held in it.

        Each committed input takes effect somewhere in its window (at once in
        lockstep); one whose window reaches into the step is a switch the IDO
        integrates (LateInput), and the last of them holds at the end.
        """
        if self._uncommitted is not None:
            self.commit(self._uncommitted)
        dt, t0 = t - self._t, self._t
        if dt <= 0 or (self._held is None and not self._pending):
            return
        if self._held is None:  # the first step: its input holds from the start
            self._held = self._pending.pop(0)[:2]
        window = list(itertools.takewhile(lambda p: p[2] < t, self._pending))  # in effect before t, perhaps
        chain = [self._held] + [p[:2] for p in window]
        at_t0 = [self._control_accel(u, *model.flight_path(self._velocity, *frame, self.v_floor)[1:], self._velocity)
                 for u, frame in chain]
        u, frame = chain[-1]
        accel = (at_t0[-1], self._control_accel(u, *model.flight_path(velocity, *frame, self.v_floor)[1:], velocity))
        late = [LateInput(min(max(lo - t0, 0.0), dt), min(max(hi - t0, 0.0), dt), before - after)
                for (_, _, lo, hi), before, after in zip(window, at_t0, at_t0[1:]) if hi > t0]
        speeds = (self._velocity, velocity)
        if self.ido is not None:
            self.ido.update(dt, speeds, accel, late)
        if self.eso is not None:  # the baseline takes each input as held from its sample on
            self.eso.update(dt, speeds, accel)
        while self._pending and self._pending[0][3] <= t:
            self._held = self._pending.pop(0)[:2]

    def _estimate(self, velocity: np.ndarray, ido_bounds) -> np.ndarray:
        if self.observer == "ido":
            return 0.5 * (ido_bounds[0] + ido_bounds[1])
        if self.observer == "eso":
            return self.eso.estimate(velocity)
        return np.zeros_like(velocity)

    # -- the law ----------------------------------------------------------------
    def _command_filter(self, safe: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """Filtered safe velocity s_f at this tick and its mean rate over the coming period.

        s_c is held for a period h, so s_f moves by ``(1 - exp(-h/tau)) (s_c - s_f)``
        in it; the feed-forward is that change divided by h (it tends to
        ``(s_c - s_f) / tau`` as h -> 0).  h is the last period seen.
        """
        if self._filtered is None:
            self._filtered = safe.copy()
        elif dt > 0:
            self._filtered = self._filtered + (1.0 - np.exp(-dt / self.tau)) * (self._target - self._filtered)
            self._period = dt
        self._target = safe
        h = self._period
        gain = -np.expm1(-h / self.tau) / h if h else 1.0 / self.tau
        return self._filtered, gain * (safe - self._filtered)

    def _feedback(self, position: np.ndarray, velocity: np.ndarray, leader_position: np.ndarray,
                  filtered: np.ndarray) -> np.ndarray:
        """``L_l^-1 (-z_l - lambda_z z_z)`` of (43)."""
        if self.uniform:
            slot_error = self.law.slot_error(position, leader_position)
            return -slot_error - self.velocity_gain * (velocity - filtered)
        z_l = self.law.formation_error(position, leader_position)
        z_z = self.law.velocity_error(velocity, filtered)
        return self.law.pinned.solve(-z_l - self.velocity_gain * z_z)

    def _frame_for(self, velocity: np.ndarray, safe: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Wind axes of the command: the velocity's, or at low speed the safe velocity's direction."""
        prev_chi, prev_gamma = self._frame
        moving = np.linalg.norm(safe, axis=1) > 1e-3
        _, s_chi, s_gamma = model.flight_path(safe, prev_chi, prev_gamma, v_floor=0.0)
        fb_chi = np.where(moving, s_chi, prev_chi)
        fb_gamma = np.where(moving, s_gamma, prev_gamma)
        _, chi, gamma = model.flight_path(velocity, fb_chi, fb_gamma, self.v_floor)
        return chi, gamma

    def step(self, t: float, position: np.ndarray, velocity: np.ndarray) -> ControlOutput:
        """One control period at time t from the measured ENU position and velocity, (N, 3) each."""
        position = np.asarray(position, dtype=float)
        velocity = np.asarray(velocity, dtype=float)
        dt = t - self._t
        self._update_observers(t, velocity)
        ido_bounds = self.ido.disturbance_bounds(velocity) if self.ido is not None else None
        d_hat = self._estimate(velocity, ido_bounds)
        ref = self.reference(t)
        virtual = self.law.virtual_velocity(position, ref.position, ref.velocity)
        if isinstance(self.safety, PotentialFieldFilter):
            safe, diag = self.safety.filter(position, virtual), None
        else:
            diag = self.safety.filter(position, virtual)
            safe = diag.velocity
        filtered, filtered_rate = self._command_filter(safe, dt)
        accel = filtered_rate + self._feedback(position, velocity, ref.position, filtered) - d_hat
        chi, gamma = self._frame_for(velocity, safe)
        u = model.equivalent_input(accel, chi, gamma, self.g, self._drift(velocity))
        command, sat = model.saturate(model.allocate(u, self.mass, self.g, self.negative_lift),
                                      self.mass, self.limits, self.g)
        self._t, self._velocity, self._frame = t, velocity, (chi, gamma)
        self._uncommitted = command  # what the observers assume is applied unless commit() says otherwise
        return ControlOutput(
            command=command, frame_chi=chi, frame_gamma=gamma, requested_input=u, saturation=sat,
            virtual_velocity=virtual, safe_velocity=safe, filtered_velocity=filtered.copy(),
            disturbance_estimate=d_hat,
            ido_bounds=ido_bounds,
            eso_estimate=self.eso.estimate().copy() if self.eso is not None else None,
            safety=diag,
        )

    def commit(self, applied: Allocation, delay: tuple[float, float] | None = None) -> None:
        """Record the input the vehicle will actually apply (after the wire's quantisation).

        The observers must see this, not the request: otherwise a clipped or
        rounded command looks like a disturbance.  ``delay`` bounds how long
        after this step's sample the input takes effect, s (a real link; the
        previous input holds until then); None: at the sample, as in lockstep.
        """
        lo, hi = (0.0, 0.0) if delay is None else delay
        self._pending.append((model.deallocate(applied, self.mass, self.g), self._frame, self._t + lo, self._t + hi))
        self._uncommitted = None
