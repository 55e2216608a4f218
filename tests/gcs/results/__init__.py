"""Tests of gcs.results: the metrics, the report and the files a flight writes."""
