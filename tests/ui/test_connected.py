"""The page of a real-time flight: ``gcs run --connect ... --ui`` against the plant simulator over UDP."""

from __future__ import annotations

import json
import time
import urllib.request

from tests.conftest import mission_variant
from tests.interop.conftest import free_udp_ports, plant_sim_process
from tests.ui.conftest import Gcs

FLIGHT_S = 5.0


def test_the_page_follows_a_connected_flight(tmp_path):
    """The state the page reads: every vehicle, OFFBOARD and armed, fresh links, a clock in real time."""
    mission = mission_variant(tmp_path, "paper.yaml", run={"duration_s": FLIGHT_S})
    base = free_udp_ports(4)
    urls = [arg for i in range(4) for arg in ("--connect", f"udpin:127.0.0.1:{base + i}")]
    samples = []
    with plant_sim_process(tmp_path / "plant.log", "--base-port", base, mission=mission):
        gcs = Gcs("run", "--avoidance", "cbf", str(mission), "--out", str(tmp_path / "out"), *urls,
                  "--ui", "127.0.0.1:0", "--connect-timeout", "60", cwd=tmp_path)
        try:
            url = gcs.url(timeout_s=60)
            with urllib.request.urlopen(url + "api/scene", timeout=5) as r:
                scene = json.loads(r.read())
            deadline = time.monotonic() + 60
            while gcs.proc.poll() is None and time.monotonic() < deadline:
                try:
                    with urllib.request.urlopen(url + "api/state", timeout=5) as r:
                        doc = json.loads(r.read())
                except OSError:  # the flight ended and its server with it
                    break
                if doc["state"] is not None:
                    samples.append((time.monotonic(), doc["state"]))
                time.sleep(0.1)
            code = gcs.wait(timeout_s=60)
        finally:
            gcs.stop()
    assert code == 0, gcs.stderr
    assert "all vehicles heard" in gcs.stderr and "loop work per tick" in gcs.stderr
    assert [v["id"] for v in scene["vehicles"]] == [1, 2, 3, 4] and len(scene["obstacles"]) > 0
    flying = [(wall, s) for wall, s in samples if s["flying"] and s["t"] > 0.5]
    assert len(flying) > 20
    for _, s in flying:
        assert [v["mode"] for v in s["vehicles"]] == ["OFFBOARD"] * 4
        assert all(v["armed"] and not v["stale"] and v["link_age_s"] < 0.5 for v in s["vehicles"])
    (w0, s0), (w1, s1) = flying[0], flying[-1]
    assert abs((s1["t"] - s0["t"]) - (w1 - w0)) < 0.5  # the page's clock runs at real time
