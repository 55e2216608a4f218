"""Shared fixtures: the shipped missions, and flights of them cached per test session."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from mission import load_mission

MISSIONS = Path(__file__).resolve().parents[1] / "mission"


@pytest.fixture(scope="session")
def mission_dir() -> Path:
    return MISSIONS


def mission_variant(tmp_path: Path, name: str, **changes) -> Path:
    """Write a copy of a shipped mission with top-level sections updated (dicts merge one level deep)."""
    data = yaml.safe_load((MISSIONS / name).read_text())
    for key, value in changes.items():
        if isinstance(value, dict) and isinstance(data.get(key), dict):
            data[key] = {**data[key], **value}
        else:
            data[key] = value
    path = tmp_path / f"{Path(name).stem}-variant.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def tlog_messages(path: Path, limit: int = 500_000) -> list:
    """Every message of a .tlog, read back with pymavlink (its reader sets ``_timestamp``)."""
    from pymavlink import mavutil

    log, out = mavutil.mavlink_connection(str(path)), []
    for _ in range(limit):
        m = log.recv_match()
        if m is None:
            break
        out.append(m)
    log.close()
    return out


@pytest.fixture(scope="session")
def paper_flights():
    """The four configurations of `gcs compare` on the full paper mission, flown once per session."""
    from gcs.flights import COMPARISON, fly_all, metrics_document

    mission = load_mission(MISSIONS / "paper.yaml")
    records = fly_all(mission, COMPARISON)
    return records, metrics_document(mission, records)


@pytest.fixture(scope="session")
def trap_flights():
    from gcs import assemble
    from gcs.flights import fly_all, metrics_document

    mission = load_mission(MISSIONS / "apf-trap.yaml")
    records = fly_all(mission, [assemble.Configuration("cbf", "ido"), assemble.Configuration("apf", "ido")])
    return records, metrics_document(mission, records)
