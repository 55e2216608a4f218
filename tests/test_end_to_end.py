"""Hardware-in-the-loop style: `plant-sim` in one process, `gcs run --connect` in another, over UDP.

The shortened paper mission is flown in real time.  Everything runs on
127.0.0.1; both processes are bounded in time and stopped in ``finally``.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time

import pytest
from pymavlink.dialects.v20 import common as mavlink

from gcs.link.enums import px4_mode_name
from gcs.link.network import UrlConnection
from gcs.link.vehicles import Link
from tests.conftest import mission_variant, tlog_messages
from tests.interop.conftest import free_udp_ports, plant_sim_process, stop

FLIGHT_S = 6.0


def held_at_the_end(tlog) -> set[int]:
    """The vehicles that the ground station sent to HOLD (AUTO.LOITER) and that accepted, from a tlog.

    Each vehicle accepts two DO_SET_MODE in a flight: OFFBOARD, then HOLD.
    """
    asked, accepted = set(), {}
    for m in tlog_messages(tlog):
        kind = m.get_type()
        if kind == "COMMAND_LONG" and m.command == mavlink.MAV_CMD_DO_SET_MODE and (m.param2, m.param3) == (4, 3):
            asked.add(m.target_system)
        if kind == "COMMAND_ACK" and m.command == mavlink.MAV_CMD_DO_SET_MODE and m.result == mavlink.MAV_RESULT_ACCEPTED:
            accepted[m.get_srcSystem()] = accepted.get(m.get_srcSystem(), 0) + 1
    return {s for s in asked if accepted.get(s) == 2}


@pytest.fixture
def short_paper(tmp_path):
    return mission_variant(tmp_path, "paper.yaml", run={"duration_s": FLIGHT_S})


def test_real_time_flight_over_udp_keeps_the_guarantees(short_paper, tmp_path):
    base = free_udp_ports(4)
    out = tmp_path / "out"
    urls = [arg for i in range(4) for arg in ("--connect", f"udpin:127.0.0.1:{base + i}")]
    with plant_sim_process(tmp_path / "plant.log", "--base-port", base, mission=short_paper):
        gcs = subprocess.run([sys.executable, "-m", "gcs.cli", "run", "--avoidance", "cbf", str(short_paper), "--out", str(out), *urls],
                             capture_output=True, text=True, timeout=90)
    assert gcs.returncode == 0, gcs.stderr
    assert "all vehicles heard" in gcs.stderr and "vehicles sent to HOLD" in gcs.stderr
    assert f"gcs: live log in {tmp_path / 'out.inflight'}" in gcs.stderr and not (tmp_path / "out.inflight").exists()
    doc = json.loads((out / "metrics.json").read_text())
    run = doc["runs"]["cbf_ido"]
    assert doc["complete"] is True and run["summary"]["collisions"] == 0
    for name, follower in run["followers"].items():
        assert follower["ido_coverage"] == [1.0, 1.0, 1.0], name  # every sample, every axis, from t = 0
    assert run["summary"]["final_slot_error_max_m"] < 0.1
    link = run["link"]
    assert link["mode"] == "real time" and link["vehicles_lost"] == [] and link["setpoint_delay_ms"]["p50"] > 0
    assert "flew over MAVLink, real time" in (out / "report.md").read_text()

    counts = {}
    for m in tlog_messages(out / "cbf_ido.tlog"):
        counts[m.get_type()] = counts.get(m.get_type(), 0) + 1
    rate = 50
    assert counts["SET_ATTITUDE_TARGET"] >= 4 * rate * (FLIGHT_S + 1.0)  # the flight and the 1 s before OFFBOARD
    assert counts["LOCAL_POSITION_NED"] >= 4 * rate * FLIGHT_S
    assert held_at_the_end(out / "cbf_ido.tlog") == {1, 2, 3, 4}


def test_link_faults_act_on_a_real_udp_link_too(short_paper, tmp_path):
    """--link-faults and --outage over UDP: packets drop both ways, the cut vehicle fails safe into HOLD
    (seen from the ground station, whose downlink still works) and is asked back into OFFBOARD."""
    base = free_udp_ports(4)
    out = tmp_path / "out"
    urls = [arg for i in range(4) for arg in ("--connect", f"udpin:127.0.0.1:{base + i}")]
    with plant_sim_process(tmp_path / "plant.log", "--base-port", base, mission=short_paper):
        gcs = subprocess.run([sys.executable, "-m", "gcs.cli", "run", "--avoidance", "cbf", str(short_paper), "--out", str(out), *urls,
                              "--link-faults", "loss=0.05,seed=3", "--outage", "3:1:2.5:uplink"],
                             capture_output=True, text=True, timeout=90)
    assert gcs.returncode == 0, gcs.stderr
    run = json.loads((out / "metrics.json").read_text())["runs"]["cbf_ido"]
    packets = run["link"]["faults"]["packets"]
    assert packets["uplink dropped (loss)"] > 20 and packets["downlink dropped (loss)"] > 50
    assert packets["uplink dropped (outage)"] > 50  # UAV3's set-points and commands of those 2.5 s
    assert "UAV3 (sysid 3) is in HOLD: asking it to switch to OFFBOARD again" in gcs.stderr, gcs.stderr
    modes = [px4_mode_name(m.custom_mode) for m in tlog_messages(out / "cbf_ido.tlog")
             if m.get_type() == "HEARTBEAT" and m.get_srcSystem() == 3]
    first = modes.index("OFFBOARD")
    failsafe = "UAV3 (sysid 3) says: Offboard lost" in gcs.stderr
    assert failsafe or "HOLD" in modes[first:], (modes, gcs.stderr)  # in HOLD for 1.5 s: a heartbeat or the text
    events = run["events"]
    assert any("UAV3 lost: taken out of the formation graph" in e for e in events), events
    assert any("UAV3 back: rejoins the formation graph" in e for e in events), events
    assert not [e for e in events if "taken out of the formation graph" in e and "UAV3" not in e], events
    assert run["summary"]["collisions"] == 0


def test_a_silenced_vehicle_is_marked_lost_within_3_5_s(short_paper, tmp_path):
    base = free_udp_ports(1)
    events = []
    with plant_sim_process(tmp_path / "plant.log", "--base-port", base, mission=short_paper) as plant:
        link = Link([UrlConnection(f"udpin:127.0.0.1:{base}")], [(1, "UAV1")], on_event=events.append)
        try:
            link.wait(lambda: link.vehicles[1].heartbeat_at is not None, 10.0)
            assert link.vehicles[1].heartbeat_at is not None, "no heartbeat from plant-sim"
            plant.terminate()
            plant.wait(timeout=5)
            silenced = time.monotonic()
            link.wait(lambda: link.vehicles[1].lost, 5.0)
            assert link.vehicles[1].lost
            assert time.monotonic() - silenced <= 3.5
            assert events[-1].startswith("UAV1 (sysid 1) lost: no heartbeat for 3.")
        finally:
            link.close()


def test_connect_without_vehicles_is_one_clear_error(short_paper, tmp_path):
    base = free_udp_ports(1)
    gcs = subprocess.run([sys.executable, "-m", "gcs.cli", "run", "--avoidance", "cbf", str(short_paper), "--out", str(tmp_path / "o"),
                          "--connect", f"udpin:127.0.0.1:{base}", "--connect-timeout", "1"],
                         capture_output=True, text=True, timeout=60)
    assert gcs.returncode == 1
    last = gcs.stderr.strip().splitlines()[-1]
    assert last.startswith("gcs: no answer within") and "UAV1 (sysid 1: no heartbeat)" in last
    assert "Traceback" not in gcs.stderr and not (tmp_path / "o").exists()


def test_ctrl_c_in_a_real_time_flight_holds_the_vehicles_and_keeps_what_was_flown(short_paper, tmp_path):
    import signal

    base = free_udp_ports(4)
    out, err = tmp_path / "out", tmp_path / "gcs.err"
    urls = [arg for i in range(4) for arg in ("--connect", f"udpin:127.0.0.1:{base + i}")]
    with plant_sim_process(tmp_path / "plant.log", "--base-port", base, mission=short_paper), open(err, "w") as fh:
        gcs = subprocess.Popen([sys.executable, "-m", "gcs.cli", "run", "--avoidance", "cbf", str(short_paper), "--out", str(out), *urls],
                               stdout=subprocess.DEVNULL, stderr=fh)
        try:
            deadline = time.monotonic() + 30
            while "all vehicles heard" not in err.read_text() and time.monotonic() < deadline:
                time.sleep(0.1)
            time.sleep(3.0)  # the 1 s before OFFBOARD, then about 2 s of flight
            gcs.send_signal(signal.SIGINT)
            status = gcs.wait(timeout=60)
        finally:
            stop(gcs)
    assert status == 130, err.read_text()
    doc = json.loads((out / "metrics.json").read_text())
    assert doc["complete"] is False and doc["runs"]["cbf_ido"]["complete"] is False
    assert held_at_the_end(out / "cbf_ido.tlog") == {1, 2, 3, 4}
    assert "vehicles sent to HOLD" in err.read_text() and "Traceback" not in err.read_text()
    assert not list(tmp_path.glob("out.inflight*"))  # the results hold what the live log had
