"""`gcs check` on the set-point profile and the aircraft model: each problem named by file, line and key."""

from __future__ import annotations

import math

import pytest

from mission import load_mission
from tests.px4_support import px4_data

from .support import Expect, assert_problems, mutate


def test_the_px4_mission_is_valid(write, gcs_check):
    path = write(px4_data())
    assert gcs_check(path).code == 0
    m = load_mission(path)
    assert m.px4_profile and m.aircraft(m.vehicles[0]).pitch_time_constant_s == 0.4  # FW_P_TC's default




@pytest.mark.parametrize("changes, expected", [
    pytest.param({"vehicle_defaults.setpoint_profile": "ideal"},
                 [Expect("vehicle_defaults.aircraft", ["flown by the px4 set-point profile", "setpoint_profile: px4"])],
                 id="aircraft-needs-px4"),
    pytest.param({"vehicle_defaults.setpoint_profile": "ideal", "safety.robust.autopilot_lag": True},
                 [Expect("vehicle_defaults.aircraft", ["flown by the px4 set-point profile"]),
                  Expect("safety.robust.autopilot_lag", ["the autopilot's lag is the px4 set-point profile's",
                                                         "setpoint_profile: px4"])],
                 id="autopilot-lag-needs-px4"),
    pytest.param({"vehicle_defaults.aircraft.lift_coefficient_max": 0.2},
                 [Expect("vehicle_defaults.aircraft", ["lift_coefficient_max (0.2) must exceed lift_coefficient_zero"])],
                 id="stall-below-zero-lift"),
    pytest.param({"vehicle_defaults.aircraft.wing_area_m2": 0.0},
                 [Expect("vehicle_defaults.aircraft.wing_area_m2", ["greater than 0"])], id="wing-area"),
    pytest.param({"vehicle_defaults.aircraft.pitch_limit_min_deg": 5.0},
                 [Expect("vehicle_defaults.aircraft.pitch_limit_min_deg", ["less than 0"])], id="pitch-limits-ordered"),
    pytest.param({"vehicle_defaults.aircraft.pitch_time_constant_s": 0.1},
                 [Expect("vehicle_defaults.aircraft.pitch_time_constant_s", ["greater than or equal to 0.2"])],
                 id="FW_P_TC-range"),
    pytest.param({"vehicle_defaults.limits.stall_speed_mps": 9.0},
                 [Expect("vehicle_defaults.limits.stall_speed_mps", ["9 m/s is below the model's stall speed", "10.2"])],
                 id="stall-speed"),
    pytest.param({"vehicle_defaults.limits.load_factor_max": 3.5},
                 [Expect("vehicle_defaults.limits.load_factor_max", ["at most 3.1", "C_L_max at the cruise speed 18"])],
                 id="load-factor"),
    pytest.param({"vehicle_defaults.limits.thrust_max_n": 25.0},
                 [Expect("vehicle_defaults.limits.thrust_max_n", ["25 N exceeds the model's full-throttle thrust 21.00 N"])],
                 id="thrust"),
    pytest.param({"vehicle_defaults.limits.bank_max_deg": 60},
                 [Expect("vehicle_defaults.limits.bank_max_deg", ["roll_limit_deg (FW_R_LIM) 50"])], id="bank-vs-FW_R_LIM"),
])
def test_problems_of_the_model(write, gcs_check, changes, expected):
    path = write(mutate(px4_data(), changes))
    assert_problems(gcs_check(path), path, expected)


def test_px4_needs_an_aircraft_model_for_every_vehicle(write, gcs_check):
    data = px4_data()
    model = data["vehicle_defaults"].pop("aircraft")
    for v in data["vehicles"][1:]:
        v["aircraft"] = model
    path = write(data)
    assert_problems(gcs_check(path), path, [Expect("vehicles[0]", ["UAV1 has no aircraft model", "px4"])])


def test_a_vehicle_overrides_the_default_model(write, gcs_check):
    """A heavier wing on one vehicle: its own stall speed is checked, against its own key."""
    data = px4_data()
    data["vehicles"][2]["aircraft"] = {**data["vehicle_defaults"]["aircraft"], "wing_area_m2": 0.25}
    path = write(data)
    stall = math.sqrt(2 * 3.0 * 9.81 / (1.225 * 0.25 * 1.4))
    assert_problems(gcs_check(path), path, [
        Expect("vehicle_defaults.limits.stall_speed_mps", ["UAV3", f"{stall:.2f} m/s"]),
        Expect("vehicle_defaults.limits.load_factor_max", ["UAV3", "at most"]),
    ])
