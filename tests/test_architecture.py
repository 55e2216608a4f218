"""The house rules of docs/development.md ("The import rules"), checked on the source.

Who may import whom is a set of import-linter contracts in ``pyproject.toml``
(``[tool.importlinter]``), run here and by ``.ci/run``:

- plant_sim never imports gcs (a real aircraft knows nothing of its ground station);
- gcs imports plant_sim in exactly one module, the embedded emulator's;
- mission imports neither; mavwire imports none of the programs;
- gcs.control is pure: no link, runner, sockets, files, clocks, printing or plotting.

import-linter follows ``import`` statements, relative ones included, through
every chain of modules.  What it cannot see is checked here on the syntax tree:
dynamic imports (``importlib``, ``__import__``), which would dodge every
contract, and calls to the I/O builtins (``print``, ``open``, ...) in the
control math, which need no import at all.
"""

from __future__ import annotations

import ast
import os
import re
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("gcs", "plant_sim", "mission", "mavwire")
CONTRACTS = {c["id"]: c for c in tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["importlinter"]["contracts"]}

#: modules of the standard library that import code by name, not by an import statement
DYNAMIC_IMPORTERS = {"importlib", "imp", "runpy", "pkgutil", "zipimport"}
#: parts of importlib that read metadata or package data and import no code
HARMLESS_IMPORTLIB = {"importlib.metadata", "importlib.resources"}
#: builtins that do I/O or run code from text without any import
IMPURE_BUILTINS = {"print", "open", "input", "exec", "eval", "compile", "breakpoint", "__import__"}


def lint_imports(root: Path) -> subprocess.CompletedProcess:
    """Run ``lint-imports`` on the packages and contracts under ``root`` (in a process of its own,
    so that it finds ``root``'s packages, not the ones this test session imported)."""
    env = {**os.environ, "PYTHONPATH": str(root), "COLUMNS": "400", "NO_COLOR": "1"}
    code = "import sys; from importlinter.cli import lint_imports_command; sys.argv[0] = 'lint-imports'; lint_imports_command()"
    return subprocess.run([sys.executable, "-c", code, "--no-cache", "--no-logo"], cwd=root, env=env,
                          capture_output=True, text=True, timeout=120, check=False)


def broken_sections(report: str) -> dict[str, str]:
    """Each broken contract's part of a lint-imports report, by contract id."""
    _, _, broken = report.partition("Broken contracts")
    names = {c["name"]: cid for cid, c in CONTRACTS.items()}
    heads = sorted((broken.find(f"\n{name}\n"), name) for name in names if f"\n{name}\n" in broken)
    ends = [start for start, _ in heads[1:]] + [len(broken)]
    return {names[name]: broken[start:end] for (start, name), end in zip(heads, ends)}


def modules(package: str, root: Path = ROOT) -> list[Path]:
    found = sorted((root / package).rglob("*.py"))
    assert found, package
    return found


def dynamic_imports(path: Path) -> list[str]:
    """Where a module imports code by name at run time, as ``line: what``."""
    found = []
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
        elif isinstance(node, ast.Name) and node.id in {"__import__", "import_module"}:
            found.append(f"{node.lineno}: {node.id}")
            continue
        elif isinstance(node, ast.Attribute) and node.attr in {"__import__", "import_module"}:
            found.append(f"{node.lineno}: .{node.attr}")
            continue
        else:
            continue
        for name in names:
            if name.split(".")[0] in DYNAMIC_IMPORTERS and not any(
                    name == ok or name.startswith(ok + ".") for ok in HARMLESS_IMPORTLIB):
                found.append(f"{node.lineno}: import {name}")
                break
    return found


def impure_calls(path: Path) -> list[str]:
    """Calls of the I/O and code-running builtins in a module, as ``line: name``."""
    tree = ast.parse(path.read_text(), filename=str(path))
    return [f"{node.lineno}: {node.func.id}" for node in ast.walk(tree)
            if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id in IMPURE_BUILTINS]


def test_import_contracts_hold():
    """lint-imports keeps every contract of pyproject.toml (plant, mission, mavwire, embedded, control)."""
    run = lint_imports(ROOT)
    assert run.returncode == 0, run.stdout + run.stderr
    assert f"Contracts: {len(CONTRACTS)} kept, 0 broken." in run.stdout


def test_control_contract_names_every_other_part_of_gcs():
    """The purity contract lists the rest of the ground station module by module: a new module of
    gcs must be added to it (or the contract would let gcs.control import it)."""
    parts = {p.stem for p in (ROOT / "gcs").glob("*.py") if p.stem != "__init__"}
    parts |= {p.parent.name for p in (ROOT / "gcs").glob("*/__init__.py")}
    expected = {f"gcs.{name}" for name in parts - {"control"}}
    assert expected <= set(CONTRACTS["control-is-pure"]["forbidden_modules"])


@pytest.mark.parametrize("path", [p for package in PACKAGES for p in modules(package)],
                         ids=lambda p: str(p.relative_to(ROOT)))
def test_no_dynamic_imports(path):
    """No module imports code by name (importlib, __import__): such an import dodges the contracts."""
    assert dynamic_imports(path) == []


@pytest.mark.parametrize("path", modules("gcs/control"), ids=lambda p: str(p.relative_to(ROOT)))
def test_control_math_calls_no_io_builtins(path):
    """gcs.control neither prints, opens files, reads input nor runs code from text."""
    assert impure_calls(path) == []


#: planted imports: (file, line appended, contract that must break, edge lint-imports must name)
PLANTS = [
    ("gcs/control/steps.py", "from ..link import network", "control-is-pure", "gcs.control.steps -> gcs.link.network"),
    ("gcs/control/steps.py", "from ..flight import embedded", "control-is-pure", "gcs.control.steps -> gcs.flight.embedded"),
    ("gcs/control/steps.py", "import time", "control-is-pure", "gcs.control.steps -> time"),
    ("gcs/control/formation.py", "import matplotlib.pyplot", "control-is-pure", "gcs.control.formation -> matplotlib"),
    ("plant_sim/scenario.py", "import gcs.flight.runner", "plant-never-imports-gcs", "plant_sim.scenario -> gcs.flight.runner"),
    ("mission/signing.py", "from plant_sim import dynamics", "mission-imports-neither", "mission.signing -> plant_sim.dynamics"),
    ("mavwire/__init__.py", "import mission", "mavwire-is-a-library", "mavwire -> mission"),
    ("gcs/results/report.py", "from plant_sim import loiter", "gcs-imports-plant-only-in-embedded", "gcs.results.report -> plant_sim.loiter"),
    ("gcs/results/metrics.py", "from ..link import vehicles", "gcs-layers", "gcs.results.metrics -> gcs.link.vehicles"),
]


@pytest.fixture(scope="module")
def planted(tmp_path_factory) -> tuple[Path, subprocess.CompletedProcess]:
    """A copy of the packages with every plant of PLANTS in it, and lint-imports' report on it."""
    root = tmp_path_factory.mktemp("planted")
    for package in PACKAGES:
        shutil.copytree(ROOT / package, root / package, ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(ROOT / "pyproject.toml", root)
    for file, line, _, _ in PLANTS:
        with open(root / file, "a") as f:
            f.write(f"\n{line}\n")
    plant = root / "plant_sim" / "loiter.py"
    plant.write_text(plant.read_text() + '\nimport importlib\n_runner = importlib.import_module("gcs.flight.runner")\n')
    return root, lint_imports(root)


def test_every_contract_fails_on_a_planted_import(planted):
    _, run = planted
    assert run.returncode != 0
    assert "Contracts: 0 kept" in run.stdout, run.stdout
    sections = broken_sections(run.stdout)
    assert set(sections) == set(CONTRACTS)


@pytest.mark.parametrize("file, line, contract, edge", PLANTS, ids=[f"{p[0]}: {p[1]}" for p in PLANTS])
def test_planted_import_is_named_under_its_contract(planted, file, line, contract, edge):
    _, run = planted
    section = broken_sections(run.stdout).get(contract, "")
    assert re.search(rf"^-\s+{re.escape(edge)} \(l\.\d+\)$", section, re.MULTILINE), section


def test_planted_dynamic_import_is_found(planted):
    """``importlib.import_module("gcs.flight.runner")`` in plant_sim is invisible to import-linter; the
    syntax check finds both the import of importlib and the call."""
    root, _ = planted
    found = dynamic_imports(root / "plant_sim" / "loiter.py")
    assert [f.split(": ")[1] for f in found] == ["import importlib", ".import_module"]


def test_planted_io_builtin_is_found(tmp_path):
    module = tmp_path / "step.py"
    module.write_text("def step(x):\n    print(x)\n    with open('log') as f:\n        return f\n")
    assert impure_calls(module) == ["2: print", "3: open"]
