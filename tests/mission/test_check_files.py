"""`gcs check` on files that are not a mission at all, on several problems at once, and the output format."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from mission import MissionError, Problem, load_mission

from .support import (
    MISSION_DIR,
    Expect,
    assert_problems,
    line_of,
    mutate,
    paper_data,
    paper_text,
    parse_problem,
    replace_once,
)


# -- YAML syntax --------------------------------------------------------------------------------------
@pytest.mark.parametrize("old, new, marker, fragment", [
    ("  seed: 0\n", "  seed: 0: 1\n", "seed: 0: 1", "mapping values are not allowed"),
    ("  seed: 0\n", "\tseed: 0\n", "\tseed", "'\\t'"),
    ("vehicles:\n", "vehicles: [\n", "vehicles: [", "expected the node content"),
    ("  - {id: 3,", "  - {id: 3", "{id: 3 name", "expected ',' or '}'"),
], ids=["mapping-value", "tab", "bracket-before-block", "missing-comma"])
def test_yaml_syntax_error_names_the_line(write, gcs_check, old, new, marker, fragment):
    text = replace_once(paper_text(), old, new)
    bad_line = line_of(text, marker)
    path = write(text=text)
    result = gcs_check(path)
    assert_problems(result, path, [Expect(None, ["YAML syntax error", fragment])])
    line, _, _ = parse_problem(result.err_lines[0], str(path))
    assert line is not None and bad_line <= line <= bad_line + 1, f"line {line}, the error is on {bad_line}: {result.err}"


def test_yaml_syntax_error_exact_line(write, gcs_check):
    text = replace_once(paper_text(), "  seed: 0\n", "  seed: 0: 1\n")
    path = write(text=text)
    assert_problems(gcs_check(path), path, [Expect(None, ["YAML syntax error"], line_of(text, "seed: 0: 1"))])


@pytest.mark.parametrize("old, new", [
    ("name: paper\n", 'name: "paper\n'),
    ("  pinned: [1]\n", "  pinned: [1\n"),
], ids=["unterminated-quote", "unclosed-bracket"])
def test_yaml_syntax_error_points_at_where_the_construct_opens(write, gcs_check, old, new):
    """PyYAML notices an unterminated quote only at the end of the file; the user needs the line it opens on."""
    text = replace_once(paper_text(), old, new)
    opened = line_of(text, new.strip())
    path = write(text=text)
    result = gcs_check(path)
    assert_problems(result, path, [Expect(None, ["YAML syntax error"])])
    line, _, message = parse_problem(result.err_lines[0], str(path))
    assert line == opened or f"line {opened}" in message, (
        f"the problem does not mention line {opened}, where the construct opens: {result.err}")


@pytest.mark.parametrize("old, new, key", [
    ("{name: Obstacle1, center_m: [30, 50, 41], radius_m: 7}",
     "{name: Obstacle1, center_m: [30, 50, 41], radius_m: 7, radius_m: 0.7}", "radius_m"),
    ("  pinned: [1]\n", "  pinned: [1]\n  pinned: [2]\n", "pinned"),
], ids=["in-flow-mapping", "in-block-mapping"])
def test_duplicate_key_is_an_error(write, gcs_check, old, new, key):
    """YAML mappings must not repeat a key; PyYAML keeps the last one silently, changing the mission."""
    text = replace_once(paper_text(), old, new)
    path = write(text=text)
    result = gcs_check(path)
    assert "Traceback" not in result.out + result.err
    assert result.code == 1, f"a repeated {key!r} was accepted: {result.out}"
    assert len(result.err_lines) == 1, result.err
    assert key in result.err and any(w in result.err.lower() for w in ("duplicate", "twice", "repeated", "more than once"))


# -- not a mission ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("text", ["", "\n\n  \n", "# only a comment\n", "---\n...\n"],
                         ids=["empty", "blank-lines", "comment", "empty-document"])
def test_empty_file(write, gcs_check, text):
    path = write(text=text)
    assert_problems(gcs_check(path), path, [Expect(None, ["empty"])])


@pytest.mark.parametrize("text, kind", [("- name: paper\n- run: {}\n", "list"), ("hello\n", "str"), ("42\n", "int")])
def test_top_level_not_a_mapping(write, gcs_check, text, kind):
    path = write(text=text)
    assert_problems(gcs_check(path), path, [Expect(None, ["top level must be a mapping", kind])])


@pytest.mark.parametrize("raw", [b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR\x00\x00", None], ids=["png", "nul-in-yaml"])
def test_binary_file(write, gcs_check, raw):
    raw = raw if raw is not None else paper_text().encode().replace(b"name: paper", b"name: pa\x00per")
    path = write(raw=raw)
    assert_problems(gcs_check(path), path, [Expect(None, ["binary file"])])


def test_non_utf8_file(write, gcs_check):
    raw = paper_text().replace("One virtual leader", "Un leader virtuel \u00e9").encode("latin-1")
    path = write(raw=raw)
    offset = raw.index(b"\xe9")
    assert_problems(gcs_check(path), path, [Expect(None, ["not UTF-8", f"offset {offset}"])])


def test_missing_file(tmp_path, gcs_check):
    path = tmp_path / "nowhere.yaml"
    assert_problems(gcs_check(path), path, [Expect(None, ["no such file"])])


def test_directory(tmp_path, gcs_check):
    assert_problems(gcs_check(tmp_path), tmp_path, [Expect(None, ["is a directory"])])


def test_oversized_file(write, gcs_check):
    path = write(raw=paper_text().encode() + b"#" * (4 * 1024 * 1024) + b"\n")
    assert_problems(gcs_check(path), path, [Expect(None, ["bytes", "at most"])])


def test_utf8_bom_is_accepted(write, gcs_check):
    path = write(raw=b"\xef\xbb\xbf" + paper_text().encode())
    result = gcs_check(path)
    assert result.code == 0, result.err


# -- several problems --------------------------------------------------------------------------------------
def test_two_bad_masses_give_two_lines(write, gcs_check):
    path = write(mutate(paper_data(), {"vehicles[0].mass_kg": -1, "vehicles[2].mass_kg": "heavy"}))
    assert_problems(gcs_check(path), path, [
        Expect("vehicles[0].mass_kg", ["greater than 0"]), Expect("vehicles[2].mass_kg", ["valid number"])])


def test_problems_of_different_kinds_are_all_reported_with_their_lines(write, gcs_check):
    text = paper_text()
    text = replace_once(text, "{id: 1, name: UAV1,", "{id: 1, name: UAV1, mass_kg: -1,")
    text = replace_once(text, "{id: 2, name: UAV2,", "{id: 2, name: UAV2, colour: red,")
    text = replace_once(text, "  duration_s: 31.6", "  duration_s: .inf")
    text = replace_once(text, "center_m: [50, 60, 45]", "center_m: [50, 60]")
    path = write(text=text)
    assert_problems(gcs_check(path), path, [
        Expect("run.duration_s", ["finite"], line_of(text, "duration_s: .inf")),
        Expect("vehicles[0].mass_kg", ["greater than 0"], line_of(text, "UAV1")),
        Expect("vehicles[1].colour", ["unknown key"], line_of(text, "UAV2")),
        Expect("obstacles[2].center_m", ["at least 3"], line_of(text, "Obstacle3")),
    ])


def test_cross_field_problems_are_all_reported(write, gcs_check):
    path = write(mutate(paper_data(), {"formation.pinned": [7], "vehicles[0].position_m": [30, 50, 41],
                                       "disturbance.initial_state": [0, 0, 9]}))
    assert_problems(gcs_check(path), path, [
        Expect("formation.pinned[0]", ["vehicle 7"]),
        Expect("vehicles[0].position_m", ["obstacles[0]"]),
        Expect("disturbance.initial_state", ["outside"]),
    ])


def test_several_files_are_each_reported(write, tmp_path, gcs_check):
    good = MISSION_DIR / "paper.yaml"
    bad = write(mutate(paper_data(), {"vehicles[1].mass_kg": 0}), name="bad.yaml")
    missing = tmp_path / "missing.yaml"
    result = gcs_check(good, bad, missing)
    assert result.code == 1
    assert "Traceback" not in result.out + result.err
    assert result.out.splitlines() == [f"{good}: ok (4 followers, 5 obstacles, 31.6 s at 50 Hz); 5 warnings"]
    warnings, errors = result.err_lines[:5], result.err_lines[5:]
    assert all(line.startswith(f"{good}:") and ": warning: " in line for line in warnings)
    assert errors[0].startswith(f"{bad}:") and "vehicles[1].mass_kg" in errors[0]
    assert errors[1] == f"{missing}: no such file"
    assert len(errors) == 2


# -- output format ----------------------------------------------------------------------------------------------
def test_long_problem_stays_on_one_line_in_a_narrow_terminal(write, gcs_check, monkeypatch):
    monkeypatch.setenv("COLUMNS", "40")
    path = write(mutate(paper_data(), {"observer.ido.Q": [[14, 3, 0], [-18, 3, 0], [0, -10, 10]],
                                       "observer.ido.W": [[30, 4, 0], [-20, 12, 0], [0, -12, 50]]}))
    assert_problems(gcs_check(path), path, [Expect("observer.ido", ["not Metzler", "complex"])])


@pytest.mark.parametrize("target", [100, 1234])
def test_line_numbers_are_printed_as_digits(write, gcs_check, target):
    """``FILE:100:`` must not turn into an emoji (Rich renders ``:100:`` as one unless told not to)."""
    text = replace_once(paper_text(), "{id: 2, name: UAV2,", "{id: 2, name: UAV2, mass_kg: heavy,")
    text = "# padding\n" * (target - line_of(text, "UAV2")) + text
    assert line_of(text, "UAV2") == target
    path = write(text=text)
    result = gcs_check(path)
    assert_problems(result, path, [Expect("vehicles[1].mass_kg", ["valid number"], target)])
    assert result.err_lines[0].startswith(f"{path}:{target}: vehicles[1].mass_kg: ")


def test_problem_lines_through_a_pipe(write):
    """The real command with stderr on a pipe, as in `gcs check m.yaml 2>&1 | grep ...`."""
    path = write(mutate(paper_data(), {"observer.ido": {"W": [[30, 4, 0], [-20, 12, 0], [0, -12, 50]],
                                                        "Q": [[14, 3, 0], [-18, 3, 0], [0, -10, 10]]},
                                       "vehicles[0].colour": "red"}))
    env = {k: v for k, v in os.environ.items() if k not in ("COLUMNS", "FORCE_COLOR")}
    proc = subprocess.run([sys.executable, "-m", "gcs.cli", "check", str(path)], capture_output=True, text=True,
                          env=env, timeout=60)
    assert proc.returncode == 1
    assert proc.stdout == ""
    assert proc.stderr.splitlines() == [f"{path}:{line_of(path.read_text(), 'colour')}: vehicles[0].colour: unknown key"]


def test_problem_lines_of_graph_and_ido_through_a_pipe(write):
    path = write(mutate(paper_data(), {"observer.ido": {"W": [[30, 4, 0], [-20, 12, 0], [0, -12, 50]],
                                                        "Q": [[14, 3, 0], [-18, 3, 0], [0, -10, 10]]},
                                       "formation.edges": [[1, 2], [1, 3]]}))
    env = {k: v for k, v in os.environ.items() if k not in ("COLUMNS", "FORCE_COLOR")}
    proc = subprocess.run([sys.executable, "-m", "gcs.cli", "check", str(path)], capture_output=True, text=True,
                          env=env, timeout=60)
    assert proc.returncode == 1
    assert "Traceback" not in proc.stderr
    lines = proc.stderr.splitlines()
    assert len(lines) == 2, proc.stderr
    text = path.read_text()
    graph_line, graph_key, graph_message = parse_problem(lines[0], str(path))
    assert (graph_key, graph_message) == ("formation.edges",
                                          "no directed spanning tree from the leader: no path reaches UAV4")
    assert graph_line in (None, line_of(text, "edges:"))
    ido_line, ido_key, ido_message = parse_problem(lines[1], str(path))
    assert ido_key == "observer.ido" and ido_message.startswith("invalid IDO design: ") and "not Metzler" in ido_message
    assert ido_line in (None, line_of(text, "ido:"))


# -- the library API behind the commands -----------------------------------------------------------------------------
def test_load_mission_raises_mission_error_with_structured_problems(write):
    text = replace_once(paper_text(), "{id: 2, name: UAV2,", "{id: 2, name: UAV2, mass_kg: 0,")
    path = write(text=text)
    with pytest.raises(MissionError) as info:
        load_mission(path)
    [problem] = info.value.problems
    assert isinstance(problem, Problem)
    assert (problem.file, problem.key, problem.line) == (str(path), "vehicles[1].mass_kg", line_of(text, "UAV2"))
    assert "greater than 0" in problem.message
    assert str(problem) == f"{path}:{problem.line}: vehicles[1].mass_kg: {problem.message}"
    assert str(info.value) == str(problem)


@pytest.mark.parametrize("raw", [b"", b"- 1\n", b"\x00", b"\xff\xfe", b"a: [1\n"],
                         ids=["empty", "list", "nul", "bad-utf8", "syntax"])
def test_load_mission_raises_only_mission_error(write, raw):
    with pytest.raises(MissionError) as info:
        load_mission(write(raw=raw))
    assert len(info.value.problems) == 1
