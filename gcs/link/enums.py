"""MAVLink and PX4 constants the link uses, with names.

PX4 packs its flight mode into HEARTBEAT.custom_mode as
``main_mode << 16 | sub_mode << 24`` (docs/real-vehicles.md, "What plant-sim does on the wire").
"""

from __future__ import annotations

from pymavlink.dialects.v20 import common as mavlink

GCS_SYSTEM_ID = 255
GCS_COMPONENT_ID = mavlink.MAV_COMP_ID_MISSIONPLANNER  # 190, as QGroundControl
AUTOPILOT_COMPONENT_ID = 1

# PX4 main modes and the AUTO sub modes (px4_custom_mode.h)
MAIN_MODES = {1: "MANUAL", 2: "ALTCTL", 3: "POSCTL", 4: "AUTO", 5: "ACRO", 6: "OFFBOARD", 7: "STABILIZED",
              8: "RATTITUDE"}
AUTO_SUB_MODES = {1: "READY", 2: "TAKEOFF", 3: "LOITER", 4: "MISSION", 5: "RTL", 6: "LAND"}
MAIN_OFFBOARD, MAIN_AUTO, SUB_LOITER = 6, 4, 3

RESULT_NAMES = {k: v.name.removeprefix("MAV_RESULT_") for k, v in mavlink.enums["MAV_RESULT"].items()
                if v.name != "MAV_RESULT_ENUM_END"}


def px4_custom_mode(main: int, sub: int = 0) -> int:
    return (main << 16) | (sub << 24)


def px4_mode_name(custom_mode: int) -> str:
    """The mode as MAVSDK and QGroundControl name it: OFFBOARD, HOLD (AUTO.LOITER), MISSION, ..."""
    main, sub = (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF
    if main == MAIN_AUTO:
        return {SUB_LOITER: "HOLD"}.get(sub, AUTO_SUB_MODES.get(sub, f"AUTO.{sub}"))
    return MAIN_MODES.get(main, f"MODE({main},{sub})")
