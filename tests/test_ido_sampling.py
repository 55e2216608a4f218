"""The IDO's interval under real sampling and telemetry noise, flown in closed loop.

Each flight runs the lockstep runner and the embedded emulator; the truth is
the plant's own disturbance, which the emulator sends as DEBUG_VECT DIST.
``cruise.yaml`` is a real fixed-wing at 18 m/s with drag and limits, flown
here by the ideal profile (its point mass, without the attitude lag and the
model error stated for it, so that the terms pinned are the sampling's); the
disturbance input is held at ``+w*`` or ``-w*`` (``kind: constant``), and the
telemetry carries uniform velocity noise at the bound the observer is told,
or none.

On cruise's design a held ``+w*`` or ``-w*`` is the worst input for every edge
of the interval (no switching w comes nearer in continuous time).  Without
noise at 50 Hz it drives each of the observer's internal coordinates to
within a few per cent of its edge, and d_y to within 1.6 % of its edge; d_x
and d_z stay about 40 % of the width from theirs, the margin the design
leaves whatever w does (the interval in d adds the internal coordinates'
widths, the truth's shares partly cancel).  With 0.05 m/s of noise the noise
terms make the interval some 19 times as wide and the truth stays 30-42 % of
the width from every edge.

The negative controls fly the same missions with one widening term removed
through a monkeypatch of the observer, to show that each term is needed.
The stated model error is pinned on cruise's own px4 profile, with a plant
made to depart from the point-mass model by less than the stated bound.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from gcs.control import ido
from gcs.flight import assemble
from gcs.flight.flights import fly_all
from mission import load_mission
from tests.conftest import MISSIONS, mission_variant

NOISE_MPS = 0.05
"""Velocity noise per axis: what a real autopilot's velocity estimate is good to."""


def fly(tmp_path, rate_hz, w, *, noise=NOISE_MPS, told=None, duration=4.0, name="cruise.yaml", seed=0):
    """Fly ``name`` at ``rate_hz`` with w held at ``w`` (None: the mission's), telemetry noise ``noise`` and
    the observer told the bound ``told`` (default: the noise); returns the cbf_ido record."""
    mission = flight_mission(tmp_path, rate_hz, w, noise=noise, told=told, duration=duration, name=name, seed=seed)
    return fly_all(mission, [assemble.Configuration("cbf", "ido")])["cbf_ido"]


def flight_mission(tmp_path, rate_hz, w, *, noise=NOISE_MPS, told=None, duration=4.0, name="cruise.yaml", seed=0,
                   substep=None):
    """The mission :func:`fly` flies (``substep``: the plant's integration step, default the mission's or the
    control period if shorter)."""
    import yaml

    from tests.conftest import MISSIONS, as_ideal

    data = as_ideal(yaml.safe_load((MISSIONS / name).read_text()))
    observer = data["observer"]
    observer["ido"] = {**observer["ido"], "velocity_noise_mps": [noise if told is None else told] * 3}
    changes = dict(run={"duration_s": duration, "control_rate_hz": rate_hz, "seed": seed,
                        "plant_substep_s": substep or min(data["run"]["plant_substep_s"], 1.0 / rate_hz),
                        "telemetry_noise": {"velocity_mps": [noise] * 3}}, observer=observer)
    if w is not None:
        changes["disturbance"] = {"input": {"kind": "constant", "value": [w]}}
    return load_mission(mission_variant(tmp_path, name, ideal=True, **changes))


def outside(rec) -> int:
    inside = (rec.ido_lower <= rec.disturbance) & (rec.disturbance <= rec.ido_upper)
    return int(np.count_nonzero(~inside))


COVERAGE_S = 6.0
"""Length of the coverage flights and of their negative controls, s."""


@pytest.mark.parametrize("noise", [NOISE_MPS, 0.0])
@pytest.mark.parametrize("rate_hz", [5, 10, 50])
@pytest.mark.parametrize("w", [2.0, -2.0])
def test_interval_holds_at_every_control_rate_with_w_at_its_bound_and_noisy_telemetry(tmp_path, rate_hz, w, noise):
    """Coverage is 100 % at 5, 10 and 50 Hz, w = +-w*, with 0.05 m/s of velocity noise on every sample and
    without noise (where the chord bound is the only widening besides ``Phi |W^-1 B| w*``: the flights
    of the chord bound's negative control).

    The first-order widening ``Phi |Theta(t1) - Theta(t0)|`` missed d on 175 samples at 50 Hz and 32 at
    10 Hz with w = -w* on this mission, without noise."""
    rec = fly(tmp_path, rate_hz, w, noise=noise, duration=COVERAGE_S)
    assert rec.complete
    assert len(rec.time) >= 6 * rate_hz
    assert outside(rec) == 0, f"{outside(rec)} samples outside"


# -- how near the truth comes to the bound -------------------------------------------------------------------
SETTLED_S = 1.0
"""Eight time constants of the observer's slowest pole (H = diag(-15, -12, -8) on cruise): the interval has
forgotten its start, and a w held since then has driven the truth to its edge."""
TIGHT_S = 3.0
"""Length of the flights that drive the truth to the bound, s."""


@dataclass
class Inside:
    """A flight seen in the observer's own coordinates: at every control sample, the internal interval
    ``[psi_lo, psi_hi]`` and the true ``psi = W^-1 (delta - Q v)`` from the emulator's exosystem state and
    velocity (the plant's, not the telemetry's), each (K, N, p)."""

    record: object
    time: np.ndarray
    psi_lo: np.ndarray
    psi: np.ndarray
    psi_hi: np.ndarray

    def margin(self, after_s: float = SETTLED_S) -> np.ndarray:
        """(K', N, p) the truth's distance to the nearer edge of its interval, as a fraction of the width, at
        the samples after ``after_s`` (negative: outside)."""
        k = self.time > after_s
        lo, psi, hi = self.psi_lo[k], self.psi[k], self.psi_hi[k]
        return np.minimum(hi - psi, psi - lo) / (hi - lo)

    def outside(self) -> int:
        return int(np.count_nonzero((self.psi < self.psi_lo) | (self.psi > self.psi_hi)))


def fly_inside(mission) -> Inside:
    """Fly ``mission`` (cbf_ido, lockstep over MAVLink, as :func:`fly`) and read the observer's internal interval
    after each control step and the emulator's exosystem state after each plant step (a test's view of both:
    neither is changed)."""
    from gcs.flight.embedded import lockstep_pair
    from gcs.flight.runner import fly as run

    transport, emulator = lockstep_pair(mission)
    fleet, step = emulator.fleet, transport._step_plant
    plant = {round(fleet.time * 1e6): (fleet.delta.copy(), fleet.velocity.copy())}

    def watched(dt):
        step(dt)
        plant[round(fleet.time * 1e6)] = (fleet.delta.copy(), fleet.velocity.copy())
    transport._step_plant = watched
    seen = []

    def attach(controller):
        inner = controller.step

        def recorded(t, *args, **kwargs):
            out = inner(t, *args, **kwargs)
            seen.append((t, controller.ido.psi_lo.copy(), controller.ido.psi_hi.copy()))
            return out
        controller.step = recorded
    try:
        record = run(mission, assemble.Configuration("cbf", "ido"), transport, on_start=attach)
    finally:
        transport.close()
    design = assemble.ido_design(mission)
    time = np.array([t for t, _, _ in seen])
    delta, velocity = (np.array(x) for x in zip(*(plant[round(t * 1e6)] for t in time)))
    psi = (delta - velocity @ design.Q.T) @ design.W_inv.T
    return Inside(record, time, np.array([lo for _, lo, _ in seen]), psi, np.array([hi for _, _, hi in seen]))


_HELD: dict[float, Inside] = {}


def held_at_bound(factory, w) -> Inside:
    """``cruise.yaml`` at 50 Hz without noise, w held at ``w`` from the start, seen from inside (flown once)."""
    if w not in _HELD:
        _HELD[w] = fly_inside(flight_mission(factory.mktemp("held"), 50, w, noise=0.0, duration=TIGHT_S))
    return _HELD[w]


def sign_changes(design, horizon_s: float = 2.0, steps: int = 4000) -> tuple[list, list]:
    """Where the worst input switches: for each internal coordinate i (and each column j of B) the lags s in
    (0, horizon] at which ``(expm(H s) W^-1 B)_ij`` changes sign, and for each output axis k those of
    ``(C expm((A - Q C) s) B)_kj = (C W expm(H s) W^-1 B)_kj``.

    ``psi_i(t) - psi_i`` from the start is ``int_0^t expm(H (t - r)) W^-1 B w(r) dr``, so the w with
    ``|w| <= w*`` that drives psi_i to its upper edge at t is ``w(r) = w* sign((expm(H (t - r)) W^-1 B)_i)``:
    bang-bang, switching at the lags t - r where that sign changes, and held at a bound where it has none.
    The same holds for d_k with C W in front."""
    import scipy.linalg as sla

    s = np.linspace(0.0, horizon_s, steps + 1)[1:]
    step = sla.expm(design.H * (s[1] - s[0]))
    power, inner, outer = sla.expm(design.H * s[0]), [], []
    for _ in s:
        x = power @ design.W_inv @ design.B
        inner.append(x)
        outer.append(design.C @ design.W @ x)
        power = power @ step

    def changes(values):
        values = np.array(values)  # (S, rows, q)
        sign = np.sign(np.where(np.abs(values) <= 1e-9 * np.abs(values).max(axis=0), 0.0, values))
        for k in range(1, len(sign)):  # a value that has decayed to nothing keeps the sign it had
            sign[k] = np.where(sign[k] == 0, sign[k - 1], sign[k])
        flips = sign[1:] * sign[:-1] < 0
        return [[s[1:][flips[:, i, j]].tolist() for j in range(values.shape[2])] for i in range(values.shape[1])]
    return changes(inner), changes(outer)


def inherent_output_margin(design) -> np.ndarray:
    """(3,) the nearest the truth d_k can come to the edge of its continuous-time interval, as a fraction of the
    width, under the worst w when that w is held at a bound (no sign change in :func:`sign_changes`).

    The interval's half-width is ``|C| |W| (-H)^-1 |W^-1 B| w*`` (each internal coordinate's own worst
    case, added with the absolute values of C W); the worst held w moves d_k by ``|C W (-H)^-1 W^-1 B| w*``
    from the centre, in which the coordinates' shares cancel where ``(C W)_kj (W^-1 B)_j`` differ in sign."""
    reach = np.linalg.solve(-design.H, design.W_inv @ design.B) @ design.input_bound
    half = np.abs(design.C) @ np.abs(design.W) @ np.linalg.solve(-design.H, design.input_gain)
    return (half - np.abs(design.C @ design.W @ reach)) / (2.0 * half)


def test_the_worst_input_for_every_edge_is_w_held_at_a_bound():
    """On cruise's design no sign changes: ``expm(H s) W^-1 B`` (H diagonal) has the sign of ``W^-1 B`` =
    (0.24, 0.33, -0.07) at every lag, and ``C expm((A - Q C) s) B`` one sign per axis, so the input that
    drives each internal coordinate and each d_k to an edge is w held at +w* or -w*, never a switching one:
    +w* drives psi_0 and psi_1 to their upper edges and psi_2 to its lower one at once.  What that leaves of
    the output interval: d_y reaches its edge (margin 0), d_x and d_z stay 40.0 % and 41.0 % of the width
    away whatever w does."""
    design = assemble.ido_design(load_mission(MISSIONS / "cruise.yaml"))
    inner, outer = sign_changes(design)
    assert inner == [[[]]] * 3 and outer == [[[]]] * 3, (inner, outer)
    np.testing.assert_allclose(inherent_output_margin(design), [0.400, 0.0, 0.410], atol=0.001)
    # where the sign does change the switch is found: H = [[-1, 0], [5, -3]], W = I, B = (1, -1) gives
    # (expm(H s) B)_1 = 2.5 e^-s - 3.5 e^-3s, zero at s = ln(1.4) / 2
    coupled = ido.IDODesign(np.array([[-1.0, 0.0], [5.0, -3.0]]), np.array([[1.0], [-1.0]]), np.eye(3, 2),
                            np.zeros((2, 3)), np.eye(2), np.array([[-1.0, 0.0], [5.0, -3.0]]), np.array([1.0]))
    inner, _ = sign_changes(coupled)
    assert inner[0] == [[]] and len(inner[1][0]) == 1
    assert inner[1][0][0] == pytest.approx(np.log(1.4) / 2, abs=1e-3)


@pytest.mark.parametrize("w", [2.0, -2.0])
def test_w_held_at_its_bound_drives_every_internal_coordinate_to_its_edge(tmp_path_factory, w):
    """With w held at +w* (or -w*), after eight time constants every internal coordinate psi_i stays within a
    few per cent of the edge the sign of ``(W^-1 B)_i w`` drives it to (50 Hz, no noise: the width is
    ``2 (-H)^-1 |W^-1 B| w*`` and the chord bound's few per cent).  Measured: median 5.4, 2.3, 1.2 % of the
    width for +w* (6.0, 2.6, 1.4 % for -w*), at most 9.4 %, nearest 1.05 %; 0 samples outside.  At 10 Hz the chord bound
    widens the interval to about twice that width and the truth stays 20-45 % from its edges; with 0.05 m/s of
    velocity noise the noise terms make it some 19 times as wide."""
    inside = held_at_bound(tmp_path_factory, w)
    assert inside.outside() == 0
    margin = inside.margin()
    assert np.all(np.median(margin, axis=(0, 1)) <= 0.07), np.median(margin, axis=(0, 1))
    assert margin.max() <= 0.12, margin.max(axis=(0, 1))


@pytest.mark.parametrize("w", [2.0, -2.0])
def test_the_output_interval_keeps_only_the_margin_the_design_leaves(tmp_path_factory, w):
    """The same flights in d: d_y comes within 1.5 % (+w*) and 1.6 % (-w*) of its edge (the inherent margin is
    0); d_x and d_z stay 40.2-40.3 % and 41.3 % of the width away, the inherent 40.0 % and 41.0 %
    (:func:`inherent_output_margin`) and the chord bound's share.  No w can bring them nearer: the interval in d adds each internal
    coordinate's width through |C| |W|, while the truth's shares through C W cancel (x: (C W)_0j (W^-1 B)_j =
    (0, 0.25, -0.25), decaying at -12 and -8/s)."""
    inside = held_at_bound(tmp_path_factory, w)
    rec = inside.record
    k = rec.time > SETTLED_S
    width = (rec.ido_upper - rec.ido_lower)[k]
    margin = np.minimum(rec.ido_upper - rec.disturbance, rec.disturbance - rec.ido_lower)[k] / width
    closest = margin.min(axis=(0, 1))
    inherent = inherent_output_margin(assemble.ido_design(rec.mission))
    assert np.all(closest >= inherent - 1e-3), (closest, inherent)
    assert np.all(closest <= inherent + 0.03), (closest, inherent)


def _no_chord_bound(self, dt, bound):
    return np.zeros((len(bound.smooth), self.design.H.shape[0]))


@pytest.mark.parametrize("removed", ["input widening", "chord bound", "a tenth of w*"])
def test_without_each_widening_the_truth_held_at_the_bound_leaves_the_internal_interval(tmp_path, monkeypatch,
                                                                                         removed):
    """Protection pinned: the widening of each period, in the observer's own coordinates.  The flight of w held
    at +w* with ``Phi |W^-1 B| w*`` removed (1642 of 1812 coordinate-samples outside), with the chord bound
    ``Gamma kappa`` removed (391), or with ``Phi |W^-1 B| w*`` ten per cent short (1023): the truth that w
    drives to the edge leaves it.  The output interval misses d in each (1532, 141 and 468 of 1812)."""
    if removed == "chord bound":
        monkeypatch.setattr(ido.IntervalObserver, "chord_deviation", _no_chord_bound)
    else:
        share = 0.0 if removed == "input widening" else 0.9
        monkeypatch.setattr(ido.IntervalObserver, "_input_widening",
                            lambda self: share * self._input_gain + self._abs_ta @ self.model_error)
    inside = fly_inside(flight_mission(tmp_path, 50, 2.0, noise=0.0, duration=TIGHT_S))
    assert inside.outside() > 0


HALF_PERIOD_S = 0.6
"""w's square wave holds each sign this long: five time constants of the slowest pole, so the truth is at the
edge each sign drives it to when w switches."""
OFFSETS = np.arange(10) / 10
"""Where in its control period each switch of w falls, as a fraction of the period: the grid of the plant's
substeps (a tenth of the period), which integrate each switch exactly."""
_SWEEPS: dict[int, dict[float, Inside]] = {}


def square_wave(offset: float, period: float):
    """A ``ConstantInput.__call__`` that flips the sign of its value every HALF_PERIOD_S, the flips at
    ``offset`` of a control period of length ``period``."""
    def square(self, t):
        phase = np.floor((t + 1e-9 - offset * period) / HALF_PERIOD_S)
        return self.value * (1.0 if phase % 2 == 0 else -1.0)
    return square


def bang_bang(factory, rate_hz) -> dict[float, Inside]:
    """``cruise.yaml`` without noise, w = +-w* switching every HALF_PERIOD_S, each switch at each of OFFSETS of
    its control period (the plant's constant input replaced by the square wave, a fixture of the plant, not
    of the observer), seen from inside; flown once per rate."""
    from plant_sim import dynamics

    if rate_hz not in _SWEEPS:
        period, flights = 1.0 / rate_hz, {}
        for offset in OFFSETS:
            with pytest.MonkeyPatch.context() as patch:
                patch.setattr(dynamics.ConstantInput, "__call__", square_wave(offset, period))
                mission = flight_mission(factory.mktemp("bang"), rate_hz, 2.0, noise=0.0, duration=TIGHT_S,
                                         substep=period / 10)
                flights[float(offset)] = fly_inside(mission)
        _SWEEPS[rate_hz] = flights
    return _SWEEPS[rate_hz]


def worst_offset(flights: dict[float, Inside]) -> float:
    """The offset whose flight brings the truth nearest to an edge of its internal interval."""
    return min(flights, key=lambda offset: flights[offset].margin().min())


@pytest.mark.parametrize("rate_hz", [10, 50])
def test_bang_bang_w_switching_within_a_period(tmp_path_factory, rate_hz):
    """w = +-w* switching sign every 0.6 s, each switch at one of ten instants of its control period: d' jumps
    between the samples, and the interval holds whatever the instant (internal and output, 0 outside).

    Between switches the truth settles at the edge each sign drives it to.  In the continuous-time interval
    no switching w comes nearer an edge than w held (:func:`sign_changes`); in these flights the switches
    change how the vehicles manoeuvre, and with it the chord bound's share: the nearest approach over the
    50 Hz sweep is 0.73 % of the internal width (offset 0.1; w held: 1.05 %), and the ten offsets differ by
    0.025 % of it (10 Hz: 9.2 %, offset 0.1)."""
    flights = bang_bang(tmp_path_factory, rate_hz)
    for offset, inside in flights.items():
        assert inside.outside() == 0, offset
        assert outside(inside.record) == 0, offset
    if rate_hz == 50:
        assert flights[worst_offset(flights)].margin().min() <= 0.02


def test_without_the_chord_bound_bang_bang_w_leaves_the_internal_interval(tmp_path_factory, monkeypatch):
    """Protection pinned: the chord bound ``Gamma kappa`` under a switching w.  The worst flight of the 50 Hz
    sweep (offset 0.1) without it: the truth leaves its internal interval (measured on 262 of 1812
    coordinate-samples; 237-262 whichever offset).  The output interval still holds d in these flights:
    this control is seen only from inside."""
    offset = worst_offset(bang_bang(tmp_path_factory, 50))  # flown with the chord bound, before the patch
    from plant_sim import dynamics

    period = 1.0 / 50
    monkeypatch.setattr(dynamics.ConstantInput, "__call__", square_wave(offset, period))
    monkeypatch.setattr(ido.IntervalObserver, "chord_deviation", _no_chord_bound)
    mission = flight_mission(tmp_path_factory.mktemp("bang"), 50, 2.0, noise=0.0, duration=TIGHT_S,
                             substep=period / 10)
    assert fly_inside(mission).outside() > 0


# -- each widening term is needed -------------------------------------------------------------------------
def test_without_the_chord_bound_the_interval_misses(tmp_path, monkeypatch):
    """Protection pinned: the second-order chord bound ``Gamma kappa`` (:meth:`IntervalObserver.chord_deviation`).

    Without it the observer assumes Theta follows its chord within each period, and at 10 Hz with w = -w*
    and no noise (the coverage test's ``[-2.0-10-0.0]``, where the interval holds) the true disturbance
    leaves the interval."""
    monkeypatch.setattr(ido.IntervalObserver, "chord_deviation",
                        lambda self, dt, bound: np.zeros((len(bound.smooth), self.design.H.shape[0])))
    rec = fly(tmp_path, 10, -2.0, noise=0.0, duration=COVERAGE_S)
    assert outside(rec) > 0


def test_without_the_noise_widening_the_interval_misses(tmp_path, monkeypatch):
    """Protection pinned: the velocity-noise widening on Theta (:meth:`IntervalObserver.noise_widening`).

    Told the noise bound but without widening Theta's ends by ``|theta_v| e`` (and the wind axes' error),
    the interval misses d under 0.05 m/s of telemetry noise."""
    real = ido.IntervalObserver.noise_widening
    monkeypatch.setattr(ido.IntervalObserver, "noise_widening", lambda self, *a: 0.0 * real(self, *a))
    misses = sum(outside(fly(tmp_path, 50, -2.0, seed=s)) for s in (0, 1))
    assert misses > 0


def test_without_the_noise_bound_the_interval_misses(tmp_path):
    """Protection pinned: the mission's ``observer.ido.velocity_noise_mps``, through every term that uses it
    (``|Q| e`` on delta, ``|W^-1 Q| e`` at the reset, Theta's ends).  Left at 0 under 0.05 m/s of noise,
    the interval misses d; told the bound, the same flights hold (the coverage test above)."""
    misses = sum(outside(fly(tmp_path, 50, w, told=0.0)) for w in (2.0, -2.0))
    assert misses > 0


# -- the stated model error ------------------------------------------------------------------------------
MODEL_ERROR_MPS2 = 0.3
"""The model error the observer is told, per axis, in the flights below."""
UNMODELLED_MPS2 = (0.25, -0.25, 0.25)
"""What the plant adds to its own acceleration there, ENU m/s^2: inside the stated bound, not in d."""


def fly_departing(tmp_path, monkeypatch, rate_hz):
    """``cruise.yaml`` on its px4 profile (the attitude lag and the aircraft model), w held at +w*, and a
    plant that departs from the point-mass model by UNMODELLED_MPS2 (a test fixture of the plant's forces;
    the emulator's DIST, the truth, is still C delta alone), the observer told MODEL_ERROR_MPS2."""
    import yaml

    from plant_sim import aircraft
    from tests.conftest import MISSIONS

    forces = aircraft.Px4Fleet._forces
    monkeypatch.setattr(aircraft.Px4Fleet, "_forces", lambda self, *a: forces(self, *a) + UNMODELLED_MPS2)
    observer = yaml.safe_load((MISSIONS / "cruise.yaml").read_text())["observer"]
    observer["ido"]["model_error_mps2"] = [MODEL_ERROR_MPS2] * 3
    mission = load_mission(mission_variant(tmp_path, "cruise.yaml", observer=observer,
                                           run={"duration_s": 6.0, "control_rate_hz": rate_hz},
                                           disturbance={"input": {"kind": "constant", "value": [2.0]}}))
    assert mission.vehicle_defaults.setpoint_profile == "px4"
    return fly_all(mission, [assemble.Configuration("cbf", "ido")])["cbf_ido"]


@pytest.mark.parametrize("rate_hz", [10, 50])
def test_the_stated_model_error_keeps_the_interval_on_a_plant_off_the_model(tmp_path, monkeypatch, rate_hz):
    """The plant accelerates 0.25 m/s^2 per axis away from F + G u + d; told a model error of 0.3, the
    interval holds d on every sample (measured median width 1.9 m/s^2 at 10 Hz, 1.4 at 50 Hz)."""
    rec = fly_departing(tmp_path, monkeypatch, rate_hz)
    assert outside(rec) == 0, f"{outside(rec)} samples outside"


def test_without_the_model_error_widening_the_interval_misses(tmp_path, monkeypatch):
    """Protection pinned: the stated model error's widening ``Phi |W^-1 Q| e`` (:meth:`IntervalObserver.update`).

    The same flight at 50 Hz, the observer's widening without the ``|W^-1 Q| e`` term: d leaves the
    interval (measured on 3479 of 3612 samples)."""
    monkeypatch.setattr(ido.IntervalObserver, "_input_widening", lambda self: self._input_gain)
    rec = fly_departing(tmp_path, monkeypatch, 50)
    assert outside(rec) > len(rec.time)


# -- width --------------------------------------------------------------------------------------------------
def continuous_time_width(mission) -> np.ndarray:
    """The width the continuous-time IDO (15)-(16) converges to, per axis: psi_hi - psi_lo tends to
    ``2 (-H)^-1 |W^-1 B| w*`` whatever the trajectory, and ``d_hi - d_lo = |C| |W| (psi_hi - psi_lo)``."""
    design = assemble.ido_design(mission)
    psi_width = 2.0 * np.linalg.solve(-design.H, design.input_gain)
    return np.abs(design.C) @ np.abs(design.W) @ psi_width


def test_continuous_time_width_is_what_a_fine_step_run_reaches(tmp_path):
    """The reference width is measured, not only computed: at 500 Hz (the chord bound is 100x smaller than
    at 50 Hz) the median width after the start is within 2 % of the continuous-time value."""
    rec = fly(tmp_path, 500, -2.0, noise=0.0, duration=1.5)
    width = rec.ido_upper - rec.ido_lower
    settled = np.median(width[rec.time > 1.0], axis=(0, 1))
    np.testing.assert_allclose(settled, continuous_time_width(rec.mission), rtol=0.02)


def test_width_at_50_hz_is_close_to_the_continuous_time_width(tmp_path):
    """At the paper's 50 Hz the interval is within 1.1x of its continuous-time width on cruise (median per
    axis after the first second; measured 1.03, 1.03, 1.06).  The first-order widening was as narrow only
    because it was not a bound: it missed d on 175 samples of this flight."""
    rec = fly(tmp_path, 50, -2.0, noise=0.0)
    width = rec.ido_upper - rec.ido_lower
    ratio = np.median(width[rec.time > 1.0], axis=(0, 1)) / continuous_time_width(rec.mission)
    assert np.all(ratio >= 1.0 - 1e-6), "no sound interval is narrower than the continuous-time one"
    assert np.all(ratio < 1.1), ratio


def test_width_during_the_paper_obstacle_passes_is_close_to_the_continuous_time_width(paper_flights):
    """During the paper mission's obstacle passes (t >= 20 s, hard turns) the median width is within 1.3x of
    the continuous-time width; the first-order widening made it 1.7x (1.41 against 0.84)."""
    records, _ = paper_flights
    rec = records["cbf_ido"]
    width = rec.ido_upper - rec.ido_lower
    ratio = np.median(width[rec.time >= 20.0]) / np.median(continuous_time_width(rec.mission))
    assert ratio < 1.3, ratio


# -- the mission's keys -------------------------------------------------------------------------------------
def write_cruise(tmp_path, **ido_keys):
    import yaml

    from tests.conftest import MISSIONS

    data = yaml.safe_load((MISSIONS / "cruise.yaml").read_text())
    data["observer"]["ido"].update(ido_keys)
    path = tmp_path / "cruise.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def test_the_controller_gets_the_missions_noise_bound_and_model(tmp_path):
    mission = load_mission(write_cruise(tmp_path, velocity_noise_mps=[0.05, 0.04, 0.1]))
    observer = assemble.controller(mission, assemble.Configuration("cbf", "ido")).ido
    np.testing.assert_array_equal(observer.velocity_noise, [0.05, 0.04, 0.1])
    assert observer.drag == mission.vehicle_defaults.drag_per_m > 0
    assert observer.v_floor == mission.vehicle_defaults.v_floor_mps
    assert observer.gravity == mission.gravity_mps2
    assert observer.stated is None  # derived from the point-mass model by default
    stated = load_mission(write_cruise(tmp_path, input_rate_bound_mps3=80.0, input_curvature_bound_mps4=900.0))
    assert assemble.interval_observer(stated).stated == (80.0, 900.0)


@pytest.mark.parametrize("keys, match", [
    (dict(velocity_noise_mps=[0.05, -0.01, 0.05]), r"cruise\.yaml:\d+: observer\.ido\.velocity_noise_mps\[1\]: .*greater than or equal to 0 \(got -0\.01\)"),
    (dict(velocity_noise_mps=[0.05]), r"observer\.ido\.velocity_noise_mps: .*at least 3"),
    (dict(input_rate_bound_mps3=80.0), r"observer\.ido: .*input_rate_bound_mps3 and input_curvature_bound_mps4 go together"),
    (dict(input_curvature_bound_mps4=0.0), r"observer\.ido\.input_curvature_bound_mps4: .*greater than 0"),
])
def test_bad_bounds_are_one_clear_error(tmp_path, keys, match):
    from mission import MissionError

    with pytest.raises(MissionError, match=match):
        load_mission(write_cruise(tmp_path, **keys))
