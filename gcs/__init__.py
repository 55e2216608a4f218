"""formation-gcs: a MAVLink ground station for fixed-wing formations."""

__version__ = "0.1.0"
