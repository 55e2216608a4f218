"""Offboard loss over real UDP, with a pymavlink client: the vehicle falls back to HOLD and warns."""

from __future__ import annotations

import time

from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink
from scipy.spatial.transform import Rotation

from .conftest import plant_sim_thread

HOLD_MODE, OFFBOARD_MODE = 4 << 16 | 3 << 24, 6 << 16
LOSS_TIMEOUT_S = 1.0  # paper.yaml keeps the default offboard_loss_timeout_s


def recv(conn, kind, accept=lambda m: True, timeout: float = 3.0):
    """The first message of type(s) ``kind`` that ``accept`` takes within ``timeout`` s, or None."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        msg = conn.recv_match(type=kind, blocking=True, timeout=max(0.0, end - time.monotonic()))
        if msg is not None and accept(msg):
            return msg
    return None


def command(conn, cmd: int, *params: float):
    params = [*params, *[0.0] * (7 - len(params))]
    conn.mav.command_long_send(1, 1, cmd, 0, *params)
    ack = recv(conn, "COMMAND_ACK", lambda m: m.command == cmd)
    assert ack is not None, f"no COMMAND_ACK for {cmd}"
    return ack.result


def set_point(conn) -> None:
    x, y, z, w = Rotation.from_euler("ZYX", [0.8, 0.1, 0.2]).as_quat()
    conn.mav.set_attitude_target_send(0, 1, 1, 0, [w, x, y, z], 0.0, 0.0, 0.0, 0.4)


def test_offboard_loss_over_udp_falls_back_to_hold(base_port):
    """Pins the offboard failsafe over real UDP: set-points stop, the armed vehicle is in HOLD within the loss
    timeout and warns."""
    with plant_sim_thread(base_port):
        conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{base_port}", source_system=255, source_component=190)
        try:
            assert conn.wait_heartbeat(timeout=5) is not None
            assert command(conn, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0, 100_000) == mavlink.MAV_RESULT_ACCEPTED
            for _ in range(10):  # 20 Hz, before the switch, as PX4 wants
                set_point(conn)
                time.sleep(0.05)
            assert command(conn, mavlink.MAV_CMD_DO_SET_MODE, 129, 6) == mavlink.MAV_RESULT_ACCEPTED
            assert command(conn, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mavlink.MAV_RESULT_ACCEPTED
            set_point(conn)
            stopped = time.monotonic()
            assert recv(conn, "HEARTBEAT", lambda m: m.custom_mode == OFFBOARD_MODE, 0.5) is not None
            texts = []
            hold = recv(conn, ["HEARTBEAT", "STATUSTEXT"],
                        lambda m: texts.append(m) if m.get_type() == "STATUSTEXT" else m.custom_mode == HOLD_MODE,
                        stopped + LOSS_TIMEOUT_S + 0.5 - time.monotonic())
            assert hold is not None, "no HOLD heartbeat within offboard_loss_timeout_s + 0.5 s"
            assert time.monotonic() - stopped >= LOSS_TIMEOUT_S - 0.05
            assert hold.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        finally:
            conn.close()
    assert [t.severity for t in texts] == [mavlink.MAV_SEVERITY_WARNING]
    assert "Offboard lost" in texts[0].text
