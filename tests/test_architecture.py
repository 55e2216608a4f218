"""The house rules of ARCHITECTURE.md, checked on the source: who may import whom.

- plant_sim never imports gcs (a real aircraft knows nothing of its ground station);
- gcs imports plant_sim in exactly one module, the embedded emulator's;
- mission imports neither;
- gcs.control is pure: no sockets, files, clocks, printing or plotting.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def imports(path: Path) -> set[str]:
    """Top-level package names a module imports (absolute imports only; relative stay inside)."""
    tree = ast.parse(path.read_text(), filename=str(path))
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names |= {alias.name.split(".")[0] for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module.split(".")[0])
    return names


def modules(package: str) -> list[Path]:
    found = sorted((ROOT / package).rglob("*.py"))
    assert found, package
    return found


@pytest.mark.parametrize("path", modules("plant_sim"), ids=lambda p: str(p.relative_to(ROOT)))
def test_plant_sim_never_imports_gcs(path):
    assert "gcs" not in imports(path)


def test_gcs_imports_plant_sim_in_one_module_only():
    users = [p.relative_to(ROOT).as_posix() for p in modules("gcs") if "plant_sim" in imports(p)]
    assert users == ["gcs/embedded.py"]


@pytest.mark.parametrize("path", modules("mission"), ids=lambda p: str(p.relative_to(ROOT)))
def test_mission_imports_neither(path):
    assert not {"gcs", "plant_sim"} & imports(path)


@pytest.mark.parametrize("path", modules("gcs/control"), ids=lambda p: str(p.relative_to(ROOT)))
def test_control_math_is_pure(path):
    impure = {"socket", "os", "sys", "io", "pathlib", "subprocess", "logging", "matplotlib", "rich", "pymavlink",
              "yaml", "mission", "threading", "asyncio", "time", "datetime"}
    assert not impure & imports(path)
    source = path.read_text()
    assert "print(" not in source and "open(" not in source


@pytest.mark.parametrize("path", modules("mavwire"), ids=lambda p: str(p.relative_to(ROOT)))
def test_mavwire_imports_none_of_the_programs(path):
    """The MAVLink codec both ends share is a library: it knows no ground station, emulator or mission."""
    assert not {"gcs", "plant_sim", "mission"} & imports(path)
