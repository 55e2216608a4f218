"""Benchmarks inside the package, for ``gcs bench`` and the scripts in benchmarks/.

- :mod:`.control_step` and :mod:`.naive`: one control step against the naive per-vehicle QP;
- :mod:`.robust_step`: the robust filter on u beside the velocity filter, in one closed-loop flight;
- :mod:`.lockstep`: real-time factor of lockstep flights, with and without the wire, and a profile by section;
- :mod:`.wire`: SET_ATTITUDE_TARGET encoded and decoded per second, against raw pymavlink;
- :mod:`.realtime`: ``plant-sim`` in a subprocess flown over UDP: ticks on time and tick latency, beside
  :mod:`.empty_loop`, the empty loop at the control rate;
- :mod:`.campaign`: campaign throughput, a batch of flights against the same flights alone;
- :mod:`.compare`: ``gcs compare``'s wall time, in a fresh interpreter, against ``gcs check``;
- :mod:`.emulator`: the emulator's 1 kHz step against the dynamics alone;
- :mod:`.fleet`: the synthetic fleets they fly;
- :mod:`.timing`: a method's calls timed on one instance, and a measurement over the (N, M) grid;
- :mod:`.command`: the command line and its table.
"""
