"""PX4-flavoured fixed-wing emulator.  It never imports ``gcs``: a real aircraft knows nothing of its ground station."""
