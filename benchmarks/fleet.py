"""Synthetic fleets for the benchmarks: now :mod:`gcs.bench.fleet` (``gcs bench`` needs them installed)."""

from gcs.bench.fleet import fleet_data, fleet_mission, scatter_state

__all__ = ["fleet_data", "fleet_mission", "scatter_state"]
