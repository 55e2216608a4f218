"""The IDO's interval under real sampling and telemetry noise, flown in closed loop.

Each flight runs the lockstep runner and the embedded emulator; the truth is
the plant's own disturbance, which the emulator sends as DEBUG_VECT DIST.
``cruise.yaml`` is a real fixed-wing at 18 m/s with drag and limits, flown
here by the ideal profile (its point mass, without the attitude lag and the
model error stated for it, so that the terms pinned are the sampling's); the
disturbance input is held at ``+w*`` or ``-w*`` (``kind: constant``), the
hardest constant the guarantee allows, and the telemetry carries uniform
velocity noise at the bound the observer is told.

The negative controls fly the same missions with one widening term removed
through a monkeypatch of the observer, to show that each term is needed.
The stated model error is pinned on cruise's own px4 profile, with a plant
made to depart from the point-mass model by less than the stated bound.
"""

from __future__ import annotations

import numpy as np
import pytest

from gcs.control import ido
from gcs.flight import assemble
from gcs.flight.flights import fly_all
from mission import load_mission
from tests.conftest import mission_variant

NOISE_MPS = 0.05
"""Velocity noise per axis: what a real autopilot's velocity estimate is good to."""


def fly(tmp_path, rate_hz, w, *, noise=NOISE_MPS, told=None, duration=4.0, name="cruise.yaml", seed=0):
    """Fly ``name`` at ``rate_hz`` with w held at ``w`` (None: the mission's), telemetry noise ``noise`` and
    the observer told the bound ``told`` (default: the noise); returns the cbf_ido record."""
    import yaml

    from tests.conftest import MISSIONS, as_ideal

    data = as_ideal(yaml.safe_load((MISSIONS / name).read_text()))
    observer = data["observer"]
    observer["ido"] = {**observer["ido"], "velocity_noise_mps": [noise if told is None else told] * 3}
    changes = dict(run={"duration_s": duration, "control_rate_hz": rate_hz, "seed": seed,
                        "plant_substep_s": min(data["run"]["plant_substep_s"], 1.0 / rate_hz),
                        "telemetry_noise": {"velocity_mps": [noise] * 3}}, observer=observer)
    if w is not None:
        changes["disturbance"] = {"input": {"kind": "constant", "value": [w]}}
    mission = load_mission(mission_variant(tmp_path, name, ideal=True, **changes))
    return fly_all(mission, [assemble.Configuration("cbf", "ido")])["cbf_ido"]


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


@pytest.mark.parametrize("offset", [0.1, 0.5, 0.9])
def test_bang_bang_w_switching_within_each_period(tmp_path, monkeypatch, offset):
    """w = +-w* switching sign once per control period at ``offset`` of the period (10 Hz), so that d'
    jumps between the samples: the interval holds whatever the instant of the switch.

    The plant's constant input is replaced by the square wave (a test fixture of the plant's input, not of
    the observer); the switches fall on plant substeps so the plant integrates them exactly."""
    from plant_sim import dynamics

    period = 0.1

    def square(self, t):
        phase = np.floor((t + 1e-9) / period - offset)
        return self.value * (1.0 if phase % 2 == 0 else -1.0)

    monkeypatch.setattr(dynamics.ConstantInput, "__call__", square)
    rec = fly(tmp_path, 10, 2.0, duration=6.0)
    assert outside(rec) == 0, f"{outside(rec)} samples outside"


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
