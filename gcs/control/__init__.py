"""Pure control mathematics of the scheme: numpy in, numpy out; no I/O, clocks or printing."""
