"""A px4-profile mission for the tests: the cruise mission with the aircraft model of a 3 kg UAV."""

from __future__ import annotations

from pathlib import Path

import yaml

from mission import load_mission

MISSIONS = Path(__file__).resolve().parents[1] / "mission"

AIRCRAFT = {
    "wing_area_m2": 0.33, "lift_coefficient_zero": 0.28, "lift_curve_slope_per_rad": 3.45,
    "lift_coefficient_max": 1.4, "drag_coefficient_zero": 0.056, "induced_drag_factor": 0.023,
    "static_thrust_n": 30.0, "propeller_speed_mps": 60.0, "motor_time_constant_s": 0.1,
}
"""The aircraft of mission/cruise.yaml (PX4's attitude parameters at their defaults)."""


def px4_data(**aircraft) -> dict:
    """cruise.yaml as a dict, flying the px4 profile with AIRCRAFT (updated by ``aircraft``)."""
    data = yaml.safe_load((MISSIONS / "cruise.yaml").read_text())
    d = data["vehicle_defaults"]
    d["setpoint_profile"] = "px4"
    d["cruise_speed_mps"] = 18.0
    d["aircraft"] = {**d.get("aircraft", AIRCRAFT), **aircraft}
    return data


def px4_mission(tmp_path: Path, **aircraft):
    path = tmp_path / "px4.yaml"
    path.write_text(yaml.safe_dump(px4_data(**aircraft), sort_keys=False))
    return load_mission(path)
