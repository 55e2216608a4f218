"""The obstacle-avoidance formation controller (43), composed from the parts.

One call of :meth:`FormationController.step` is one control period on the
data path of docs/scheme.md::

    vehicle state -> observer (IDO/ESO) -> formation law (33) -> safety filter
    (CBF-QP or APF) -> command filter -> acceleration law (43) -> allocation
    (47) with limits

Acceleration law (43), with s_f the command-filtered safe velocity::

    a = ds_f/dt - L_l^-1 lambda_z z_z - d_hat,   z_z = L_l (v - s_f)
    u = G^-1 (a - F)

The printed (43) also has ``-L_l^-1 z_l``, a pull of each vehicle towards its
slot that bypasses the safety filter: at equilibrium ``v -> s_f - z_l /
lambda_z``, so a slot inside or behind a barrier drags the vehicle through it
(docs/scheme.md, "The acceleration law (43)").  Without it the cascade
``z_l' = -lambda_l z_l + L_l^-1 z_z``, ``z_z' = -lambda_z z_z + L_l (d - d_hat)`` still
converges, and the vehicle tracks the safe velocity; ``slot_feedback=True`` restores the printed form.

The robust filter (``gcs.control.robust``), where the configuration has one,
then decides the input: it returns the u nearest to (43)'s that keeps every
barrier over the coming hold and is flyable as it is; allocation (47) and the
saturation after it only encode it (the saturation is a projection onto the
flyable inputs, :func:`gcs.control.model.project_input`, which is the identity
on what the filter returns).

Derivative of the safe velocity.  s_c of (41) is the solution of a QP and
has no analytic derivative.  It passes through a first-order command filter
``tau ds_f/dt = s_c - s_f``, discretised exactly for s_c held over the
control period h.  The feed-forward is the exact mean of ds_f/dt over the
period the command is held, ``(1 - exp(-h/tau)) / h (s_c - s_f)``: the
instantaneous ``(s_c - s_f) / tau`` overshoots a ramp by 21% at h = 20 ms,
tau = 50 ms.  The filter starts at s_c, so it adds no start-up transient.

An imperfect link (``gcs.control.faults``).  ``step`` takes, beside the
states, when each was sampled and which vehicles the link lost:

- with a tracker (``gcs.control.tracking``), the formation law, the safety
  filter and (43) act on the states predicted to the control instant;
  the observers always take the states as sampled;
- states older than ``stale_after_s`` and lost vehicles are untrusted: moving
  obstacles for the others in the CBF-QP (the APF baseline ignores trust);
- a lost vehicle leaves the formation graph (rebuilt once per change, with
  the spanning-tree check and re-pinning); when it returns its IDO interval
  restarts from the exosystem bound and its ESO and tracker from its state;
- on a lossy link (``input_hold_s`` set) the observers advance each vehicle
  from its last sample to its new one, with the applied input known only to
  be one of the recent set-points (``gcs.control.ido``).  Without faults the
  exact step of today runs, unchanged;
- on a lossy link the formation law, the safety filter and (43) act on each
  vehicle's state carried from its sample to the instant the command takes
  effect, through the set-points already sent (``gcs.control.prediction``,
  a Smith predictor; it replaces the tracker's prediction, which then only
  smooths the samples), and (43) takes as d_hat the point of the IDO's
  guaranteed interval nearest zero: under lost set-points any sharper
  estimate mistakes a set-point that never arrived for disturbance, and its
  midpoint is as wide as the hull of the candidate inputs.

Events (topology changes, re-pinning, restarts, trust) collect in ``events``
as (mission time, text) for the runner's record.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from . import model
from .apf import PotentialFieldFilter
from .cbf import SafetyResult
from .eso import ExtendedStateObserver
from .faults import FaultPolicy, moving_obstacles, untrusted
from .formation import FormationLaw
from .graph import without
from .ido import ExosystemBound, IntervalObserver, LateInput, propagate_state_bound
from .model import Allocation, InputLimits
from .prediction import effect_times, predict
from .robust import RobustBarrierFilter, RobustResult
from .tracking import StateTracker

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
    untrusted: np.ndarray | None = None
    """(N,) bool: vehicles the safety filter held out of its trusted set (stale or lost)."""
    nominal_input: np.ndarray | None = None
    """u of (43) before the robust filter, (N, 3); None without one."""
    guard: RobustResult | None = None
    """The robust filter's diagnostics, if it ran."""
    departure: np.ndarray | None = None
    """(N,) how far the input the vehicle applies strays from what the robust filter took it to be within the
    period, |u| in g: from the command, the larger of its start's and its end's distance (an autopilot's lag ramps
    it from one to the other); with ``autopilot_lag``, from the ramp the filter kept (its start from the input
    taken at the window's start, its end from the command) beyond ``lag_tolerance_g``; set by
    :meth:`FormationController.commit`."""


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
    tracker : StateTracker, optional
        Predicts the states to the control instant (telemetry latency); None: the states as given.
    faults : FaultPolicy, optional
        Trust, lost vehicles and lossy-link inputs; the default trusts states up to 0.2 s old.
    names : list of str, optional
        Vehicle names for the events.
    guard : RobustBarrierFilter, optional
        The robust filter on u, after (43); None: (43)'s input is sent, projected onto the flyable set.
    period_s : float
        The control period, s (the hold of the first command, before a period has been seen).
    disturbance_bound : array_like, shape (3,)
        Per axis: the bound on |d| the robust filter uses without an IDO, m/s^2.
    disturbance_rate_bound : float
        The bound on |d'| it uses without an IDO, m/s^3.
    slot_feedback : bool
        Keep the printed (43)'s ``-L_l^-1 z_l`` (module docstring); False by default.
    """

    def __init__(self, law: FormationLaw, velocity_gain, safety, reference, mass, limits: list[InputLimits],
                 observer: str = "ido", ido: IntervalObserver | None = None,
                 eso: ExtendedStateObserver | None = None, command_filter_s: float = 0.05,
                 v_floor: float = 1.0, g: float = model.GRAVITY, drag_per_m=0.0,
                 tracker: StateTracker | None = None, faults: FaultPolicy | None = None,
                 names: list[str] | None = None, guard: RobustBarrierFilter | None = None, period_s: float = 0.02,
                 disturbance_bound=(np.inf, np.inf, np.inf), disturbance_rate_bound: float = np.inf,
                 slot_feedback: bool = False):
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
        self.tracker = tracker
        self.faults = FaultPolicy() if faults is None else faults
        self.names = list(names) if names is not None else [f"vehicle {i}" for i in range(n)]
        self._base_law = law
        self.events: list[tuple[float, str]] = []
        self.guard = guard
        self.period_s = float(period_s)
        self.disturbance_bound = np.broadcast_to(np.asarray(disturbance_bound, dtype=float), (3,)).copy()
        self.disturbance_rate_bound = float(disturbance_rate_bound)
        self.slot_feedback = bool(slot_feedback)
        if ido is not None:
            d = ido.design
            self._rate_of_state = np.abs(d.C @ d.A)
            self._rate_of_input = np.abs(d.C @ d.B) @ d.input_bound

    def reset(self, t: float, velocity: np.ndarray, delta_bounds: tuple[np.ndarray, np.ndarray] | None = None,
              heading: tuple[float, float] = (0.0, 0.0),
              held: tuple[Allocation, tuple[np.ndarray, np.ndarray]] | None = None) -> None:
        """Start the observers and filters at time t from the measured velocity.

        The IDO's interval starts from the bound on delta(0) (docs/ido.md, (I8): the
        initial interval needs a known bound on delta(0), mapped into psi(0)); the ESO from
        the velocity with a zero estimate; the command filter at the first safe
        velocity.  The formation graph, trust and link bookkeeping start afresh.

        Parameters
        ----------
        t : float
            Mission time, s.
        velocity : ndarray, shape (N, 3)
            Measured ENU velocity, m/s.
        delta_bounds : tuple of ndarray, each shape (p,), optional
            Lower and upper bound on the exosystem state delta(0) of (8); required with an IDO.
        heading : tuple of float
            (chi, gamma) of the wind axes of a vehicle below ``v_floor`` before any command, rad.
        held : tuple, optional
            What the vehicles fly until the first command takes effect: an Allocation
            (thrust N, lift N, bank rad, each (N,)) and its commanded (chi, gamma), each
            (N,) in rad; None: the first command is taken to hold from t.

        Raises
        ------
        ValueError
            With an IDO and no ``delta_bounds``.
        """
        n = len(velocity)
        self._exosystem = None
        self._last_box = None
        if self.ido is not None:
            if delta_bounds is None:
                raise ValueError("the IDO needs the bound on the exosystem's initial state")
            self._exosystem = ExosystemBound(self.ido.design, *delta_bounds)
            self._exosystem_t = t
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
        self._pending: list[tuple[np.ndarray, tuple, float, float, np.ndarray]] = []  # ..., u at its ramp's end
        self._held_end = None  # where the held input's ramp ends this step (None: it is held)
        if held is None or not hasattr(self, "_reach"):  # a lagging autopilot's reach from the last commit on
            self._reach: model.Reach | None = None
            self._reach_start: np.ndarray | None = None
        self._uncommitted = None  # the last command, until commit() says what the vehicle applies
        self._last_bank = None  # the last command's bank, for a command of zero lift
        self._last_output: ControlOutput | None = None  # the last step's, which commit() completes
        self._last_delay = (0.0, 0.0)  # the window of the last command committed, after its control instant
        # the imperfect link: topology, trust, per-vehicle samples, and the candidate inputs of a lossy link
        self.law = self._base_law
        self._t0, self._delta_bounds = t, delta_bounds
        self._lost = np.zeros(n, bool)
        self._untrusted = np.zeros(n, bool)
        self._sample = self._sampled_velocity = None
        self._history: list[tuple[np.ndarray, np.ndarray, np.ndarray, float, float]] = []
        self._snapshot: dict[int, tuple[float, np.ndarray, np.ndarray]] = {}  # IDO state bound at a loss
        self._restarting: dict[int, float] = {}  # vehicles back, and the control instant they came back
        self._restarted: set[int] = set()
        if self.tracker is not None:
            self.tracker.forget(slice(None))
        if self.guard is not None:
            self.guard.previous = None

    # -- observers ------------------------------------------------------------
    def _drift(self, velocity: np.ndarray, drag: np.ndarray | None = None) -> np.ndarray:
        """F of (6) at ``velocity`` with the vehicles' drag, or ``drag`` for rows that are not one per vehicle."""
        return model.drift(velocity, self.g, self.drag if drag is None else drag)

    def _control_accel(self, u: np.ndarray, chi: np.ndarray, gamma: np.ndarray, velocity: np.ndarray) -> np.ndarray:
        """Known part ``F + G u`` of the acceleration for an applied u."""
        return model.acceleration(u, chi, gamma, self.g, self._drift(velocity))

    def _angles_at(self, velocity: np.ndarray):
        """``frame -> (chi, gamma)`` of :func:`model.flight_path` at ``velocity`` with that fallback frame,
        the velocity's angles computed once for all frames."""
        speed, chi, gamma = model.flight_path(velocity, 0.0, 0.0, self.v_floor)
        slow = speed < self.v_floor
        if not slow.any():
            return lambda frame: (chi, gamma)
        return lambda frame: (np.where(slow, frame[0], chi), np.where(slow, frame[1], gamma))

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
            first = self._pending.pop(0)
            self._held, self._held_end = first[:2], first[4]
        window = list(itertools.takewhile(lambda p: p[2] < t, self._pending))  # in effect before t, perhaps
        chain = [self._held] + [p[:2] for p in window]
        angles, drift0 = self._angles_at(self._velocity), self._drift(self._velocity)
        at_t0 = [model.acceleration(u, *angles(frame), self.g, drift0) for u, frame in chain]
        u, frame = chain[-1]
        end = window[-1][4] if window else (u if self._held_end is None else self._held_end)  # a ramp's end
        angles = model.flight_path(velocity, *frame, self.v_floor)[1:]
        late = [LateInput(min(max(lo - t0, 0.0), dt), min(max(hi - t0, 0.0), dt), before - after)
                for (_, _, lo, hi, _), before, after in zip(window, at_t0, at_t0[1:]) if hi > t0]
        commanded = None
        if self.ido is not None and not late and self._last_delay == (0.0, 0.0):
            # the input took effect at t0: surely below v_floor then, the vehicle keeps the commanded axes
            # all period (plant_sim.dynamics), whatever its speed at t1
            speed0 = np.linalg.norm(self._velocity, axis=1) + np.linalg.norm(self.ido.velocity_error(self._velocity),
                                                                             axis=1)
            commanded = speed0 < self.v_floor
            angles = tuple(np.where(commanded, f, a) for f, a in zip(frame, angles))
        accel = (at_t0[-1], self._control_accel(end, *angles, velocity))
        speeds = (self._velocity, velocity)
        if self.ido is not None:
            self.ido.update(dt, speeds, accel, late, commanded)
        if self.eso is not None:  # the baseline takes each input as held from its sample on
            self.eso.update(dt, speeds, accel)
        if self._held_end is not None:
            self._held, self._held_end = (self._held_end, self._held[1]), None
        while self._pending and self._pending[0][3] <= t:
            done = self._pending.pop(0)
            self._held = (done[4], done[1])

    # -- an imperfect link ------------------------------------------------------
    def _candidate_accels(self, idx: np.ndarray, s0: np.ndarray, s1: np.ndarray, v0: np.ndarray, v1: np.ndarray):
        """``F + G u_k`` of every recent set-point k for vehicles idx at their s0 and s1, (K, M, 3) each, and
        whether k may be in effect in ``[s0, s1]`` (K, M): it may have arrived, and may still be held."""
        hist = self._history
        u = np.stack([h[0][idx] for h in hist])
        chi, gamma = np.stack([h[1][idx] for h in hist]), np.stack([h[2][idx] for h in hist])
        lo, hi = np.array([h[3] for h in hist])[:, None], np.array([h[4] for h in hist])[:, None]
        mask = (lo <= s1[None]) & (hi + self.faults.input_hold_s >= s0[None])
        mask[:, ~mask.any(axis=0)] = True  # nothing fits (a hold too short for the link): every one may
        k, m = mask.shape
        drag = np.broadcast_to(self.drag[idx], (k, m)).ravel()

        def accel(v):
            flat = np.broadcast_to(v, (k, m, 3)).reshape(-1, 3)
            _, c, g = model.flight_path(flat, chi.ravel(), gamma.ravel(), self.v_floor)
            return model.acceleration(u.reshape(-1, 3), c, g, self.g, self._drift(flat, drag)).reshape(k, m, 3)
        return accel(v0), accel(v1), mask

    def _history_arrays(self, idx) -> tuple[np.ndarray, tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """The likeliest effect time c_m of every recent set-point (K,), and (u, chi, gamma) of vehicles idx."""
        hist = self._history
        effect = effect_times([h[3] for h in hist], [h[4] for h in hist])
        return effect, tuple(np.stack([h[i][idx] for h in hist]) for i in range(3))

    def _predicted(self, t: float, position: np.ndarray, velocity: np.ndarray, sample: np.ndarray,
                   lost: np.ndarray, d_hat: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
        """The states at the instant the coming command takes effect, and that instant
        (``gcs.control.prediction``); lost vehicles stay as sampled."""
        until = t + 0.5 * (self._last_delay[0] + self._last_delay[1])
        if self.tracker is not None:  # its smoothed states at their sample times
            position, velocity, sample = self.tracker.state[:, 0], self.tracker.state[:, 1], self.tracker.time
        position, velocity = position.copy(), velocity.copy()
        idx = np.flatnonzero(~lost)
        if len(idx) and self._history:
            effect, inputs = self._history_arrays(idx)
            position[idx], velocity[idx] = predict(position[idx], velocity[idx], sample[idx], until, effect, inputs,
                                                   d_hat[idx], self.g, self.drag[idx], self.v_floor)
        return position, velocity, until

    def _update_observers_sampled(self, sample: np.ndarray, velocity: np.ndarray, skip: np.ndarray) -> None:
        """Lossy link: advance each vehicle's observers from its last sample to its new one, over the hull of
        the set-points that may have been in effect meanwhile (``gcs.control.ido``)."""
        if self._uncommitted is not None:
            self.commit(self._uncommitted)
        if self._sample is None:
            self._sample, self._sampled_velocity = sample.copy(), velocity.copy()
            return
        new = (sample > self._sample + 1e-9) & ~skip
        idx = np.flatnonzero(new)
        if len(idx) and self._history:
            s0, s1 = self._sample[idx], sample[idx]
            v0, v1 = self._sampled_velocity[idx], velocity[idx]
            a0, a1, mask = self._candidate_accels(idx, s0, s1, v0, v1)
            if self.ido is not None:
                self.ido.update_hull(idx, s1 - s0, *self.ido.theta_hull((v0, v1), (a0, a1), mask, s1 - s0, idx))
            if self.eso is not None:  # the baseline takes the newest set-point that may be in effect
                latest, cols = len(mask) - 1 - np.argmax(mask[::-1], axis=0), np.arange(len(idx))
                self.eso.update_vehicles(idx, s1 - s0, (v0, v1), (a0[latest, cols], a1[latest, cols]))
        self._sample[new], self._sampled_velocity[new] = sample[new], velocity[new]
        heard = ~(skip | self._lost)
        oldest = self._sample[heard].min() if heard.any() else -np.inf
        while len(self._history) > 1 and self._history[0][4] + self.faults.input_hold_s < oldest:
            self._history.pop(0)  # no vehicle can still hold it

    def _track_links(self, t: float, lost: np.ndarray) -> np.ndarray:
        """Follow the lost set: rebuild the graph on a change, log it; return the vehicles back this step."""
        gone, back = lost & ~self._lost, self._lost & ~lost
        if not (gone.any() or back.any()):
            return back
        for j in np.flatnonzero(gone):
            if self.faults.input_hold_s is not None and self.ido is not None and self._sample is not None:
                lo, hi = self.ido.state_bounds(self._sampled_velocity[j:j + 1])  # valid at its last sample
                self._snapshot[int(j)] = (float(self._sample[j]), lo[0], hi[0])
        if self.tracker is not None and back.any():
            self.tracker.forget(back)
        self._lost = lost.copy()
        graph, repinned = without(self._base_law.graph, lost, self.faults.repin_lost, names=self.names)
        self.law = FormationLaw(graph, self._base_law.offsets, self._base_law.position_gain)
        for j in np.flatnonzero(gone):
            self.events.append((t, f"{self.names[j]} lost: taken out of the formation graph"))
        for j in np.flatnonzero(back):
            self.events.append((t, f"{self.names[j]} back: rejoins the formation graph"))
        if repinned:
            self.events.append((t, "re-pinned to the leader (no other path from it): "
                                + ", ".join(self.names[i] for i in repinned)))
        return back

    def _restart_observers(self, sample: np.ndarray, velocity: np.ndarray) -> None:
        """Vehicles back after a gap: their IDO intervals from the exosystem bound (``gcs.control.ido``).

        The link reports a vehicle back once it flies the ground station's
        set-points again, at the control instant t_r; a state sampled before
        t_r may still be from its HOLD loiter, whose inputs are unknown.  So
        each new sample re-starts the interval from the exosystem bound (which
        holds whatever the inputs) until one is sampled at or after t_r; from
        there the observer runs on.
        """
        for j, since in list(self._restarting.items()):
            at = float(sample[j])
            if self._sample is not None and at <= self._sample[j] + 1e-9 and j in self._restarted:
                continue  # no new state of it yet
            if self.ido is not None and self._delta_bounds is not None:
                lo, hi = propagate_state_bound(self.ido.design, *self._delta_bounds, at - self._t0)
                if j in self._snapshot:
                    then, s_lo, s_hi = self._snapshot[j]
                    g_lo, g_hi = propagate_state_bound(self.ido.design, s_lo, s_hi, at - then)
                    lo, hi = np.maximum(lo, g_lo), np.minimum(hi, g_hi)
                self.ido.reset_vehicles([j], velocity[j:j + 1], lo[None], hi[None])
            if self.eso is not None:
                self.eso.restart_vehicles([j], velocity[j:j + 1])
            if self._sample is not None:
                self._sample[j], self._sampled_velocity[j] = at, velocity[j]
            self._restarted.add(j)
            if at >= since - 1e-9:
                del self._restarting[j]
                self._restarted.discard(j)
                self._snapshot.pop(j, None)
                width = float(np.max(hi - lo)) if self.ido is not None and self._delta_bounds is not None else 0.0
                self.events.append((at, f"{self.names[j]}: observers restarted from the exosystem bound "
                                        f"(widest IDO state interval {width:.3g})"))

    def _log_trust(self, t: float, distrust: np.ndarray, age: np.ndarray, lost: np.ndarray) -> None:
        for j in np.flatnonzero(distrust != self._untrusted):
            if distrust[j]:
                why = "lost" if lost[j] else f"state {age[j]:.3f} s old, beyond {self.faults.stale_after_s:g} s"
                self.events.append((t, f"{self.names[j]} untrusted by the safety filter ({why})"))
            else:
                self.events.append((t, f"{self.names[j]} trusted again by the safety filter"))
        self._untrusted = distrust

    def _estimate(self, velocity: np.ndarray, ido_bounds) -> np.ndarray:
        if self.observer == "ido" and self.faults.input_hold_s is not None:  # lossy: no more than is proven
            return np.clip(0.0, *ido_bounds)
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
        """``-L_l^-1 lambda_z z_z`` of (43), and ``-L_l^-1 z_l`` too with ``slot_feedback``."""
        if self.uniform:
            feedback = -self.velocity_gain * (velocity - filtered)
            return feedback - self.law.slot_error(position, leader_position) if self.slot_feedback else feedback
        z_z = self.law.velocity_error(velocity, filtered)
        rhs = -self.velocity_gain * z_z
        if self.slot_feedback:
            rhs = rhs - self.law.formation_error(position, leader_position)
        return self.law.pinned.solve(rhs)

    def _disturbance_box(self, velocity: np.ndarray, ido_bounds,
                         sampled_at: float | None) -> tuple[tuple[np.ndarray, np.ndarray], np.ndarray]:
        """What the robust filter takes the disturbance to be: (lower, upper) at the sample, (N, 3) each, and a
        bound on |d'| (N,).  With the IDO feeding (43): its guaranteed interval, intersected with the
        exosystem's own bound from delta(0) (:class:`gcs.control.ido.ExosystemBound`), and
        ``|d'| = |C (A delta + B w)| <= |C A| |delta|max + |C B| w*`` from the state interval; otherwise the
        mission's stated bounds."""
        n = len(velocity)
        if self.observer == "ido" and ido_bounds is not None:
            lo, hi = self.ido.state_bounds(velocity)
            d_lo, d_hi = ido_bounds
            if self._exosystem is not None and sampled_at is not None and sampled_at >= self._exosystem_t:
                # both hold at the common sample time: their intersection does
                self._exosystem.advance(sampled_at - self._exosystem_t)
                self._exosystem_t = sampled_at
                a_lo, a_hi = self._exosystem.state_bounds()
                lo, hi = np.maximum(lo, a_lo), np.minimum(hi, a_hi)
                b_lo, b_hi = self._exosystem.disturbance_bounds()
                d_lo, d_hi = np.maximum(d_lo, b_lo), np.minimum(d_hi, b_hi)
            d_lo, d_hi = self._continued(sampled_at, d_lo, d_hi, lo, hi)
            delta = np.maximum(np.abs(lo), np.abs(hi))
            rate = np.linalg.norm(delta @ self._rate_of_state.T + self._rate_of_input, axis=1)
            error = self.ido.model_error  # the plant's departure from F + G u acts as more disturbance
            if error.any():
                d_lo, d_hi = d_lo - error, d_hi + error
                rate = rate + 4.0 * np.linalg.norm(error) / self.period_s  # a bump of height e within a period
            return (d_lo, d_hi), rate
        bound = np.broadcast_to(self.disturbance_bound, (n, 3))
        return (-bound, bound), np.full(n, self.disturbance_rate_bound)

    def _continued(self, sampled_at: float | None, d_lo: np.ndarray, d_hi: np.ndarray, lo: np.ndarray,
                   hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The disturbance box at the sample, intersected with the last sample's box grown by how far d can move
        since: ``|d(t) - d(t_prev)| <= (t - t_prev) max |d'|``, with ``|d'|`` per axis over the step bounded from
        the last state interval (``IntervalObserver._reach``): docs/robust-filter.md (R7).

        Both boxes hold, so their intersection does.  The IDO's interval holds d through its internal state,
        which also carries the input's part of Theta: where the wind axes may turn fast (a speed near v_floor)
        that part widens it for a step, while d, the exosystem's output, moves only at its rate.  The boxes are
        (N, 3) at ``sampled_at``; the state interval ``[lo, hi]`` (N, p) is kept for the next step.  Without a
        common sample time (a lossy link's per-vehicle samples) the box is returned as it is.
        """
        last, self._last_box = self._last_box, None
        if sampled_at is None:
            return d_lo, d_hi
        if last is not None and last[1].shape == d_lo.shape and sampled_at >= last[0]:
            t_prev, p_lo, p_hi, s_lo, s_hi = last
            step = sampled_at - t_prev
            reach = self._d_moved(step, s_lo, s_hi)
            c_lo, c_hi = np.maximum(d_lo, p_lo - reach), np.minimum(d_hi, p_hi + reach)
            keep = c_lo <= c_hi  # empty only where an assumption failed: then the IDO's box alone
            d_lo, d_hi = np.where(keep, c_lo, d_lo), np.where(keep, c_hi, d_hi)
        self._last_box = (sampled_at, d_lo, d_hi, lo, hi)
        return d_lo, d_hi

    def _d_moved(self, step: float, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        """How far d can move per axis in ``step`` seconds from a state in ``[lo, hi]``, (N, 3):
        ``step max |d'|``, from ``|d'| = |C A delta + C B w|`` over the step."""
        return self.ido._reach(np.full(len(lo), step), lo, hi)[1] * step

    def _frame_for(self, velocity: np.ndarray, safe: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Wind axes of the command: the velocity's, or at low speed the safe velocity's direction."""
        speed, chi, gamma = model.flight_path(velocity, 0.0, 0.0, self.v_floor)
        slow = speed < self.v_floor
        if not slow.any():  # the fallback is needed only below the floor
            return chi, gamma
        prev_chi, prev_gamma = self._frame
        moving = np.linalg.norm(safe, axis=1) > 1e-3
        _, s_chi, s_gamma = model.flight_path(safe, prev_chi, prev_gamma, v_floor=0.0)
        fb_chi = np.where(moving, s_chi, prev_chi)
        fb_gamma = np.where(moving, s_gamma, prev_gamma)
        return np.where(slow, fb_chi, chi), np.where(slow, fb_gamma, gamma)  # flight_path's rule, angles reused

    def step(self, t: float, position: np.ndarray, velocity: np.ndarray, sample_time: np.ndarray | None = None,
             lost: np.ndarray | None = None) -> ControlOutput:
        """One control period: the chain (33) -> corrected (41) -> command filter -> corrected (43) -> (47).

        ``s'_d`` of (33), the safe ``s_c`` of corrected (41) (CBF-QP, or the APF
        baseline), the command filter's ``s_f``, and then, corrected (43),
        ``u = G^-1 (ds_f/dt - L_l^-1 lambda_z z_z - F - d_hat)`` with ``z_z = L_l (v -
        s_f)``: the printed ``-L_l^-1 z_l`` is left out unless ``slot_feedback``
        (docs/scheme.md, "The acceleration law (43)": it pulls each vehicle to its slot past the filter).
        d_hat is the IDO's midpoint ``(d_hi + d_lo) / 2`` of (43), on a lossy link the point of the
        IDO interval nearest zero, the ESO's estimate, or zero.  The robust filter,
        if given, then decides u; allocation (47) in its corrected form and the
        projection onto the flyable inputs follow (module docstring).

        Parameters
        ----------
        t : float
            Control instant, s.
        position : array_like, shape (N, 3)
            Measured ENU positions, m.
        velocity : array_like, shape (N, 3)
            Measured ENU velocities, m/s.
        sample_time : array_like, shape (N,), optional
            When each state was sampled, s; None: at t.
        lost : array_like of bool, shape (N,), optional
            The vehicles the link lost; None: none.

        Returns
        -------
        ControlOutput
            The command (T N, L N, mu rad) and every intermediate, per vehicle.
        """
        position = np.asarray(position, dtype=float)
        velocity = np.asarray(velocity, dtype=float)
        n = len(position)
        sample = np.full(n, float(t)) if sample_time is None else np.asarray(sample_time, dtype=float)
        lost = np.zeros(n, bool) if lost is None else np.asarray(lost, dtype=bool)
        dt = t - self._t
        for j in np.flatnonzero(self._track_links(t, lost)):
            self._restarting[int(j)] = t
        restarting = np.zeros(n, bool)
        restarting[list(self._restarting)] = True
        if self.faults.input_hold_s is None:
            self._update_observers(t, velocity)
        else:
            self._update_observers_sampled(sample, velocity, lost | restarting)
        if self._restarting:
            self._restart_observers(sample, velocity)
        ido_bounds = self.ido.disturbance_bounds(velocity) if self.ido is not None else None
        d_hat = self._estimate(velocity, ido_bounds)
        measured_velocity, age = velocity, t - sample
        distrust = untrusted(age, lost, self.faults)
        self._log_trust(t, distrust, age, lost)
        moving = moving_obstacles(np.flatnonzero(distrust), position, velocity, age, self.faults) \
            if distrust.any() else None
        if self.tracker is not None:
            self.tracker.update(sample, position, velocity)
        when = t
        if self.faults.input_hold_s is not None and self.faults.predict_commands:
            position, velocity, when = self._predicted(t, position, velocity, sample, lost, d_hat)
        elif self.tracker is not None:
            position, velocity = self.tracker.predict(t)
        ref = self.reference(when)
        virtual = self.law.virtual_velocity(position, ref.position, ref.velocity)
        if isinstance(self.safety, PotentialFieldFilter):
            safe, diag = self.safety.filter(position, virtual), None
        else:
            diag = self.safety.filter(position, virtual, moving, velocity=velocity)
            safe = diag.velocity
        filtered, filtered_rate = self._command_filter(safe, dt)
        accel = filtered_rate + self._feedback(position, velocity, ref.position, filtered) - d_hat
        chi, gamma = self._frame_for(velocity, safe)
        drift = self._drift(velocity)
        u = model.equivalent_input(accel, chi, gamma, self.g, drift)
        nominal, guard = u, None
        if self.guard is not None:
            common = float(sample[0]) if np.all(sample == sample[0]) else None
            box, rate = self._disturbance_box(measured_velocity, ido_bounds, common)
            period = self._period or self.period_s
            # each vehicle's window: from its own sample to the next command's arrival.  A vehicle the link
            # reports lost is sent no command (its window is the period's); to the others an untrusted one is a
            # moving obstacle whose growth covers its age, so a stale state stretches no one else's window.
            horizon = period + self._last_delay[1] + np.where(lost, 0.0, np.maximum(age, 0.0))
            # lockstep, the state as sampled: the command takes effect at that state
            at_sample = (self._last_delay == (0.0, 0.0)) & (age < 1e-6) & (velocity is measured_velocity)
            guard = self.guard.filter(position, velocity, u, model.wind_axes(chi, gamma), drift, box, rate,
                                      horizon, moving, at_sample=at_sample, lag=self._lag_rows())
            u = guard.input
        # zero lift keeps the last command's bank: the roll set-point does not swing with rounding noise
        command, sat = model.saturate(model.allocate(u, self.mass, self.g, self.negative_lift, self._last_bank),
                                      self.mass, self.limits, self.g, self._last_bank)
        self._last_bank = np.clip(command.bank, -self.limits.bank_max, self.limits.bank_max)
        self._t, self._velocity, self._frame = t, measured_velocity, (chi, gamma)
        self._uncommitted = command  # what the observers assume is applied unless commit() says otherwise
        self._last_output = ControlOutput(
            command=command, frame_chi=chi, frame_gamma=gamma, requested_input=u, saturation=sat,
            virtual_velocity=virtual, safe_velocity=safe, filtered_velocity=filtered.copy(),
            disturbance_estimate=d_hat,
            ido_bounds=ido_bounds,
            eso_estimate=self.eso.estimate().copy() if self.eso is not None else None,
            safety=diag, untrusted=distrust, nominal_input=nominal if guard is not None else None, guard=guard,
        )
        return self._last_output

    def _lag_rows(self) -> tuple[model.Reach, np.ndarray] | None:
        """The autopilot's lag for the robust filter (``RobustBarrierFilter.filter(lag=)``): the box of inputs the
        vehicles can reach by the period's end and the input they apply at its start (where the last period's
        ramp ended); None without a lagging autopilot or before its first period."""
        if self._reach is None or not self.guard.config.autopilot_lag:
            return None
        return self._reach, self._reach_start

    def commit(self, applied: Allocation, delay: tuple[float, float] | None = None) -> None:
        """Record the input the vehicle will actually apply (after the wire's quantisation).

        The observers must see this, not the request: otherwise a clipped or
        rounded command looks like a disturbance
        (docs/scheme.md, "The interval disturbance observer (9)-(20)").  It is the u of the
        known acceleration ``F + G u`` in the IDO's Theta (12), (14) and in the ESO's
        docs/scheme.md (S3).  Without a call the observers take the command of the
        last :meth:`step` as applied.

        Parameters
        ----------
        applied : Allocation
            Thrust (N), lift (N) and bank (rad), each shape (N,), as applied; its
            ``ramp_to``, if set, is where the applied input ends the period.
        delay : tuple of float, optional
            Bounds (lo, hi) on how long after this step's sample the input takes
            effect, s (a real link; the previous input holds until then); None: at the
            sample, as in lockstep.
        """
        lo, hi = (0.0, 0.0) if delay is None else delay
        self._last_delay = (lo, hi)
        u = model.deallocate(applied, self.mass, self.g)
        end = u if applied.ramp_to is None else model.deallocate(applied.ramp_to, self.mass, self.g)
        self._pending.append((u, self._frame, self._t + lo, self._t + hi, end))
        if self._uncommitted is not None and self._last_output is not None:
            asked = model.deallocate(self._uncommitted, self.mass, self.g)
            guard = self._last_output.guard
            if guard is not None and guard.lag_start is not None:  # the filter kept the ramp from there to u
                off = np.maximum(np.linalg.norm(u - guard.lag_start, axis=1), np.linalg.norm(end - asked, axis=1))
                self._last_output.departure = np.maximum(0.0, off - self.guard.config.lag_tolerance_g)
            else:  # it took its answer as held
                self._last_output.departure = np.maximum(np.linalg.norm(u - asked, axis=1),
                                                         np.linalg.norm(end - asked, axis=1))
        if applied.reach is not None and applied.ramp_to is not None:
            self._reach, self._reach_start = applied.reach, end
        self._uncommitted = None
        if self.faults.input_hold_s is not None:
            if not self._history:  # what the vehicles held before: in effect until this one may have arrived
                first = self._held if self._held is not None else (u, self._frame)
                self._history.append((first[0], *first[1], -np.inf, self._t + hi))
            self._history.append((u, *self._frame, self._t + lo, self._t + hi))
