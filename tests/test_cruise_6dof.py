"""mission/cruise-6dof.yaml, flown by `gcs run` (robust filter, IDO) in lockstep on both plants.

The verdict asked of each: no collision, the smallest barrier value >= 0, the minimum separation held,
the formation converged and re-converged after the field, IDO coverage 100 % with the mission's stated
model-error bound, and no sample below the stall speed.
"""

from __future__ import annotations

import json

import pytest
import yaml

from gcs import cli
from mission import load_mission
from tests.px4_support import MISSIONS

SIX_DOF = MISSIONS / "cruise-6dof.yaml"


def fly(out, plant: str) -> dict:
    assert cli.main(["run", str(SIX_DOF), "--plant", plant, "--out", str(out)]) == 0
    doc = json.loads((out / "metrics.json").read_text())
    assert doc["complete"] is True
    return doc["runs"]["robust_ido"]["summary"]


@pytest.fixture(scope="module")
def on_jsbsim(tmp_path_factory) -> dict:
    return fly(tmp_path_factory.mktemp("six-dof") / "jsbsim", "jsbsim")


def verdict(s: dict) -> dict:
    """Which of the criteria the flight failed, with its numbers (empty: it passed all)."""
    m = load_mission(SIX_DOF)
    checks = {
        "collisions": s["collisions"] == 0,
        "min_barrier_m": s["min_barrier_m"] is not None and s["min_barrier_m"] >= 0.0,
        "min_separation_m": s["min_separation_m"] >= m.safety.min_separation_m,
        "formation_converged_s": s["formation_converged_s"] is not None,
        "formation_reconverged_s": s["formation_reconverged_s"] is not None,
        "ido_coverage_min": s["ido_coverage_min"] == 1.0,
        "samples_below_stall": s["samples_below_stall"] == 0,
    }
    return {key: s[key] for key, ok in checks.items() if not ok}


@pytest.mark.slow
def test_on_the_point_mass_the_robust_filter_holds(tmp_path):
    s = fly(tmp_path / "point-mass", "point-mass")
    assert verdict(s) == {} and s["relaxed_steps"] == 0  # and its QP is feasible on every step


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason="on JSBSim the plant departs from the IDO's model by up to 1.3, 1.2, 2.1 "
                                       "m/s^2 in the first second and 2.0, 1.7, 4.6 m/s^2 around obstacle 5, beyond "
                                       "the stated 0.1, 0.1, 0.35: the IDO's coverage is below 100 % "
                                       "(docs/jsbsim.md)")
def test_on_jsbsim_the_robust_filter_holds(on_jsbsim):
    assert verdict(on_jsbsim) == {}


@pytest.mark.slow
def test_on_jsbsim_all_but_the_ido_coverage_holds(on_jsbsim):
    """The same flight: collisions, barrier, separation, convergence, re-convergence and stall all pass."""
    assert set(verdict(on_jsbsim)) <= {"ido_coverage_min"}, verdict(on_jsbsim)


@pytest.mark.slow
def test_the_filter_covers_the_ramp_the_autopilot_flies(tmp_path):
    """With ``safety.robust.autopilot_lag`` (the mission's) the input applied stays on the ramp the filter kept on
    all but the first step, before the first reach is known; taking its answer as applied, it strays on hundreds."""
    s = fly(tmp_path / "lag", "point-mass")
    assert s["relaxed_steps"] == 0 and s["departure_steps"] <= 1, s
    data = yaml.safe_load(SIX_DOF.read_text())
    data["safety"]["robust"]["autopilot_lag"] = False
    held = tmp_path / "held.yaml"
    held.write_text(yaml.safe_dump(data))
    assert cli.main(["run", str(held), "--out", str(tmp_path / "held")]) == 0
    taken = json.loads((tmp_path / "held" / "metrics.json").read_text())["runs"]["robust_ido"]["summary"]
    assert taken["departure_steps"] > 100, taken
