"""gcs replay reads tlogs of any MAVLink vehicle: GLOBAL_POSITION_INT as well as LOCAL_POSITION_NED."""

from __future__ import annotations

import math
import socket
import struct

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from gcs import cli
from gcs.link.enums import MAIN_AUTO, MAIN_OFFBOARD, SUB_LOITER, px4_custom_mode
from gcs.ui.replay import EARTH_RADIUS_M, Player, ReplayError, read_tlog, replay_scene
from gcs.ui.snapshot import Publisher

LAT0, LON0 = 47.397742, 8.545594  # degrees


def _tlog(path, messages):
    """A tlog of (seconds, sysid, message): 8-byte big-endian microseconds, then the packet."""
    with open(path, "wb") as fh:
        for t, sysid, msg in messages:
            mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=1)
            fh.write(struct.pack(">Q", int((1_700_000_000 + t) * 1e6)) + msg.pack(mav))


def _heartbeat(main, sub=0, armed=True):
    flags = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (mavlink.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0)
    return mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_FIXED_WING, mavlink.MAV_AUTOPILOT_PX4, flags,
                                             px4_custom_mode(main, sub), mavlink.MAV_STATE_ACTIVE, 3)


def _global(t, north_m, east_m, up_m):
    lat = LAT0 + math.degrees(north_m / EARTH_RADIUS_M)
    lon = LON0 + math.degrees(east_m / (EARTH_RADIUS_M * math.cos(math.radians(LAT0))))
    return mavlink.MAVLink_global_position_int_message(int(t * 1e3), round(lat * 1e7), round(lon * 1e7),
                                                       round((500 + up_m) * 1e3), round(up_m * 1e3), 1500, 0, -100, 0)


def test_a_vehicle_sending_global_positions_replays_in_a_local_frame(tmp_path):
    path = tmp_path / "px4.tlog"
    messages = [(0.0, 7, _heartbeat(MAIN_OFFBOARD))]
    messages += [(0.1 * k, 7, _global(0.1 * k, 15.0 * 0.1 * k, 0.0, 1.0 * 0.1 * k)) for k in range(51)]
    messages += [(2.0, 7, _heartbeat(MAIN_OFFBOARD)), (3.0, 7, _heartbeat(MAIN_AUTO, SUB_LOITER))]
    _tlog(path, messages)
    rec = read_tlog(path)
    track = rec.tracks[7]
    assert rec.duration_s == pytest.approx(5.0)
    np.testing.assert_allclose(track.p[-1], [0.0, 75.0, 5.0], atol=0.05)  # east, north, up about the first fix
    np.testing.assert_allclose(track.v[0], [0.0, 15.0, 1.0])  # NED cm/s to ENU m/s
    assert [text for _, text in rec.events] == ["sysid 7 mode HOLD"]
    publisher = Publisher(replay_scene(rec, None, "px4"))
    player = Player(rec, publisher, None)
    row = player.state(2.55)["vehicles"][0]
    assert row["mode"] == "OFFBOARD" and row["armed"] and not row["stale"]
    np.testing.assert_allclose(row["pos"][1], 37.5, atol=0.1)
    assert player.state(4.0)["vehicles"][0]["mode"] == "HOLD"
    player.control("seek", t=1.0)
    assert publisher.latest.state["t"] == 1.0
    with pytest.raises(ValueError, match="unknown replay action"):
        player.control("rewind")


def test_a_tlog_without_positions_is_one_clear_error(tmp_path, capsys):
    path = tmp_path / "empty.tlog"
    _tlog(path, [(0.0, 7, _heartbeat(MAIN_OFFBOARD))])
    with pytest.raises(ReplayError, match="empty.tlog: no LOCAL_POSITION_NED or GLOBAL_POSITION_INT"):
        read_tlog(path)
    assert cli.main(["replay", str(path), "--ui", "127.0.0.1:0"]) == 1
    assert capsys.readouterr().err == f"gcs: {path}: no LOCAL_POSITION_NED or GLOBAL_POSITION_INT from any vehicle\n"
    assert cli.main(["replay", str(tmp_path / "missing.tlog"), "--ui", "0"]) == 1
    assert "missing.tlog: no such tlog" in capsys.readouterr().err


def test_ui_flags_are_checked_before_anything_flies(capsys):
    for argv, message in ((["run", "m.yaml", "--ui-control"], "--ui-control needs --ui"),
                          (["run", "m.yaml", "--ui", "host:port"], "the port 'port' is not a number"),
                          (["run", "m.yaml", "--pace", "0"], "must be a positive factor"),
                          (["run", "m.yaml", "--pace", "1", "--connect", "udpin:0.0.0.0:14540"], "--pace is for")):
        with pytest.raises(SystemExit) as exc:
            cli.main(argv)
        assert exc.value.code == 2
        assert message in capsys.readouterr().err


def test_a_port_taken_is_one_clear_error(tmp_path, capfd):
    path = tmp_path / "px4.tlog"
    _tlog(path, [(0.1 * k, 7, _global(0.1 * k, 1.5 * k, 0.0, 0.0)) for k in range(5)])
    with socket.create_server(("127.0.0.1", 0)) as taken:
        port = taken.getsockname()[1]
        assert cli.main(["replay", str(path), "--ui", f"127.0.0.1:{port}"]) == 1
    err = capfd.readouterr().err
    assert err == f"gcs: --ui 127.0.0.1:{port}: the page's server cannot listen there: Address already in use\n"


def _ardupilot_heartbeat(custom_mode=10, armed=True):
    flags = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (mavlink.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0)
    return mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_FIXED_WING, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, flags,
                                             custom_mode, mavlink.MAV_STATE_ACTIVE, 3)


def _local(t, north_m, east_m, up_m):
    return mavlink.MAVLink_local_position_ned_message(int(t * 1e3), north_m, east_m, -up_m, 12.0, 0.0, -0.5)


def test_a_vehicle_sending_both_is_replayed_from_its_local_positions_alone(tmp_path):
    """Another autopilot's tlog: LOCAL_POSITION_NED and GLOBAL_POSITION_INT (the global one first); every
    position comes from LOCAL_POSITION_NED's frame, none from the other.  Its messages are events."""
    path = tmp_path / "ardupilot.tlog"
    messages = [(0.0, 3, _ardupilot_heartbeat()), (0.0, 3, _global(0.0, 0.0, 0.0, 0.0))]
    for k in range(1, 31):
        t = 0.1 * k
        messages.append((t, 3, _global(t, 12.0 * t, 0.0, 0.5 * t)))  # about the first fix
        messages.append((t + 0.01, 3, _local(t, 100.0 + 12.0 * t, -40.0, 80.0 + 0.5 * t)))  # about the home
    messages.append((1.5, 3, mavlink.MAVLink_statustext_message(mavlink.MAV_SEVERITY_INFO, b"Reached waypoint #2")))
    messages.append((2.0, 3, _ardupilot_heartbeat(custom_mode=11)))
    _tlog(path, messages)
    rec = read_tlog(path)
    track = rec.tracks[3]
    assert len(track.t) == 30 and track.t[0] == pytest.approx(0.0)  # time 0: its first position (no arming)
    np.testing.assert_allclose(track.p[:, 0], -40.0, atol=1e-4)  # east, in the local frame throughout
    np.testing.assert_allclose(track.p[-1], [-40.0, 100.0 + 36.0, 81.5], atol=1e-3)
    np.testing.assert_allclose(track.v[0], [0.0, 12.0, 0.5], atol=1e-6)
    assert [text for _, text in rec.events] == ["sysid 3 says: Reached waypoint #2", "sysid 3 mode RTL"]
    row = Player(rec, Publisher(replay_scene(rec, None, "ardupilot")), None).state(1.0)["vehicles"][0]
    assert row["mode"] == "AUTO" and row["armed"]  # ArduPlane's name for custom mode 10
    np.testing.assert_allclose(row["pos"], [-40.0, 100.0 + 12.0 * 1.1, 80.0 + 0.5 * 1.1], atol=1e-3)
