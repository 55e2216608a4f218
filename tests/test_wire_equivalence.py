"""Going over MAVLink changes a lockstep flight only by the wire's float32 quantisation."""

import numpy as np
import pytest

from gcs.flight import assemble
from gcs.flight.embedded import lockstep_transport
from gcs.flight.runner import fly
from mission import load_mission
from tests.conftest import mission_variant
from tests.wire_baseline import DirectTransport


@pytest.mark.parametrize("name, position_tol", [("paper.yaml", 5e-5), ("cruise.yaml", 1e-3)])
def test_mavlink_lockstep_matches_the_direct_plant(tmp_path, name, position_tol):
    mission = load_mission(mission_variant(tmp_path, name, run={"duration_s": 12.0}))
    cfg = assemble.Configuration("cbf", "ido")
    direct = fly(mission, cfg, DirectTransport(mission))
    transport = lockstep_transport(mission)
    wire = fly(mission, cfg, transport)
    transport.close()
    np.testing.assert_allclose(wire.time, direct.time, atol=1e-9)
    np.testing.assert_allclose(wire.position, direct.position, atol=position_tol)
    np.testing.assert_allclose(wire.disturbance, direct.disturbance, atol=1e-6)  # DIST is float32
    scale = np.abs(direct.ido_upper - direct.ido_lower).max()
    np.testing.assert_allclose(wire.ido_lower, direct.ido_lower, atol=1e-3 * scale)
    # and the differences are the wire's, not zero: the runs are not the same path twice
    assert np.abs(wire.position - direct.position).max() > 0
