"""Fixtures for the mission-validation tests: write a mission into tmp_path, run the CLIs in-process."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from gcs import cli as gcs_cli
from plant_sim import cli as plant_cli

from .support import Result


@pytest.fixture
def write(tmp_path: Path):
    """``write(data)`` dumps a dict, ``write(text=...)`` / ``write(raw=...)`` writes as is; returns the path."""

    def _write(data: dict | None = None, *, text: str | None = None, raw: bytes | None = None,
               name: str = "mission.yaml") -> Path:
        path = tmp_path / name
        if raw is not None:
            path.write_bytes(raw)
        elif text is not None:
            path.write_text(text, encoding="utf-8")
        else:
            path.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
        return path

    return _write


@pytest.fixture
def gcs_check(capsys):
    """``gcs_check(*paths)`` runs ``gcs check`` in-process and returns its exit status and output."""

    def _run(*paths) -> Result:
        capsys.readouterr()
        code = gcs_cli.main(["check", *(str(p) for p in paths)])
        out, err = capsys.readouterr()
        return Result(code, out, err)

    return _run


@pytest.fixture
def plant_sim(capsys):
    """``plant_sim(*args)`` runs the ``plant-sim`` command in-process."""

    def _run(*args) -> Result:
        capsys.readouterr()
        code = plant_cli.main([str(a) for a in args])
        out, err = capsys.readouterr()
        return Result(code, out, err)

    return _run
