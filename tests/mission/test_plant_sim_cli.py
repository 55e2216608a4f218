"""`plant-sim MISSION` describes the vehicles of a mission at start-up (on stderr), and rejects a broken one
like `gcs check` does.  `--duration 0` opens the vehicles' sockets and stops at once."""

from __future__ import annotations

import re

import pytest

from .support import MISSION_DIR, PAPER, Expect, assert_problems, line_of, mutate, paper_data, paper_text, replace_once

VEHICLE_LINE = re.compile(r"\s+sysid\s+(?P<sysid>\d+)\s+(?P<label>\S+)\s+"
                          r"udp 127\.0\.0\.1:(?P<port>\d+)\s+mass (?P<mass>\S+) kg")


def vehicles(out: str) -> list[tuple[int, str, int, str]]:
    return [(int(m["sysid"]), m["label"], int(m["port"]), m["mass"])
            for m in map(VEHICLE_LINE.match, out.splitlines()) if m]


def test_describes_the_paper_mission(plant_sim):
    result = plant_sim(PAPER, "--duration", 0)
    assert result.code == 0, result.err
    assert result.out == ""
    head = result.err.splitlines()[0]
    assert head.startswith(f"{PAPER}: 4 vehicles, 5 obstacles")
    assert vehicles(result.err) == [(1, "UAV1", 14540, "1"), (2, "UAV2", 14541, "1"),
                                    (3, "UAV3", 14542, "1"), (4, "UAV4", 14543, "1")]
    assert result.err.count("no input limits (idealised model)") == 4
    assert result.err.splitlines()[-1].startswith("plant-sim: stopped after")


def test_base_port_moves_every_vehicle(plant_sim):
    result = plant_sim(PAPER, "--base-port", 15000, "--duration", 0)
    assert result.code == 0, result.err
    assert [port for _, _, port, _ in vehicles(result.err)] == [15000, 15001, 15002, 15003]


def test_describes_the_limits_of_the_cruise_mission(plant_sim):
    result = plant_sim(MISSION_DIR / "cruise.yaml", "--duration", 0)
    assert result.code == 0, result.err
    assert [mass for *_, mass in vehicles(result.err)] == ["3"] * 4
    assert result.err.count("T <= 20 N, |bank| <= 45 deg, n in [0, 3], stall 11 m/s") == 4


def test_bad_base_port_is_a_usage_error(plant_sim):
    result = plant_sim(PAPER, "--base-port", 0)
    assert result.code == 2
    assert result.out == ""
    assert "--base-port 0" in result.err and "Traceback" not in result.err


@pytest.mark.parametrize("changes, key, fragments", [
    ({"vehicles[1].mass_kg": "heavy"}, "vehicles[1].mass_kg", ["valid number"]),
    ({"vehicles[0].colour": "red"}, "vehicles[0].colour", ["unknown key"]),
    ({"vehicles[0].position_m": [30, 50, 41]}, "vehicles[0].position_m", ["UAV1", "obstacles[0]"]),
    ({"vehicles[3].id": 3}, "vehicles", ["unique"]),
])
def test_rejects_a_broken_mission(write, plant_sim, changes, key, fragments):
    path = write(mutate(paper_data(), changes))
    assert_problems(plant_sim(path), path, [Expect(key, fragments)])


def test_rejects_with_the_line_number(write, plant_sim):
    text = replace_once(paper_text(), "{id: 2, name: UAV2,", "{id: 2, name: UAV2, mass_kg: -3,")
    path = write(text=text)
    assert_problems(plant_sim(path), path, [Expect("vehicles[1].mass_kg", ["greater than 0"], line_of(text, "UAV2"))])


def test_reports_the_same_problems_as_gcs_check(write, plant_sim, gcs_check):
    path = write(mutate(paper_data(), {"vehicles[0].mass_kg": -1, "run.control_rate_hz": 0, "formation.gain": 1}))
    from_plant, from_gcs = plant_sim(path), gcs_check(path)
    assert from_plant.code == from_gcs.code == 1
    assert from_plant.err_lines == from_gcs.err_lines
    assert len(from_plant.err_lines) == 3


@pytest.mark.parametrize("kind", ["missing", "directory", "binary", "empty"])
def test_rejects_a_file_that_is_not_a_mission(tmp_path, write, plant_sim, kind):
    path = {"missing": lambda: tmp_path / "nope.yaml", "directory": lambda: tmp_path,
            "binary": lambda: write(raw=b"\x00\x01"), "empty": lambda: write(text="")}[kind]()
    fragment = {"missing": "no such file", "directory": "is a directory", "binary": "binary", "empty": "empty"}[kind]
    assert_problems(plant_sim(path), path, [Expect(None, [fragment])])
