"""Altitude mode (ALTCTL) stick mapping: PX4 ``FlightTaskManualAltitude`` with ``StickTiltXY`` / ``StickYaw`` (pure).

The pitch/roll sticks give a horizontal acceleration (tilt) directly, not a velocity: nothing holds the
horizontal position, as in PX4.  The throttle commands a climb rate; a centred throttle brakes and then locks
the altitude (``MPC_HOLD_MAX_Z``).  :func:`tilt_thrust` composes the vertical thrust of the position
controller with the stick acceleration into one thrust vector.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from autopilot.constants import GRAVITY_M_S2
from autopilot.control.manual import expo_deadzone
from autopilot.control.manual_input import Sticks

NAN = float("nan")


@dataclass(frozen=True)
class AltitudeSetpoint:
    """What Altitude mode asks of the position controller this step.

    Attributes
    ----------
    acc_ne_m_s2 : tuple of 2 float
        Horizontal acceleration setpoint, north/east, m/s^2 (from the tilt sticks).
    pos_z_sp_m : float
        Locked altitude, local NED down, m; NaN while the pilot climbs/descends or the vehicle still moves.
    vel_z_sp_m_s : float
        Vertical velocity setpoint, NED down, m/s (0 braking / holding).
    yaw_rate_sp_rad_s : float
        Yaw-rate setpoint, rad/s, clockwise positive.
    """
    acc_ne_m_s2: tuple
    pos_z_sp_m: float
    vel_z_sp_m_s: float
    yaw_rate_sp_rad_s: float


def max_tilt_acceleration(man_tilt_max_deg: float) -> float:
    """PX4 ``StickTiltXY``: the horizontal acceleration of a full stick, ``tan(tilt) g`` within [0.02, 3] g.

    Parameters
    ----------
    man_tilt_max_deg : float
        ``MPC_MAN_TILT_MAX``, deg (clamped to [0, 89]).

    Returns
    -------
    float
        m/s^2.
    """
    tilt = math.radians(max(0.0, min(89.0, man_tilt_max_deg)))
    return max(0.02, min(3.0, math.tan(tilt))) * GRAVITY_M_S2


def tilt_acceleration(sticks: Sticks, yaw_rad: float, man_tilt_max_deg: float) -> tuple:
    """Pitch/roll sticks -> horizontal acceleration, NED (unit-length limited, rotated into the heading).

    Parameters
    ----------
    sticks : Sticks
        The sticks (``pitch`` forward, ``roll`` right).
    yaw_rad : float
        Heading the sticks are relative to (the yaw setpoint), rad.
    man_tilt_max_deg : float
        ``MPC_MAN_TILT_MAX``, deg.

    Returns
    -------
    tuple of 2 float
        North, east acceleration, m/s^2.
    """
    x, y = sticks.pitch, sticks.roll
    n = math.hypot(x, y)
    if n > 1.0:
        x, y = x / n, y / n
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    a = max_tilt_acceleration(man_tilt_max_deg)
    return ((c * x - s * y) * a, (s * x + c * y) * a)


class AltitudeSticks:
    """Altitude mode: sticks -> :class:`AltitudeSetpoint`, holding the altitude lock between steps.

    Attributes
    ----------
    z_lock_m : float
        The locked altitude, NED down, m (NaN: not locked).
    """

    def __init__(self):
        self.z_lock_m = NAN

    def reset(self) -> None:
        """Forget the altitude lock (mode entry)."""
        self.z_lock_m = NAN

    def update(self, sticks: Sticks, pos_z_m: float, vel_z_m_s: float, yaw_sp_rad: float, params) -> AltitudeSetpoint:
        """One step.

        Parameters
        ----------
        sticks : Sticks
            The sticks.
        pos_z_m, vel_z_m_s : float
            Position (m) and velocity (m/s), NED down.
        yaw_sp_rad : float
            Yaw setpoint the tilt sticks are relative to, rad.
        params : mapping of str to float
            ``MPC_HOLD_DZ``, ``MPC_Z_MAN_EXPO``, ``MPC_YAW_EXPO``, ``MPC_Z_VEL_MAX_UP``, ``MPC_Z_VEL_MAX_DN``,
            ``MPC_HOLD_MAX_Z``, ``MPC_MAN_TILT_MAX``, ``MPC_MAN_Y_MAX``.

        Returns
        -------
        AltitudeSetpoint
        """
        dz = params["MPC_HOLD_DZ"]
        down = -sticks.throttle
        vmax = params["MPC_Z_VEL_MAX_DN"] if down > 0.0 else params["MPC_Z_VEL_MAX_UP"]
        vz_sp = vmax * expo_deadzone(down, params["MPC_Z_MAN_EXPO"], dz)
        apply_brake = abs(vz_sp) <= 1e-6
        hold_max = params["MPC_HOLD_MAX_Z"]
        stopped = hold_max < 1e-6 or abs(vel_z_m_s) < hold_max
        if apply_brake and stopped and self.z_lock_m != self.z_lock_m:
            self.z_lock_m = pos_z_m
        elif not apply_brake:
            self.z_lock_m = NAN
        yaw_rate = expo_deadzone(sticks.yaw, params["MPC_YAW_EXPO"], dz) * math.radians(params["MPC_MAN_Y_MAX"])
        return AltitudeSetpoint(tilt_acceleration(sticks, yaw_sp_rad, params["MPC_MAN_TILT_MAX"]), self.z_lock_m,
                                vz_sp, yaw_rate)


def tilt_thrust(acc_ne_m_s2, thr_z: float, thr_max: float) -> tuple:
    """Horizontal acceleration + the vertical thrust of the position controller -> thrust vector.

    PX4 ``ControlMath`` (body z along ``(-a_n, -a_e, g)``, collective ``thr_z / cos(tilt)``), vertical first:
    the horizontal part is cut to fit ``thr_max``.

    Parameters
    ----------
    acc_ne_m_s2 : sequence of 2 float
        Horizontal acceleration setpoint, north/east, m/s^2.
    thr_z : float
        Vertical thrust, NED, normalised (negative = up).
    thr_max : float
        ``MPC_THR_MAX``.

    Returns
    -------
    tuple of 3 float
        Thrust vector, NED, normalised.
    """
    k = -thr_z / GRAVITY_M_S2
    tx, ty = acc_ne_m_s2[0] * k, acc_ne_m_s2[1] * k
    max_xy = math.sqrt(max(thr_max * thr_max - thr_z * thr_z, 0.0))
    h = math.hypot(tx, ty)
    if h > max_xy:
        tx, ty = (tx * max_xy / h, ty * max_xy / h) if h > 0 else (0.0, 0.0)
    return (tx, ty, thr_z)
