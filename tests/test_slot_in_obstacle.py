"""mission/slot-in-obstacle.yaml: slots the safety filter must not let a follower reach.

UAV2's final slot lies 3 m inside the Trap's barrier and UAV1's slot path
crosses the Pillar's on the way.  The robust filter (the default) keeps every
vehicle outside every barrier; the paper's chain with (43) as printed (its
``-z_l`` feedback, ``slot_feedback``) pulls UAV2 into the Trap, which shows
that the flight tests what they claim.  The results folder lists the slots that
could not be reached.
"""

from __future__ import annotations

import json
from unittest import mock

import numpy as np
import pytest
import yaml

from gcs import cli
from gcs.flight import assemble
from gcs.results import report
from mission import load_mission
from tests.conftest import MISSIONS
from tests.scenes import fly_scene

FLIGHT_S = 18.0
"""Through the Pillar (9.3 s to 10.7 s) and 3 s of UAV2 held at the Trap, whose barrier its slot enters at 14.8 s;
the printed (43) takes UAV2 into the barrier from 16.1 s."""


@pytest.fixture(scope="module")
def mission():
    m = load_mission(MISSIONS / "slot-in-obstacle.yaml")
    return m.model_copy(update={"run": m.run.model_copy(update={"duration_s": FLIGHT_S})})


def _printed_43(mission, config):
    """The controller with (43) as printed: the -z_l feedback towards the slot, whatever the filter decided."""
    ctrl = _controller(mission, config)
    ctrl.slot_feedback = True
    return ctrl


_controller = assemble.controller


@pytest.fixture(scope="module")
def robust(mission):
    return fly_scene(mission, "robust")


@pytest.fixture(scope="module")
def printed(mission):
    with mock.patch("gcs.flight.assemble.controller", _printed_43):
        return fly_scene(mission, "cbf")


def _obstacle_clearance(flown) -> np.ndarray:
    """(K, N, M) distance from each vehicle to each obstacle's surface at every plant step, m."""
    centres = np.array([o.center_m for o in flown.mission.obstacles])
    radii = np.array([o.radius_m for o in flown.mission.obstacles])
    return np.linalg.norm(flown.position[:, :, None, :] - centres, axis=3) - radii


def test_robust_filter_keeps_every_vehicle_outside_every_barrier(robust, mission):
    margin = mission.safety.margin_m
    rec = robust.record
    assert rec.complete
    assert rec.obstacle_clearance.min() >= margin - 1e-6  # at every control sample
    true = _obstacle_clearance(robust)  # and at every plant step, on the emulator's own positions
    assert true.min() >= margin - 1e-6
    assert robust.separation().min() >= mission.safety.min_separation_m + margin - 1e-6
    # the barrier binds: UAV2 presses on the Trap's (1.11 m from its surface, the barrier 1 m out)
    trap = [o.name for o in mission.obstacles].index("Trap")
    assert true[:, 1, trap].min() < margin + 0.2


def test_uav2_stays_off_its_slot_by_at_least_the_slot_depth(robust, mission):
    trap = next(o for o in mission.obstacles if o.name == "Trap")
    slot = robust.record.slot[-1, 1]
    depth = trap.radius_m + mission.safety.margin_m - np.linalg.norm(slot - trap.center_m)
    assert depth > 3.0
    assert np.linalg.norm(robust.record.slot_error[-1, 1]) >= depth - 1e-6


def test_printed_43_takes_uav2_into_the_barrier(printed, mission):
    """Negative control: the same flight without the robust filter, with the printed (43), breaks the claim."""
    margin = mission.safety.margin_m
    assert printed.record.obstacle_clearance.min() < margin - 0.1
    assert _obstacle_clearance(printed)[:, 1].min() < margin - 0.1


# -- the results folder ----------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def results(tmp_path_factory):
    """``gcs run`` of the mission in fast motion: the leader's move in 2 s, 3 s of flight; both kinds of warning."""
    data = yaml.safe_load((MISSIONS / "slot-in-obstacle.yaml").read_text())
    data["run"]["duration_s"] = 3.0
    data["leader"]["reference"]["duration_s"] = 2.0
    folder = tmp_path_factory.mktemp("slot")
    path = folder / "fast.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    out = folder / "out"
    assert cli.main(["run", str(path), "--out", str(out), "--avoidance", "robust"]) == 0
    return path, out


def test_metrics_list_the_warnings_of_gcs_check(results):
    path, out = results
    doc = json.loads((out / "metrics.json").read_text())
    expected = [str(w) for w in assemble.slot_warnings(load_mission(path), str(path))]
    assert len(expected) == 2
    assert "final slot" in expected[1] and "crosses" in expected[0]
    assert doc["slot_warnings"] == expected
    assert "slot_warnings" in doc["definitions"]


def test_report_lists_the_slots_that_could_not_be_reached(results):
    _, out = results
    text = (out / "report.md").read_text()
    section = text.split("## Slots inside barriers", 1)[1].split("\n## ", 1)[0]
    items = [line[2:] for line in section.splitlines() if line.startswith("- ")]
    assert items == json.loads((out / "metrics.json").read_text())["slot_warnings"]
    assert "could not be at its slot" in section


def test_report_without_warnings_has_no_such_section(results):
    _, out = results
    doc = json.loads((out / "metrics.json").read_text())
    doc["slot_warnings"] = []
    assert "Slots inside barriers" not in report.report_md(doc, [], "", "m.yaml")


def test_report_lists_at_most_twenty_and_counts_the_rest(results):
    _, out = results
    doc = json.loads((out / "metrics.json").read_text())
    doc["slot_warnings"] = [f"warning {k}" for k in range(23)]
    text = report.report_md(doc, [], "", "m.yaml")
    assert "- warning 19\n- ... and 3 more in metrics.json" in text and "- warning 20" not in text
