"""Quaternion attitude control, tilt before yaw (PX4 ``AttitudeControl.cpp``, after Brescianini, Hehn and
D'Andrea, "Nonlinear Quadrocopter Attitude Control", ETH IDSC 2013).

1. Reduced attitude: ``qd_red`` rotates the current thrust axis onto the desired one (roll/pitch only).
2. Yaw is blended in with weight ``MC_YAW_WEIGHT`` so tilt is corrected first.
3. ``qe = q^-1 qd``, ``e = 2 sign(qe_w) qe_vec``, ``rate_sp = K e`` (yaw gain divided by the weight so
   the small-error yaw gain stays ``MC_YAW_P``), plus the yaw-rate feed-forward, clamped to the rate limits.
"""
from __future__ import annotations

import math

from autopilot.frames import quat_conj, quat_from_two_vectors, quat_mul, quat_normalize
from autopilot.params import ParamDef

PARAMS = (
    ParamDef("MC_ROLL_P", 9.0, 0.0, 20.0, "1/s", "Roll attitude P gain"),
    ParamDef("MC_PITCH_P", 9.0, 0.0, 20.0, "1/s", "Pitch attitude P gain"),
    ParamDef("MC_YAW_P", 2.8, 0.0, 10.0, "1/s", "Yaw attitude P gain"),
    ParamDef("MC_YAW_WEIGHT", 0.4, 0.0, 1.0, "", "Yaw weight relative to roll/pitch"),
    ParamDef("MC_ROLLRATE_MAX", 220.0, 0.0, 1800.0, "deg/s", "Max roll rate"),
    ParamDef("MC_PITCHRATE_MAX", 220.0, 0.0, 1800.0, "deg/s", "Max pitch rate"),
    ParamDef("MC_YAWRATE_MAX", 200.0, 0.0, 1800.0, "deg/s", "Max yaw rate"),
)


def _dcm_z(q):
    """Third column of R(q): the body z axis expressed in NED."""
    w, x, y, z = q
    return (2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y))


class AttitudeControl:
    """Quaternion attitude P controller producing body-rate setpoints (PX4 ``AttitudeControl``).

    Parameters
    ----------
    params : ParamStore or mapping of str to float
        Reads ``MC_ROLL_P``, ``MC_PITCH_P``, ``MC_YAW_P`` (1/s), ``MC_YAW_WEIGHT`` and
        ``MC_*RATE_MAX`` (deg/s); cached by :meth:`load`.

    Attributes
    ----------
    yaw_w : float
        Yaw weight (``MC_YAW_WEIGHT``, at least 1e-3).
    k : tuple of 3 float
        Roll, pitch, yaw gains, 1/s (yaw divided by ``yaw_w``).
    rate_max : tuple of 3 float
        Roll, pitch, yaw rate limits, rad/s.
    """
    def __init__(self, params):
        self.load(params)

    def load(self, p) -> None:
        """Cache gains and rate limits from the parameters (call again when they change).

        Parameters
        ----------
        p : ParamStore or mapping of str to float
            Parameter values, units as in :data:`PARAMS`.
        """
        self.yaw_w = max(p["MC_YAW_WEIGHT"], 1e-3)
        self.k = (p["MC_ROLL_P"], p["MC_PITCH_P"], p["MC_YAW_P"] / self.yaw_w)
        self.rate_max = (math.radians(p["MC_ROLLRATE_MAX"]), math.radians(p["MC_PITCHRATE_MAX"]),
                         math.radians(p["MC_YAWRATE_MAX"]))

    def update(self, q, qd, yaw_rate_ff_rad_s: float = 0.0):
        """Current attitude q, desired qd (both body->NED) -> body rate setpoint (rad/s, FRD).

        Parameters
        ----------
        q : sequence of 4 float
            Current attitude ``(w, x, y, z)``, body FRD -> NED, unit norm.
        qd : sequence of 4 float
            Desired attitude ``(w, x, y, z)``, body FRD -> NED, unit norm.
        yaw_rate_ff_rad_s : float
            Yaw-rate feed-forward about the NED down axis, rad/s (projected onto the body axes).

        Returns
        -------
        list of 3 float
            Body-rate setpoint ``(p, q, r)``, FRD, rad/s, each clamped to ``rate_max``.
        """
        e_z = _dcm_z(q)
        e_z_d = _dcm_z(qd)
        qd_red = quat_from_two_vectors(e_z, e_z_d)
        if abs(qd_red[1]) > 1 - 1e-5 or abs(qd_red[2]) > 1 - 1e-5:
            qd_red = qd                      # upside-down: the full attitude is as good
        else:
            qd_red = quat_mul(qd_red, q)
        q_mix = quat_mul(quat_conj(qd_red), qd)
        if q_mix[0] < 0:
            q_mix = (-q_mix[0], -q_mix[1], -q_mix[2], -q_mix[3])
        c0 = max(-1.0, min(1.0, q_mix[0]))
        c3 = max(-1.0, min(1.0, q_mix[3]))
        w = self.yaw_w
        qd = quat_normalize(quat_mul(qd_red, (math.cos(w * math.acos(c0)), 0.0, 0.0, math.sin(w * math.asin(c3)))))
        qe = quat_mul(quat_conj(q), qd)
        s = 2.0 if qe[0] >= 0 else -2.0
        e = (s * qe[1], s * qe[2], s * qe[3])
        k = self.k
        # yaw-rate feed-forward: world z expressed in the body frame
        zb = _dcm_z(quat_conj(q))
        out = []
        for i in range(3):
            v = k[i] * e[i] + zb[i] * yaw_rate_ff_rad_s
            lim = self.rate_max[i]
            out.append(-lim if v < -lim else (lim if v > lim else v))
        return out
