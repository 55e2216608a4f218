"""The IDO interval holds in closed loop at the mission's real control rate, not only at 1 kHz.

The true w(t) here is random, uniform within the bound w* and redrawn every
plant substep, so the disturbance's rate changes within every control period
(the signals chosen to reach the interval's ends are in
``tests/test_ido_sampling.py``).  The cruise mission adds input saturation:
the observer must see the input the vehicle applies.
"""

from __future__ import annotations

import numpy as np
import pytest

from gcs.control import ido
from gcs.flight import assemble
from gcs.flight.flights import fly_all
from mission import load_mission
from tests.conftest import mission_variant
from tests.test_ido_sampling import continuous_time_width


def fly_random(tmp_path, seed):
    """``paper.yaml`` for 12 s at its 50 Hz with w uniform within w* and redrawn every 10 ms; the cbf_ido record."""
    path = mission_variant(tmp_path, "paper.yaml", run={"duration_s": 12.0, "seed": seed},
                           disturbance={"input": {"kind": "random", "hold_s": 0.01}})
    mission = load_mission(path)
    assert mission.run.control_rate_hz == 50
    return fly_all(mission, [assemble.Configuration("cbf", "ido")])["cbf_ido"]


def outside(rec) -> int:
    inside = (rec.ido_lower <= rec.disturbance) & (rec.disturbance <= rec.ido_upper)
    return int(np.count_nonzero(~inside))


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_coverage_under_random_bounded_input(tmp_path, seed):
    rec = fly_random(tmp_path, seed)
    mission = rec.mission
    inside = (rec.ido_lower <= rec.disturbance) & (rec.disturbance <= rec.ido_upper)
    assert inside.all(), f"{np.count_nonzero(~inside)} samples outside"
    # informative: the median width over the second half is within 1.15x of the continuous-time width
    # (measured 1.04, 1.04, 1.08 per axis); no sound interval is narrower
    width = rec.ido_upper - rec.ido_lower
    ratio = np.median(width[len(width) // 2:], axis=(0, 1)) / continuous_time_width(mission)
    assert np.all(ratio >= 1.0 - 1e-6) and np.all(ratio < 1.15), ratio


def test_without_the_input_widening_the_interval_misses(tmp_path, monkeypatch):
    """Protection pinned: the widening ``Phi |W^-1 B| w*`` of corrected (15)-(16), what the exosystem's unknown
    input adds each period (:meth:`IntervalObserver._input_widening`).

    The flight of seed 1 above, the observer widened by the stated model error's term alone (none on
    paper.yaml): d leaves the interval (measured on 1716 of 7212 vehicle-axis samples; seeds 2 and 3: 1680, 1589)."""
    monkeypatch.setattr(ido.IntervalObserver, "_input_widening", lambda self: self._abs_ta @ self.model_error)
    rec = fly_random(tmp_path, 1)
    assert outside(rec) > 0, "the interval held without |W^-1 B| w*"


def test_coverage_with_saturated_inputs(mission_dir):
    mission = load_mission(mission_dir / "cruise.yaml")
    rec = fly_all(mission, [assemble.Configuration("cbf", "ido")])["cbf_ido"]
    assert rec.saturated.sum() > 100, "the cruise mission should saturate its inputs"
    inside = (rec.ido_lower <= rec.disturbance) & (rec.disturbance <= rec.ido_upper)
    assert inside.all(), f"{np.count_nonzero(~inside)} samples outside"
