"""The vehicle's MAVLink side, sans-I/O: no sockets, no clocks, times passed in.

* :mod:`~autopilot.mavlink.codec` -- MAVLink 2 framing with our identity and a parser that never raises;
  PX4 bytewise parameter encoding and ``custom_mode`` layout.
* :mod:`~autopilot.mavlink.vehicle_link` -- :class:`~autopilot.mavlink.vehicle_link.MavlinkVehicle`:
  routes received messages to the protocol handlers below, turns offboard setpoints and sticks into
  typed :mod:`autopilot.stack_io` values, and produces the periodic traffic (heartbeat, telemetry
  streams, events).
* :mod:`~autopilot.mavlink.command_protocol` -- COMMAND_LONG / COMMAND_INT / SET_MODE to typed commands
  and COMMAND_ACKs.
* :mod:`~autopilot.mavlink.mission_protocol` -- the mission upload/download protocol (PX4's
  ``MavlinkMissionManager``).
* :mod:`~autopilot.mavlink.param_protocol` -- the parameter protocol (PX4's ``MavlinkParametersManager``).
* :mod:`~autopilot.mavlink.telemetry` -- one pure builder per telemetry message, from a
  :class:`~autopilot.stack_io.FlightStatus`.
* :mod:`~autopilot.mavlink.outbox` -- :class:`~autopilot.mavlink.outbox.Out`, what every handler returns
  (a message and the peer it is for).

The UDP endpoint (:mod:`autopilot.shell.endpoint`, :mod:`autopilot.shell.link_service`) decodes
bytes, calls ``handle``/``poll`` with the simulation and wall time, encodes the returned messages and
sends them.
"""
