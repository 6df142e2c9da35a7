"""Pure controllers of the flight stack (PX4 ``mc_pos_control``, ``mc_att_control``, ``mc_rate_control``).

:mod:`~autopilot.control.trajectory` (reference generation) -> :mod:`~autopilot.control.position`
(NED position/velocity -> thrust vector and attitude setpoint) -> :mod:`~autopilot.control.attitude`
(quaternion -> body-rate setpoint) -> :mod:`~autopilot.control.rate` (body rate -> normalised torque),
then :mod:`autopilot.mixer`.  No clocks or I/O: time comes in as ``dt_s``.
"""
