"""Flight logging, pure part: PX4 ULog topic formats, the status -> topic records mapping, the logger's
parameters and its start/stop rule (SDLOG_MODE).  Files are written by the shell
(:mod:`autopilot.shell.ulog_writer`)."""
