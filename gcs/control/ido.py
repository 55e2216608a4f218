"""Interval disturbance observer (IDO), eqs. (8)-(27), in the corrected form of docs/scheme.md.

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
period ``[t0, t1]``, ``dt = t1 - t0``, from sampled velocity and the input the
vehicle applied.  A Metzler H makes ``E = expm(H dt)``, ``Phi = int_0^dt
expm(H r) dr``, ``Psi = int_0^dt expm(H r) (dt - r) dr`` and ``Gamma =
int_0^dt expm(H r) r (dt - r) / 2 dr`` non-negative (:func:`step_matrices`), so
with ``psi(t1) = E psi(t0) + int_0^dt expm(H (dt - r)) (Theta + W^-1 B w) dr``::

    psi_hi(t1) = E psi_hi(t0) + Phi Theta0 + Psi (Theta1 - Theta0) / dt     (Theta's chord, exactly)
                 + Phi |W^-1 B| w*                                         (15)-(16)
                 + Gamma kappa                                             (the chord bound)
                 + noise                                                   (the noise bound)

and psi_lo with the signs turned, hold whenever ``|Theta(t0 + r) - chord(r)|
<= kappa r (dt - r) / 2`` elementwise over the period.

The chord bound.  ``Theta = theta_v v - theta_a a`` with ``a = F + G u`` and
``theta_v = W^-1 (A - Q C) Q``, ``theta_a = W^-1 Q``.  Assumptions: the plant
is the point mass (6) with known g, drag k and v_floor (the wind axes are the
command's if the speed is below v_floor when the input takes effect, until the
next; else the velocity's, frozen where the speed falls to v_floor:
plant_sim.dynamics); the input is held over the
period, or switches as :class:`LateInput` says; |d| and |d'| are bounded by
the interval itself and w* (an induction over the steps: the interval at t0
holds, so the bounds over the step hold, so the interval at t1 holds).  Then
with u held, ``a(r) = f(v(r))`` for ``f(v) = F(v) + g R(v / |v|) u``, and for c
the chord of v and ``lambda = r / dt``::

    a(r) - chord_a(r) = [f(v(r)) - f(c(r))] + [f(c(r)) - ((1 - lambda) f(v0) + lambda f(v1))]
    |.| <= L |v(r) - c(r)| + M2 |v1 - v0|^2 lambda (1 - lambda) / 2
    |v_k(r) - c_k(r)| <= R_k r (dt - r) / dt

where R_k bounds the range of ``v'_k = a_k + d_k`` over the period, L and M2
the first and second derivatives of f over the velocities the period can
reach: R depends only on the direction, ``|dR/dv| <= 1/V_h + 1/V`` and
``|d^2 R/dv^2| <= (1/V_h + 1/V)^2 + 1/V_h^2 + 1/(V V_h) + 1/V^2``, each times
``|G u| = |a - F(v)|`` (which the rotation leaves unchanged); the drag adds
``2 k V`` and ``3 k``.  a moves by at most L times the path's diameter
``|v1 - v0| + 2 D``, d by ``|d'| dt``, and the path stays within
``D <= |R| dt / 4`` of its chord, which closes the bound while ``L dt / 2 <
1/2``.  So kappa = ``|theta_v| 2 R / dt + |theta_a| 1 (2 L |R| / dt + M2
|v1 - v0|^2 / dt^2)``: second order in dt, since R and ``|v1 - v0|`` are of
order dt.  The speeds V, V_h are bounded below from the segment [v0, v1] and
the path's coarse distance from it, ``(2 |G u| + 2 k V^2 + |d'| dt) dt / 4``
(F + G u stays within ``|G u|`` of F however the axes turn).  Where the speed
may reach v_floor within the period (the axes may switch), or the course is
undefined, or the bound does not close, a range bound holds instead:
``|theta_v| 1 D_coarse + |theta_a| 1 (2 |G u| + 2 k V^2)`` times Phi,
refined to ``|theta_a| (|a1 - a0| + delta)`` when one end is surely below
v_floor and the other surely above.  Stated bounds on ``|a'|`` and ``|a''|``
(``input_rate_bound``, ``input_curvature_bound``) replace this derivation
for any known-acceleration model.

The noise bound.  The measured velocity is within ``e + rounding |v|`` of the
truth per axis (``velocity_noise``; MAVLink's float32).  Then ``delta = W psi
+ Q v`` widens by ``|Q| e`` (:meth:`IntervalObserver.state_bounds`), psi(0) by
``|W^-1 Q| e``, and Theta at each end by ``|theta_v| e`` plus ``|theta_a|``
times the error of F + G u computed on the measured velocity's wind axes
(the angles move by at most ``asin(|e| / |v|)``), which enters as ``(Phi -
Psi / dt) b0 + (Psi / dt) b1``.

Inputs known only to lie among candidates (a lossy link).  When set-points
may be lost, duplicated or reordered, the vehicle holds at each instant the
last set-point that reached it: the one before a lost one holds longer, an
old one that arrives late replaces a newer one, and after its offboard-loss
timeout T without any it leaves OFFBOARD.  At time r the applied input is
therefore one of the candidates m, committed at t_m with an arrival window
``[t_m + lo_m, t_m + hi_m]``, that could have arrived (``t_m + lo_m <= r``) and
could still be held (``t_m + hi_m + T >= r``).  Over a step ``[t0, t1]``
each candidate's Theta_m(r) lies in the box ``[min(Theta_m(t0),
Theta_m(t1)) - dev_m, max(...) + dev_m]`` with ``dev_m = kappa_m dt^2 / 8``
from the chord bound, where R is the range of v' as the applied input
switches among the candidates at unknown times (plus the noise bound).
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

from . import model
from .steps import StepCache

LATE_GRID_S = 1e-4
"""Grid the delay window of a late input is widened to (0.1 ms), so its matrices can be cached."""
LATE_CACHE_SIZE = 20_000
CHUNK_ROWS = 512
"""Vehicles whose chord bound is computed at once (its temporaries are a few dozen arrays of that many rows)."""
FLOAT32_ROUNDING = 2.0 ** -23
"""Relative error of a velocity sent as a MAVLink float32 (half an ulp is 2^-24; twice that for margin)."""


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
    """``X+ = max(X, 0)`` elementwise, the positive part of corrected (19)-(20).

    Parameters
    ----------
    x : ndarray

    Returns
    -------
    ndarray, shape of ``x``
    """
    return np.maximum(x, 0.0)


def negative_part(x: np.ndarray) -> np.ndarray:
    """``X- = X+ - X`` elementwise, so ``X = X+ - X-`` with both parts non-negative.

    The negative part of corrected (19)-(20) (``W-``, and ``C-`` where C has negative
    entries), and of ``W^-1`` in the start of the interval, docs/ido.md (I8).

    Parameters
    ----------
    x : ndarray

    Returns
    -------
    ndarray, shape of ``x``
    """
    return np.maximum(-x, 0.0)


def is_metzler(h: np.ndarray, tol: float = 1e-9) -> bool:
    """Whether ``h`` is Metzler (Theorem 1): every off-diagonal entry is >= -tol, relative to its scale.

    Theorem 1 asks it of ``H = W^-1 (A - Q C) W``, the matrix of (14)-(16).

    Parameters
    ----------
    h : ndarray, shape (p, p)
    tol : float
        Tolerance, relative to ``max(1, max|h|)``.

    Returns
    -------
    bool
    """
    off = h - np.diag(np.diag(h))
    return bool(np.all(off >= -tol * max(1.0, np.abs(h).max())))


def is_hurwitz(h: np.ndarray) -> bool:
    """Whether ``h`` is Hurwitz (Theorem 1): every eigenvalue has a negative real part.

    Theorem 1 asks it of ``H = W^-1 (A - Q C) W``, the matrix of (14)-(16).

    Parameters
    ----------
    h : ndarray, shape (p, p)

    Returns
    -------
    bool
    """
    return bool(np.all(np.linalg.eigvals(h).real < 0.0))


def observability_matrix(a: np.ndarray, q: np.ndarray) -> np.ndarray:
    """The observability matrix ``[q; q a; ...; q a^(p-1)]`` of Lemma 2 (O_1s, O_2s).

    Lemma 2 gives the W of (9)-(10) as ``W^-1 = O_2s^-1 O_1s``.

    Parameters
    ----------
    a : ndarray, shape (p, p)
    q : ndarray, shape (p,) or (1, p)
        A row vector.

    Returns
    -------
    ndarray, shape (p, p)
    """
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
        """``|W^-1 B| w*`` of (17)-(18) and of (15)-(16), corrected (docs/scheme.md: printed without the ``| |``).

        Returns
        -------
        ndarray, shape (p,)
            In the unit of psi per second.
        """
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

    With ``W`` given, ``H = W^-1 (A - Q C) W`` (Theorem 1) must be Metzler and
    Hurwitz.  Without ``W``, H defaults to ``diag(eig(A - Q C))`` (which needs
    real, distinct, negative eigenvalues) and W comes from Lemma 2:
    ``W^-1 = O2^-1 O1`` with the observability matrices of ``(A - Q C, q1)`` and
    ``(H, q2)``; q1 and q2 default to rows of ones.  docs/scheme.md: none of the
    paper's four printed designs is valid (every H is Hurwitz, none Metzler).

    Parameters
    ----------
    A, B, C : array_like, shapes (p, p), (p, q), (3, p)
        Exosystem (8).
    Q : array_like, shape (p, 3)
        Observer gain of (13).
    input_bound : array_like, shape (q,)
        w*, the known bound on |w| of (8).
    W : array_like, shape (p, p), optional
        A given coordinate change of (9).
    H : array_like, shape (p, p), optional
        A target Metzler and Hurwitz H with the spectrum of ``A - Q C`` (without W).
    q1, q2 : array_like, shape (p,), optional
        The row vectors of Lemma 2 (without W).

    Returns
    -------
    IDODesign

    Raises
    ------
    IDODesignError
        Wrong shapes, a singular W, an H that is not Metzler or not Hurwitz (with
        the reason when no W can make it Metzler), or pairs of Lemma 2 that are
        not observable.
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

    The matrices of docs/ido.md (I3).  One augmented expm; all three are non-negative
    when H is Metzler.

    Parameters
    ----------
    h : ndarray, shape (p, p)
    dt : float
        Step length, s.

    Returns
    -------
    E, Phi, Psi : ndarray, shape (p, p) each
        Dimensionless, s and s^2.
    """
    n = h.shape[0]
    aug = np.zeros((3 * n, 3 * n))
    aug[:n, :n] = h
    aug[:n, n:2 * n] = np.eye(n)
    aug[n:2 * n, 2 * n:] = np.eye(n)
    big = sla.expm(aug * dt)
    return big[:n, :n], big[:n, n:2 * n], big[:n, 2 * n:]


def input_integral_bound(a: np.ndarray, b: np.ndarray, duration: float, max_nodes: int = 20000) -> np.ndarray:
    """An upper bound on ``int_0^duration |expm(A s) B| ds``, elementwise.

    On a grid of m steps eta: ``eta sum_i (|expm(A s_i) B| + |expm(A s_i)| 1 (exp(|A| eta) - 1) max|B|)``
    with |A| the infinity norm: the second term bounds ``|expm(A s_i) (expm(A sigma) - I) B|`` for sigma in
    [0, eta].

    Parameters
    ----------
    a : ndarray, shape (p, p)
        Exosystem A of (8), 1/s.
    b : ndarray, shape (p, q)
        Exosystem B of (8).
    duration : float
        Length of the integral, s (0 or less: zero).
    max_nodes : int
        Most grid steps (at least 1000, else one per ms).

    Returns
    -------
    ndarray, shape (p, q)
        In the unit of B times s.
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
    """Where the exosystem (8) state can be ``duration`` after it lay in [lower, upper], whatever ``|w| <= w*``.

    ``expm(A tau) c +- (|expm(A tau)| rho + int_0^tau |expm(A s) B| ds w*)`` with c the centre and rho the
    half-width of the box (module docstring, "Re-initialising after a gap").

    Parameters
    ----------
    design : IDODesign
    lower, upper : array_like, shape (..., p)
        The box delta lay in.
    duration : float
        Time since, s (negative counts as 0).

    Returns
    -------
    lower, upper : ndarray, shape (..., p) each
        The box delta lies in now, in the unit of delta.
    """
    lower, upper = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
    e = sla.expm(design.A * max(duration, 0.0))
    centre, radius = 0.5 * (lower + upper), 0.5 * (upper - lower)
    spread = radius @ np.abs(e).T + input_integral_bound(design.A, design.B, duration) @ design.input_bound
    mid = centre @ e.T
    return mid - spread, mid + spread


def step_matrices(h: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``E``, ``Phi``, ``Psi`` of :func:`integral_expm` and the chord-deviation weight ``Gamma``, docs/ido.md (I3).

    ``Gamma = int_0^dt expm(H s) s (dt - s) / 2 ds``: the weight of a bound ``kappa r (dt - r) / 2`` on
    Theta's deviation from its chord, integrated through ``expm(H (dt - r))``.  From one augmented expm
    whose last block is ``P3 = int_0^dt expm(H s) (dt - s)^2 / 2 ds``, ``Gamma = dt Psi / 2 - P3``
    (``s (dt - s) = dt (dt - s) - (dt - s)^2``).  All four are non-negative when H is Metzler (Gamma's
    round-off below zero is clipped: it is of order 1e-16 of dt^3).

    Parameters
    ----------
    h : ndarray, shape (p, p)
        The observer matrix H of Theorem 1, 1/s.
    dt : float
        Step length, s.

    Returns
    -------
    E, Phi, Psi, Gamma : ndarray, shape (p, p) each
        Dimensionless, s, s^2 and s^3.
    """
    n = h.shape[0]
    aug = np.zeros((4 * n, 4 * n))
    aug[:n, :n] = h
    for k in range(3):
        aug[k * n:(k + 1) * n, (k + 1) * n:(k + 2) * n] = np.eye(n)
    big = sla.expm(aug * dt)
    e, phi, psi, p3 = (big[:n, k * n:(k + 1) * n] for k in range(4))
    return e, phi, psi, np.maximum(0.5 * dt * psi - p3, 0.0)


def _norm(x: np.ndarray) -> np.ndarray:
    """Euclidean norm over the last axis (without np.linalg.norm's per-call overhead)."""
    return np.sqrt(np.einsum("...i,...i->...", x, x))


def _segment_distance(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance from the origin to the segment [a, b], row by row, shape (...,)."""
    step = b - a
    length = np.sum(step * step, axis=-1)
    t = np.clip(-np.sum(a * step, axis=-1) / np.where(length > 0, length, 1.0), 0.0, 1.0)
    return _norm(a + t[..., None] * step)


@dataclass(frozen=True)
class ChordBound:
    """How far Theta may leave its chord over one step, per vehicle (module docstring, "The chord bound").

    Where ``smooth``: ``|v_k(r) - c_k(r)| <= velocity_k r (dt - r) / 2`` with c the chord of the true
    velocity, and ``|a(r) - chord_a(r)| <= accel r (dt - r) / 2`` for each input that may be applied
    (``a = F + G u``).  Elsewhere ``|Theta - chord| <= rough`` at every instant of the step.
    """

    smooth: np.ndarray
    """(M,) bool."""
    velocity: np.ndarray
    """(M, 3), m/s^3."""
    accel: np.ndarray
    """(..., M), m/s^4: one per input (K, M) for candidates."""
    rough: np.ndarray
    """(..., M, p)."""
    turning: np.ndarray
    """(M,): the difference D of two inputs' F + G u stays within ``turning |D(t0)|`` of its value at t0."""
    drift_rate: float = 0.0
    """With stated bounds: and within ``drift_rate s`` after s seconds (each input moves at its rate)."""


class IntervalObserver:
    """The runtime IDO (15)-(20) for N followers that share one design.

    Parameters
    ----------
    design : IDODesign
    velocity_noise : float or array_like, shape (3,)
        e, per ENU axis: ``|v_measured - v_true| <= e + velocity_rounding |v_measured|`` elementwise, m/s.
    gravity : float
        g of F (6), m/s^2.
    drag_per_m : float
        The vehicles' quadratic drag k of F (6), 1/m (0: the paper's drag-free model).
    v_floor : float
        Speed below which the plant takes its wind axes from the command (``gcs.control.model.flight_path``).
    velocity_rounding : float
        Relative rounding of the measured velocity: a MAVLink float32 by default, 0 for an exact one.
    input_rate_bound, input_curvature_bound : float, optional
        Stated bounds on ``|d/dt (F + G u)|`` (m/s^3) and ``|d^2/dt^2 (F + G u)|`` (m/s^4) while an input
        is held, both or neither.  Omitted: derived each step from the point-mass model (6) (module
        docstring); given: they replace that derivation, for any known-acceleration model.
    """

    def __init__(self, design: IDODesign, velocity_noise=0.0, gravity: float = 9.81, drag_per_m: float = 0.0,
                 v_floor: float = 1.0, velocity_rounding: float = FLOAT32_ROUNDING,
                 input_rate_bound: float | None = None, input_curvature_bound: float | None = None):
        self.design = design
        d = design
        self.velocity_noise = np.broadcast_to(np.asarray(velocity_noise, dtype=float), (3,)).copy()
        if np.any(self.velocity_noise < 0) or not np.all(np.isfinite(self.velocity_noise)):
            raise ValueError(f"velocity_noise must be finite and non-negative, got {self.velocity_noise.tolist()}")
        self.gravity, self.drag, self.v_floor = float(gravity), float(drag_per_m), float(v_floor)
        self.velocity_rounding = float(velocity_rounding)
        if (input_rate_bound is None) != (input_curvature_bound is None):
            raise ValueError("give both input_rate_bound and input_curvature_bound, or neither")
        self.stated = None if input_rate_bound is None else (float(input_rate_bound), float(input_curvature_bound))
        self._theta_v = d.W_inv @ (d.A - d.Q @ d.C) @ d.Q  # Theta's velocity term
        self._theta_a = d.W_inv @ d.Q  # Theta's input term
        self._abs_tv, self._abs_ta = np.abs(self._theta_v), np.abs(self._theta_a)
        self._ta_rows = self._abs_ta.sum(axis=1)  # |theta_a| 1: a norm bound spread over the three axes
        self._w_pos, self._w_neg = positive_part(d.W), negative_part(d.W)
        self._c_pos, self._c_neg = positive_part(d.C), negative_part(d.C)
        self._abs_q = np.abs(d.Q)
        self._abs_c, self._abs_ca = np.abs(d.C), np.abs(d.C @ d.A)
        self._cb_rate = np.abs(d.C @ d.B) @ d.input_bound
        self._reach_in = np.abs(d.B) @ d.input_bound
        self._input_gain = d.input_gain
        self._step = StepCache(lambda dt: step_matrices(design.H, dt))
        """E, Phi, Psi and Gamma of a step length."""
        self._growth = StepCache(lambda dt: integral_expm(np.abs(design.A), dt)[:2])
        """expm(|A| dt) and its integral: how far |delta| can grow in a step."""
        self._late_cache: dict[tuple[int, int], np.ndarray] = {}
        self.psi_hi = self.psi_lo = None
        self.model_error = np.zeros(3)
        """A stated bound e per ENU axis on |dv/dt - (F + G u) - d|, m/s^2: the plant's departure from the point-mass
        model (the autopilot lag's residual, gcs.control.lag).  Theta then errs by at most |W^-1 Q| e, and the
        interval widens by Phi |W^-1 Q| e each step."""

    # -- the measured velocity ---------------------------------------------------
    def velocity_error(self, velocity: np.ndarray) -> np.ndarray:
        """Bound on ``|v_measured - v_true|`` per axis at a measured velocity: ``e + velocity_rounding |v|``.

        docs/ido.md (I6).

        Parameters
        ----------
        velocity : ndarray, shape (..., 3)
            Measured velocity, m/s.

        Returns
        -------
        ndarray, shape (..., 3)
            m/s.
        """
        return self.velocity_noise + self.velocity_rounding * np.abs(velocity)

    def _drive(self, velocity: np.ndarray, control_accel: np.ndarray) -> np.ndarray:
        """``|G u| = |(F + G u) - F(v)|``, which the rotation of the wind axes leaves unchanged, shape (...,)."""
        return _norm(control_accel - model.drift(velocity, self.gravity, self.drag))

    def _frame_error(self, velocity: np.ndarray, error: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """How far the wind axes at a measured velocity may be from the true ones: ``(rel, drag)`` with
        ``|(F + G u)_measured - (F + G u)_true| <= rel |G u| + drag``, shape (M,) each.

        With the speed clear of v_floor, ``|R(v~) - R(v)| <= |d chi| + |d gamma|`` and each angle moves
        by at most ``asin(|e_h| / |v~_h|)``, ``asin(|e| / |v~|)``; below it both use the command's axes;
        near it either may, and ``rel = 2``.  The drag term is ``k (2 |v~| + |e|) |e|``.
        """
        speed, horizontal = _norm(velocity), _norm(velocity[..., :2])
        en, eh = _norm(error), _norm(error[..., :2])
        clear = (speed - en >= self.v_floor) & (horizontal > eh)
        below = speed + en < self.v_floor
        with np.errstate(divide="ignore", invalid="ignore"):
            angles = (np.arcsin(np.clip(eh / np.where(clear, horizontal, 1.0), 0.0, 1.0))
                      + np.arcsin(np.clip(en / np.where(clear, speed, 1.0), 0.0, 1.0)))
        rel = np.where(en == 0.0, 0.0, np.where(clear, angles, np.where(below, 0.0, 2.0)))
        return rel, self.drag * (2.0 * speed + en) * en

    # -- the chord bound -----------------------------------------------------------
    def _reach(self, dt, lower: np.ndarray, upper: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Bounds on ``|d|`` and ``|d'|`` per axis over a step from delta in [lower, upper] at its start,
        (M, 3) each: ``|delta(r)| <= expm(|A| r) |delta(t0)| + int_0^r expm(|A| s) ds |B| w*`` (a comparison
        system with non-negative matrix, so the bound grows with r and its value at dt holds over the step);
        ``d = C delta``, ``d' = C A delta + C B w``."""
        size = np.maximum(np.abs(lower), np.abs(upper))
        grown = np.empty_like(size)
        for sel, (growth, integral) in self._growth.groups(np.broadcast_to(dt, size.shape[:1])):
            grown[sel] = size[sel] @ growth.T + integral @ self._reach_in
        return grown @ self._abs_c.T, grown @ self._abs_ca.T + self._cb_rate

    def chord_bound(self, dt, velocity: tuple[np.ndarray, np.ndarray], drive: np.ndarray,
                    disturbance: tuple[np.ndarray, np.ndarray], switches=None, spread=None,
                    control_accel=None, commanded=None) -> ChordBound:
        """Bound Theta's deviation from its chord over a step from what is measured at its ends.

        With ``a(r) = f(v(r))``, ``f(v) = F(v) + g R(v / |v|) u`` for the input held, and c the chord of v::

            a(r) - chord_a(r) = [f(v(r)) - f(c(r))] + [f(c(r)) - chord of f along the segment]
            |...| <= L |v(r) - c(r)| + M2 |v1 - v0|^2 lambda (1 - lambda) / 2
            |v_k(r) - c_k(r)| <= R_k r (dt - r) / dt,      R_k >= the range of v'_k over the step

        with L and M2 bounds on the first and second derivatives of f over the velocities the step can
        reach (``|dR/dv| <= 1/V_h + 1/V``, second derivatives ``(1/V_h + 1/V)^2 + 1/V_h^2 + 1/(V V_h)
        + 1/V^2`` times ``|G u|``; drag ``2 k V`` and ``3 k``), and R from ``v' = a + d``: a moves by at most
        L times the path's diameter, d by ``|d'| dt``, each switch of input adds its jump.  The path
        stays within D of its chord, ``D <= R dt / 4``, which closes the bound (while ``L dt / 2 < 1/2``).
        Theta is that of (12) with the corrected G of (7).  With stated input bounds
        (``input_rate_bound``, ``input_curvature_bound``) those replace the derivation.

        Parameters
        ----------
        dt : float or ndarray, shape (M,)
            Step length, s.
        velocity : tuple of ndarray, each shape (M, 3)
            Measured (v(t0), v(t1)), m/s.
        drive : ndarray, shape (M,) or (K, M)
            Bound on ``|G u|`` of each input that may be applied (0 for one that may not), m/s^2.
        disturbance : tuple of ndarray, each shape (M, 3)
            Bounds on |d| (m/s^2) and |d'| (m/s^3) per axis over the step (:meth:`_reach`).
        switches : tuple, optional
            (|jumps| (M,), |jumps| per axis (M, 3), count): the inputs switch within the
            step by these sums of ``|a_before - a_after|`` at t0 (late inputs), m/s^2.
        spread : ndarray, shape (M, 3), optional
            The applied input switches among candidates at unknown times, whose
            ``F + G u`` at the ends span this range per axis, m/s^2.
        control_accel : tuple of ndarray, each shape (M, 3), optional
            Measured (a(t0), a(t1)) of the one input held, m/s^2: where the speed surely
            crosses v_floor, ``rough`` is refined by :meth:`_crossing_deviation`.
        commanded : ndarray of bool, shape (M,), optional
            Vehicles whose wind axes are surely the commanded direction all step (:meth:`update`): as
            below v_floor all step, they do not turn.

        Returns
        -------
        ChordBound
            Per vehicle: whether the smooth bound holds, its velocity (m/s^3) and
            acceleration (m/s^4) curvature bounds, and the rough bound elsewhere.
        """
        g, k = self.gravity, self.drag
        v0, v1 = velocity
        n = v0.shape[0]
        dt = np.broadcast_to(np.asarray(dt, dtype=float), (n,))
        err0, err1 = self.velocity_error(v0), self.velocity_error(v1)
        e0, e1 = _norm(err0), _norm(err1)
        s0, s1 = _norm(v0), _norm(v1)
        d_size, d_rate = _norm(disturbance[0]), disturbance[1]
        rate_size = _norm(d_rate)
        jump, jump_axes, count = switches if switches is not None else (np.zeros(n), np.zeros((n, 3)), 0)
        drive_max = drive if drive.ndim == 1 else drive.max(axis=0)
        dv = _norm(v1 - v0) + e0 + e1  # |v(t1) - v(t0)| of the true velocity
        climb = g + drive_max + d_size  # d|v|/dt <= this: drag only slows
        speed_max = 0.5 * (s0 + e0 + s1 + e1 + climb * dt)
        accel = climb + k * speed_max ** 2  # |v'|
        # whatever the axes do, F + G u stays within |G u| of F, and F within k V^2 of gravity: so v' spans at most
        # this, and v stays within a quarter of it times dt of its chord
        coarse = np.minimum((2.0 * drive_max + 2.0 * k * speed_max ** 2 + rate_size * dt) * dt / 4.0, accel * dt / 2.0)
        speed_max = np.minimum(speed_max, np.maximum(s0 + e0, s1 + e1) + coarse)  # |v| <= |chord| + coarse
        rough = (coarse[..., None] * self._abs_tv.sum(axis=1)
                 + (2.0 * drive + 2.0 * k * speed_max ** 2)[..., None] * self._ta_rows)
        if self.stated is not None:
            return self._stated_chord(dt, drive, d_rate, jump_axes, count, spread, rough)
        speed_min = np.maximum(_segment_distance(v0, v1) - coarse - np.maximum(e0, e1),
                               0.5 * (s0 - e0 + s1 - e1 - accel * dt))
        horizontal_min = (_segment_distance(v0[:, :2], v1[:, :2]) - coarse
                          - np.maximum(_norm(err0[:, :2]), _norm(err1[:, :2])))
        moving = (speed_min >= self.v_floor) & (horizontal_min > 0.0)  # wind axes from v all step
        slow = speed_max < self.v_floor  # from the command all step: they do not turn
        if commanded is not None:
            slow = slow | commanded
        vs, vh = np.where(moving, speed_min, 1.0), np.where(moving, horizontal_min, 1.0)
        unit = np.where(moving, 1.0 / vh + 1.0 / vs, 0.0)
        hessian = np.where(moving, unit ** 2 + 1.0 / vh ** 2 + 1.0 / (vs * vh) + 1.0 / vs ** 2, 0.0)
        lip = drive * unit + 2.0 * k * speed_max
        curv = drive * hessian + 3.0 * k
        lip_max, curv_max = (x if x.ndim == 1 else x.max(axis=0) for x in (lip, curv))
        if spread is None:
            c = lip_max + jump * unit
            denom = 1.0 - c * dt / 2.0
            path = (c * dv + rate_size * dt + jump) * dt / 4.0 / np.maximum(denom, 0.5)
            range_v = (c * (dv + 2.0 * path))[:, None] + jump_axes + d_rate * dt[:, None]
        else:
            denom = 1.0 - lip_max * dt / 2.0
            path = ((_norm(spread) + curv_max * dv ** 2 / 4.0 + rate_size * dt) * dt / 4.0
                    / np.maximum(denom, 0.5))
            range_v = spread + (2.0 * (lip_max * path + curv_max * dv ** 2 / 8.0))[:, None] + d_rate * dt[:, None]
            # no narrower than one input held throughout would give: the hull contains the exact step's interval
            held = (lip_max * dv + rate_size * dt) * dt / 4.0 / np.maximum(denom, 0.5)
            path = np.maximum(path, held)
            range_v = np.maximum(range_v, (lip_max * (dv + 2.0 * held))[:, None] + d_rate * dt[:, None])
        smooth = (moving | slow) & (denom > 0.5)
        if control_accel is not None and spread is None and count == 0 and not smooth.all():
            crossing = self._crossing_deviation(velocity, control_accel, drive, coarse, dv, speed_max)
            rough = np.minimum(rough, coarse[:, None] * self._abs_tv.sum(axis=1) + crossing)
        velocity_k = 2.0 * range_v / dt[:, None]
        accel_k = 2.0 * lip * _norm(range_v) / dt + curv * dv ** 2 / dt ** 2
        return ChordBound(smooth, np.where(smooth[:, None], velocity_k, 0.0), np.where(smooth, accel_k, 0.0),
                          rough, np.where(smooth, unit * (dv + path), 2.0))

    def _crossing_deviation(self, velocity, control_accel, drive, coarse, dv, speed_max) -> np.ndarray:
        """``|theta_a| (|a1 - a0| + delta + noise)``, (M, p), a bound on the input part of ``|Theta - chord|``
        where one end is surely below v_floor (axes of the command: ``a = a_end`` up to drag) and the other
        surely above (axes of v, which stays within ``coarse + dv`` of that end: the axes turn by at most
        ``2 asin((coarse + dv) / (2 m))`` in gamma, m = v_floor, and in chi with m the horizontal speed);
        whatever the crossings, ``a(r)`` is within delta of a0 or of a1.  Elsewhere ``inf``."""
        k, m = self.drag, self.v_floor
        (v0, _), (a0, a1) = velocity, control_accel
        errs = [self.velocity_error(v) for v in velocity]
        speeds = [_norm(v) for v in velocity]
        en = [_norm(e) for e in errs]
        below = [s + e < m for s, e in zip(speeds, en)]
        above = [s - e >= m for s, e in zip(speeds, en)]
        reach = coarse + dv
        out = np.full(v0.shape[:1] + (self._ta_rows.shape[0],), np.inf)
        for up, low in ((1, 0), (0, 1)):
            horizontal = _norm(velocity[up][:, :2]) - _norm(errs[up][:, :2]) - reach
            turn_g = 2.0 * np.arcsin(np.clip(reach / (2.0 * m), 0.0, 1.0))
            turn_c = np.where(horizontal > 0, 2.0 * np.arcsin(np.clip(reach / (2.0 * np.maximum(horizontal, 1e-300)),
                                                                      0.0, 1.0)), np.pi)
            delta = drive * (turn_c + turn_g) + 2.0 * k * speed_max * (dv + 2.0 * coarse)
            rel, drag = self._frame_error(velocity[up], errs[up])
            noise = rel * self._drive(velocity[up], control_accel[up]) + drag + k * (2.0 * speeds[low] + en[low]) * en[low]
            bound = (np.abs(a1 - a0) + (delta + noise)[:, None]) @ self._abs_ta.T
            out = np.where((below[low] & above[up])[:, None], bound, out)
        return out

    def _stated_chord(self, dt, drive, d_rate, jump_axes, count, spread, rough) -> ChordBound:
        """:meth:`chord_bound` from the stated bounds on a's rate and curvature, whatever the speed."""
        rate, curvature = self.stated
        n = dt.shape[0]
        bend = np.minimum(curvature, 4.0 * rate / dt)  # bend dt^2 / 8 = min(curvature dt^2 / 8, rate dt / 2)
        if spread is None:
            range_v = (rate * dt * (1 + 2 * count))[:, None] + jump_axes + d_rate * dt[:, None]
            velocity = 2.0 * range_v / dt[:, None]
            if count == 0:
                velocity = np.minimum(velocity, rate + d_rate)
        else:
            range_v = spread + (2.0 * bend * dt ** 2 / 8.0)[:, None] + d_rate * dt[:, None]
            range_v = np.maximum(range_v, (rate * dt)[:, None] + d_rate * dt[:, None])
            velocity = 2.0 * range_v / dt[:, None]
        return ChordBound(np.ones(n, dtype=bool), velocity, np.broadcast_to(bend, drive.shape), rough,
                          np.zeros(n), 2.0 * rate)

    def chord_deviation(self, dt: float, bound: ChordBound) -> np.ndarray:
        """What Theta's deviation from its chord adds to each side of psi(t0 + dt)::

            Gamma (|theta_v| kappa_v + |theta_a| 1 kappa_a)     where smooth (second order in dt)
            Phi rough                                          elsewhere

        The term ``Gamma kappa`` of docs/ido.md (I2), with kappa of (I4); elsewhere the
        range bound (I5).

        Parameters
        ----------
        dt : float
            Step length, s.
        bound : ChordBound
            From :meth:`chord_bound`.

        Returns
        -------
        ndarray, shape (M, p)
            In the unit of psi.
        """
        _, phi, _, gamma = self._step(dt)
        kappa = bound.velocity @ self._abs_tv.T + bound.accel[..., None] * self._ta_rows
        return np.where(bound.smooth[:, None], kappa @ gamma.T, bound.rough @ phi.T)

    def noise_widening(self, dt: float, velocity: tuple[np.ndarray, np.ndarray],
                       control_accel: tuple[np.ndarray, np.ndarray], late: Sequence[LateInput],
                       bound: ChordBound, frames=None) -> np.ndarray:
        """What the velocity's noise adds to each side of psi(t0 + dt).

        Theta at each end is off by at most ``b_j = |theta_v| e_j + |theta_a| 1 (rel_j |G u| + drag_j)``
        (:meth:`_frame_error`), so the chord by ``(Phi - Psi / dt) b_0 + (Psi / dt) b_1``;
        each late switch's ``J = -W^-1 Q (a_before - a_after)`` by ``|theta_a| 1 rel_0 |a_before - a_after|``
        for as long as it may hold, ``M(s_hi)`` (:meth:`_late_input`); and the wind axes turn that difference by
        ``ChordBound.turning`` of its size meanwhile.  The ``noise`` of docs/ido.md (I2), (I7), with ``e_j``
        from (I6).

        Parameters
        ----------
        dt : float
            Step length, s.
        velocity : tuple of ndarray, each shape (M, 3)
            Measured (v(t0), v(t1)), m/s.
        control_accel : tuple of ndarray, each shape (M, 3)
            ``F + G u`` at t0 and at t1, m/s^2.
        late : sequence of LateInput
            The switches of input within the step.
        bound : ChordBound
            From :meth:`chord_bound`.
        frames : list of tuple, optional
            The wind-axes error ``(rel, drag)`` at each end, each (M,); computed if None.

        Returns
        -------
        ndarray, shape (M, p)
            In the unit of psi.
        """
        _, phi, psi, _ = self._step(dt)
        if frames is None:
            frames = [self._frame_error(v, self.velocity_error(v)) for v in velocity]
        ends = []
        for v, a, (rel, drag) in zip(velocity, control_accel, frames):
            ends.append(self.velocity_error(v) @ self._abs_tv.T
                        + (rel * self._drive(v, a) + drag)[..., None] * self._ta_rows)
        out = ends[0] @ (phi - psi / dt).T + ends[1] @ (psi / dt).T
        rel0 = frames[0][0]
        for switch in late:
            size = _norm(switch.accel_change)
            moved = size * bound.turning + bound.drift_rate * switch.delay_hi_s
            held = self._held_for(dt, math.ceil(switch.delay_hi_s / LATE_GRID_S - 1e-9))
            out = out + (size * rel0 + moved)[..., None] * self._ta_rows @ held.T
        return out

    # -- the interval -------------------------------------------------------------
    def reset(self, velocity: np.ndarray, delta_lower: np.ndarray, delta_upper: np.ndarray) -> None:
        """Start from the known bound ``delta_lower <= delta(0) <= delta_upper``.

        psi(0) of (10) with ``vartheta = Q v`` (13), ``psi = W^-1 delta - W^-1 Q v``: the
        bound maps into psi(0) with the parts of ``W^-1``; v(0) is measured, so
        psi(0) widens by ``|W^-1 Q| e``.

        Parameters
        ----------
        velocity : ndarray, shape (N, 3)
            Measured velocity, m/s.
        delta_lower, delta_upper : array_like, shape (p,) or (N, p)
            Bound on the exosystem state delta(0) of (8).
        """
        m = self.design.W_inv
        m_pos, m_neg = positive_part(m), negative_part(m)
        lo = np.broadcast_to(delta_lower, (velocity.shape[0], m.shape[0]))
        hi = np.broadcast_to(delta_upper, (velocity.shape[0], m.shape[0]))
        known = velocity @ (m @ self.design.Q).T
        noise = self.velocity_error(velocity) @ self._abs_ta.T
        self.psi_hi = hi @ m_pos.T - lo @ m_neg.T - known + noise
        self.psi_lo = lo @ m_pos.T - hi @ m_neg.T - known - noise

    def reset_vehicles(self, index, velocity: np.ndarray, delta_lower: np.ndarray, delta_upper: np.ndarray) -> None:
        """Re-start the intervals of some vehicles from bounds on their delta now, as :meth:`reset` does.

        ``psi = W^-1 (delta - Q v)`` of (10) bounded with the parts of ``W^-1``, widened by the
        velocity's noise: docs/ido.md (I8).

        Parameters
        ----------
        index : array_like of int, shape (M,)
            Rows of the vehicles.
        velocity : ndarray, shape (M, 3)
            Their measured velocity, m/s.
        delta_lower, delta_upper : ndarray, shape (M, p)
            Bounds on their exosystem state now.
        """
        m = self.design.W_inv
        m_pos, m_neg = positive_part(m), negative_part(m)
        known = velocity @ (m @ self.design.Q).T
        noise = self.velocity_error(velocity) @ self._abs_ta.T
        self.psi_hi[index] = delta_upper @ m_pos.T - delta_lower @ m_neg.T - known + noise
        self.psi_lo[index] = delta_lower @ m_pos.T - delta_upper @ m_neg.T - known - noise

    def theta(self, velocity: np.ndarray, control_accel: np.ndarray) -> np.ndarray:
        """Theta of (12) with ``vartheta = Q v`` (13): ``Theta = W^-1 (A - Q C) Q v - W^-1 Q (F + G u)``.

        Parameters
        ----------
        velocity : ndarray, shape (N, 3)
            Velocity, m/s.
        control_accel : ndarray, shape (N, 3)
            ``F + G u``, m/s^2.

        Returns
        -------
        ndarray, shape (N, p)
            In the unit of psi per second.
        """
        return velocity @ self._theta_v.T - control_accel @ self._theta_a.T

    def update(self, dt: float, velocity: tuple[np.ndarray, np.ndarray],
               control_accel: tuple[np.ndarray, np.ndarray], late: Sequence[LateInput] = (),
               commanded: np.ndarray | None = None) -> None:
        """Advance the interval over one period ``[t0, t0 + dt]``: corrected (15)-(16), discretised.

        Corrected (15)-(16) carry ``|W^-1 B| w*`` (docs/scheme.md: the printed ones drop the
        absolute value); the discretisation keeps the order of the bounds (module
        docstring)::

            psi_hi(t1) = E psi_hi(t0) + Phi Theta(t0) + Psi (Theta(t1) - Theta(t0)) / dt + widening
            widening   = Phi |W^-1 B| w* + chord deviation (Gamma kappa) + noise + Phi |W^-1 Q| model_error

        and psi_lo with the widening subtracted.

        Parameters
        ----------
        dt : float
            Length of the period, s.
        velocity : tuple of ndarray, each shape (N, 3)
            Measured (v(t0), v(t0 + dt)), m/s.
        control_accel : tuple of ndarray, each shape (N, 3)
            ``F + G u`` at t0 and at t0 + dt for the applied u, m/s^2.
        late : sequence of LateInput
            Inputs that took effect only some time after t0 (a real link's
            latency), each switch from the input before it; ``control_accel``
            is that of the last.
        commanded : ndarray of bool, shape (N,), optional
            Vehicles whose wind axes are surely the commanded direction all period (the input took effect at
            t0 with the speed surely below v_floor, plant_sim.dynamics): their axes do not turn, and
            ``control_accel`` at both ends is in those axes.
        """
        late = [s for s in late if s.delay_hi_s > 0.0]  # a switch by t0 leaves the last input held
        e, phi, psi, _ = self._step(dt)
        th0 = self.theta(velocity[0], control_accel[0])
        th1 = self.theta(velocity[1], control_accel[1])
        centre = th0 @ phi.T + (th1 - th0) @ psi.T / dt  # Theta's chord, integrated exactly
        lower, upper = self.state_bounds(velocity[0])
        widen = np.empty_like(centre)
        for start in range(0, len(centre), CHUNK_ROWS):  # the bound's temporaries stay small at any N
            rows = slice(start, start + CHUNK_ROWS)
            widen[rows] = self._widening(dt, rows, velocity, control_accel, late, lower[rows], upper[rows],
                                         None if commanded is None or late else commanded[rows])
        widen += self._input_widening() @ phi.T
        for switch in late:
            c, w = self._late_input(dt, switch)
            centre, widen = centre + c, widen + w
        self.psi_hi = self.psi_hi @ e.T + centre + widen
        self.psi_lo = self.psi_lo @ e.T + centre - widen

    def _widening(self, dt: float, rows: slice, velocity, control_accel, late, lower, upper,
                  commanded=None) -> np.ndarray:
        """The chord and noise widening of :meth:`update` for the vehicles ``rows``."""
        velocity = tuple(v[rows] for v in velocity)
        control_accel = tuple(a[rows] for a in control_accel)
        late = [LateInput(s.delay_lo_s, s.delay_hi_s, s.accel_change[rows]) for s in late]
        disturbance = self._reach(dt, lower, upper)
        drive = np.maximum(self._drive(velocity[0], control_accel[0]), self._drive(velocity[1], control_accel[1]))
        jump = sum((_norm(s.accel_change) for s in late), np.zeros(len(drive)))
        jump_axes = sum((np.abs(s.accel_change) for s in late), np.zeros((len(drive), 3)))
        bound = self.chord_bound(dt, velocity, drive + jump, disturbance, switches=(jump, jump_axes, len(late)),
                                 control_accel=control_accel, commanded=commanded)
        frames = [self._frame_error(v, self.velocity_error(v)) for v in velocity]
        if commanded is not None:  # the commanded axes are known exactly: no error from the measured velocity's
            frames = [(np.where(commanded, 0.0, rel), drag) for rel, drag in frames]
        return self.chord_deviation(dt, bound) + self.noise_widening(dt, velocity, control_accel, late, bound, frames)

    def _input_widening(self) -> np.ndarray:
        """``|W^-1 B| w* + |W^-1 Q| e`` (p,): what Theta's unknown part adds per unit of Phi, the disturbance's
        input and the stated model error e."""
        return self._input_gain + self._abs_ta @ self.model_error

    def theta_hull(self, velocity: tuple[np.ndarray, np.ndarray], control_accel: tuple[np.ndarray, np.ndarray],
                   candidate: np.ndarray, dt=None, index=None) -> tuple[np.ndarray, np.ndarray]:
        """``[Theta_lo, Theta_hi]`` over the candidate inputs of a step (module docstring, a lossy link).

        Each candidate's Theta of (12) lies within its chord's box widened by the
        chord bound (``kappa dt^2 / 8``) and the noise; the hull is taken over the
        candidates that may be applied.

        Parameters
        ----------
        velocity : tuple of ndarray, each shape (M, 3)
            Measured (v(t0), v(t1)), m/s.
        control_accel : tuple of ndarray, each shape (K, M, 3)
            ``F + G u_k`` of each candidate k at t0 and at t1, m/s^2.
        candidate : ndarray of bool, shape (K, M)
            Whether input k may be applied to vehicle m within the step.
        dt : array_like, shape (M,)
            The step of each vehicle, s.
        index : array_like of int, shape (M,)
            The rows of those vehicles (their intervals at t0 bound the disturbance in the step).

        Returns
        -------
        theta_lo, theta_hi : ndarray, shape (M, p) each
            In the unit of psi per second.

        Raises
        ------
        ValueError
            Without ``dt`` or ``index``.
        """
        if dt is None or index is None:
            raise ValueError("theta_hull needs each vehicle's step dt and its row index to bound Theta "
                             "between the samples")
        dt = np.broadcast_to(np.asarray(dt, dtype=float), candidate.shape[1:])
        v0, v1 = velocity
        a0, a1 = control_accel
        th0, th1 = self.theta(v0[None], a0), self.theta(v1[None], a1)
        disturbance = self._reach(dt, *self.state_bounds(v0, np.asarray(index)))
        drive = np.where(candidate, np.maximum(self._drive(v0[None], a0), self._drive(v1[None], a1)), 0.0)
        noise_a = []
        for v, a in ((v0, a0), (v1, a1)):
            rel, drag = self._frame_error(v, self.velocity_error(v))
            noise_a.append(rel * self._drive(v[None], a) + drag)
        err_a = np.maximum(*noise_a)  # (K, M): the true F + G u at the ends within this of the measured
        mask = candidate[:, :, None]
        acc_lo = np.where(mask, np.minimum(a0, a1) - err_a[..., None], np.inf).min(axis=0)
        acc_hi = np.where(mask, np.maximum(a0, a1) + err_a[..., None], -np.inf).max(axis=0)
        bound = self.chord_bound(dt, velocity, drive, disturbance, spread=acc_hi - acc_lo)
        kappa = (bound.velocity @ self._abs_tv.T)[None] + bound.accel[..., None] * self._ta_rows
        deviation = np.where(bound.smooth[None, :, None], kappa * (dt ** 2 / 8.0)[None, :, None], bound.rough)
        err_v = np.maximum(self.velocity_error(v0), self.velocity_error(v1))
        spread = deviation + (err_v @ self._abs_tv.T)[None] + err_a[..., None] * self._ta_rows
        lo = np.where(mask, np.minimum(th0, th1) - spread, np.inf).min(axis=0)
        hi = np.where(mask, np.maximum(th0, th1) + spread, -np.inf).max(axis=0)
        return lo, hi

    def update_hull(self, index: np.ndarray, dt: np.ndarray, theta_lo: np.ndarray, theta_hi: np.ndarray) -> None:
        """Advance the intervals of vehicles ``index`` each over its own period, with Theta in a box.

        Corrected (15)-(16) with Theta anywhere in ``[Theta_lo, Theta_hi]``:
        ``psi_hi = E psi_hi + Phi (Theta_hi + |W^-1 B| w* + |W^-1 Q| e)``, ``psi_lo = E psi_lo + Phi (Theta_lo -
        |W^-1 B| w* - |W^-1 Q| e)``, with e the stated ``model_error``.

        Parameters
        ----------
        index : array_like of int, shape (M,)
            Rows of the vehicles.
        dt : ndarray, shape (M,)
            Each vehicle's period, s.
        theta_lo, theta_hi : ndarray, shape (M, p)
            The box of Theta over the period (:meth:`theta_hull`), in the unit of psi per second.
        """
        index = np.asarray(index)
        gain = self._input_widening()
        for sel, (e, phi, *_) in self._step.groups(dt):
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

    def state_bounds(self, velocity: np.ndarray, index=None) -> tuple[np.ndarray, np.ndarray]:
        """Bounds on the exosystem state delta, from corrected (19)-(20).

        docs/scheme.md: since ``delta = W psi + Q v`` (9), the bounds use the parts of W,
        not of ``W^-1`` as printed; v is measured, so
        ``delta_hi = W+ psi_hi - W- psi_lo + Q v~ + |Q| e`` and
        ``delta_lo = W+ psi_lo - W- psi_hi + Q v~ - |Q| e``.

        Parameters
        ----------
        velocity : ndarray, shape (N, 3) or (M, 3)
            Measured velocity of the vehicles, m/s.
        index : array_like of int, shape (M,), optional
            Rows to take; every vehicle if None.

        Returns
        -------
        lower, upper : ndarray, shape (N, p) or (M, p) each
            In the unit of delta.
        """
        psi_hi, psi_lo = (self.psi_hi, self.psi_lo) if index is None else (self.psi_hi[index], self.psi_lo[index])
        known = velocity @ self.design.Q.T
        noise = self.velocity_error(velocity) @ self._abs_q.T
        hi = psi_hi @ self._w_pos.T - psi_lo @ self._w_neg.T + known + noise
        lo = psi_lo @ self._w_pos.T - psi_hi @ self._w_neg.T + known - noise
        return lo, hi

    def disturbance_bounds(self, velocity: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper disturbance bounds, corrected (19)-(20): ``d = C delta`` split with C+ and C-.

        docs/scheme.md: the bounds come from ``delta = W psi + Q v`` with the parts of W
        (:meth:`state_bounds`), not the printed parts of ``W^-1``; C is split the same
        way where it has negative entries.

        Parameters
        ----------
        velocity : ndarray, shape (N, 3)
            Measured velocity, m/s.

        Returns
        -------
        d_lo, d_hi : ndarray, shape (N, 3) each
            m/s^2.
        """
        lo, hi = self.state_bounds(velocity)
        d_hi = hi @ self._c_pos.T - lo @ self._c_neg.T
        d_lo = lo @ self._c_pos.T - hi @ self._c_neg.T
        return d_lo, d_hi

    def estimate(self, velocity: np.ndarray) -> np.ndarray:
        """Midpoint estimate ``d_hat = (d_hi + d_lo) / 2`` used by (43).

        Parameters
        ----------
        velocity : ndarray, shape (N, 3)
            Measured velocity, m/s.

        Returns
        -------
        ndarray, shape (N, 3)
            m/s^2.
        """
        lo, hi = self.disturbance_bounds(velocity)
        return 0.5 * (lo + hi)


class ExosystemBound:
    """Where the exosystem state can be, from its initial bound alone, whatever the input ``|w| <= w*``.

    ``delta(t) in expm(A t) c +- (|expm(A t)| rho + int_0^t |expm(A s) B| ds w*)`` from ``delta(0) in
    [c - rho, c + rho]`` (:func:`propagate_state_bound`), kept up to date step by step: ``expm(A t)`` is
    advanced by each step's ``expm(A dt)`` and the integral gains ``dt (|expm(A t) B| + |expm(A t)| 1
    (exp(|A| dt) - 1) max|B|)``, the bound of :func:`input_integral_bound` on a grid of the steps.  It needs
    no measurement, so it holds for every vehicle at every instant, lost or not; intersected with the IDO's
    interval it caps that interval where the IDO's own bound is loose (near v_floor).
    """

    def __init__(self, design: IDODesign, lower: np.ndarray, upper: np.ndarray):
        self.design = design
        lower, upper = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
        self._centre, self._radius = 0.5 * (lower + upper), 0.5 * (upper - lower)
        p, q = design.B.shape
        self._power = np.eye(p)
        self._integral = np.zeros((p, q))
        self._norm_a = np.abs(design.A).sum(axis=1).max()
        self._max_b = np.abs(design.B).max()
        self._step: tuple[float, np.ndarray] | None = None  # (dt, expm(A dt)) of the last step

    def advance(self, dt: float) -> None:
        """Move the bound on by dt: ``expm(A t)`` and the integral J of docs/ido.md (I9).

        Parameters
        ----------
        dt : float
            Time step, s; zero or negative leaves the bound unchanged.
        """
        if dt <= 0:
            return
        power = self._power
        slack = np.expm1(self._norm_a * dt) * self._max_b
        self._integral = self._integral + dt * (np.abs(power @ self.design.B)
                                                + np.abs(power).sum(axis=1, keepdims=True) * slack)
        if self._step is None or self._step[0] != dt:
            self._step = (dt, sla.expm(self.design.A * dt))
        self._power = power @ self._step[1]

    def state_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper bounds on the exosystem state delta of (8) now.

        Returns
        -------
        lower, upper : ndarray, shape (p,) each
            In the unit of delta.
        """
        mid = self._power @ self._centre
        spread = np.abs(self._power) @ self._radius + self._integral @ self.design.input_bound
        return mid - spread, mid + spread

    def disturbance_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper bounds on ``d = C delta`` of (8) now, with C split into C+ and C-.

        Returns
        -------
        d_lo, d_hi : ndarray, shape (3,) each
            m/s^2.
        """
        lo, hi = self.state_bounds()
        c_pos, c_neg = positive_part(self.design.C), negative_part(self.design.C)
        return c_pos @ lo - c_neg @ hi, c_pos @ hi - c_neg @ lo
