"""`gcs check` on missions with schema problems: types, shapes, unknown and missing keys, signs, finiteness.

Each broken mission is paper.yaml with one change; the command must exit 1
and print exactly the expected problems, one line each, no traceback.
"""

from __future__ import annotations

import pytest

from .support import (
    DELETE,
    Expect,
    assert_problems,
    line_of,
    mutate,
    paper_data,
    paper_text,
    parse_problem,
    replace_once,
)

NAN, INF = float("nan"), float("inf")


def case(key, value, fragments, *, expect_key=None, id=None):
    return pytest.param(key, value, expect_key or key, fragments, id=id or key)


def check_one_change(write, gcs_check, key, value, expect_key, fragments):
    path = write(mutate(paper_data(), {key: value}))
    assert_problems(gcs_check(path), path, [Expect(expect_key, fragments)])


# -- types and shapes ---------------------------------------------------------------------
@pytest.mark.parametrize("key, value, expect_key, fragments", [
    case("vehicles[1].mass_kg", "heavy", ["valid number", "'heavy'"]),
    case("run.control_rate_hz", "fast", ["valid number", "'fast'"]),
    case("vehicles[0].position_m", "1, 2, 3", ["valid list"], id="vector-as-string"),
    case("formation.pinned", 1, ["valid list"], id="pinned-not-a-list"),
    case("vehicles[2].id", 1.5, ["valid integer"], id="fractional-id"),
    case("vehicles[0].name", ["UAV1"], ["valid string"], id="name-a-list"),
    case("leader.reference.kind", "spiral", ["'spiral'", "polynomial"], expect_key="leader.reference"),
    # YAML reads `yes`/`true` as a boolean; a boolean is not a mass or a coordinate.
    case("vehicles[0].mass_kg", True, ["number"], id="bool-as-mass"),
    case("vehicles[0].position_m[1]", True, ["number"], id="bool-as-coordinate"),
])
def test_type_error(write, gcs_check, key, value, expect_key, fragments):
    check_one_change(write, gcs_check, key, value, expect_key, fragments)


@pytest.mark.parametrize("key, value, expect_key, fragments", [
    case("vehicles[0].position_m", [1.0, 2.0], ["at least 3"], id="position-2-entries"),
    case("vehicles[0].position_m", [1.0, 2.0, 3.0, 4.0], ["at most 3"], id="position-4-entries"),
    case("vehicles[2].offset_m", [0, 3], ["at least 3"]),
    case("vehicles[1].velocity_mps", [], ["at least 3"]),
    case("formation.velocity_gain", [5, 5], ["at least 3"]),
    case("obstacles[1].center_m", [45, 30], ["at least 3"]),
    case("leader.reference.coefficients", [[0, 0, 0.1], [0, 0, 0.1]], ["at least 3"]),
    case("formation.edges[0]", [2, 1, 3], ["at most 2"]),
    case("vehicles", [], ["at least 1"], id="no-vehicles"),
])
def test_unit_or_shape_error(write, gcs_check, key, value, expect_key, fragments):
    check_one_change(write, gcs_check, key, value, expect_key, fragments)


@pytest.mark.parametrize("key", ["colour", "vehicles[0].colour", "safety.cbf.gain", "obstacles[2].radius",
                                 "run.duration", "disturbance.initial_state_bound.middle"])
def test_unknown_key(write, gcs_check, key):
    check_one_change(write, gcs_check, key, 1, key, ["unknown key"])


@pytest.mark.parametrize("key", ["run.duration_s", "observer", "vehicles[3].position_m", "observer.ido.Q",
                                 "disturbance.initial_state_bound.upper", "obstacles[4].radius_m", "leader.reference.kind"])
def test_missing_required_key(write, gcs_check, key):
    expect_key = "leader.reference" if key == "leader.reference.kind" else key
    fragments = ["kind"] if key == "leader.reference.kind" else ["required key is missing"]
    check_one_change(write, gcs_check, key, DELETE, expect_key, fragments)


# -- signs ----------------------------------------------------------------------------------
@pytest.mark.parametrize("key, value", [
    ("obstacles[0].radius_m", 0), ("obstacles[3].radius_m", -12),
    ("vehicles[0].mass_kg", 0), ("vehicles[2].mass_kg", -1.5), ("vehicle_defaults.mass_kg", 0),
    ("run.control_rate_hz", 0), ("run.control_rate_hz", -50),
    ("run.plant_substep_s", 0), ("run.plant_substep_s", -0.01),
    ("run.duration_s", 0), ("formation.position_gain[2]", -8), ("observer.eso.bandwidth_radps", 0),
])
def test_non_positive_value(write, gcs_check, key, value):
    check_one_change(write, gcs_check, key, value, key, ["greater than 0", f"(got {value!r})"])


@pytest.mark.parametrize("changes", [
    {"run.plant_substep_s": 0.05},  # 50 Hz: the period is 0.02 s
    {"run.control_rate_hz": 200},  # 0.01 s substep, 0.005 s period
])
def test_plant_substep_longer_than_control_period(write, gcs_check, changes):
    path = write(mutate(paper_data(), changes))
    assert_problems(gcs_check(path), path, [Expect("run.plant_substep_s", ["exceeds the control period"])])


def test_plant_substep_equal_to_control_period_is_accepted(write, gcs_check):
    path = write(mutate(paper_data(), {"run.plant_substep_s": 0.02}))
    result = gcs_check(path)
    assert result.code == 0, result.err
    assert f"{path}: ok" in result.out


# -- finiteness -----------------------------------------------------------------------------
@pytest.mark.parametrize("key, value", [
    ("vehicles[0].position_m[0]", NAN), ("vehicles[3].position_m[2]", INF), ("vehicles[1].position_m[1]", -INF),
    ("vehicles[2].offset_m[0]", NAN), ("obstacles[0].center_m[1]", INF),
    ("formation.position_gain[1]", INF), ("formation.velocity_gain[0]", NAN),
    ("disturbance.A[1][1]", NAN), ("disturbance.B[1][0]", INF), ("disturbance.C[2][2]", NAN),
    ("observer.ido.Q[0][0]", -INF), ("leader.reference.coefficients[0][2]", NAN),
    ("disturbance.input_bound[0]", INF), ("run.duration_s", INF),
])
def test_non_finite_number(write, gcs_check, key, value):
    check_one_change(write, gcs_check, key, value, key, ["must be a finite number", repr(value)])


def test_non_finite_in_a_key_that_defaults(write, gcs_check):
    path = write(mutate(paper_data(), {"vehicles[1].velocity_mps": [0, -INF, 0]}))
    assert_problems(gcs_check(path), path, [Expect("vehicles[1].velocity_mps[1]", ["must be a finite number", "-inf"])])


def test_non_finite_in_given_W(write, gcs_check):
    path = write(mutate(paper_data(), {"observer.ido.W": [[NAN, 0, 0], [0, 1, 0], [0, 0, 1]]}))
    assert_problems(gcs_check(path), path, [Expect("observer.ido.W[0][0]", ["must be a finite number", "nan"])])


def test_non_finite_written_by_hand(write, gcs_check):
    """`.nan` and `.inf` as a user types them in the file, not as PyYAML dumps them."""
    text = paper_text()
    text = replace_once(text, "position_m: [-2.0, 2.0, -3.5]", "position_m: [.nan, 2.0, -3.5]")
    text = replace_once(text, "position_gain: [3, 3, 8]", "position_gain: [3, .inf, 8]")
    text = replace_once(text, "A: [[0, 1, 0], [-1, 0, 0]", "A: [[0, 1, 0], [-.inf, 0, 0]")
    path = write(text=text)
    assert_problems(gcs_check(path), path, [
        Expect("vehicles[2].position_m[0]", ["must be a finite number", "nan"], line_of(text, "UAV3")),
        Expect("formation.position_gain[1]", ["must be a finite number", "inf"], line_of(text, "position_gain: [3, .inf, 8]")),
        Expect("disturbance.A[1][0]", ["must be a finite number", "-inf"], line_of(text, "A: [[")),
    ])


# -- line numbers ---------------------------------------------------------------------------
FLOW_UAV2 = "  - {id: 2, name: UAV2, offset_m: [0, -3, 5],  position_m: [-1.0, -5.0, 6.0]}\n"
BLOCK_UAV2_HEAVY = ("  - id: 2\n"
                    "    name: UAV2\n"
                    "    offset_m: [0, -3, 5]\n"
                    "    mass_kg: heavy\n"
                    "    position_m: [-1.0, -5.0, 6.0]\n")


@pytest.mark.parametrize("old, new, key, fragments, marker", [
    ("{id: 2, name: UAV2,", "{id: 2, name: UAV2, mass_kg: heavy,", "vehicles[1].mass_kg", ["valid number", "'heavy'"],
     "UAV2"),
    (FLOW_UAV2, BLOCK_UAV2_HEAVY, "vehicles[1].mass_kg", ["valid number"], "mass_kg: heavy"),
    ("{id: 1, name: UAV1,", "{id: 1, name: UAV1, colour: red,", "vehicles[0].colour", ["unknown key"], "UAV1"),
    ("  mass_kg: 1.0 ", "  mass_kg: -1.0 ", "vehicle_defaults.mass_kg", ["greater than 0", "-1.0"], "mass_kg: -1.0"),
], ids=["type-error-in-a-flow-mapping", "type-error-in-a-block-mapping", "nested-unknown-key",
        "vehicle-defaults-error"])
def test_line_of_a_problem(write, gcs_check, old, new, key, fragments, marker):
    text = replace_once(paper_text(), old, new)
    path = write(text=text)
    assert_problems(gcs_check(path), path, [Expect(key, fragments, line_of(text, marker))])


def test_line_of_a_top_level_unknown_key(write, gcs_check):
    text = paper_text() + "colour: red\n"
    path = write(text=text)
    assert_problems(gcs_check(path), path, [Expect("colour", ["unknown key"], line_of(text, "colour: red"))])


def test_line_of_a_missing_key_is_in_its_section(write, gcs_check):
    text = "".join(line for line in paper_text().splitlines(keepends=True) if not line.startswith("  duration_s:"))
    path = write(text=text)
    result = gcs_check(path)
    assert_problems(result, path, [Expect("run.duration_s", ["required key is missing"])])
    line, _, _ = parse_problem(result.err_lines[0], str(path))
    run_line = line_of(text, "run:")
    assert line is not None and run_line <= line <= line_of(text, "  seed:"), (
        f"line {line} is outside the run section (lines {run_line}..): {result.err}")


def test_crlf_line_endings_keep_line_numbers(write, gcs_check):
    text = replace_once(paper_text(), "{id: 2, name: UAV2,", "{id: 2, name: UAV2, mass_kg: heavy,")
    path = write(raw=text.replace("\n", "\r\n").encode())
    assert_problems(gcs_check(path), path, [Expect("vehicles[1].mass_kg", ["valid number"], line_of(text, "UAV2"))])
