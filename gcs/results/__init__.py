"""The results: what a flown record becomes, on disk while it flies and in the results folder after.

- :mod:`.metrics`: the numbers of ``metrics.json`` and what each means;
- :mod:`.report`: the figures, tables, ``telemetry.csv`` and ``report.md``;
- :mod:`.output`: writing them so that nothing is half-written (atomic files, a folder renamed into place,
  the in-flight folder and its flush interval);
- :mod:`.live`: the live telemetry table a run writes while it flies.
"""
