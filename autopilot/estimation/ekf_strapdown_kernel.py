"""The EKF's nominal-state strapdown step as one numba-compiled call (the Python form stays in the propagation).

:meth:`~autopilot.estimation.ekf_propagation.PropagationMixin._propagate` integrates the nominal state on every IMU
sample (250 Hz): about sixty float operations, which cost ~2-3 us as Python bytecode.  :func:`strapdown_kernel`
does the same expressions in the same order on a packed state buffer (:data:`NS` doubles: the 16 nominal states,
then the bias-corrected rate, the NED specific force and its increments over the interval) in one compiled call
(:func:`autopilot.estimation.ekf_kernel.compiled_strapdown`) of one array and seven floats (~0.5 us with the call).
The Python form of the step is the propagation's own code (``SITL_NO_NUMBA=1``, no numba, or a cold numba cache
while :mod:`sitl.kernel_warm_up` compiles this family); the two give the same doubles (``tests/unit/test_ekf_fast.py``): ``njit(cache=True)`` without fastmath keeps IEEE
arithmetic in source order (no contraction into fused multiply-adds) and ``sqrt`` is correctly rounded in both.
"""
from __future__ import annotations

import math

from autopilot.estimation.ekf_constants import G_M_S2
from autopilot.estimation.ekf_gps_checks import (AT_REST_HOLD_US, G_M_S2 as MOVE_G_M_S2, MOVE_ACCEL_M_S2,
                                                 MOVE_GYRO_RAD_S, MOVE_LPF_ALPHA)
from autopilot.estimation.ekf_history import MO_A, MO_G, MO_MOVED, MO_REST, NS as _NS, push_history

#: Length of the packed buffer: x (16), rate (3), specific force NED (3), its increments over dt (3), then the
#: cumulative corrections of position and velocity (n, e, d each; :func:`push_history` reads them), the increments
#: accumulated since the last covariance prediction (NED, m/s; the compiled path's ``_dvn`` ...), then the motion
#: detector and the delayed-state history ring (:mod:`.ekf_history`).
NS = _NS
_G = G_M_S2


def strapdown_outputs(S, t, ax, ay, az, gx, gy, gz, dt):
    """The tick's sample check, motion detector and :func:`strapdown_kernel`, the history entry, then the results as
    the Python values the filter keeps (one compiled call).

    The EKF's per-tick Python work around the step, done here on the same doubles with the same operations: the
    sample check (``|f|^2 < 40000`` and ``|w|^2 < 2500``; a failing sample changes nothing and is left to the
    Python path), the motion detector's update in the buffer (:func:`sample_motion`), the nominal state, the rate
    and acceleration tuples (gravity added: ``f_d + g``), the delayed-state history entry (position and velocity
    minus the cumulative corrections ``S[25:31]``, :func:`.ekf_history.push_history`) and the accumulated velocity
    increments.

    Parameters
    ----------
    S : numpy.ndarray, shape (NS,)
        The packed buffer (:data:`NS`); ``S[25:31]`` the cumulative corrections (p n, e, d in m, then v n, e, d in
        m/s, NED), ``S[31:34]`` the accumulated increments, then the motion detector and the history.
    t : int
        Time of the sample, us (the history entry's time).
    ax, ay, az, gx, gy, gz, dt
        As :func:`strapdown_kernel`.

    Returns
    -------
    tuple
        ``(code, x, rate, acc)``: ``code`` -2 when the sample fails the check (nothing done, the rest not
        meaningful), -1 when the step is not finite (``S`` unchanged but the motion detector), else 0; ``x`` the 16
        nominal states; ``rate`` body FRD rad/s; ``acc`` NED m/s^2 with gravity.  The specific force times ``dt``
        (m/s NED) is added to the accumulated increments ``S[31:34]``.
    """
    code = sample_motion(S, t, ax, ay, az, gx, gy, gz)
    if code == 0:
        if strapdown_kernel(S, ax, ay, az, gx, gy, gz, dt):
            S[31] += S[22]                  # (the propagation's ``self._dvn += v[22]``, ...)
            S[32] += S[23]
            S[33] += S[24]
            push_history(S, t)
        else:
            code = -1
    return (code,) + kernel_outputs(S)


def sample_motion(S, t, ax, ay, az, gx, gy, gz):
    """The IMU sample check and the motion detector's update in the buffer (the EKF's ``update`` and
    ``MotionDetector.update`` expressions, in their order).

    Parameters
    ----------
    S : numpy.ndarray, shape (NS,)
        The packed buffer; the detector's ``S[MO_G]``, ``S[MO_A]``, ``S[MO_MOVED]``, ``S[MO_REST]``
        (:mod:`.ekf_history`) are read and, for a sample passing the check, written.
    t : int
        Time of the sample, us.
    ax, ay, az : float
        Specific force, body FRD, m/s^2 (raw).
    gx, gy, gz : float
        Angular rate, body FRD, rad/s (raw).

    Returns
    -------
    int
        -2 when the sample fails the check (the detector unchanged), else 0.
    """
    a2 = ax * ax + ay * ay + az * az
    g2 = gx * gx + gy * gy + gz * gz
    if not (a2 < 40000.0 and g2 < 2500.0):
        return -2
    mg = S[MO_G]
    ma = S[MO_A]
    g = mg + MOVE_LPF_ALPHA * (math.sqrt(g2) - mg)
    a = ma + MOVE_LPF_ALPHA * (abs(math.sqrt(a2) - MOVE_G_M_S2) - ma)
    S[MO_G] = g
    S[MO_A] = a
    if g > MOVE_GYRO_RAD_S or a > MOVE_ACCEL_M_S2:
        S[MO_MOVED] = t
    S[MO_REST] = 1.0 if t - S[MO_MOVED] >= AT_REST_HOLD_US else 0.0
    return 0


def kernel_outputs(S):
    """The Python values of a propagated buffer: ``(x, rate, acc)`` as :func:`strapdown_outputs` returns them (the
    same expressions as the propagation's Python lines).

    Parameters
    ----------
    S : numpy.ndarray, shape (NS,)
        The packed buffer after :func:`strapdown_kernel` (:data:`NS`).

    Returns
    -------
    tuple
        ``(x, rate, acc)``, see :func:`strapdown_outputs`.
    """
    x = (S[0], S[1], S[2], S[3], S[4], S[5], S[6], S[7], S[8], S[9], S[10], S[11], S[12], S[13], S[14], S[15])
    return (x, (S[16], S[17], S[18]), (S[19], S[20], S[21] + _G))


def strapdown_kernel(S, ax, ay, az, gx, gy, gz, dt):
    """One IMU interval of the nominal state on the packed buffer ``S`` (the propagation's expressions, in order).

    Parameters
    ----------
    S : numpy.ndarray, shape (NS,)
        In: ``S[0:16]`` the nominal state (q w, x, y, z body FRD -> NED; v NED m/s; p NED m; gyro bias rad/s;
        accel bias m/s^2).  Out, when the step is finite: ``S[0:10]`` the propagated q, v, p (biases unchanged),
        ``S[16:19]`` the bias-corrected rate (body FRD, rad/s), ``S[19:22]`` the specific force in NED (m/s^2,
        gravity not added), ``S[22:25]`` that force times ``dt`` (m/s).  Not written when the result is not finite.
    ax, ay, az : float
        Specific force, body FRD, m/s^2 (raw, biases not removed).
    gx, gy, gz : float
        Angular rate, body FRD, rad/s (raw, biases not removed).
    dt : float
        Interval, s.

    Returns
    -------
    bool
        False if the propagated state is not finite (``S`` left as it was).
    """
    qw = S[0]
    qx = S[1]
    qy = S[2]
    qz = S[3]
    vn = S[4]
    ve = S[5]
    vd = S[6]
    pn = S[7]
    pe = S[8]
    pd = S[9]
    wx = gx - S[10]
    wy = gy - S[11]
    wz = gz - S[12]
    fx = ax - S[13]
    fy = ay - S[14]
    fz = az - S[15]
    hdt = 0.5 * dt
    hx = wx * hdt
    hy = wy * hdt
    hz = wz * hdt
    h2 = hx * hx + hy * hy + hz * hz
    dw = 1.0 - 0.5 * h2
    s = 1.0 - h2 * (1.0 / 6.0)
    dx = hx * s
    dy = hy * s
    dz = hz * s
    fx2 = fx + (hy * fz - hz * fy)
    fy2 = fy + (hz * fx - hx * fz)
    fz2 = fz + (hx * fy - hy * fx)
    tx = 2.0 * (qy * fz2 - qz * fy2)
    ty = 2.0 * (qz * fx2 - qx * fz2)
    tz = 2.0 * (qx * fy2 - qy * fx2)
    an = fx2 + qw * tx + (qy * tz - qz * ty)
    ae = fy2 + qw * ty + (qz * tx - qx * tz)
    ad = fz2 + qw * tz + (qx * ty - qy * tx)
    nw = qw * dw - qx * dx - qy * dy - qz * dz
    nx = qw * dx + qx * dw + qy * dz - qz * dy
    ny = qw * dy - qx * dz + qy * dw + qz * dx
    nz = qw * dz + qx * dy - qy * dx + qz * dw
    inv = 1.0 / math.sqrt(nw * nw + nx * nx + ny * ny + nz * nz)
    nw = nw * inv
    nx = nx * inv
    ny = ny * inv
    nz = nz * inv
    vn1 = vn + an * dt
    ve1 = ve + ae * dt
    vd1 = vd + (ad + _G) * dt
    pn += (vn + vn1) * hdt
    pe += (ve + ve1) * hdt
    pd += (vd + vd1) * hdt
    if not math.isfinite(nw + nx + ny + nz + vn1 + ve1 + vd1 + pn + pe + pd):
        return False
    S[0] = nw
    S[1] = nx
    S[2] = ny
    S[3] = nz
    S[4] = vn1
    S[5] = ve1
    S[6] = vd1
    S[7] = pn
    S[8] = pe
    S[9] = pd
    S[16] = wx
    S[17] = wy
    S[18] = wz
    S[19] = an
    S[20] = ae
    S[21] = ad
    S[22] = an * dt
    S[23] = ae * dt
    S[24] = ad * dt
    return True


def inject_kernel(S, X, lim_a):
    """The error injection of ``CorrectionMixin._inject`` on the packed buffer (the same expressions, in order).

    The error state ``X`` is moved into the nominal state ``S[0:16]`` (attitude by ``exp(dtheta) (x) q``, velocity
    and position added, the biases added and clamped, gyro to +-0.5 rad/s, accelerometer to ``lim_a``) and into
    the cumulative corrections ``S[25:31]``; ``X`` is set to zero.

    Parameters
    ----------
    S : numpy.ndarray, shape (NS,)
        The packed buffer (:data:`NS`), holding the filter's nominal state and corrections.
    X : numpy.ndarray, shape (15, 1)
        The filter's error state (filterpy's ``x``; zeroed).
    lim_a : float
        ``EKF2_ABL_LIM``, m/s^2.

    Returns
    -------
    tuple
        ``(ok, x, corrections)``: ``ok`` False when the correction is not finite (``S`` unchanged, ``X`` zeroed);
        ``x`` the 16 new nominal states; ``corrections`` the new ``(p_n, p_e, p_d, v_n, v_e, v_d)`` offsets.
    """
    d0 = X[0, 0]
    d1 = X[1, 0]
    d2 = X[2, 0]
    d3 = X[3, 0]
    d4 = X[4, 0]
    d5 = X[5, 0]
    d6 = X[6, 0]
    d7 = X[7, 0]
    d8 = X[8, 0]
    d9 = X[9, 0]
    d10 = X[10, 0]
    d11 = X[11, 0]
    d12 = X[12, 0]
    d13 = X[13, 0]
    d14 = X[14, 0]
    for i in range(15):
        X[i, 0] = 0.0
    tot = 0.0                           # (sum(d): left to right from zero)
    tot += d0
    tot += d1
    tot += d2
    tot += d3
    tot += d4
    tot += d5
    tot += d6
    tot += d7
    tot += d8
    tot += d9
    tot += d10
    tot += d11
    tot += d12
    tot += d13
    tot += d14
    if not math.isfinite(tot):
        return False, kernel_state(S), (S[25], S[26], S[27], S[28], S[29], S[30])
    qw = S[0]
    qx = S[1]
    qy = S[2]
    qz = S[3]
    ex = 0.5 * d0
    ey = 0.5 * d1
    ez = 0.5 * d2
    ew = 1.0
    nw = ew * qw - ex * qx - ey * qy - ez * qz
    nx = ew * qx + ex * qw + ey * qz - ez * qy
    ny = ew * qy - ex * qz + ey * qw + ez * qx
    nz = ew * qz + ex * qy - ey * qx + ez * qw
    inv = 1.0 / math.sqrt(nw * nw + nx * nx + ny * ny + nz * nz)
    S[28] += d3
    S[29] += d4
    S[30] += d5
    S[25] += d6
    S[26] += d7
    S[27] += d8
    nlim_a = -lim_a
    S[10] = _clamp(S[10] + d9, -0.5, 0.5)
    S[11] = _clamp(S[11] + d10, -0.5, 0.5)
    S[12] = _clamp(S[12] + d11, -0.5, 0.5)
    S[13] = _clamp(S[13] + d12, nlim_a, lim_a)
    S[14] = _clamp(S[14] + d13, nlim_a, lim_a)
    S[15] = _clamp(S[15] + d14, nlim_a, lim_a)
    S[0] = nw * inv
    S[1] = nx * inv
    S[2] = ny * inv
    S[3] = nz * inv
    S[4] += d3
    S[5] += d4
    S[6] += d5
    S[7] += d6
    S[8] += d7
    S[9] += d8
    return True, kernel_state(S), (S[25], S[26], S[27], S[28], S[29], S[30])


def _clamp(b, lo, hi):
    """``min(hi, max(lo, b))`` by the injection's two conditionals (the same picks, NaN and signed zeros included)."""
    m = b if b > lo else lo
    return m if m < hi else hi


def kernel_state(S):
    """The 16 nominal states of the packed buffer as a tuple.

    Parameters
    ----------
    S : numpy.ndarray, shape (NS,)
        The packed buffer (:data:`NS`).

    Returns
    -------
    tuple of 16 float
    """
    return (S[0], S[1], S[2], S[3], S[4], S[5], S[6], S[7], S[8], S[9], S[10], S[11], S[12], S[13], S[14], S[15])
