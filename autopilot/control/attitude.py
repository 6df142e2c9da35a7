"""Quaternion attitude control, tilt before yaw (PX4 ``AttitudeControl.cpp``, after Brescianini, Hehn and
D'Andrea, "Nonlinear Quadrocopter Attitude Control", ETH IDSC 2013).

1. Reduced attitude: ``qd_red`` rotates the current thrust axis onto the desired one (roll/pitch only).
2. Yaw is blended in with weight ``MC_YAW_WEIGHT`` so tilt is corrected first.
3. ``qe = q^-1 qd``, ``e = 2 sign(qe_w) qe_vec``, ``rate_sp = K e`` (yaw gain divided by the weight so
   the small-error yaw gain stays ``MC_YAW_P``), plus the yaw-rate feed-forward, clamped to the rate limits.
"""
from __future__ import annotations

import math

from math import acos, asin, cos, sin, sqrt

from autopilot.control import inner_kernel
from autopilot.frames import quat_from_two_vectors
from autopilot.params import ParamDef

_INF = math.inf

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
    compiled : bool or None
        :meth:`update` runs the numba-compiled :func:`~autopilot.control.inner_kernel.attitude_rates`
        (else the same function in Python); both give the same doubles.  Default:
        :func:`~autopilot.control.inner_kernel.compiled_default`.

    Attributes
    ----------
    yaw_w : float
        Yaw weight (``MC_YAW_WEIGHT``, at least 1e-3).
    k : tuple of 3 float
        Roll, pitch, yaw gains, 1/s (yaw divided by ``yaw_w``).
    rate_max : tuple of 3 float
        Roll, pitch, yaw rate limits, rad/s.

    Notes
    -----
    ``k``, ``rate_max`` and ``yaw_w`` are read by :meth:`update` as :meth:`load` left them (call it again after
    changing them).
    """
    def __init__(self, params, compiled: bool | None = None):
        self.set_compiled(inner_kernel.compiled_default() if compiled is None else compiled)
        self.load(params)

    def set_compiled(self, on: bool) -> None:
        """Run the compiled kernel (True) or its Python form (False); the same doubles either way.

        Parameters
        ----------
        on : bool
            Compiled (requires numba).
        """
        self.compiled = bool(on)
        self._kernel = None                    # looked up at the first update (a cold numba cache compiles it then)

    def __getstate__(self) -> dict:
        """Pickle without the kernel (rebuilt by ``__setstate__``)."""
        state = self.__dict__.copy()
        state.pop("_kernel", None)
        return state

    def __setstate__(self, state: dict) -> None:
        """Restore a pickled controller and look its kernel up again."""
        self.__dict__.update(state)
        self._kernel = None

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
        self._gains = self.k + self.rate_max + (self.yaw_w,)      # the kernel's last seven arguments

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

        Notes
        -----
        :func:`~autopilot.control.inner_kernel.attitude_rates`; its rare cases (thrust axes almost opposite, a
        quaternion that cannot be normalised: ``ValueError``) run :meth:`update_python`.
        """
        k = self._kernel
        if k is None:
            k = self._kernel = (inner_kernel.compiled(inner_kernel.attitude_rates) if self.compiled
                                else inner_kernel.attitude_rates)
        code, r0, r1, r2 = k(*q, *qd, yaw_rate_ff_rad_s, *self._gains)
        if code == 0:
            return [r0, r1, r2]
        return self.update_python(q, qd, yaw_rate_ff_rad_s)

    def update_python(self, q, qd, yaw_rate_ff_rad_s: float = 0.0):
        """:meth:`update` in Python with the quaternion helpers (its rare cases; the same doubles otherwise).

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
        # the same expressions as _dcm_z, quat_from_two_vectors, quat_mul, quat_conj and quat_normalize, inlined
        # (one function call instead of ten at 250 Hz); the rare branches call the helpers
        w0, x0, y0, z0 = q
        dw, dx, dy, dz = qd
        u0, u1, u2 = 2 * (x0 * z0 + w0 * y0), 2 * (y0 * z0 - w0 * x0), 1 - 2 * (x0 * x0 + y0 * y0)
        v0, v1, v2 = 2 * (dx * dz + dw * dy), 2 * (dy * dz - dw * dx), 1 - 2 * (dx * dx + dy * dy)
        d = u0 * v0 + u1 * v1 + u2 * v2
        if d < -0.999999:
            rw, rx, ry, rz = quat_from_two_vectors((u0, u1, u2), (v0, v1, v2))
        else:
            a0, a1, a2, a3 = 1.0 + d, u1 * v2 - u2 * v1, u2 * v0 - u0 * v2, u0 * v1 - u1 * v0
            n = sqrt(a0 * a0 + a1 * a1 + a2 * a2 + a3 * a3)
            if not 0.0 < n < _INF:                     # (not n > 0.0 or not math.isfinite(n))
                raise ValueError(f"cannot normalise quaternion {(a0, a1, a2, a3)}")
            rw, rx, ry, rz = a0 / n, a1 / n, a2 / n, a3 / n
        if abs(rx) > 1 - 1e-5 or abs(ry) > 1 - 1e-5:
            rw, rx, ry, rz = dw, dx, dy, dz        # upside-down: the full attitude is as good
        else:                                      # qd_red = qd_red * q
            rw, rx, ry, rz = (rw * w0 - rx * x0 - ry * y0 - rz * z0,
                              rw * x0 + rx * w0 + ry * z0 - rz * y0,
                              rw * y0 - rx * z0 + ry * w0 + rz * x0,
                              rw * z0 + rx * y0 - ry * x0 + rz * w0)
        # q_mix = conj(qd_red) * qd
        cw, cx, cy, cz = rw, -rx, -ry, -rz
        m0 = cw * dw - cx * dx - cy * dy - cz * dz
        m3 = cw * dz + cx * dy - cy * dx + cz * dw
        if m0 < 0:
            m0, m3 = -m0, -m3
        c0 = m0 if m0 < 1.0 else 1.0                   # max(-1.0, min(1.0, m)): NaN -> 1.0 as there
        c0 = c0 if c0 > -1.0 else -1.0
        c3 = m3 if m3 < 1.0 else 1.0
        c3 = c3 if c3 > -1.0 else -1.0
        w = self.yaw_w
        bw, bz = cos(w * acos(c0)), sin(w * asin(c3))
        # qd = normalize(qd_red * (bw, 0, 0, bz))
        t0 = rw * bw - rx * 0.0 - ry * 0.0 - rz * bz
        t1 = rw * 0.0 + rx * bw + ry * bz - rz * 0.0
        t2 = rw * 0.0 - rx * bz + ry * bw + rz * 0.0
        t3 = rw * bz + rx * 0.0 - ry * 0.0 + rz * bw
        n = sqrt(t0 * t0 + t1 * t1 + t2 * t2 + t3 * t3)
        if not 0.0 < n < _INF:
            raise ValueError(f"cannot normalise quaternion {(t0, t1, t2, t3)}")
        t0, t1, t2, t3 = t0 / n, t1 / n, t2 / n, t3 / n
        # qe = conj(q) * qd
        iw, ix, iy, iz = w0, -x0, -y0, -z0
        e0 = iw * t0 - ix * t1 - iy * t2 - iz * t3
        e1 = iw * t1 + ix * t0 + iy * t3 - iz * t2
        e2 = iw * t2 - ix * t3 + iy * t0 + iz * t1
        e3 = iw * t3 + ix * t2 - iy * t1 + iz * t0
        s = 2.0 if e0 >= 0 else -2.0
        k0, k1, k2 = self.k
        l0, l1, l2 = self.rate_max
        # yaw-rate feed-forward: world z expressed in the body frame (_dcm_z of conj(q))
        zb0, zb1, zb2 = 2 * (ix * iz + iw * iy), 2 * (iy * iz - iw * ix), 1 - 2 * (ix * ix + iy * iy)
        r0 = k0 * (s * e1) + zb0 * yaw_rate_ff_rad_s
        r1 = k1 * (s * e2) + zb1 * yaw_rate_ff_rad_s
        r2 = k2 * (s * e3) + zb2 * yaw_rate_ff_rad_s
        return [-l0 if r0 < -l0 else (l0 if r0 > l0 else r0),
                -l1 if r1 < -l1 else (l1 if r1 > l1 else r1),
                -l2 if r2 < -l2 else (l2 if r2 > l2 else r2)]
