"""Interval disturbance observer (IDO), eqs. (8)-(27), in the corrected form of NOTES.md.

The disturbance of each follower comes from the exosystem (8)::

    d(delta)/dt = A delta + B w,    d = C delta,    |w| <= w*  (elementwise)

and enters the acceleration: ``dv/dt = F + G u + d``.  With the observer
variable ``psi = W^-1 (delta - Q v)`` (9)-(13)::

    d(psi)/dt = H psi + W^-1 B w + Theta,       H = W^-1 (A - Q C) W
    Theta     = W^-1 (A - Q C) Q v - W^-1 Q (F + G u)          (12)

and the interval observer (15)-(16) carries ``|W^-1 B| w*`` (the absolute
value that the printed (15)-(16) drop).  The disturbance bounds are NOT the
printed (19)-(20) with the parts of ``W^-1``: since ``delta = W psi + Q v``::

    delta_hi = W+ psi_hi - W- psi_lo + Q v,   delta_lo = W+ psi_lo - W- psi_hi + Q v
    d_hi = C+ delta_hi - C- delta_lo,          d_lo = C+ delta_lo - C- delta_hi

with ``X+ = max(X, 0)`` and ``X- = X+ - X``.  The order ``psi_lo <= psi <= psi_hi``
is kept only when H is Metzler and Hurwitz.

Discretisation.  The ground station runs the observer once per control
period from sampled velocity and the input the vehicle applied.  A Metzler
H makes ``E = expm(H dt)`` and ``Phi = int_0^dt expm(H r) dr`` non-negative,
so the exact step keeps the order of the bounds.  Within the period Theta is
not constant (velocity and the wind axes move).  The straight line between
its end values is integrated exactly (a first-order hold, with ``Psi =
int_0^dt expm(H r) (dt - r) dr``), and the interval is widened on each side
by ``Phi |Theta(t1) - Theta(t0)|``: the bounds hold for any Theta(t) that
stays within that distance of the line.

Inputs known only to lie among candidates (a lossy link).  When set-points
may be lost, duplicated or reordered, the vehicle holds at each instant the
last set-point that reached it: the one before a lost one holds longer, an
old one that arrives late replaces a newer one, and after its offboard-loss
timeout T without any it leaves OFFBOARD.  At time r the applied input is
therefore one of the candidates m, committed at t_m with an arrival window
``[t_m + lo_m, t_m + hi_m]``, that could have arrived (``t_m + lo_m <= r``) and
could still be held (``t_m + hi_m + T >= r``).  Over a step ``[t0, t1]``
each candidate's Theta_m(r) lies, under the assumption of the exact step
(within ``|Theta_m(t1) - Theta_m(t0)|`` of its chord), in the box
``[min(Theta_m(t0), Theta_m(t1)) - |dTheta_m|, max(...) + |dTheta_m|]``.
The applied Theta(r) switches among the candidates at unknown times, so it
lies in the elementwise hull ``[Theta_lo, Theta_hi]`` of the boxes, and since
``expm(H (t1 - r)) >= 0``::

    psi_hi(t1) = E psi_hi(t0) + Phi (Theta_hi + |W^-1 B| w*)
    psi_lo(t1) = E psi_lo(t0) + Phi (Theta_lo - |W^-1 B| w*)

whatever the switching pattern (:meth:`IntervalObserver.update_hull`).  Each
vehicle advances over its own interval between its samples (stale states
are integrated to their sample time, not to the control instant), with E
and Phi cached by interval length.

Re-initialising after a gap.  A vehicle that was lost flew inputs the ground
station does not know (its HOLD loiter), but the exosystem (8) does not
depend on them.  From ``delta(t) in [c - rho, c + rho]`` and ``|w| <= w*``::

    delta(t + tau) in expm(A tau) c +- (|expm(A tau)| rho + int_0^tau |expm(A s) B| ds w*)

(:func:`propagate_state_bound`; the integral is bounded from above on a grid
of step eta with ``|expm(A (s_i + sigma)) B| <= |expm(A s_i) B| + |expm(A s_i)|
(exp(|A| eta) - 1) max|B|``).  The bound from the mission's delta(0) bound
and the one from the vehicle's last valid interval both hold; their
intersection re-starts its interval, with psi from the velocity measured then.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg as sla

from .steps import StepCache

LATE_GRID_S = 1e-4
"""Grid the delay window of a late input is widened to (0.1 ms), so its matrices can be cached."""
LATE_CACHE_SIZE = 20_000


@dataclass(frozen=True)
class LateInput:
    """A switch of input at a time s after t0 of an observer step, ``delay_lo_s <= s <= delay_hi_s``:
    a set-point that reached the vehicle only that long after the step began."""

    delay_lo_s: float
    delay_hi_s: float
    accel_change: np.ndarray
    """``(F + G u_before) - (F + G u_after)`` at t0, shape (N, 3)."""


class IDODesignError(ValueError):
    """An IDO design (A, B, C, Q, W) does not give a Metzler and Hurwitz H."""


def positive_part(x: np.ndarray) -> np.ndarray:
    """``X+ = max(X, 0)`` elementwise."""
    return np.maximum(x, 0.0)


def negative_part(x: np.ndarray) -> np.ndarray:
    """``X- = X+ - X`` elementwise, so ``X = X+ - X-`` with both parts non-negative."""
    return np.maximum(-x, 0.0)


def is_metzler(h: np.ndarray, tol: float = 1e-9) -> bool:
    """True if every off-diagonal entry of ``h`` is >= -tol (relative to its scale)."""
    off = h - np.diag(np.diag(h))
    return bool(np.all(off >= -tol * max(1.0, np.abs(h).max())))


def is_hurwitz(h: np.ndarray) -> bool:
    """True if every eigenvalue of ``h`` has a negative real part."""
    return bool(np.all(np.linalg.eigvals(h).real < 0.0))


def observability_matrix(a: np.ndarray, q: np.ndarray) -> np.ndarray:
    """``[q; q a; ...; q a^(n-1)]`` for a row vector q, as in Lemma 2."""
    rows = [np.atleast_2d(q)]
    for _ in range(a.shape[0] - 1):
        rows.append(rows[-1] @ a)
    return np.vstack(rows)


@dataclass(frozen=True)
class IDODesign:
    """A validated IDO design and the constants its runtime needs.

    Attributes
    ----------
    A, B, C : exosystem matrices of (8), shapes (p, p), (p, q), (3, p).
    Q : observer gain of (13), shape (p, 3).
    W : change of coordinates of (9), shape (p, p).
    H : ``W^-1 (A - Q C) W``, Metzler and Hurwitz, shape (p, p).
    input_bound : w* of (8), shape (q,).
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    Q: np.ndarray
    W: np.ndarray
    H: np.ndarray
    input_bound: np.ndarray
    W_inv: np.ndarray = field(init=False)

    def __post_init__(self):
        object.__setattr__(self, "W_inv", np.linalg.inv(self.W))

    @property
    def input_gain(self) -> np.ndarray:
        """``|W^-1 B| w*`` of (15)-(18), shape (p,)."""
        return np.abs(self.W_inv @ self.B) @ self.input_bound


def _check_shapes(A, B, C, Q, w_star) -> None:
    p = A.shape[0]
    if A.shape != (p, p):
        raise IDODesignError(f"A must be square, got shape {A.shape}")
    if B.ndim != 2 or B.shape[0] != p:
        raise IDODesignError(f"B must have {p} rows, got shape {B.shape}")
    if C.shape != (3, p):
        raise IDODesignError(f"C must have shape (3, {p}), got {C.shape}")
    if Q.shape != (p, 3):
        raise IDODesignError(f"Q must have shape ({p}, 3), got {Q.shape}")
    if w_star.shape != (B.shape[1],):
        raise IDODesignError(f"the input bound w* must have {B.shape[1]} entries, got {w_star.shape[0]}")
    if np.any(w_star < 0):
        raise IDODesignError("the input bound w* must be non-negative")


def _no_metzler_reason(closed_loop: np.ndarray) -> str:
    """Why no W can make ``W^-1 M W`` Metzler, or '' if some W might."""
    eig = np.linalg.eigvals(closed_loop)
    rightmost = eig[np.argmax(eig.real)]
    if abs(rightmost.imag) > 1e-9 * max(1.0, abs(rightmost)):
        return (
            f"A - Q C has complex rightmost eigenvalues {rightmost.real:.4g} +- {abs(rightmost.imag):.4g}j, "
            "and a Metzler matrix has a real rightmost eigenvalue, so no W can make H Metzler"
        )
    return ""


def design_ido(
    A, B, C, Q, input_bound, W=None, H=None, q1=None, q2=None
) -> IDODesign:
    """Check or complete an IDO design and raise :class:`IDODesignError` if it is invalid.

    With ``W`` given, ``H = W^-1 (A - Q C) W`` must be Metzler and Hurwitz.
    Without ``W``, H defaults to ``diag(eig(A - Q C))`` (which needs real,
    distinct, negative eigenvalues) and W comes from Lemma 2:
    ``W^-1 = O2^-1 O1`` with the observability matrices of ``(A - Q C, q1)``
    and ``(H, q2)``; q1 and q2 default to rows of ones.

    Parameters
    ----------
    A, B, C, Q : array_like
        Exosystem (8) and observer gain (13).
    input_bound : array_like, shape (q,)
        w*, the known bound on |w|.
    W, H : array_like, optional
        A given coordinate change, or a target Metzler Hurwitz H.
    """
    A, B, C, Q = (np.atleast_2d(np.asarray(x, dtype=float)) for x in (A, B, C, Q))
    w_star = np.atleast_1d(np.asarray(input_bound, dtype=float))
    _check_shapes(A, B, C, Q, w_star)
    closed_loop = A - Q @ C
    if W is not None:
        W = np.asarray(W, dtype=float)
        if W.shape != A.shape or abs(np.linalg.det(W)) < 1e-12 * max(1.0, np.abs(W).max()) ** A.shape[0]:
            raise IDODesignError(f"W must be an invertible {A.shape[0]}x{A.shape[0]} matrix")
        h = np.linalg.solve(W, closed_loop @ W)
        return IDODesign(A, B, C, Q, W, _validated_h(h, closed_loop), w_star)
    reason = _no_metzler_reason(closed_loop)
    if reason:
        raise IDODesignError(reason)
    if H is None:
        eig = np.linalg.eigvals(closed_loop)
        if np.any(np.abs(eig.imag) > 1e-9):
            raise IDODesignError("A - Q C has complex eigenvalues: give a Metzler H with the same spectrum")
        eig = np.sort(eig.real)
        if np.min(np.diff(eig), initial=np.inf) < 1e-6:
            raise IDODesignError("A - Q C has repeated eigenvalues: give a Metzler H with the same spectrum")
        H = np.diag(eig)
    H = np.asarray(H, dtype=float)
    _validated_h(H, closed_loop)
    n = A.shape[0]
    q1 = np.ones(n) if q1 is None else np.asarray(q1, dtype=float)
    q2 = np.ones(n) if q2 is None else np.asarray(q2, dtype=float)
    o1, o2 = observability_matrix(closed_loop, q1), observability_matrix(H, q2)
    if np.linalg.matrix_rank(o1) < n or np.linalg.matrix_rank(o2) < n:
        raise IDODesignError("Lemma 2 needs observable pairs (A - Q C, q1) and (H, q2)")
    W_inv = np.linalg.solve(o2, o1)
    residual = W_inv @ closed_loop - H @ W_inv
    if np.abs(residual).max() > 1e-8 * max(1.0, np.abs(closed_loop).max()) * max(1.0, np.abs(W_inv).max()):
        raise IDODesignError("H and A - Q C do not have the same eigenvalues")
    return IDODesign(A, B, C, Q, np.linalg.inv(W_inv), H, w_star)


def _validated_h(h: np.ndarray, closed_loop: np.ndarray) -> np.ndarray:
    problems = []
    if not is_metzler(h):
        off = h - np.diag(np.diag(h))
        i, j = np.unravel_index(np.argmin(off), off.shape)
        problems.append(f"H = W^-1 (A - Q C) W is not Metzler: H[{i},{j}] = {h[i, j]:.4g} < 0")
        reason = _no_metzler_reason(closed_loop)
        if reason:
            problems.append(reason)
    if not is_hurwitz(h):
        problems.append(f"H is not Hurwitz: eigenvalues {np.round(np.linalg.eigvals(h), 4).tolist()}")
    if problems:
        raise IDODesignError("; ".join(problems))
    return h


def integral_expm(h: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``E = expm(H dt)``, ``Phi = int_0^dt expm(H r) dr`` and ``Psi = int_0^dt expm(H r) (dt - r) dr``.

    One augmented expm; all three are non-negative when H is Metzler.
    """
    n = h.shape[0]
    aug = np.zeros((3 * n, 3 * n))
    aug[:n, :n] = h
    aug[:n, n:2 * n] = np.eye(n)
    aug[n:2 * n, 2 * n:] = np.eye(n)
    big = sla.expm(aug * dt)
    return big[:n, :n], big[:n, n:2 * n], big[:n, 2 * n:]


def input_integral_bound(a: np.ndarray, b: np.ndarray, duration: float, max_nodes: int = 20000) -> np.ndarray:
    """An upper bound on ``int_0^duration |expm(A s) B| ds``, elementwise, shape (p, q).

    On a grid of m steps eta: ``eta sum_i (|expm(A s_i) B| + |expm(A s_i)| 1 (exp(|A| eta) - 1) max|B|)``
    with |A| the infinity norm: the second term bounds ``|expm(A s_i) (expm(A sigma) - I) B|`` for sigma in
    [0, eta].
    """
    p, q = b.shape
    if duration <= 0:
        return np.zeros((p, q))
    m = int(min(max_nodes, max(1000, np.ceil(duration / 1e-3))))
    eta = duration / m
    step = sla.expm(a * eta)
    slack = np.expm1(np.abs(a).sum(axis=1).max() * eta) * np.abs(b).max()
    total, power = np.zeros((p, q)), np.eye(p)
    for _ in range(m):
        total += np.abs(power @ b) + np.abs(power).sum(axis=1, keepdims=True) * slack
        power = power @ step
    return eta * total


def propagate_state_bound(design: IDODesign, lower: np.ndarray, upper: np.ndarray,
                          duration: float) -> tuple[np.ndarray, np.ndarray]:
    """Where the exosystem state can be ``duration`` s after it lay in [lower, upper], shape (..., p) each.

    ``expm(A tau) c +- (|expm(A tau)| rho + int_0^tau |expm(A s) B| ds w*)`` (module docstring).
    """
    lower, upper = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
    e = sla.expm(design.A * max(duration, 0.0))
    centre, radius = 0.5 * (lower + upper), 0.5 * (upper - lower)
    spread = radius @ np.abs(e).T + input_integral_bound(design.A, design.B, duration) @ design.input_bound
    mid = centre @ e.T
    return mid - spread, mid + spread


class IntervalObserver:
    """The runtime IDO (15)-(20) for N followers that share one design.

    Parameters
    ----------
    design : IDODesign
    """

    def __init__(self, design: IDODesign):
        self.design = design
        d = design
        self._theta_v = d.W_inv @ (d.A - d.Q @ d.C) @ d.Q  # Theta's velocity term
        self._theta_a = d.W_inv @ d.Q  # Theta's input term
        self._w_pos, self._w_neg = positive_part(d.W), negative_part(d.W)
        self._c_pos, self._c_neg = positive_part(d.C), negative_part(d.C)
        self._step = StepCache(lambda dt: integral_expm(design.H, dt))
        """E, Phi and Psi of a step length."""
        self._late_cache: dict[tuple[int, int], np.ndarray] = {}
        self.psi_hi = self.psi_lo = None

    def reset(self, velocity: np.ndarray, delta_lower: np.ndarray, delta_upper: np.ndarray) -> None:
        """Start from the known bound ``delta_lower <= delta(0) <= delta_upper``.

        The bound maps into psi(0) with the parts of ``W^-1``; v(0) is measured.
        """
        m = self.design.W_inv
        m_pos, m_neg = positive_part(m), negative_part(m)
        lo = np.broadcast_to(delta_lower, (velocity.shape[0], m.shape[0]))
        hi = np.broadcast_to(delta_upper, (velocity.shape[0], m.shape[0]))
        known = velocity @ (m @ self.design.Q).T
        self.psi_hi = hi @ m_pos.T - lo @ m_neg.T - known
        self.psi_lo = lo @ m_pos.T - hi @ m_neg.T - known

    def reset_vehicles(self, index, velocity: np.ndarray, delta_lower: np.ndarray, delta_upper: np.ndarray) -> None:
        """Re-start the intervals of some vehicles from bounds on their delta now, shape (M, p) each."""
        m = self.design.W_inv
        m_pos, m_neg = positive_part(m), negative_part(m)
        known = velocity @ (m @ self.design.Q).T
        self.psi_hi[index] = delta_upper @ m_pos.T - delta_lower @ m_neg.T - known
        self.psi_lo[index] = delta_lower @ m_pos.T - delta_upper @ m_neg.T - known

    def theta(self, velocity: np.ndarray, control_accel: np.ndarray) -> np.ndarray:
        """Theta of (12) with ``control_accel = F + G u``, shape (N, p)."""
        return velocity @ self._theta_v.T - control_accel @ self._theta_a.T

    def update(self, dt: float, velocity: tuple[np.ndarray, np.ndarray],
               control_accel: tuple[np.ndarray, np.ndarray], late: Sequence[LateInput] = ()) -> None:
        """Advance the interval over one period ``[t0, t0 + dt]``.

        Parameters
        ----------
        velocity : (v(t0), v(t0 + dt)), each shape (N, 3)
        control_accel : ``F + G u`` at t0 and at t0 + dt for the applied u, each shape (N, 3)
        late : sequence of LateInput
            Inputs that took effect only some time after t0 (a real link's
            latency), each switch from the input before it; ``control_accel``
            is that of the last.
        """
        e, phi, psi = self._step(dt)
        th0 = self.theta(velocity[0], control_accel[0])
        th1 = self.theta(velocity[1], control_accel[1])
        # Theta's straight line between its end values, integrated exactly, is the centre;
        # the widening covers any path within |Theta(t1) - Theta(t0)| of it.
        centre = th0 @ phi.T + (th1 - th0) @ psi.T / dt
        widen = (np.abs(th1 - th0) + self.design.input_gain) @ phi.T
        for switch in late:
            c, w = self._late_input(dt, switch)
            centre, widen = centre + c, widen + w
        self.psi_hi = self.psi_hi @ e.T + centre + widen
        self.psi_lo = self.psi_lo @ e.T + centre - widen

    def theta_hull(self, velocity: tuple[np.ndarray, np.ndarray], control_accel: tuple[np.ndarray, np.ndarray],
                   candidate: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``[Theta_lo, Theta_hi]`` over the candidate inputs of a step, each (M, p) (module docstring).

        Parameters
        ----------
        velocity : (v(t0), v(t1)), each (M, 3)
        control_accel : ``F + G u_k`` of each candidate k at t0 and at t1, each (K, M, 3)
        candidate : (K, M) bool, whether input k may be applied to vehicle m within the step
        """
        th0 = self.theta(velocity[0][None], control_accel[0])
        th1 = self.theta(velocity[1][None], control_accel[1])
        spread = np.abs(th1 - th0)
        mask = candidate[:, :, None]
        lo = np.where(mask, np.minimum(th0, th1) - spread, np.inf).min(axis=0)
        hi = np.where(mask, np.maximum(th0, th1) + spread, -np.inf).max(axis=0)
        return lo, hi

    def update_hull(self, index: np.ndarray, dt: np.ndarray, theta_lo: np.ndarray, theta_hi: np.ndarray) -> None:
        """Advance the intervals of vehicles ``index`` each over its own period dt (M,), with Theta in a box.

        ``psi_hi = E psi_hi + Phi (Theta_hi + |W^-1 B| w*)``, ``psi_lo = E psi_lo + Phi (Theta_lo - |W^-1 B| w*)``.
        """
        index = np.asarray(index)
        gain = self.design.input_gain
        for sel, (e, phi, _) in self._step.groups(dt):
            rows = index[sel]
            self.psi_hi[rows] = self.psi_hi[rows] @ e.T + (theta_hi[sel] + gain) @ phi.T
            self.psi_lo[rows] = self.psi_lo[rows] @ e.T + (theta_lo[sel] - gain) @ phi.T

    def _late_input(self, dt: float, late: LateInput) -> tuple[np.ndarray, np.ndarray]:
        """What the input before a switch, held for a delay in [lo, hi] after t0, adds to psi(t0 + dt).

        With switches s_1 <= s_2 <= ... from input a_0 to a_1 to ... to the
        last, Theta differs from the last input's by the sum over the switches
        of ``J_j = -W^-1 Q (a_(j-1) - a_j)`` while t < s_j; each adds
        ``M(s_j) J_j``, with ``M(s) = int_0^s expm(H (dt - r)) dr
        = expm(H (dt - s)) Phi(s)``, non-negative and growing in s for a Metzler
        H, so a delay in [lo, hi] lies within ``M(lo) J + (M(hi) - M(lo)) [min(J, 0), max(J, 0)]``.

        The window is widened to the grid of LATE_GRID_S (lo down, hi up): M
        grows in s, so the bound stays sound, and M is computed once per
        (dt, grid point) instead of four matrix exponentials per switch.
        """
        jump = -late.accel_change @ self._theta_a.T
        m_lo = self._held_for(dt, math.floor(late.delay_lo_s / LATE_GRID_S + 1e-9))
        m_hi = self._held_for(dt, math.ceil(late.delay_hi_s / LATE_GRID_S - 1e-9))
        spread = m_hi - m_lo
        return jump @ (m_lo + 0.5 * spread).T, np.abs(jump) @ (0.5 * spread).T

    def _held_for(self, dt: float, k: int) -> np.ndarray:
        """M(s) of :meth:`_late_input` at s = k LATE_GRID_S (clipped to [0, dt]), cached."""
        key = (round(dt * 1e9), k)
        if key not in self._late_cache:
            if len(self._late_cache) > LATE_CACHE_SIZE:
                self._late_cache.clear()
            s = min(max(k * LATE_GRID_S, 0.0), dt)
            if s == 0.0:
                m = np.zeros_like(self.design.H)
            else:
                e_rest, _, _ = integral_expm(self.design.H, dt - s)
                _, phi_s, _ = integral_expm(self.design.H, s)
                m = e_rest @ phi_s
            self._late_cache[key] = m
        return self._late_cache[key]

    def state_bounds(self, velocity: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Bounds on the exosystem state delta, shape (N, p) each."""
        known = velocity @ self.design.Q.T
        hi = self.psi_hi @ self._w_pos.T - self.psi_lo @ self._w_neg.T + known
        lo = self.psi_lo @ self._w_pos.T - self.psi_hi @ self._w_neg.T + known
        return lo, hi

    def disturbance_bounds(self, velocity: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper disturbance bounds (19)-(20), corrected, each shape (N, 3)."""
        lo, hi = self.state_bounds(velocity)
        d_hi = hi @ self._c_pos.T - lo @ self._c_neg.T
        d_lo = lo @ self._c_pos.T - hi @ self._c_neg.T
        return d_lo, d_hi

    def estimate(self, velocity: np.ndarray) -> np.ndarray:
        """Midpoint estimate ``d_hat = (d_hi + d_lo) / 2`` used by (43), shape (N, 3)."""
        lo, hi = self.disturbance_bounds(velocity)
        return 0.5 * (lo + hi)
