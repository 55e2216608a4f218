"""Mission schema and loader shared by the ground station and the emulator.

``mission`` imports neither ``gcs`` nor ``plant_sim``.
"""

from .load import MissionError, Problem, load_mission, locate, locator
from .schema import Mission

__all__ = ["Mission", "MissionError", "Problem", "load_mission", "locate", "locator"]
