"""The page's per-vehicle count of the steps on which the safety filter gave way."""

from __future__ import annotations

import numpy as np

from gcs.ui.snapshot import relaxed_by_vehicle

NAMES = ["UAV1", "UAV2", "UAV3", "UAV-4"]


def test_a_robust_step_counts_for_the_vehicles_its_causes_name():
    gave_way = np.array([False, True, True, False, True])
    causes = [(1, ["obstacle UAV1-Obstacle5"]), (2, ["pair UAV2-UAV-4", "speed UAV1"]), (4, ["speed UAV3"])]
    np.testing.assert_array_equal(relaxed_by_vehicle(NAMES, gave_way, causes), [2, 1, 1, 1])


def test_a_step_that_names_no_vehicle_counts_for_all():
    """The paper's CBF-QP is one problem for the formation: its relaxed steps name no vehicle."""
    np.testing.assert_array_equal(relaxed_by_vehicle(NAMES, np.array([True, False, True]), []), [2, 2, 2, 2])


def test_a_name_inside_another_is_not_counted():
    """UAV1 is not UAV10: a cause names a vehicle only as a whole name."""
    names = ["UAV1", "UAV10"]
    np.testing.assert_array_equal(relaxed_by_vehicle(names, np.array([True]), [(0, ["obstacle UAV10-O1"])]), [0, 1])
