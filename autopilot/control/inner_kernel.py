"""Attitude and body-rate control arithmetic as flat kernels (numba-compiled when it is there).

:class:`~autopilot.control.attitude.AttitudeControl` and :class:`~autopilot.control.rate.RateControl` call
these at the control rate (250 Hz).  One source serves both paths, as :mod:`autopilot.estimation.ekf_kernel`
and :mod:`sitl.sensor_kernel` do: :func:`compiled` builds ``numba.njit(cache=True)`` of a kernel (no
fastmath: IEEE arithmetic in source order, no contraction into fused multiply-adds; ``math.acos``, ``asin``,
``cos``, ``sin`` are libm's, ``sqrt`` is the correctly rounded instruction), the fallback (``SITL_NO_NUMBA=1``
in the environment, or no numba) calls the very same function on Python floats and lists.  Both give what
the former per-class Python code gave, bit for bit (tests/unit/test_inner_kernel.py, ``bench/trace_flight.py``).

CPython computes ``x ** 2`` as libm's ``pow(x, 2.0)``, which need not round as ``x * x`` does; numba lowers
``x ** y`` to LLVM's ``pow``, which LLVM rewrites into ``x * x`` when ``y`` is the constant 2.  So the rate kernel
reads its exponent 2.0 from the gains (``G_TWO``): a run-time value, so the compiled code calls libm's ``pow`` as
CPython does (and ``x ** 2.0`` is ``x ** 2`` in CPython: the integer exponent is converted to 2.0).

The kernels take scalars and return tuples; the rate kernel keeps its state in a flat container
(:data:`RATE_STATE_SIZE` values: a numpy array for the compiled kernel, a list for the fallback).
"""
from __future__ import annotations

import importlib.util
import math
import os

from autopilot.numba_cache import entry_point, lazy_njit  # noqa: F401  (entry_point: the control kernels' callers)

#: True when numba is installed and ``SITL_NO_NUMBA`` is unset, empty or "0" (read at import).
JITABLE = importlib.util.find_spec("numba") is not None and os.environ.get("SITL_NO_NUMBA", "") in ("", "0")

_COMPILED: dict = {}
_DEFAULT: list = []             # [bool]: whether new controllers use the compiled kernels (see compiled_default)
_INF = math.inf
_I_FACTOR_RATE = math.radians(400.0)

# rate state layout: integrator (3), derivative filter (3), previous rate (3), previous-rate-valid flag,
# the (dt, cut-off) the filter coefficient was computed for, the coefficient
S_INT, S_DF, S_PREV, S_HAS_PREV, S_ALPHA_DT, S_ALPHA_FC, S_ALPHA = 0, 3, 6, 9, 10, 11, 12
RATE_STATE_SIZE = 13
# rate gains layout: kp (3), ki (3), kd (3), kff (3), integrator limits (3), derivative cut-off (Hz), the
# exponent 2.0 of the integrator's gain reduction (a run-time value: see the module docstring)
G_KP, G_KI, G_KD, G_KFF, G_ILIM, G_FC, G_TWO = 0, 3, 6, 9, 12, 15, 16
RATE_GAINS_SIZE = 17


def rate_state_init() -> list:
    """A cleared rate state (integrator and filter zero, no previous rate, no filter coefficient).

    Returns
    -------
    list of float
        :data:`RATE_STATE_SIZE` values (the coefficient cache holds NaN: recomputed at the first step).
    """
    nan = math.nan
    return [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, nan, nan, 1.0]


def attitude_rates(w0, x0, y0, z0, dw, dx, dy, dz, yaw_rate_ff, k0, k1, k2, l0, l1, l2, yaw_w):
    """:meth:`AttitudeControl.update <autopilot.control.attitude.AttitudeControl.update>`'s arithmetic on scalars.

    Parameters
    ----------
    w0, x0, y0, z0 : float
        Current attitude quaternion, body FRD -> NED.
    dw, dx, dy, dz : float
        Desired attitude quaternion, body FRD -> NED.
    yaw_rate_ff : float
        Yaw-rate feed-forward about the NED down axis, rad/s.
    k0, k1, k2 : float
        Roll, pitch, yaw gains, 1/s (yaw already divided by the yaw weight).
    l0, l1, l2 : float
        Roll, pitch, yaw rate limits, rad/s.
    yaw_w : float
        Yaw weight.

    Returns
    -------
    tuple of (int, float, float, float)
        ``(0, p, q, r)``: the body-rate setpoint, FRD, rad/s; ``(1, 0, 0, 0)``: a rare case (thrust axes almost
        opposite, or a quaternion that cannot be normalised) the caller computes with the helpers (or raises).
    """
    u0, u1, u2 = 2 * (x0 * z0 + w0 * y0), 2 * (y0 * z0 - w0 * x0), 1 - 2 * (x0 * x0 + y0 * y0)
    v0, v1, v2 = 2 * (dx * dz + dw * dy), 2 * (dy * dz - dw * dx), 1 - 2 * (dx * dx + dy * dy)
    d = u0 * v0 + u1 * v1 + u2 * v2
    if d < -0.999999:
        return 1, 0.0, 0.0, 0.0
    a0, a1, a2, a3 = 1.0 + d, u1 * v2 - u2 * v1, u2 * v0 - u0 * v2, u0 * v1 - u1 * v0
    n = math.sqrt(a0 * a0 + a1 * a1 + a2 * a2 + a3 * a3)
    if not 0.0 < n < _INF:
        return 1, 0.0, 0.0, 0.0
    rw, rx, ry, rz = a0 / n, a1 / n, a2 / n, a3 / n
    if abs(rx) > 1 - 1e-5 or abs(ry) > 1 - 1e-5:
        rw, rx, ry, rz = dw, dx, dy, dz
    else:
        rw, rx, ry, rz = (rw * w0 - rx * x0 - ry * y0 - rz * z0,
                          rw * x0 + rx * w0 + ry * z0 - rz * y0,
                          rw * y0 - rx * z0 + ry * w0 + rz * x0,
                          rw * z0 + rx * y0 - ry * x0 + rz * w0)
    cw, cx, cy, cz = rw, -rx, -ry, -rz
    m0 = cw * dw - cx * dx - cy * dy - cz * dz
    m3 = cw * dz + cx * dy - cy * dx + cz * dw
    if m0 < 0:
        m0, m3 = -m0, -m3
    c0 = m0 if m0 < 1.0 else 1.0
    c0 = c0 if c0 > -1.0 else -1.0
    c3 = m3 if m3 < 1.0 else 1.0
    c3 = c3 if c3 > -1.0 else -1.0
    bw, bz = math.cos(yaw_w * math.acos(c0)), math.sin(yaw_w * math.asin(c3))
    t0 = rw * bw - rx * 0.0 - ry * 0.0 - rz * bz
    t1 = rw * 0.0 + rx * bw + ry * bz - rz * 0.0
    t2 = rw * 0.0 - rx * bz + ry * bw + rz * 0.0
    t3 = rw * bz + rx * 0.0 - ry * 0.0 + rz * bw
    n = math.sqrt(t0 * t0 + t1 * t1 + t2 * t2 + t3 * t3)
    if not 0.0 < n < _INF:
        return 1, 0.0, 0.0, 0.0
    t0, t1, t2, t3 = t0 / n, t1 / n, t2 / n, t3 / n
    iw, ix, iy, iz = w0, -x0, -y0, -z0
    e0 = iw * t0 - ix * t1 - iy * t2 - iz * t3
    e1 = iw * t1 + ix * t0 + iy * t3 - iz * t2
    e2 = iw * t2 - ix * t3 + iy * t0 + iz * t1
    e3 = iw * t3 + ix * t2 - iy * t1 + iz * t0
    s = 2.0 if e0 >= 0 else -2.0
    zb0, zb1, zb2 = 2 * (ix * iz + iw * iy), 2 * (iy * iz - iw * ix), 1 - 2 * (ix * ix + iy * iy)
    r0 = k0 * (s * e1) + zb0 * yaw_rate_ff
    r1 = k1 * (s * e2) + zb1 * yaw_rate_ff
    r2 = k2 * (s * e3) + zb2 * yaw_rate_ff
    return (0, -l0 if r0 < -l0 else (l0 if r0 > l0 else r0),
            -l1 if r1 < -l1 else (l1 if r1 > l1 else r1),
            -l2 if r2 < -l2 else (l2 if r2 > l2 else r2))


def rate_step(s, g, r0, r1, r2, s0, s1, s2, dt_s, landed, sp0, sp1, sp2, sn0, sn1, sn2):
    """:meth:`RateControl.update <autopilot.control.rate.RateControl.update>`'s arithmetic: one PID step.

    Parameters
    ----------
    s : array or list of float
        Rate state (layout ``S_*``), updated in place.
    g : array or list of float
        Gains (layout ``G_*``): kp, ki, kd, kff per axis (normalised torque per rad/s, per rad, per rad/s^2),
        integrator limits (normalised torque), derivative cut-off (Hz), 2.0.
    r0, r1, r2 : float
        Measured body rate, FRD, rad/s.
    s0, s1, s2 : float
        Body-rate setpoint, FRD, rad/s.
    dt_s : float
        Time since the previous update, s.
    landed : bool
        On the ground: the integrator does not run.
    sp0, sp1, sp2, sn0, sn1, sn2 : bool
        Per axis, the allocator saturated positive / negative last step.

    Returns
    -------
    tuple of 3 float
        Torque demand ``(roll, pitch, yaw)``, normalised, not clamped.
    """
    if s[S_HAS_PREV] != 0.0:
        p0, p1, p2 = s[S_PREV], s[S_PREV + 1], s[S_PREV + 2]
    else:
        p0, p1, p2 = r0, r1, r2
    s[S_PREV], s[S_PREV + 1], s[S_PREV + 2], s[S_HAS_PREV] = r0, r1, r2, 1.0
    fc = g[G_FC]
    if dt_s != s[S_ALPHA_DT] or fc != s[S_ALPHA_FC]:
        s[S_ALPHA_DT], s[S_ALPHA_FC] = dt_s, fc
        s[S_ALPHA] = dt_s / (dt_s + 1.0 / (2 * math.pi * fc)) if fc > 0 else 1.0
    alpha = s[S_ALPHA]
    e0, e1, e2 = s0 - r0, s1 - r1, s2 - r2
    if dt_s > 0:
        s[S_DF] += alpha * ((r0 - p0) / dt_s - s[S_DF])
        s[S_DF + 1] += alpha * ((r1 - p1) / dt_s - s[S_DF + 1])
        s[S_DF + 2] += alpha * ((r2 - p2) / dt_s - s[S_DF + 2])
    else:
        s[S_DF] += alpha * (0.0 - s[S_DF])
        s[S_DF + 1] += alpha * (0.0 - s[S_DF + 1])
        s[S_DF + 2] += alpha * (0.0 - s[S_DF + 2])
    o0 = g[G_KP] * e0 + s[S_INT] - g[G_KD] * s[S_DF] + g[G_KFF] * s0
    o1 = g[G_KP + 1] * e1 + s[S_INT + 1] - g[G_KD + 1] * s[S_DF + 1] + g[G_KFF + 1] * s1
    o2 = g[G_KP + 2] * e2 + s[S_INT + 2] - g[G_KD + 2] * s[S_DF + 2] + g[G_KFF + 2] * s2
    if not landed:
        two = g[G_TWO]
        ei = e0
        if (sp0 and ei > 0) or (sn0 and ei < 0):
            ei = 0.0
        f = 1.0 - (e0 / _I_FACTOR_RATE) ** two
        v = s[S_INT] + (f if f > 0.0 else 0.0) * g[G_KI] * ei * dt_s
        lim = g[G_ILIM]
        s[S_INT] = -lim if v < -lim else (lim if v > lim else v)
        ei = e1
        if (sp1 and ei > 0) or (sn1 and ei < 0):
            ei = 0.0
        f = 1.0 - (e1 / _I_FACTOR_RATE) ** two
        v = s[S_INT + 1] + (f if f > 0.0 else 0.0) * g[G_KI + 1] * ei * dt_s
        lim = g[G_ILIM + 1]
        s[S_INT + 1] = -lim if v < -lim else (lim if v > lim else v)
        ei = e2
        if (sp2 and ei > 0) or (sn2 and ei < 0):
            ei = 0.0
        f = 1.0 - (e2 / _I_FACTOR_RATE) ** two
        v = s[S_INT + 2] + (f if f > 0.0 else 0.0) * g[G_KI + 2] * ei * dt_s
        lim = g[G_ILIM + 2]
        s[S_INT + 2] = -lim if v < -lim else (lim if v > lim else v)
    return o0, o1, o2


def thrust_attitude(t0, t1, t2, yaw_sp_rad, two):
    """:func:`~autopilot.control.position.thrust_to_attitude`'s arithmetic (PX4 ``bodyzToAttitude``) on scalars.

    Parameters
    ----------
    t0, t1, t2 : float
        Thrust vector, NED, normalised.
    yaw_sp_rad : float
        Yaw setpoint, rad.
    two : float
        2.0 (the exponent of the squares, a run-time value: see the module docstring).

    Returns
    -------
    tuple of 5 float
        ``(w, x, y, z, thrust)``: the attitude setpoint, body FRD -> NED, ``w >= 0``, and ``|thr_ned|``.
    """
    mag = math.sqrt(t0 ** two + t1 ** two + t2 ** two)
    if mag > 1e-6:
        m02, m12, m22 = -t0 / mag, -t1 / mag, -t2 / mag
    else:
        m02, m12, m22 = 0.0, 0.0, 1.0
    y0, y1, y2 = -math.sin(yaw_sp_rad), math.cos(yaw_sp_rad), 0.0
    m00, m10, m20 = y1 * m22 - y2 * m12, y2 * m02 - y0 * m22, y0 * m12 - y1 * m02
    if m22 < 0:
        m00, m10, m20 = -m00, -m10, -m20
    n = math.sqrt(m00 ** two + m10 ** two + m20 ** two)
    if n < 1e-6:
        m00, m10, m20 = 0.0, 0.0, 1.0
    else:
        m00, m10, m20 = m00 / n, m10 / n, m20 / n
    m01, m11, m21 = m12 * m20 - m22 * m10, m22 * m00 - m02 * m20, m02 * m10 - m12 * m00
    tr = m00 + m11 + m22
    if tr > 0:
        s = math.sqrt(tr + 1.0) * 2
        q0, q1, q2, q3 = 0.25 * s, (m21 - m12) / s, (m02 - m20) / s, (m10 - m01) / s
    elif m00 > m11 and m00 > m22:
        s = math.sqrt(1.0 + m00 - m11 - m22) * 2
        q0, q1, q2, q3 = (m21 - m12) / s, 0.25 * s, (m01 + m10) / s, (m02 + m20) / s
    elif m11 > m22:
        s = math.sqrt(1.0 + m11 - m00 - m22) * 2
        q0, q1, q2, q3 = (m02 - m20) / s, (m01 + m10) / s, 0.25 * s, (m12 + m21) / s
    else:
        s = math.sqrt(1.0 + m22 - m00 - m11) * 2
        q0, q1, q2, q3 = (m10 - m01) / s, (m02 + m20) / s, (m12 + m21) / s, 0.25 * s
    if q0 < 0:
        q0, q1, q2, q3 = -q0, -q1, -q2, -q3
    return q0, q1, q2, q3, mag


def compiled(fn):
    """The numba-compiled version of :func:`attitude_rates`, :func:`rate_step` or :func:`thrust_attitude` (built once).

    The signatures are explicit (float64 scalars, bool flags, float64 arrays), so integer or numpy-scalar
    arguments convert instead of compiling another specialisation; cached on disk (``cache=True``).

    Parameters
    ----------
    fn : callable
        :func:`attitude_rates`, :func:`rate_step` or :func:`thrust_attitude`.

    Returns
    -------
    numba dispatcher

    Raises
    ------
    RuntimeError
        numba is off (``SITL_NO_NUMBA=1`` at import) or not installed.
    """
    def sig():
        from numba import types
        f8, b1, arr = types.float64, types.boolean, types.float64[::1]
        if fn is attitude_rates:
            return types.Tuple((types.int64, f8, f8, f8))(*([f8] * 16))
        if fn is thrust_attitude:
            return types.UniTuple(f8, 5)(f8, f8, f8, f8, f8)
        if fn is rate_step:
            return types.UniTuple(f8, 3)(arr, arr, *([f8] * 7), b1, *([b1] * 6))
        raise ValueError(f"not a kernel of this module: {fn!r}")
    return lazy_njit(_COMPILED, fn, JITABLE, "inner-loop", sig)


def compiled_default() -> bool:
    """Whether the control kernels run compiled (:func:`set_compiled_default` changes it; initially :data:`JITABLE`).

    As the EKF's kernel: compiled whenever numba is there (a cold disk cache compiles the kernels at their first
    call: about 3.2 s of CPU for the fused inner step, the trajectory's and ``thrust_to_attitude``'s).  A vehicle
    shell that must answer soon on a cold cache (:func:`~autopilot.control.inner_step.cache_warm` False) sets
    False before the first step, runs :func:`~autopilot.control.inner_step.warm_up` in a child process and sets
    True when it is done: the controllers fly the Python forms (the same doubles) meanwhile, and the flight
    stack's follow at their next step.

    Returns
    -------
    bool
        The current default.
    """
    if not _DEFAULT:
        _DEFAULT.append(JITABLE)
    return _DEFAULT[0]


def set_compiled_default(on: bool) -> None:
    """Set :func:`compiled_default` (the flight stack's controllers, trajectory and ``thrust_to_attitude`` follow).

    Parameters
    ----------
    on : bool
        Use the compiled kernels (ignored without numba).
    """
    _DEFAULT[:] = [bool(on) and JITABLE]
