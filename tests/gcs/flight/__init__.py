"""Tests of gcs.flight: assembling a flight, flying it and its record."""
