"""MAVLink 2 signing in real time over UDP: plant-sim with a key, the ground station with the same key.

Everything runs on 127.0.0.1, bounded in time, and is stopped in ``finally``.
"""

from __future__ import annotations

import json
import socket
import subprocess
import sys
import time

from pymavlink.dialects.v20 import common as mavlink

from gcs.link.network import UrlConnection
from gcs.link.vehicles import Link
from tests.conftest import mission_variant, tlog_messages
from tests.interop.conftest import free_udp_ports, plant_sim_process, plant_sim_thread

KEY = bytes(range(33, 65))
ARM = mavlink.MAV_CMD_COMPONENT_ARM_DISARM


def test_an_unsigned_client_neither_commands_nor_takes_the_link_of_a_signed_vehicle(base_port):
    """Pins signing over real UDP: an unsigned client neither commands a signed vehicle nor takes its link."""
    with plant_sim_thread(base_port, signing_key=KEY) as server:
        vehicle_port = server.ports(0)[0]
        attacker = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        attacker.bind(("127.0.0.1", 0))
        attacker.settimeout(0.3)
        link = Link([UrlConnection(f"udpin:127.0.0.1:{base_port}")], [(1, "UAV1")])
        link.connections[0].sign(KEY)
        try:
            assert link.wait(lambda: link.vehicles[1].heartbeat_at is not None, 5.0), "no signed heartbeat"
            mav = mavlink.MAVLink(None, 255, 190)
            for k in range(5):
                attacker.sendto(mav.command_long_encode(1, 1, ARM, k, 1, 0, 0, 0, 0, 0, 0).pack(mav), ("127.0.0.1",
                                                                                                      vehicle_port))
                time.sleep(0.05)
            time.sleep(0.2)
            assert not server.emulator.armed(0) and server.emulator.vehicles[0].rejected["unsigned"] == 5
            assert server.links[0].peer in (None, ("127.0.0.1", base_port))  # never the attacker's address
            try:
                heard = attacker.recv(2048)
            except TimeoutError:
                heard = b""
            assert heard == b""
            link.require(1, ARM, [1], "arming")  # the signed ground station gets through at once
            assert server.emulator.armed(0) and link.connections[0].rejected == {}
            link.require(1, ARM, [0], "disarming")
        finally:
            link.close()
            attacker.close()


def test_a_signed_real_time_flight_over_udp(tmp_path):
    """Pins signing over real UDP, its other side: a signed real-time flight flies with no packet refused."""
    mission = mission_variant(tmp_path, "paper.yaml", run={"duration_s": 4.0})
    key_file = tmp_path / "key.hex"
    key_file.write_text(KEY.hex() + "\n")
    key_file.chmod(0o600)
    base = free_udp_ports(4)
    out = tmp_path / "out"
    urls = [arg for i in range(4) for arg in ("--connect", f"udpin:127.0.0.1:{base + i}")]
    log = tmp_path / "plant.log"
    with plant_sim_process(log, "--base-port", base, "--signing-key-file", key_file, mission=mission):
        gcs = subprocess.run([sys.executable, "-m", "gcs.cli", "run", "--avoidance", "cbf", str(mission), "--out", str(out), *urls,
                              "--signing-key-file", str(key_file)], capture_output=True, text=True, timeout=90)
    assert gcs.returncode == 0, gcs.stderr
    assert "all vehicles heard" in gcs.stderr
    doc = json.loads((out / "metrics.json").read_text())
    run = doc["runs"]["cbf_ido"]
    assert doc["complete"] is True and run["link"]["signed"] is True and run["link"]["rejected_packets"] == {}
    armed = {m.get_srcSystem() for m in tlog_messages(out / "cbf_ido.tlog") if m.get_type() == "COMMAND_ACK"
             and m.command == ARM and m.result == mavlink.MAV_RESULT_ACCEPTED}
    assert armed == {1, 2, 3, 4}  # every vehicle took the signed commands
    assert "rejected" not in log.read_text()  # plant-sim lists what it rejected when it stops
    for text in (gcs.stderr, log.read_text(), (out / "metrics.json").read_text(), (out / "report.md").read_text()):
        assert KEY.hex() not in text.lower()
