"""One-entry memos for the telemetry builders: a stream built for both links from the same status is built once.

:meth:`~autopilot.mavlink.vehicle_link.MavlinkVehicle.poll` builds each link's due streams from the same
:class:`~autopilot.stack_io.FlightStatus` (a frozen value, one per control tick); at ``--speed 0`` the two
links' fast streams are due in the same poll most of the time, and GLOBAL_POSITION_INT, VFR_HUD, ALTITUDE
and POSITION_TARGET_GLOBAL_INT all convert the same position to geodetic.  The memos return the value
computed for the last arguments when they are the same objects (identity, never equality: a status that
compares equal but is another object is built again), so what goes on the wire is unchanged; a
message object may then be shared by two outgoing frames (encoding does not change it).

Pure: no clocks or I/O; each memo holds one entry (its last arguments and result), replaced atomically,
so several vehicles in one process only miss more often.
"""
from __future__ import annotations

import functools


def last_built(builder):
    """Wrap a stream builder ``builder(status, t_us)``: the same message for the same status object and time.

    Parameters
    ----------
    builder : callable
        A pure function of a :class:`~autopilot.stack_io.FlightStatus` and the vehicle time (us) returning a
        pymavlink message or None.

    Returns
    -------
    callable
        ``built(status, t_us)`` with the builder's name and docstring; calls ``builder`` unless ``status``
        is the object of the previous call and ``t_us`` equals its time.
    """
    last = [(None, None, None)]

    @functools.wraps(builder)
    def built(status, t_us):
        e = last[0]
        if e[0] is status and e[1] == t_us and status is not None:
            return e[2]
        msg = builder(status, t_us)
        last[0] = (status, t_us, msg)
        return msg
    return built


def last_value(fn):
    """Wrap a pure one-argument function: the previous result when called again with the same object.

    Parameters
    ----------
    fn : callable
        A pure function of one immutable argument (a status, a quaternion tuple).

    Returns
    -------
    callable
        ``memo(arg)`` with ``fn``'s name and docstring; calls ``fn`` unless ``arg`` is the previous argument
        object.
    """
    last = [(None, None)]

    @functools.wraps(fn)
    def memo(arg):
        e = last[0]
        if e[0] is arg and arg is not None:
            return e[1]
        v = fn(arg)
        last[0] = (arg, v)
        return v
    return memo
