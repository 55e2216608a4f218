"""Benchmarks inside the package, for ``gcs bench`` and the scripts in benchmarks/.

- :mod:`.control_step` and :mod:`.naive`: one control step against the naive per-vehicle QP;
- :mod:`.lockstep`: real-time factor of lockstep flights, with and without the wire, and a profile by section;
- :mod:`.wire`: SET_ATTITUDE_TARGET encoded and decoded per second, against raw pymavlink;
- :mod:`.realtime`: ``plant-sim`` in a subprocess flown over UDP: ticks on time and tick latency;
- :mod:`.fleet`: the synthetic fleets they fly;
- :mod:`.command`: the command line and its table.
"""
