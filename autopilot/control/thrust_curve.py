"""Thrust-curve compensation of the motor outputs: PX4's ``THR_MDL_FAC`` (``mixer_module`` ``FunctionMotors``).

The allocator works in thrust: its rotor commands are fractions of each rotor's maximum thrust.  A real
ESC (and the Gazebo motor model) maps its command ``u`` to a rotor speed roughly linear in ``u``, so the
thrust is roughly quadratic in ``u``.  PX4 models the relative thrust as

    rel_thrust = f u^2 + (1 - f) u,     f = THR_MDL_FAC in [0, 1]

and sends each motor the ``u`` that solves it for the allocated thrust (0 < f <= 1; f = 0 passes the
thrust through, a thrust-linear ESC).  Negative (reversible) commands are mirrored as PX4 does.
"""
from __future__ import annotations

import math

from autopilot.params import ParamDef

PARAMS = (
    ParamDef("THR_MDL_FAC", 0.0, 0.0, 1.0, "", "Thrust to motor control signal model parameter "
             "(rel_thrust = f u^2 + (1 - f) u; 0 = thrust linear in the command)"),
)


def thrust_to_command(thrust_rel: float, fac: float) -> float:
    """The motor command ``u`` whose modelled relative thrust ``f u^2 + (1 - f) u`` is ``thrust_rel``.

    Parameters
    ----------
    thrust_rel : float
        Allocated relative thrust of one rotor, fraction of its maximum (negative: reversed).
    fac : float
        ``THR_MDL_FAC``; outside (0, 1] the thrust is returned unchanged.

    Returns
    -------
    float
        Motor command, same sign and range as ``thrust_rel`` (1 -> 1, 0 -> 0).
    """
    if not 0.0 < fac <= 1.0:
        return thrust_rel
    b = 1.0 - fac
    tmp1 = b / (2.0 * fac)
    tmp2 = b * b / (4.0 * fac * fac)
    if thrust_rel > 0.0:
        return -tmp1 + math.sqrt(tmp2 + thrust_rel / fac)
    if thrust_rel < 0.0:
        return tmp1 - math.sqrt(tmp2 - thrust_rel / fac)
    return 0.0


def command_to_thrust(u: float, fac: float) -> float:
    """The modelled relative thrust of a motor command (the inverse of :func:`thrust_to_command`).

    Parameters
    ----------
    u : float
        Motor command in [-1, 1].
    fac : float
        ``THR_MDL_FAC`` (outside (0, 1]: thrust linear in the command).

    Returns
    -------
    float
        Relative thrust ``f u |u| + (1 - f) u`` (``u`` itself for ``f`` outside (0, 1]).
    """
    if not 0.0 < fac <= 1.0:
        return u
    return fac * u * abs(u) + (1.0 - fac) * u


def apply_thrust_curve(motors, fac: float) -> tuple:
    """Map every allocated rotor thrust to its motor command (the output stage after the mixer).

    Parameters
    ----------
    motors : sequence of float
        Allocated rotor thrusts, fractions of maximum, rotor order.
    fac : float
        ``THR_MDL_FAC``.

    Returns
    -------
    tuple of float
        Motor commands, rotor order (the input itself when ``fac`` is 0).
    """
    if not 0.0 < fac <= 1.0:
        return tuple(motors)
    # thrust_to_command per rotor, written out: its constants (the same expressions) computed once per call
    b = 1.0 - fac
    tmp1 = b / (2.0 * fac)
    tmp2 = b * b / (4.0 * fac * fac)
    sqrt = math.sqrt
    return tuple([-tmp1 + sqrt(tmp2 + m / fac) if m > 0.0 else (tmp1 - sqrt(tmp2 - m / fac) if m < 0.0 else 0.0)
                  for m in motors])
