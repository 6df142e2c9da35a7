"""Manual control: MANUAL_CONTROL sticks -> setpoints, as PX4 maps them for a multicopter (pure).

* The sticks are :class:`~autopilot.control.manual_input.Sticks` (PX4's ``manual_control_setpoint``); their
  liveness is :mod:`autopilot.control.manual_input`.
* **ALTCTL** (:mod:`autopilot.control.manual_altitude`; ``FlightTaskManualAltitude`` with ``StickTiltXY`` and ``StickYaw``): pitch/roll sticks (unit length
  limited, rotated into the heading frame) -> horizontal acceleration ``stick tan(MPC_MAN_TILT_MAX) g``; the
  throttle (``expo_deadzone`` with ``MPC_Z_MAN_EXPO``, ``MPC_HOLD_DZ``) -> climb rate up to ``MPC_Z_VEL_MAX_UP`` /
  ``_DN``; a centred throttle locks the altitude once the vertical speed is below ``MPC_HOLD_MAX_Z``; the yaw
  stick (``MPC_YAW_EXPO``) -> yaw rate up to ``MPC_MAN_Y_MAX``.
* **STABILIZED**, and **MANUAL** on a multicopter (PX4's ``vehicle_control_mode`` keeps attitude control on for
  rotary wings): ``mc_att_control`` ``generate_attitude_setpoint``: the tilt vector ``(roll, -pitch)
  MPC_MAN_TILT_MAX`` (norm-limited) as an axis-angle, yaw setpoint integrated from ``r MPC_MAN_Y_MAX`` while the
  throttle is above 5 % of its upper half, collective from :func:`throttle_curve` (``MPC_THR_CURVE``,
  ``MPC_MANTHR_MIN``, ``MPC_THR_MAX``; the centred stick gives the learnt hover thrust,
  :class:`StickHoverThrust`, or ``MPC_THR_HOVER`` with curve 2); no altitude hold.
* **ACRO** (``mc_rate_control``): body rates ``superexpo(stick, MC_ACRO_EXPO, MC_ACRO_SUPEXPO)`` times
  ``MC_ACRO_R_MAX`` / ``_P_MAX`` / ``_Y_MAX`` (pitch rate from ``-x``), collective = throttle stick ``z``.
"""
from __future__ import annotations

import math

from autopilot.control import manual_input
from autopilot.control.manual_input import CENTRED, Sticks  # noqa: F401  (re-exported)
from autopilot.frames import euler_to_quat, quat_from_axis_angle, quat_to_euler, wrap_pi
from autopilot.params import INT32, ParamDef

NAN = float("nan")

PARAMS = manual_input.PARAMS + (
    ParamDef("MPC_MAN_TILT_MAX", 35.0, 1.0, 89.0, "deg", "Maximal tilt angle in Stabilized or Altitude mode"),
    ParamDef("MPC_MAN_Y_MAX", 150.0, 0.0, 400.0, "deg/s", "Maximal yaw rate in Stabilized, Altitude, Position mode"),
    ParamDef("MPC_HOLD_DZ", 0.1, 0.0, 1.0, "", "Deadzone of the sticks in manual piloted modes"),
    ParamDef("MPC_HOLD_MAX_Z", 0.6, 0.0, 3.0, "m/s", "Maximum vertical speed for the altitude lock"),
    ParamDef("MPC_Z_MAN_EXPO", 0.6, 0.0, 1.0, "", "Throttle stick expo in Altitude mode"),
    ParamDef("MPC_YAW_EXPO", 0.6, 0.0, 1.0, "", "Yaw stick expo in Altitude mode"),
    ParamDef("MPC_THR_CURVE", 0, 0, 2, "", "Thrust curve mapping in Stabilized Mode", INT32,
             ((0, "Rescale to estimated hover thrust"), (1, "No rescale"), (2, "Rescale to hover thrust parameter"))),
    ParamDef("MPC_MANTHR_MIN", 0.08, 0.0, 1.0, "", "Minimum collective thrust in Stabilized mode"),
    ParamDef("MC_ACRO_R_MAX", 100.0, 0.0, 1800.0, "deg/s", "Acro mode maximum roll rate"),
    ParamDef("MC_ACRO_P_MAX", 100.0, 0.0, 1800.0, "deg/s", "Acro mode maximum pitch rate"),
    ParamDef("MC_ACRO_Y_MAX", 100.0, 0.0, 1800.0, "deg/s", "Acro mode maximum yaw rate"),
    ParamDef("MC_ACRO_EXPO", 0.0, 0.0, 1.0, "", "Acro mode expo factor for roll and pitch"),
    ParamDef("MC_ACRO_EXPO_Y", 0.0, 0.0, 1.0, "", "Acro mode expo factor for yaw"),
    ParamDef("MC_ACRO_SUPEXPO", 0.0, 0.0, 0.95, "", "Acro mode super expo factor for roll and pitch"),
    ParamDef("MC_ACRO_SUPEXPOY", 0.0, 0.0, 0.95, "", "Acro mode super expo factor for yaw"),
)


# ------------------------------------------------------------------------------------------- stick shaping
def deadzone(value: float, dz: float) -> float:
    """PX4 ``math::deadzone``: 0 inside ``|value| <= dz``, rescaled linearly to reach +-1 outside.

    Parameters
    ----------
    value : float
        Stick, [-1, 1] (clamped).
    dz : float
        Deadzone, [0, 0.99] (clamped).

    Returns
    -------
    float
        Shaped stick, [-1, 1].
    """
    x = max(-1.0, min(1.0, value))
    dz = max(0.0, min(0.99, dz))
    if abs(x) <= dz:
        return 0.0
    return (x - math.copysign(dz, x)) / (1.0 - dz)


def expo(value: float, e: float) -> float:
    """PX4 ``math::expo``: ``(1 - e) v + e v^3``.

    Parameters
    ----------
    value : float
        Stick, [-1, 1] (clamped).
    e : float
        Expo, [0, 1] (clamped).

    Returns
    -------
    float
    """
    x = max(-1.0, min(1.0, value))
    e = max(0.0, min(1.0, e))
    return (1.0 - e) * x + e * x * x * x


def expo_deadzone(value: float, e: float, dz: float) -> float:
    """PX4 ``math::expo_deadzone``: :func:`expo` of :func:`deadzone`.

    Parameters
    ----------
    value : float
        Stick, [-1, 1].
    e : float
        Expo, [0, 1].
    dz : float
        Deadzone, [0, 0.99].

    Returns
    -------
    float
    """
    return expo(deadzone(value, dz), e)


def superexpo(value: float, e: float, g: float) -> float:
    """PX4 ``math::superexpo``: ``expo(v, e) (1 - g) / (1 - |v| g)``.

    Parameters
    ----------
    value : float
        Stick, [-1, 1] (clamped).
    e : float
        Expo, [0, 1].
    g : float
        Super expo, [0, 0.99] (clamped).

    Returns
    -------
    float
    """
    x = max(-1.0, min(1.0, value))
    g = max(0.0, min(0.99, g))
    return expo(x, e) * (1.0 - g) / (1.0 - abs(x) * g)


def throttle_curve(throttle_01: float, curve: int, manthr_min: float, thr_hover: float, thr_max: float) -> float:
    """PX4 ``MulticopterAttitudeControl::throttle_curve``: throttle stick -> collective thrust (Stabilized).

    Parameters
    ----------
    throttle_01 : float
        Throttle stick, [0, 1].
    curve : int
        ``MPC_THR_CURVE``: 0 piecewise linear through (0, ``manthr_min``), (0.5, ``thr_hover``),
        (1, ``thr_max``); 1 linear from ``manthr_min`` to ``thr_max``.
    manthr_min, thr_hover, thr_max : float
        ``MPC_MANTHR_MIN``, ``MPC_THR_HOVER``, ``MPC_THR_MAX``, normalised thrust.

    Returns
    -------
    float
        Collective thrust, normalised [0, 1].
    """
    t = max(0.0, min(1.0, throttle_01))
    if int(curve) == 1:
        return manthr_min + t * (thr_max - manthr_min)
    if t <= 0.5:
        return manthr_min + (t / 0.5) * (thr_hover - manthr_min)
    return thr_hover + ((t - 0.5) / 0.5) * (thr_max - thr_hover)


class StickHoverThrust:
    """The hover thrust a centred throttle stick gives in Stabilized (PX4 ``mc_att_control``).

    ``MPC_THR_HOVER`` until the hover thrust estimator has reported; then slewed at
    :attr:`SLEW_PER_S` towards its estimate (clamped to [0.05, 0.9]) while that is valid, and back towards
    ``MPC_THR_HOVER`` when it is not.

    Attributes
    ----------
    value : float or None
        The hover thrust for the throttle curve, normalised [0, 1] (None: ``MPC_THR_HOVER``).
    """

    SLEW_PER_S = 0.05            #: PX4 ``_hover_thrust_slew_rate``: 5 % per second

    def __init__(self):
        self.value = None
        self._t_us = None

    def update(self, t_us: int, valid: bool, hover_thrust: float, thr_hover_param: float) -> None:
        """One hover thrust estimator report.

        Parameters
        ----------
        t_us : int
            Time of the report, us.
        valid : bool
            The estimate is valid (PX4 ``hover_thrust_estimate.valid``).
        hover_thrust : float
            The estimate, normalised collective thrust.
        thr_hover_param : float
            ``MPC_THR_HOVER``, normalised.
        """
        # min/max as conditionals with the builtins' picks (min(a, b) is b only when b < a, max(a, b) b only when
        # b > a: NaN and signed zeros come out as before); the hover thrust estimator reports at 125 Hz
        if valid and hover_thrust == hover_thrust:
            target = hover_thrust if hover_thrust < 0.9 else 0.9
            target = target if target > 0.05 else 0.05
        else:
            target = thr_hover_param
        if self.value is None or self._t_us is None:
            self.value = thr_hover_param
        else:
            dt = (t_us - self._t_us) * 1e-6
            step = self.SLEW_PER_S * (dt if dt > 0.0 else 0.0)
            d = target - self.value
            d = d if d < step else step
            m = -step
            self.value += d if d > m else m
        self._t_us = t_us


# ------------------------------------------------------------------------------------------- STABILIZED
def stabilized_setpoint(sticks: Sticks, yaw_sp_rad: float, yaw_rad: float, dt_s: float, params,
                        reset_yaw: bool, hover_thrust: float | None = None) -> tuple:
    """PX4 ``mc_att_control`` ``generate_attitude_setpoint``: sticks -> attitude, yaw-rate feed-forward, thrust.

    Parameters
    ----------
    sticks : Sticks
        The sticks.
    yaw_sp_rad : float
        The manual yaw setpoint carried between steps, rad.
    yaw_rad : float
        Current heading, rad.
    dt_s : float
        Time step, s.
    params : mapping of str to float
        ``MPC_MAN_TILT_MAX``, ``MPC_MAN_Y_MAX``, ``MPC_THR_CURVE``, ``MPC_MANTHR_MIN``, ``MPC_THR_HOVER``,
        ``MPC_THR_MAX``.
    reset_yaw : bool
        Restart the yaw setpoint at the current heading (landed, mode entry).
    hover_thrust : float or None
        The learnt hover thrust for a centred stick with ``MPC_THR_CURVE`` 0 (:class:`StickHoverThrust`),
        normalised; None: ``MPC_THR_HOVER``.

    Returns
    -------
    q_sp : tuple of 4 float
        Attitude setpoint ``(w, x, y, z)``, body FRD -> NED.
    thrust : float
        Collective thrust, normalised [0, 1].
    yaw_rate_ff_rad_s : float
        Yaw-rate feed-forward, rad/s (NED down axis).
    yaw_sp_rad : float
        The updated manual yaw setpoint, rad.
    """
    tilt_max = math.radians(params["MPC_MAN_TILT_MAX"])
    yaw_rate = sticks.yaw * math.radians(params["MPC_MAN_Y_MAX"])
    if sticks.throttle < -0.9:          # arming-gesture guard: do not wind up yaw on the ground
        reset_yaw = True
    if reset_yaw:
        yaw_sp_rad = yaw_rad
    elif max(0.0, min(1.0, sticks.throttle)) > 0.05:
        yaw_sp_rad = wrap_pi(yaw_sp_rad + yaw_rate * dt_s)
    vx, vy = sticks.roll * tilt_max, -sticks.pitch * tilt_max
    n = math.hypot(vx, vy)
    if n > tilt_max:
        vx, vy = vx * tilt_max / n, vy * tilt_max / n
        n = tilt_max
    roll, pitch, yaw_extra = quat_to_euler(quat_from_axis_angle((vx, vy, 0.0), n))
    q_sp = euler_to_quat(roll, pitch, yaw_sp_rad + yaw_extra)
    curve = int(params["MPC_THR_CURVE"])
    hover = hover_thrust if curve == 0 and hover_thrust is not None else params["MPC_THR_HOVER"]
    thrust = throttle_curve(sticks.throttle_01, 1 if curve == 1 else 0, params["MPC_MANTHR_MIN"], hover,
                            params["MPC_THR_MAX"])
    return q_sp, thrust, yaw_rate, yaw_sp_rad


# ------------------------------------------------------------------------------------------- ACRO
def acro_setpoint(sticks: Sticks, params) -> tuple:
    """PX4 ``mc_rate_control`` Acro: sticks -> body rates with (super) expo, throttle -> collective directly.

    Parameters
    ----------
    sticks : Sticks
        The sticks.
    params : mapping of str to float
        ``MC_ACRO_R_MAX``, ``MC_ACRO_P_MAX``, ``MC_ACRO_Y_MAX`` (deg/s), ``MC_ACRO_EXPO``, ``MC_ACRO_EXPO_Y``,
        ``MC_ACRO_SUPEXPO``, ``MC_ACRO_SUPEXPOY``.

    Returns
    -------
    rate_sp_frd_rad_s : tuple of 3 float
        Body rate setpoint, FRD, rad/s.
    thrust : float
        Collective thrust, normalised [0, 1].
    """
    e, g = params["MC_ACRO_EXPO"], params["MC_ACRO_SUPEXPO"]
    ey, gy = params["MC_ACRO_EXPO_Y"], params["MC_ACRO_SUPEXPOY"]
    rate = (superexpo(sticks.roll, e, g) * math.radians(params["MC_ACRO_R_MAX"]),
            superexpo(-sticks.pitch, e, g) * math.radians(params["MC_ACRO_P_MAX"]),
            superexpo(sticks.yaw, ey, gy) * math.radians(params["MC_ACRO_Y_MAX"]))
    return rate, max(0.0, min(1.0, sticks.throttle_01))
