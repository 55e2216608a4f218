"""The generated reference pages of the docs (docs/reference/) match the code they are generated from."""

from __future__ import annotations

import typing
from pathlib import Path

import pytest

from mission.schema import Mission
from tools import docs_reference

COMMAND = "python -m tools.docs_reference"


@pytest.mark.parametrize("name", sorted(docs_reference.PAGES))
def test_the_committed_reference_page_is_what_the_code_generates(tmp_path, name):
    docs_reference.write(tmp_path)
    committed = docs_reference.REFERENCE / name
    assert committed.exists(), f"docs/reference/{name} is missing: run `{COMMAND}`"
    assert committed.read_text(encoding="utf-8") == (tmp_path / name).read_text(encoding="utf-8"), (
        f"docs/reference/{name} is stale: run `{COMMAND}` and commit the result")


def test_every_mission_key_has_a_description_for_the_reference():
    """A key added to mission/schema.py without an attribute docstring would show an empty description."""
    bare = [path for path, field in docs_reference.schema_fields(Mission)
            if not field.description and not docs_reference._models_in(field.annotation)
            and not (path.endswith(".kind") and typing.get_origin(field.annotation) is typing.Literal)]
    assert bare == [], f"mission/schema.py fields without a docstring: {bare}"


def test_every_mission_key_is_in_the_reference():
    page = docs_reference.mission_reference()
    for path, _ in docs_reference.schema_fields(Mission):
        section, _, key = path.rpartition(".")
        heading = f"## `{section}`" if section else "## The top level"
        assert heading in page, heading
        table = page.split(heading + "\n", 1)[1].split("\n## ", 1)[0]
        assert f"| `{key}` |" in table, path


def test_units_come_from_the_key_suffix():
    assert docs_reference.unit_of("duration_s") == "s"
    assert docs_reference.unit_of("velocity_mps") == "m/s"
    assert docs_reference.unit_of("input_rate_bound_mps3") == "m/s³"
    assert docs_reference.unit_of("class_k_gain_per_s") == "1/s"
    assert docs_reference.unit_of("latency_ms") == "ms"
    assert docs_reference.unit_of("loss") == ""


def test_a_key_whose_name_carries_no_unit_takes_it_from_the_schema():
    fields = dict(docs_reference.schema_fields(Mission))
    for path, unit in (("formation.position_gain", "1/s"), ("formation.velocity_gain", "1/s"),
                       ('leader.reference (kind: "polynomial").coefficients', "m/sᵏ")):
        assert docs_reference.unit_of(path.rpartition(".")[2], fields[path]) == unit, path
    page = docs_reference.mission_reference()
    assert "| `position_gain` | list of 3 numbers > 0 | 1/s |" in page


def _arguments(parser, out):
    """(command, argument) of every argument of ``parser`` and its subcommands, with its help text."""
    import argparse

    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub in action.choices.values():
                _arguments(sub, out)
        elif not isinstance(action, (argparse._HelpAction, argparse._VersionAction)):
            out.append((parser.prog, action.option_strings[0] if action.option_strings else action.metavar,
                        action.help))
    return out


def test_every_command_line_argument_has_help_text():
    """The CLI reference's meaning column comes from argparse's help: an argument without one is unexplained."""
    from gcs import cli as gcs_cli
    from plant_sim import cli as plant_cli

    arguments = _arguments(gcs_cli.parser(), []) + _arguments(plant_cli.parser(), [])
    assert ("gcs run", "--observer") in {(prog, name) for prog, name, _ in arguments}
    bare = [(prog, name) for prog, name, text in arguments if not text]
    assert bare == [], f"arguments without help=: {bare}"


def test_the_performance_page_holds_the_tables_of_the_committed_bench_document():
    import json

    from tools import performance_table

    doc = json.loads(performance_table.BENCH.read_text(encoding="utf-8"))
    page = performance_table.PAGE.read_text(encoding="utf-8")
    assert performance_table.render(page, doc) == page, (
        "docs/performance.md's tables differ from docs/bench.json: run `python -m tools.performance_table`")


def test_a_missed_target_reads_not_met():
    from tools import performance_table

    row = {"vehicles": 100, "obstacles": 20, "ours_median_ms": 1.4, "ours_p10_ms": 1.0, "ours_p90_ms": 2.0,
           "ours_per_vehicle_us": 14.0, "qp_rows_median": 100, "naive_median_ms": 140.0, "naive_scaled_by": 1,
           "naive_over_ours": 100.0, "ours_safety_median_ms": 0.5, "naive_over_ours_safety": 280.0}
    (first, *_) = performance_table._control_targets([row])
    assert first.endswith("| **not met** |") and "1.400 ms" in first
    (met, *_) = performance_table._control_targets([{**row, "ours_median_ms": 0.9}])
    assert met.endswith("| met |")


def test_merge_takes_another_documents_parts_and_the_page_names_their_machine(tmp_path):
    import json

    from tools import performance_table

    doc = json.loads(performance_table.BENCH.read_text(encoding="utf-8"))
    machine = {**doc["machine"], "cpu": "Other CPU", "load_average_1min": 3.25}
    emulator = [{"vehicles": 1000, "repeats": 5, "steps_per_block": 1000, "step_us": 1000.0,
                 "emulator_median_us": 1200.0, "emulator_min_us": 1100.0, "emulator_max_us": 1500.0,
                 "dynamics_median_us": 400.0, "endpoints_and_telemetry_us": 800.0, "emulator_over_dynamics": 3.0,
                 "packets_per_step": 137.0}]
    merged = performance_table.merge(doc, {"machine": machine, "quick": False, "emulator": emulator})
    assert merged["emulator"] == emulator and merged["control_step"] == doc["control_step"]
    assert merged["merged"]["emulator"] == {"machine": machine, "quick": False}
    text = performance_table.tables(merged)
    assert "Measured apart by `gcs bench --only emulator` (`emulator`): 2 CPUs of `Other CPU`" in text
    assert "load average 3.2 at the start" in text.split("Measured apart", 1)[1]
    row = next(line for line in text.splitlines() if line.startswith("| emulator: 1000 vehicles"))
    assert "1200 us per 1000 us step (1100..1500, 5 blocks)" in row and row.endswith("| **not met** |")
    bench, page = tmp_path / "bench.json", tmp_path / "page.md"
    bench.write_text(json.dumps(doc), encoding="utf-8")
    page.write_text("head\n<!-- bench:begin -->\n<!-- bench:end -->\ntail\n", encoding="utf-8")
    parts = tmp_path / "parts.json"
    parts.write_text(json.dumps({"machine": machine, "emulator": emulator}), encoding="utf-8")
    assert performance_table.main([str(bench), "--page", str(page), "--merge", str(parts)]) == 0
    assert json.loads(bench.read_text(encoding="utf-8"))["emulator"] == emulator and "Other CPU" in page.read_text()
    parts.write_text(json.dumps({"machine": machine}), encoding="utf-8")
    assert performance_table.main([str(bench), "--page", str(page), "--merge", str(parts)]) == 1  # no part


def _layout() -> dict[str, str]:
    """docs/development.md's layout block: each folder's text by its path (``gcs/control``, ``plant_sim``)."""
    page = (docs_reference.ROOT / "docs" / "development.md").read_text(encoding="utf-8")
    block = page.split("## The layout", 1)[1].split("```\n", 2)[1]
    out, top, current = {}, None, None
    for line in block.splitlines():
        indent, words = len(line) - len(line.lstrip()), line.split(None, 1)
        if indent <= 2 and words and words[0].endswith("/"):  # "mission/  ..." or "  flight/  ..."
            name = words[0].rstrip("/")
            top = name if indent == 0 else top
            current = name if indent == 0 else f"{top}/{name}"
            out[current] = words[1] if len(words) > 1 else ""
        elif indent > 2 and current:
            out[current] += " " + line.strip()
        else:  # "  cli.py  ...": a file, not a folder
            current = None
    return out


@pytest.mark.parametrize("folder", ["mission", "plant_sim", "gcs/flight", "gcs/results", "gcs/link", "gcs/control",
                                    "gcs/bench", "gcs/campaign", "tools"])
def test_the_development_layout_names_every_module(folder):
    """gcs/ui's line names the view's parts (the live page, replay, report.html) rather than its modules."""
    import re

    text = _layout()[folder]
    modules = sorted(p.stem for p in (docs_reference.ROOT / folder).glob("*.py") if p.stem != "__init__")
    missing = [m for m in modules if not re.search(rf"\b{m}\b", text)]
    assert modules and missing == [], f"docs/development.md's layout leaves out {folder}/{missing}"


# Where the repository's text names .md files: source, YAML and the docs themselves.
NAMED_IN = ["gcs", "plant_sim", "mission", "mavwire", "tools", "tests", "benchmarks", "campaign", "docs"]
TOP_FILES = ["README.md", "pyproject.toml", "mkdocs.yml", ".ci/run"]
SUFFIXES = {".py", ".yaml", ".yml", ".md", ".toml", ".js", ".html"}
MD_PATH = r"(?<![\w./-])((?:\.\./)*\w[\w./-]*\.md)\b"
WRITTEN = {"report.md", "tables.md"}
"""Files of a results folder (gcs/flight/flights.py writes them), named as such, not files of the repository."""
PLACEHOLDERS = {"docs/PAGE.md", "page.md"}
"""tests/gcs/control/test_docstrings.py's citation pattern, and the page it writes into a temporary folder."""


def _texts():
    root = docs_reference.ROOT
    files = [root / f for f in TOP_FILES] + [p for d in NAMED_IN for p in sorted((root / d).rglob("*"))
                                             if p.suffix in SUFFIXES and p.is_file()]
    for path in files:
        yield path, path.read_text(encoding="utf-8")


def _resolve(name: str, named_in):
    root = docs_reference.ROOT
    for base in (root, root / "docs", root / "docs" / "reference", named_in.parent):
        if (base / name).is_file():
            return base / name
    return None


def test_every_md_file_named_in_the_repository_exists():
    """A page, docstring or comment that sends the reader to a .md file names one the repository has (relative
    to the repository's root, docs/, docs/reference/ or the naming file's folder)."""
    import re

    missing, names = [], 0
    for path, text in _texts():
        for match in re.finditer(MD_PATH, text):
            name = match.group(1)
            names += 1
            if Path(name).name in WRITTEN or name in PLACEHOLDERS:
                continue
            if _resolve(name, path) is None:
                missing.append(f"{path.relative_to(docs_reference.ROOT)}: {name}")
    assert names > 100 and missing == [], "\n".join(missing)


def test_every_section_named_beside_a_page_is_a_heading_of_it():
    """``docs/scheme.md, "The model (5)-(7)"`` (or after README): the quoted section is a heading of that page."""
    import re

    wrong, cited = [], 0
    for path, text in _texts():
        for match in re.finditer(r"(?<![\w./-])((?:\.\./)*\w[\w./-]*\.md|README)\b" + r',\s+"([^"]+)"', text):
            page = _resolve("README.md" if match.group(1) == "README" else match.group(1), path)
            if page is None or page.suffix != ".md":
                continue
            cited += 1
            title = " ".join(match.group(2).split())
            headings = {" ".join(line.lstrip("#").split()) for line in page.read_text(encoding="utf-8").splitlines()
                        if line.startswith("#")}
            if title not in headings:
                wrong.append(f"{path.relative_to(docs_reference.ROOT)}: {match.group(1)}, \"{title}\"")
    assert cited > 10 and wrong == [], "\n".join(wrong)
