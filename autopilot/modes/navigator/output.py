"""The navigator's output record (:class:`NavOutput`), one built per navigator step."""
from __future__ import annotations

from dataclasses import dataclass

from autopilot.modes.mode_table import Mode

NAN = float("nan")

__all__ = ["NavOutput"]


@dataclass(init=False)
class NavOutput:
    """What the navigator asks for this tick (one is built per navigator step: ``NavOutput()`` takes no arguments).

    Every field's default is a class attribute (nothing is written at construction: the object is built at 125 Hz);
    a mode assigns the fields it sets.  ``reached`` and ``texts`` default to an empty tuple: a mode adds to them by
    assignment (``out.texts = [*out.texts, text]``), never in place.

    Attributes
    ----------
    pos_sp, vel_sp, acc_sp : tuple of 3 float
        Trajectory setpoint: position (m), velocity (m/s), acceleration (m/s^2), local NED; NaN = not controlled.
    yaw_sp : float
        Yaw setpoint, rad (NaN: keep the heading).
    yaw_rate_sp : float
        Yaw-rate setpoint, rad/s (NaN: none).
    vel_limit_up, vel_limit_dn : float or None
        Vertical speed limits, m/s (None: the parameters).
    land : bool
        Descending to land: the land detector may trigger.
    idle : bool
        On the ground: keep the motors at idle, no control.
    switch_to : Mode or None
        Mode switch requested from the commander.
    reached : tuple or list of int
        Mission items reached this tick (MISSION_ITEM_REACHED).
    texts : tuple or list of str
        Status texts for the pilot.
    line_step : tuple or None
        HOLD's trajectory line step left to the caller (only with ``NavContext.defer_line_step``):
        ``(pos_ned_m, waypoints, dt_s, limits)``, the arguments of ``Trajectory.update(pos_ned_m, waypoints, dt_s,
        limits, False, False)``; ``pos_sp``, ``vel_sp`` and ``acc_sp`` are its result, set when the caller runs it
        (:meth:`Navigator.finish_line_step <autopilot.modes.navigator.Navigator.finish_line_step>`, or with position
        control in one kernel call: :func:`autopilot.control.outer_step.line_position`) before anything else
        touches the trajectory.
    """
    pos_sp: tuple = (NAN, NAN, NAN)
    vel_sp: tuple = (NAN, NAN, NAN)
    acc_sp: tuple = (NAN, NAN, NAN)
    yaw_sp: float = NAN
    yaw_rate_sp: float = NAN
    vel_limit_up: float | None = None
    vel_limit_dn: float | None = None
    land: bool = False
    idle: bool = False
    switch_to: Mode | None = None
    reached: tuple | list = ()
    texts: tuple | list = ()
    line_step: tuple | None = None
