"""Body-rate PID (PX4 ``rate_control.cpp``): derivative on the measurement, integrator limits,
anti-windup from the allocator's saturation flags.

``torque = P e + I - D d(omega_filtered)/dt + FF omega_sp``, normalised (1 = the mixer's unit torque).
The integrator is frozen in the direction the allocator reports saturated, its gain is reduced for
large errors (``i_factor = max(0, 1 - (e / 400 deg/s)^2)``), it is clamped to ``MC_*R_INT_LIM`` and only
runs in the air.
"""
from __future__ import annotations

import math

from autopilot.params import ParamDef

PARAMS = (
    ParamDef("MC_ROLLRATE_P", 0.30, 0.01, 1.0, "", "Roll rate P gain"),
    ParamDef("MC_ROLLRATE_I", 0.20, 0.0, 2.0, "", "Roll rate I gain"),
    ParamDef("MC_ROLLRATE_D", 0.006, 0.0, 0.05, "", "Roll rate D gain"),
    ParamDef("MC_ROLLRATE_FF", 0.0, 0.0, 1.0, "", "Roll rate feed-forward"),
    ParamDef("MC_ROLLRATE_K", 1.0, 0.01, 5.0, "", "Roll rate controller gain"),
    ParamDef("MC_RR_INT_LIM", 0.30, 0.0, 1.0, "", "Roll rate integrator limit"),
    ParamDef("MC_PITCHRATE_P", 0.30, 0.01, 1.0, "", "Pitch rate P gain"),
    ParamDef("MC_PITCHRATE_I", 0.20, 0.0, 2.0, "", "Pitch rate I gain"),
    ParamDef("MC_PITCHRATE_D", 0.006, 0.0, 0.05, "", "Pitch rate D gain"),
    ParamDef("MC_PITCHRATE_FF", 0.0, 0.0, 1.0, "", "Pitch rate feed-forward"),
    ParamDef("MC_PITCHRATE_K", 1.0, 0.01, 5.0, "", "Pitch rate controller gain"),
    ParamDef("MC_PR_INT_LIM", 0.30, 0.0, 1.0, "", "Pitch rate integrator limit"),
    ParamDef("MC_YAWRATE_P", 0.30, 0.0, 1.0, "", "Yaw rate P gain"),
    ParamDef("MC_YAWRATE_I", 0.10, 0.0, 2.0, "", "Yaw rate I gain"),
    ParamDef("MC_YAWRATE_D", 0.0, 0.0, 0.05, "", "Yaw rate D gain"),
    ParamDef("MC_YAWRATE_FF", 0.0, 0.0, 1.0, "", "Yaw rate feed-forward"),
    ParamDef("MC_YAWRATE_K", 1.0, 0.01, 5.0, "", "Yaw rate controller gain"),
    ParamDef("MC_YR_INT_LIM", 0.30, 0.0, 1.0, "", "Yaw rate integrator limit"),
    ParamDef("IMU_DGYRO_CUTOFF", 30.0, 0.0, 1000.0, "Hz", "Cutoff of the D-term gyro derivative low-pass"),
)

_I_FACTOR_RATE = math.radians(400.0)


class RateControl:
    """Body-rate PID with D on the measurement and saturation-aware integrator (PX4 ``RateControl``).

    Parameters
    ----------
    params : ParamStore or mapping of str to float
        Reads ``MC_*RATE_{P,I,D,FF,K}``, ``MC_*R_INT_LIM`` and ``IMU_DGYRO_CUTOFF`` (Hz); cached by
        :meth:`load`.

    Attributes
    ----------
    integral : list of 3 float
        Integrator state, normalised torque (roll, pitch, yaw).
    kp, ki, kd, kff : tuple of 3 float
        Effective gains (P, I, D already multiplied by ``MC_*RATE_K``), normalised torque per rad/s
        (``ki`` per rad, ``kd`` per rad/s^2).
    ilim : tuple of 3 float
        Integrator limits, normalised torque.
    d_cutoff_hz : float
        Cut-off of the first-order low-pass on the rate derivative, Hz (0 = no filter).
    """
    def __init__(self, params):
        self.integral = [0.0, 0.0, 0.0]
        self._prev_rate = None
        self._d_filt = [0.0, 0.0, 0.0]
        self._alpha_dt_s = self._alpha_fc_hz = None     # the (dt, cut-off) _alpha was computed for
        self._alpha = 1.0
        self.load(params)

    def load(self, p) -> None:
        """Cache gains and limits from the parameters (call again when they change; state is kept).

        Parameters
        ----------
        p : ParamStore or mapping of str to float
            Parameter values, units as in :data:`PARAMS`.
        """
        self.kp = (p["MC_ROLLRATE_P"] * p["MC_ROLLRATE_K"], p["MC_PITCHRATE_P"] * p["MC_PITCHRATE_K"],
                   p["MC_YAWRATE_P"] * p["MC_YAWRATE_K"])
        self.ki = (p["MC_ROLLRATE_I"] * p["MC_ROLLRATE_K"], p["MC_PITCHRATE_I"] * p["MC_PITCHRATE_K"],
                   p["MC_YAWRATE_I"] * p["MC_YAWRATE_K"])
        self.kd = (p["MC_ROLLRATE_D"] * p["MC_ROLLRATE_K"], p["MC_PITCHRATE_D"] * p["MC_PITCHRATE_K"],
                   p["MC_YAWRATE_D"] * p["MC_YAWRATE_K"])
        self.kff = (p["MC_ROLLRATE_FF"], p["MC_PITCHRATE_FF"], p["MC_YAWRATE_FF"])
        self.ilim = (p["MC_RR_INT_LIM"], p["MC_PR_INT_LIM"], p["MC_YR_INT_LIM"])
        self.d_cutoff_hz = p["IMU_DGYRO_CUTOFF"]

    def reset(self) -> None:
        """Clear the integrator, the derivative filter and the previous rate (e.g. on arming)."""
        self.integral = [0.0, 0.0, 0.0]
        self._prev_rate = None
        self._d_filt = [0.0, 0.0, 0.0]

    def update(self, rate_frd_rad_s, rate_sp_frd_rad_s, dt_s: float, landed: bool,
               sat_pos=(False, False, False), sat_neg=(False, False, False)):
        """One PID step: body-rate error -> normalised torque (roll, pitch, yaw).

        Parameters
        ----------
        rate_frd_rad_s : sequence of 3 float
            Measured body rate, FRD, rad/s.
        rate_sp_frd_rad_s : sequence of 3 float
            Body-rate setpoint, FRD, rad/s.
        dt_s : float
            Time since the previous update, s (> 0; 0 disables the derivative this step).
        landed : bool
            True on the ground: the integrator does not run.
        sat_pos, sat_neg : tuple of 3 bool
            Per axis, the allocator could not increase / decrease the torque last step
            (:attr:`autopilot.mixer.Allocation.saturated_pos` / ``saturated_neg``): the integrator is
            frozen in that direction.

        Returns
        -------
        list of 3 float
            Torque demand ``(roll, pitch, yaw)``, normalised (1 = the mixer's unit torque), not clamped.
        """
        prev = self._prev_rate if self._prev_rate is not None else rate_frd_rad_s
        self._prev_rate = rate_frd_rad_s
        fc = self.d_cutoff_hz
        if dt_s != self._alpha_dt_s or fc != self._alpha_fc_hz:      # the same value while dt repeats
            self._alpha_dt_s, self._alpha_fc_hz = dt_s, fc
            self._alpha = dt_s / (dt_s + 1.0 / (2 * math.pi * fc)) if fc > 0 else 1.0
        alpha = self._alpha
        kp, ki, kd, kff, ilim = self.kp, self.ki, self.kd, self.kff, self.ilim      # locals: 250 Hz
        integral, d_filt = self.integral, self._d_filt
        s0, s1, s2 = rate_sp_frd_rad_s
        r0, r1, r2 = rate_frd_rad_s
        e0, e1, e2 = s0 - r0, s1 - r1, s2 - r2
        if dt_s > 0:
            d_filt[0] += alpha * ((r0 - prev[0]) / dt_s - d_filt[0])
            d_filt[1] += alpha * ((r1 - prev[1]) / dt_s - d_filt[1])
            d_filt[2] += alpha * ((r2 - prev[2]) / dt_s - d_filt[2])
        else:
            d_filt[0] += alpha * (0.0 - d_filt[0])
            d_filt[1] += alpha * (0.0 - d_filt[1])
            d_filt[2] += alpha * (0.0 - d_filt[2])
        out = [kp[0] * e0 + integral[0] - kd[0] * d_filt[0] + kff[0] * s0,
               kp[1] * e1 + integral[1] - kd[1] * d_filt[1] + kff[1] * s1,
               kp[2] * e2 + integral[2] - kd[2] * d_filt[2] + kff[2] * s2]
        if not landed:
            # the three axes written out (the same expressions; max(0.0, f) as a conditional, NaN -> 0.0 as max)
            ei = e0
            if (sat_pos[0] and ei > 0) or (sat_neg[0] and ei < 0):
                ei = 0.0
            f = 1.0 - (e0 / _I_FACTOR_RATE) ** 2
            v = integral[0] + (f if f > 0.0 else 0.0) * ki[0] * ei * dt_s
            lim = ilim[0]
            integral[0] = -lim if v < -lim else (lim if v > lim else v)
            ei = e1
            if (sat_pos[1] and ei > 0) or (sat_neg[1] and ei < 0):
                ei = 0.0
            f = 1.0 - (e1 / _I_FACTOR_RATE) ** 2
            v = integral[1] + (f if f > 0.0 else 0.0) * ki[1] * ei * dt_s
            lim = ilim[1]
            integral[1] = -lim if v < -lim else (lim if v > lim else v)
            ei = e2
            if (sat_pos[2] and ei > 0) or (sat_neg[2] and ei < 0):
                ei = 0.0
            f = 1.0 - (e2 / _I_FACTOR_RATE) ** 2
            v = integral[2] + (f if f > 0.0 else 0.0) * ki[2] * ei * dt_s
            lim = ilim[2]
            integral[2] = -lim if v < -lim else (lim if v > lim else v)
        return out
