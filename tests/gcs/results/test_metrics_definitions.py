"""Every key a flown metrics.json writes is defined in gcs.results.metrics.DEFINITIONS, which the file carries."""

from __future__ import annotations

import pytest

from gcs.results.metrics import DEFINITIONS

BY_NAME = {"runs", "followers"}
"""Maps whose keys are names (of configurations, of followers): their entries' keys must be defined."""
CONTAINERS = {"summary"}
"""Defined keys whose own keys are each defined; every other defined key holding a mapping is a group whose
definition covers what it holds (qp, link, input_envelope, ...)."""


def undefined_keys(doc: dict, path: str = "") -> list[str]:
    """The key paths of ``doc`` that neither are defined nor sit under a defined group."""
    out = []
    for key, value in doc.items():
        here = f"{path}.{key}" if path else key
        if key not in DEFINITIONS:
            out.append(here)
            continue
        if key in BY_NAME:
            for name, entry in value.items():
                out += undefined_keys(entry, f"{here}.{name}")
        elif key in CONTAINERS:
            out += undefined_keys(value, here)
    return out


@pytest.fixture(scope="module")
def flown(tmp_path_factory):
    """apf-trap (it names a trapped vehicle) for 2 s in every configuration gcs compare flies."""
    from gcs.flight.flights import COMPARISON, fly_all, metrics_document
    from mission import load_mission
    from tests.conftest import mission_variant

    mission = load_mission(mission_variant(tmp_path_factory.mktemp("trap"), "apf-trap.yaml",
                                           run={"duration_s": 2.0}))
    return metrics_document(mission, fly_all(mission, COMPARISON))


def test_every_key_of_a_flown_metrics_json_is_defined(flown):
    assert "trapped_vehicle" in flown and len(flown["runs"]) == 5
    assert undefined_keys(flown) == []


def test_an_undefined_key_is_found_where_it_sits():
    run = {"avoidance": "cbf", "summary": {"collisions": 0, "new_count": 1},
           "followers": {"UAV1": {"collisions": 0, "qp": {"anything": 1}, "odd_m": 2.0}}}
    assert undefined_keys({"mission": "m", "runs": {"cbf_ido": run}, "extra": {}}) == [
        "runs.cbf_ido.summary.new_count", "runs.cbf_ido.followers.UAV1.odd_m", "extra"]
