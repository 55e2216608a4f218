"""Shared fixtures: the shipped missions, flights of them cached per test session, and a Dask client."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from mission import load_mission

MISSIONS = Path(__file__).resolve().parents[1] / "mission"


@pytest.fixture(scope="session")
def mission_dir() -> Path:
    return MISSIONS


def as_ideal(data: dict) -> dict:
    """A mission's data flown by the ideal set-point profile: no aircraft model (so no attitude lag) and no stated
    model error.  For tests whose plant is the ideal point mass (tests/gcs/faulty_link.py's) or that pin it."""
    data["vehicle_defaults"].pop("aircraft", None)
    data["vehicle_defaults"]["setpoint_profile"] = "ideal"
    data["observer"]["ido"].pop("model_error_mps2", None)
    return data


def mission_variant(tmp_path: Path, name: str, ideal: bool = False, **changes) -> Path:
    """Write a copy of a shipped mission with top-level sections updated (dicts merge one level deep);
    ``ideal``: flown by the ideal profile (:func:`as_ideal`)."""
    data = yaml.safe_load((MISSIONS / name).read_text())
    if ideal:
        data = as_ideal(data)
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
    from gcs.flight.flights import COMPARISON, fly_all, metrics_document

    mission = load_mission(MISSIONS / "paper.yaml")
    records = fly_all(mission, COMPARISON)
    return records, metrics_document(mission, records)


@pytest.fixture(scope="session")
def trap_flights():
    from gcs.flight import assemble
    from gcs.flight.flights import fly_all, metrics_document

    mission = load_mission(MISSIONS / "apf-trap.yaml")
    records = fly_all(mission, [assemble.Configuration("cbf", "ido"), assemble.Configuration("apf", "ido")])
    return records, metrics_document(mission, records)


@pytest.fixture(scope="module")
def client():
    """A Dask client on an in-process cluster (one worker, two threads), per test module."""
    from distributed import Client
    with Client(processes=False, n_workers=1, threads_per_worker=2, dashboard_address=None) as c:
        yield c
