"""A JSBSim 6-DOF plant: the Aerosonde small UAV flown by PX4's fixed-wing attitude loop.

- :mod:`.airframe`: the aircraft file shipped here, its level trim, stall and derivatives;
- :mod:`.autopilot`: PX4's attitude and rate controllers, and their gains from the airframe;
- :mod:`.fleet`: :class:`JSBSimFleet`, N aircraft from attitude set-points to ENU states;
- :mod:`.frames`: every conversion between JSBSim's frames and units and ours;
- :mod:`.plant`: :class:`~.plant.JSBSimPlant`, the fleet behind the emulator's MAVLink face (``--plant jsbsim``),
  loaded only when it flies.
"""

from .airframe import Airframe, LevelTrim, TrimError
from .autopilot import AttitudeController, Px4Parameters, identify_gains
from .fleet import JSBSimFleet

__all__ = ["Airframe", "AttitudeController", "JSBSimFleet", "LevelTrim", "Px4Parameters", "TrimError",
           "identify_gains"]
