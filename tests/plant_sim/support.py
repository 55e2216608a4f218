"""A pymavlink ground station that talks to an in-process Emulator through receive/outgoing."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import yaml
from pymavlink.dialects.v20 import common as mavlink
from scipy.spatial.transform import Rotation

from mission import Mission, load_mission

MISSIONS = Path(__file__).resolve().parents[2] / "mission"
GCS_SYSID, GCS_COMPID = 255, 190


def paper():
    return load_mission(MISSIONS / "paper.yaml")


def cruise():
    return load_mission(MISSIONS / "cruise.yaml")


def cruise_ideal():
    """cruise.yaml flown by the ideal profile: its point mass without the aircraft model, whose attitude is the
    wind frame's (course, flight path, bank), and its HOLD loiter at the default cruise speed."""
    data = yaml.safe_load((MISSIONS / "cruise.yaml").read_text())
    for key in ("aircraft", "cruise_speed_mps"):  # the HOLD loiter at the default 15 m/s, as the recorded bytes have
        data["vehicle_defaults"].pop(key)
    data["vehicle_defaults"]["setpoint_profile"] = "ideal"
    mission = Mission.model_validate(data)
    assert not mission.problems()
    return mission


def quaternion(roll=0.0, pitch=0.0, yaw=0.0) -> list[float]:
    """[w, x, y, z] of FRD/NED Euler angles."""
    x, y, z, w = Rotation.from_euler("ZYX", [yaw, pitch, roll]).as_quat()
    return [w, x, y, z]


class GroundStation:
    """Crafts packets with pymavlink, feeds them to an Emulator and parses what comes back."""

    def __init__(self, emulator):
        self.emulator = emulator
        self.mav = mavlink.MAVLink(file=None, srcSystem=GCS_SYSID, srcComponent=GCS_COMPID)

    def send(self, index: int, msg) -> None:
        self.emulator.receive(index, msg.pack(self.mav))
        self.mav.seq = (self.mav.seq + 1) % 256

    def read(self, index: int) -> list:
        """Messages vehicle ``index`` sent since the last read; each packet must hold exactly one."""
        parser = mavlink.MAVLink(file=None)
        out = []
        for packet in self.emulator.outgoing(index):
            msgs = parser.parse_buffer(packet)
            assert msgs is not None and len(msgs) == 1, packet
            out.append(msgs[0])
        return out

    def command(self, index: int, command: int, *params: float, target: int | None = None) -> list:
        """Send a COMMAND_LONG and return the replies."""
        params = [*params, *[0.0] * (7 - len(params))]
        target = self.emulator.sysids[index] if target is None else target
        self.send(index, self.mav.command_long_encode(target, 1, command, 0, *params))
        return self.read(index)

    def ack(self, index: int, command: int, *params: float, target: int | None = None) -> int:
        """The result of the one COMMAND_ACK a command gets."""
        acks = [m for m in self.command(index, command, *params, target=target) if m.get_type() == "COMMAND_ACK"]
        assert len(acks) == 1, acks
        assert acks[0].command == command
        assert (acks[0].target_system, acks[0].target_component) == (GCS_SYSID, GCS_COMPID)
        return acks[0].result

    def set_point(self, index: int, roll=0.0, pitch=0.0, yaw=0.0, pitch_rate=0.0, thrust=0.5, type_mask=0,
                  target: int | None = None) -> None:
        target = self.emulator.sysids[index] if target is None else target
        self.send(index, self.mav.set_attitude_target_encode(0, target, 1, type_mask, quaternion(roll, pitch, yaw),
                                                             0.0, pitch_rate, 0.0, thrust))

    def arm(self, index: int) -> None:
        assert self.ack(index, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mavlink.MAV_RESULT_ACCEPTED

    def set_mode(self, index: int, main: int, sub: int = 0) -> int:
        return self.ack(index, mavlink.MAV_CMD_DO_SET_MODE, 129, main, sub)

    def offboard(self, index: int, **set_point) -> None:
        """Stream one set-point, switch to OFFBOARD and arm."""
        self.set_point(index, **set_point)
        assert self.set_mode(index, 6) == mavlink.MAV_RESULT_ACCEPTED
        self.arm(index)


def of_type(messages, name: str) -> list:
    return [m for m in messages if m.get_type() == name]


def speed_and_centre_distance(emulator, index: int) -> tuple[float, float]:
    f = emulator.fleet
    return (float(np.linalg.norm(f.velocity[index])),
            float(np.hypot(*(f.position[index, :2] - emulator.loiter.centre[index]))))
