"""The ground station's side of MAVLink 2 signing, in lockstep against the embedded emulator.

With a key the ground station signs everything, flies a signed fleet
normally, and refuses (and counts, in the link summary) telemetry that is
unsigned or signed with another key.
"""

from __future__ import annotations

from functools import partial

import numpy as np
import pytest

from gcs.flight import assemble
from gcs.flight.embedded import lockstep_pair
from gcs.flight.runner import fly
from gcs.link.errors import LinkError
from gcs.link.network import PipeConnection
from gcs.link.vehicles import Link
from mission import load_mission
from plant_sim.emulator import Emulator
from tests.conftest import MISSIONS, mission_variant

KEY = bytes(range(7, 39))
OTHER_KEY = bytes(range(50, 82))


def test_a_signed_lockstep_flight_flies_as_an_unsigned_one(tmp_path):
    """Pins signing's cost: a signed flight is bit-for-bit the unsigned one, every packet signed and accepted."""
    mission = load_mission(mission_variant(tmp_path, "paper.yaml", run={"duration_s": 3.0}))
    cfg = assemble.Configuration("cbf", "ido")
    runs = {}
    for key in (None, KEY):
        transport, emulator = lockstep_pair(mission, signing_key=key)
        runs[key] = fly(mission, cfg, transport)
        summary = transport.summary()
        transport.close()
        assert summary["signed"] is (key is not None) and summary["rejected_packets"] == {}
        assert all(v.rejected == {} for v in emulator.vehicles)
    vehicle_mav, gcs_mav = emulator.vehicles[0].mav, transport.link.connections[0].mav
    assert vehicle_mav.signing.goodsig_count > 100 and gcs_mav.signing.goodsig_count > 100
    np.testing.assert_allclose(runs[KEY].position, runs[None].position, atol=0)  # signing changes no bit


@pytest.mark.parametrize("vehicle_key, reason", [(None, "unsigned"), (OTHER_KEY, "bad_signature")])
def test_a_signed_ground_station_refuses_foreign_telemetry(vehicle_key, reason):
    """Pins signing on the ground station: telemetry unsigned or signed with another key is refused, no vehicle is
    heard."""
    emulator = Emulator(load_mission(MISSIONS / "paper.yaml"), signing_key=vehicle_key)
    pipes = [PipeConnection(f"pipe:{s}", partial(emulator.receive, i), partial(emulator.outgoing, i))
             for i, s in enumerate(emulator.sysids)]
    for pipe in pipes:
        pipe.sign(KEY)
    link = Link(pipes, [(s, f"UAV{s}") for s in emulator.sysids])
    emulator.advance(0.0)
    with pytest.raises(LinkError, match=r"no answer within 0.2 s from UAV1 \(sysid 1: no heartbeat\)"):
        link.wait_for_vehicles(0.2)
    rejected = link.rejected_packets()
    assert set(rejected) == {reason} and rejected[reason] >= 4 * 9  # every packet due at t = 0
    assert all(np.isnan(v.position).all() for v in link.vehicles.values())
