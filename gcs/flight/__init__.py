"""The flight: from a validated mission to a flown record, in the order the data takes.

- :mod:`.assemble`: the mission's controller, observers and filters, built from ``gcs.control``;
- :mod:`.runner`: the control loop, which reads, computes and sends each period and records the flight;
- :mod:`.transport`: the interface the loop flies over (read states, send commands, engage, advance),
  which the embedded emulator and the real links (:mod:`gcs.link.transport`) implement;
- :mod:`.embedded`: the emulated vehicles of a lockstep run, in this process, behind in-memory MAVLink pipes;
- :mod:`.flights`: one or more configurations of a mission flown, and their records handed to
  :mod:`gcs.results` for the results folder.
"""
