"""The ground station's MAVLink link: connections, vehicles, set-points and the tlog.

The link does the I/O.  Its only maths is the frame conversion (:mod:`.frames`)
and the set-point encoding (:mod:`.setpoint`); the control maths lives in
:mod:`gcs.control`.
"""
