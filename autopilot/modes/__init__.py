"""Flight modes and their logic (PX4 ``commander`` + ``navigator``), pure: no clocks, no I/O.

``mode_table`` (modes, encodings, transition properties), ``commander`` (arming, modes, home),
``land_detector``, ``failsafe``, ``navigator`` (one class per auto mode), ``mission_geometry``, ``home``.
"""
