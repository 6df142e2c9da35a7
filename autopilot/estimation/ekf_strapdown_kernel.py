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

#: Length of the packed buffer: x (16), rate (3), specific force NED (3), its increments over dt (3).
NS = 25
_G = G_M_S2


def strapdown_kernel(S, ax, ay, az, gx, gy, gz, dt):
    """One IMU interval of the nominal state on the packed buffer ``S`` (the propagation's expressions, in order).

    Parameters
    ----------
    S : numpy.ndarray, shape (25,)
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
