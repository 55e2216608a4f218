"""Tests of gcs.control.ido: design checks (Metzler, Hurwitz) and the interval guarantee.

The truth is simulated here, independently of the module: the exosystem (8)
``delta' = A delta + B w`` with a random bounded w held piecewise constant,
driving a vehicle ``v' = a(t) + C delta`` whose known acceleration a(t) is a
sum of sinusoids.  Both are linear, so the test discretises them exactly
(matrix exponential of the augmented system) on a 1 ms grid.
"""

import types

import numpy as np
import pytest
import scipy.linalg as sla

from gcs.control.ido import (
    IDODesignError,
    IntervalObserver,
    LateInput,
    design_ido,
    integral_expm,
    is_hurwitz,
    is_metzler,
    negative_part,
    positive_part,
)

# Simulation section of the paper.
A = np.array([[0, 1, 0], [-1, 0, 0], [0, -1, 0]], float)
B = np.array([[0], [2], [0]], float)
C = np.eye(3)
W_PRINTED = np.array([[30, 4, 0], [-20, 12, 0], [0, -12, 50]], float)
Q_PRINTED = {
    "Q1": np.array([[30, 4, 0], [-20, 12, 0], [0, -12, 50]], float),
    "Q2": np.array([[14, 3, 0], [-18, 3, 0], [0, -10, 10]], float),
    "Q3": np.array([[40, 3, 0], [-1, 9, 0], [0, -10, 20]], float),
    "Q4": np.array([[7, 3, 0], [-9, 9, 0], [0, -10, 25]], float),
}
W_STAR = 2.0
# A valid design (docs/scheme.md): A - Q C has eigenvalues {-8, -12, -15}.
Q_VALID = np.array([[10, 3, 0], [1, 10, 0], [0, 1, 15]], float)
DELTA0_LO, DELTA0_HI = -np.ones(3), np.ones(3)

H_FINE = 1e-3  # truth grid, s
OMEGA = np.array([1.3, 0.7, 2.1])  # known acceleration a_k(t) = AMP_k sin(OMEGA_k t + PHASE_k)
AMP = np.array([2.0, 3.0, 1.5])
PHASE = np.array([0.0, 0.5, 0.4])


# The known acceleration here is not the point-mass model's F + G u: its bounds are stated.
SINE_BOUNDS = dict(input_rate_bound=float(np.linalg.norm(AMP * OMEGA)),
                   input_curvature_bound=float(np.linalg.norm(AMP * OMEGA ** 2)))
HELD_BOUNDS = dict(input_rate_bound=0.0, input_curvature_bound=0.0)  # piecewise-constant commands


def observer_of(design, **kwargs):
    """An IDO for the sinusoidal known acceleration of :func:`simulate`."""
    return IntervalObserver(design, **{**SINE_BOUNDS, **kwargs})


@pytest.fixture(scope="module")
def design():
    return design_ido(A, B, C, Q_VALID, [W_STAR])


def simulate(seeds, duration=10.0, hold=0.03, zero_w=False, bang_bang=False):
    """Exact samples of (delta, v, a) every H_FINE seconds, one vehicle per seed.

    Returns delta, v, a, each of shape (steps + 1, len(seeds), 3).
    """
    # Augmented state [delta, v, sin, cos]: v' = AMP * sin + C delta; sin' = OMEGA cos; cos' = -OMEGA sin.
    m = np.zeros((12, 12))
    m[:3, :3] = A
    m[3:6, :3] = C
    for k in range(3):
        m[3 + k, 6 + k] = AMP[k]
        m[6 + k, 9 + k] = OMEGA[k]
        m[9 + k, 6 + k] = -OMEGA[k]
    big = np.zeros((13, 13))
    big[:12, :12] = m
    big[:3, 12:] = B
    e = sla.expm(big * H_FINE)
    ad, bd = e[:12, :12], e[:12, 12:]
    steps = int(round(duration / H_FINE))
    x = np.zeros((len(seeds), 12))
    w = np.zeros((len(seeds), steps))
    tt = np.arange(steps) * H_FINE
    for i, seed in enumerate(seeds):
        rng = np.random.default_rng(seed)
        x[i, :3] = rng.uniform(DELTA0_LO, DELTA0_HI)
        x[i, 3:6] = rng.uniform(-10, 10, 3)
        x[i, 6:9], x[i, 9:] = np.sin(PHASE), np.cos(PHASE)
        values = rng.uniform(-W_STAR, W_STAR, int(np.ceil(duration / hold)) + 1)
        if bang_bang:
            values = W_STAR * np.sign(values)
        if not zero_w:
            w[i] = values[np.floor(tt / hold + 1e-9).astype(int)]
    out = np.empty((steps + 1, len(seeds), 12))
    out[0] = x
    for k in range(steps):
        x = x @ ad.T + w[:, k:k + 1] @ bd.T
        out[k + 1] = x
    return out[:, :, :3], out[:, :, 3:6], AMP * out[:, :, 6:9]


def run_observer(observer, delta, v, a, every):
    """Run the observer once per ``every`` truth samples; returns d, bounds and psi bounds per sample."""
    observer.reset(v[0], DELTA0_LO, DELTA0_HI)
    lo, hi = observer.disturbance_bounds(v[0])
    out = {"d": [delta[0] @ C.T], "lo": [lo], "hi": [hi], "psi_lo": [observer.psi_lo], "psi_hi": [observer.psi_hi],
           "v": [v[0]]}
    for k0 in range(0, len(v) - every, every):
        k1 = k0 + every
        observer.update(every * H_FINE, (v[k0], v[k1]), (a[k0], a[k1]))
        lo, hi = observer.disturbance_bounds(v[k1])
        for key, val in (("d", delta[k1] @ C.T), ("lo", lo), ("hi", hi), ("psi_lo", observer.psi_lo),
                         ("psi_hi", observer.psi_hi), ("v", v[k1])):
            out[key].append(val)
    return {k: np.array(val) for k, val in out.items()}


@pytest.fixture(scope="module")
def truth():
    """20 seeds x 10 s: 15 with uniform w, 5 with bang-bang w = +-w*."""
    uniform = simulate(range(15))
    bang = simulate(range(100, 105), bang_bang=True)
    return tuple(np.concatenate([u, b], axis=1) for u, b in zip(uniform, bang))


class TestPrintedDesigns:
    @pytest.mark.parametrize("name", ["Q1", "Q2", "Q3", "Q4"])
    def test_printed_design_is_rejected(self, name):
        """Each printed (W, Q) is rejected because H = W^-1 (A - Q C) W is not Metzler."""
        q = Q_PRINTED[name]
        h = np.linalg.solve(W_PRINTED, (A - q @ C) @ W_PRINTED)
        off = h - np.diag(np.diag(h))
        assert off.min() < -0.5  # not Metzler, computed here
        assert np.all(np.linalg.eigvals(h).real < 0)  # but Hurwitz
        with pytest.raises(IDODesignError, match="not Metzler") as info:
            design_ido(A, B, C, q, [W_STAR], W=W_PRINTED)
        assert "not Hurwitz" not in str(info.value)
        eig = np.linalg.eigvals(A - q @ C)
        rightmost = eig[np.argmax(eig.real)]
        complex_rightmost = abs(rightmost.imag) > 1e-9
        assert complex_rightmost == (name in ("Q2", "Q4"))
        assert ("complex rightmost eigenvalues" in str(info.value)) == complex_rightmost

    @pytest.mark.parametrize("name", ["Q2", "Q4"])
    def test_complex_rightmost_pair_rejected_without_w(self, name):
        """For Q2 and Q4 no W can help: the design is rejected even when W is left to Lemma 2."""
        with pytest.raises(IDODesignError, match="complex rightmost eigenvalues"):
            design_ido(A, B, C, Q_PRINTED[name], [W_STAR])


class TestValidDesign:
    def test_valid_design(self, design):
        """Q = [[10,3,0],[1,10,0],[0,1,15]] gives a Metzler, Hurwitz H with eigenvalues {-8,-12,-15}."""
        h = design.H
        off = h - np.diag(np.diag(h))
        assert off.min() >= 0
        np.testing.assert_allclose(np.sort(np.linalg.eigvals(h).real), [-15.0, -12.0, -8.0], atol=1e-9)
        np.testing.assert_allclose(np.linalg.eigvals(h).imag, 0.0, atol=1e-12)
        np.testing.assert_allclose(np.linalg.inv(design.W) @ (A - Q_VALID @ C) @ design.W, h, atol=1e-9)
        np.testing.assert_allclose(design.W_inv @ design.W, np.eye(3), atol=1e-12)

    def test_input_gain_has_absolute_value(self, design):
        """(15)-(16) use |W^-1 B| w*; here W^-1 B has a negative entry, so the absolute value matters."""
        w_inv_b = np.linalg.inv(design.W) @ B
        assert w_inv_b.min() < 0
        np.testing.assert_allclose(design.input_gain, np.abs(w_inv_b).ravel() * W_STAR, atol=1e-12)

    def test_given_metzler_h(self):
        """A non-diagonal Metzler H with the spectrum of A - Q C is accepted and W^-1 (A - Q C) W = H."""
        h = np.array([[-8.0, 1.0, 0.0], [0.0, -12.0, 2.0], [0.0, 0.0, -15.0]])
        design = design_ido(A, B, C, Q_VALID, [W_STAR], H=h)
        np.testing.assert_allclose(design.H, h)
        np.testing.assert_allclose(np.linalg.inv(design.W) @ (A - Q_VALID @ C) @ design.W, h, atol=1e-8)

    def test_given_w_for_valid_design(self, design):
        """Passing back the W of a valid design gives the same H."""
        again = design_ido(A, B, C, Q_VALID, [W_STAR], W=design.W)
        np.testing.assert_allclose(again.H, design.H, atol=1e-9)


class TestDesignErrors:
    def test_wrong_spectrum_h(self):
        with pytest.raises(IDODesignError, match="same eigenvalues"):
            design_ido(A, B, C, Q_VALID, [W_STAR], H=np.diag([-1.0, -2.0, -3.0]))

    def test_not_hurwitz_h(self):
        with pytest.raises(IDODesignError, match="not Hurwitz"):
            design_ido(A, B, C, Q_VALID, [W_STAR], H=np.diag([1.0, -2.0, -3.0]))

    def test_repeated_eigenvalues(self):
        with pytest.raises(IDODesignError, match="repeated eigenvalues"):
            design_ido(A, B, C, A + 5 * np.eye(3), [W_STAR])

    def test_singular_w(self):
        with pytest.raises(IDODesignError, match="invertible"):
            design_ido(A, B, C, Q_VALID, [W_STAR], W=np.ones((3, 3)))

    @pytest.mark.parametrize("kwargs, match", [
        (dict(B=np.zeros((2, 1))), "B must have 3 rows"),
        (dict(C=np.eye(2)), r"C must have shape \(3, 3\)"),
        (dict(Q=np.eye(2)), r"Q must have shape \(3, 3\)"),
        (dict(input_bound=[1.0, 2.0]), "must have 1 entries"),
        (dict(input_bound=[-1.0]), "non-negative"),
    ])
    def test_shapes_checked(self, kwargs, match):
        args = dict(A=A, B=B, C=C, Q=Q_VALID, input_bound=[W_STAR])
        args.update(kwargs)
        with pytest.raises(IDODesignError, match=match):
            design_ido(**args)


class TestHelpers:
    def test_parts(self):
        x = np.array([[1.0, -2.0], [0.0, 3.0]])
        np.testing.assert_array_equal(positive_part(x), [[1, 0], [0, 3]])
        np.testing.assert_array_equal(negative_part(x), [[0, 2], [0, 0]])
        np.testing.assert_array_equal(positive_part(x) - negative_part(x), x)

    def test_metzler_hurwitz(self):
        assert is_metzler(np.array([[-1.0, 2.0], [0.0, -3.0]]))
        assert not is_metzler(np.array([[-1.0, -0.1], [0.0, -3.0]]))
        assert is_hurwitz(np.array([[-1.0, 2.0], [0.0, -3.0]]))
        assert not is_hurwitz(np.array([[0.0, 1.0], [-1.0, 0.0]]))

    def test_integral_expm(self, design):
        """E = expm(H dt), Phi = int_0^dt expm(H r) dr and Psi = int_0^dt expm(H r)(dt - r) dr, by Gauss-Legendre."""
        h = design.H + np.array([[0, 1.0, 0], [0, 0, 0.5], [0, 0, 0]])
        e, phi, psi = integral_expm(h, 0.02)
        np.testing.assert_allclose(e, sla.expm(0.02 * h), atol=1e-14)
        nodes, weights = np.polynomial.legendre.leggauss(12)
        r = 0.01 * (nodes + 1.0)
        ref = sum(0.01 * wk * sla.expm(h * rk) for rk, wk in zip(r, weights))
        ref_psi = sum(0.01 * wk * sla.expm(h * rk) * (0.02 - rk) for rk, wk in zip(r, weights))
        np.testing.assert_allclose(phi, ref, atol=1e-12)
        np.testing.assert_allclose(psi, ref_psi, atol=1e-14)
        assert np.all(e >= 0) and np.all(phi >= 0) and np.all(psi >= 0)


class TestInterval:
    def test_reset_is_the_tight_box_of_delta0(self, design):
        """reset maps the delta(0) box into the smallest psi(0) box: the max/min of W^-1 (delta - Q v) over corners."""
        rng = np.random.default_rng(11)
        v0 = rng.normal(scale=10.0, size=(4, 3))
        lo, hi = np.array([-1.0, -0.5, 0.2]), np.array([2.0, 0.5, 0.3])
        observer = IntervalObserver(design, velocity_rounding=0.0)
        observer.reset(v0, lo, hi)
        corners = np.array([[c0, c1, c2] for c0 in (lo[0], hi[0]) for c1 in (lo[1], hi[1]) for c2 in (lo[2], hi[2])])
        w_inv = np.linalg.inv(design.W)
        psi = np.einsum("ij,ckj->cki", w_inv, corners[:, None, :] - (v0 @ Q_VALID.T)[None])
        np.testing.assert_allclose(observer.psi_hi, psi.max(axis=0), atol=1e-12)
        np.testing.assert_allclose(observer.psi_lo, psi.min(axis=0), atol=1e-12)

    @pytest.mark.parametrize("every, label", [(1, "1 kHz"), (20, "50 Hz")])
    def test_coverage_from_t0(self, design, truth, every, label):
        """lower <= d <= upper on every sample from t = 0, every axis, 20 seeds x 10 s."""
        delta, v, a = truth
        out = run_observer(observer_of(design), delta, v, a, every)
        assert out["d"].shape[0] == 10_000 // every + 1
        assert np.all(out["lo"] <= out["d"] + 1e-9), label
        assert np.all(out["d"] <= out["hi"] + 1e-9), label
        assert np.all(np.isfinite(out["lo"])) and np.all(np.isfinite(out["hi"]))

    @pytest.mark.parametrize("every", [1, 20])
    def test_printed_bounds_19_20_fail(self, design, truth, every):
        """The printed (19)-(20), with the parts of W^-1 instead of W, miss d on most samples."""
        delta, v, a = truth
        out = run_observer(observer_of(design), delta, v, a, every)
        m = np.linalg.inv(design.W)
        m_pos, m_neg = np.maximum(m, 0), np.maximum(-m, 0)
        known = np.einsum("ij,tnj->tni", C @ Q_VALID, out["v"])
        d_hi = np.einsum("ij,tnj->tni", C @ m_pos, out["psi_hi"]) - np.einsum("ij,tnj->tni", C @ m_neg,
                                                                               out["psi_lo"]) + known
        d_lo = np.einsum("ij,tnj->tni", C @ m_pos, out["psi_lo"]) - np.einsum("ij,tnj->tni", C @ m_neg,
                                                                               out["psi_hi"]) + known
        missed = ((out["d"] < d_lo - 1e-9) | (out["d"] > d_hi + 1e-9)).any(axis=2)
        assert missed.mean() > 0.9
        # ... while the library's bound never misses on the same run.
        assert np.all((out["lo"] <= out["d"] + 1e-9) & (out["d"] <= out["hi"] + 1e-9))

    def test_printed_15_16_without_absolute_value_fail(self, design, truth):
        """Dropping the absolute value of (15)-(16), i.e. using W^-1 B w*, loses the guarantee."""
        printed = types.SimpleNamespace(A=design.A, B=design.B, C=design.C, Q=design.Q, W=design.W, H=design.H,
                                        W_inv=design.W_inv, input_bound=design.input_bound, input_gain=(design.W_inv @ design.B).ravel() * W_STAR)
        delta, v, a = truth
        out = run_observer(observer_of(printed), delta, v, a, 1)
        missed = ((out["d"] < out["lo"] - 1e-9) | (out["d"] > out["hi"] + 1e-9)).any(axis=2)
        assert missed.mean() > 0.05

    @pytest.mark.parametrize("every, tol", [(1, 1e-3), (20, 5e-3)])
    def test_midpoint_converges_without_input(self, design, every, tol):
        """With w = 0 the midpoint (d_hi + d_lo)/2 converges to d within a few seconds.

        At 50 Hz the first-order hold of Theta keeps it within 5e-3 (the mean of Theta's end
        values left 0.02).
        """
        delta, v, a = simulate(range(200, 205), duration=6.0, zero_w=True)
        out = run_observer(observer_of(design), delta, v, a, every)
        est = 0.5 * (out["lo"] + out["hi"])
        err = np.abs(est - out["d"])
        t = np.arange(len(err)) * every * H_FINE
        assert err[0].max() > 0.1  # it starts wrong ...
        assert err[t >= 3.0].max() < tol  # ... and converges


def _late_flight(seed, period=0.02, delay=0.012, steps=300):
    """A vehicle whose commanded acceleration jumps every period and reaches it ``delay`` after each sample.

    Exact on the 1 ms grid: within each millisecond both the input and w are constant.
    Returns velocity and truth d at the samples, and the commanded accelerations.
    """
    rng = np.random.default_rng(seed)
    per, late = round(period / H_FINE), round(delay / H_FINE)
    commands = rng.uniform(-40, 40, (steps, 3))  # large jumps, as the paper's start from rest asks
    w = rng.uniform(-W_STAR, W_STAR, steps * per)
    big = np.zeros((7, 7))  # [delta, v | w] with the input added separately
    big[:3, :3], big[3:6, :3], big[:3, 6:] = A, C, B
    e = sla.expm(big * H_FINE)
    ad, bd = e[:6, :6], e[:6, 6:]
    x = np.concatenate([rng.uniform(DELTA0_LO, DELTA0_HI), rng.uniform(-5, 5, 3)])
    v, d = [x[3:].copy()], [x[:3] @ C.T]
    held = np.zeros(3)
    for k in range(steps):
        for j in range(per):
            if j == late:
                held = commands[k]
            x = x @ ad.T + w[k * per + j] * bd[:, 0]
            x[3:] += held * H_FINE
        v.append(x[3:].copy())
        d.append(x[:3] @ C.T)
    return np.array(v), np.array(d), commands


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_late_input_keeps_the_interval_when_the_delay_is_known(design, seed):
    """Over a real link the set-point reaches the vehicle only some ms after its sample.  Told the delay's
    bounds, the IDO still encloses d on every sample; assuming the input held from the sample, it does not."""
    period = 0.02
    v, d, commands = _late_flight(seed, period)
    covered = {}
    for told in (True, False):
        obs = IntervalObserver(design, **HELD_BOUNDS)
        obs.reset(v[0][None], DELTA0_LO, DELTA0_HI)
        inside, previous = [], np.zeros(3)
        for k in range(len(commands)):
            a = commands[k][None]
            late = [LateInput(0.011, 0.013, (previous - commands[k])[None])] if told else []
            obs.update(period, (v[k][None], v[k + 1][None]), (a, a), late)
            lo, hi = obs.disturbance_bounds(v[k + 1][None])
            inside.append(np.all((lo <= d[k + 1] + 1e-9) & (d[k + 1] <= hi + 1e-9)))
            previous = commands[k]
        covered[told] = np.mean(inside)
    assert covered[True] == 1.0
    assert covered[False] < 0.9


def test_a_late_input_with_no_delay_changes_nothing(design):
    rng = np.random.default_rng(5)
    v0, v1, a0, a1 = (rng.normal(size=(2, 3)) for _ in range(4))
    plain, zero = IntervalObserver(design, **HELD_BOUNDS), IntervalObserver(design, **HELD_BOUNDS)
    for obs in (plain, zero):
        obs.reset(v0, DELTA0_LO, DELTA0_HI)
    plain.update(0.02, (v0, v1), (a0, a1))
    zero.update(0.02, (v0, v1), (a0, a1), [LateInput(0.0, 0.0, rng.normal(size=(2, 3)))])
    np.testing.assert_allclose(zero.psi_hi, plain.psi_hi, atol=1e-12)
    np.testing.assert_allclose(zero.psi_lo, plain.psi_lo, atol=1e-12)


def test_a_late_input_window_off_the_grid_is_widened_outward_and_computed_once(design, monkeypatch):
    """The window [lo, hi] becomes [floor, ceil] on the 0.1 ms grid: the interval contains the exact one, is
    barely wider, and the matrices of a window seen before cost no matrix exponential."""
    from gcs.control import ido

    rng = np.random.default_rng(9)
    v0, v1, a0, a1 = (rng.normal(size=(2, 3)) for _ in range(4))
    jump = rng.normal(size=(2, 3)) * 30

    def width(grid, lo=0.01234, hi=0.01456):
        monkeypatch.setattr(ido, "LATE_GRID_S", grid)
        obs = IntervalObserver(design, **HELD_BOUNDS)
        obs.reset(v0, DELTA0_LO, DELTA0_HI)
        obs.update(0.02, (v0, v1), (a0, a1), [LateInput(lo, hi, jump)])
        return obs.psi_lo.copy(), obs.psi_hi.copy(), obs

    exact_lo, exact_hi, _ = width(1e-9)
    lo, hi, obs = width(1e-4)
    assert np.all(lo <= exact_lo + 1e-12) and np.all(hi >= exact_hi - 1e-12)
    assert np.max((hi - lo) - (exact_hi - exact_lo)) < 0.02 * np.max(exact_hi - exact_lo)
    calls = []
    monkeypatch.setattr(ido, "integral_expm", lambda *a: calls.append(a) or (_ for _ in ()).throw(AssertionError))
    obs.update(0.02, (v0, v1), (a0, a1), [LateInput(0.01231, 0.01452, jump)])  # the same grid points
    assert calls == []


def test_step_matrices_are_computed_once_per_nanosecond_and_the_cache_stays_bounded():
    """A real link's periods differ by microseconds: the observers' matrices of a step length are kept, but no
    more than the cache's size of lengths (it empties when full), and a length within the same nanosecond
    reuses the first one's matrices."""
    from gcs.control.steps import StepCache

    calls = []
    cache = StepCache(lambda dt: calls.append(dt) or (dt,), size=100)
    assert cache(0.02) == (0.02,) and cache(0.02 + 1e-13) == (0.02,) and calls == [0.02]
    for us in range(20_000, 25_000):
        cache(us * 1e-6)
    assert len(calls) == 5_000 and len(cache._by_ns) <= 100
    groups = [(sel.tolist(), matrices) for sel, matrices in cache.groups([0.03, 0.02, 0.03 + 1e-13])]
    assert groups == [([False, True, False], (0.02,)), ([True, False, True], (0.03,))]  # per length, first dt's


def test_per_vehicle_steps_of_many_lengths_match_one_step_each(design):
    """update_hull over vehicles with their own periods gives what a fresh observer gives for each alone."""
    rng = np.random.default_rng(4)
    n = 6
    v0 = rng.normal(size=(n, 3))
    lo_theta, hi_theta = rng.normal(size=(n, 3)) - 1.0, rng.normal(size=(n, 3)) + 1.0
    dt = 0.02 + rng.integers(-3000, 3000, n) * 1e-6
    obs = IntervalObserver(design)
    obs.reset(v0, DELTA0_LO, DELTA0_HI)
    obs.update_hull(np.arange(n), dt, lo_theta, hi_theta)
    for i in range(n):
        alone = IntervalObserver(design)
        alone.reset(v0[i:i + 1], DELTA0_LO, DELTA0_HI)
        alone.update_hull(np.array([0]), dt[i:i + 1], lo_theta[i:i + 1], hi_theta[i:i + 1])
        np.testing.assert_allclose(obs.psi_lo[i], alone.psi_lo[0], rtol=1e-13, atol=1e-15)
        np.testing.assert_allclose(obs.psi_hi[i], alone.psi_hi[0], rtol=1e-13, atol=1e-15)
