"""One strapdown attitude/velocity increment from a bias-corrected IMU sample (plain floats, pure).

Used by the external-estimate propagator; the EKF's nominal-state prediction writes the same expressions out in
:meth:`~autopilot.estimation.ekf_propagation.PropagationMixin._propagate` (one call less at 250 Hz;
``tests/unit/test_ekf_fast.py`` checks the two bit for bit), so both integrate the IMU identically: second-order
quaternion increment from the angular rate, specific force taken in the mid-interval body frame (first-order
rotation compensation), rotated into NED with the start attitude.
"""
from __future__ import annotations

import math


def strapdown_step(qw, qx, qy, qz, wx, wy, wz, fx, fy, fz, dt):
    """One IMU interval of attitude and specific force (plain floats; shared by EKF and external propagation).

    Parameters
    ----------
    qw, qx, qy, qz : float
        Attitude at the start of the interval, body FRD -> NED, unit quaternion (w, x, y, z).
    wx, wy, wz : float
        Bias-corrected angular rate, body FRD, rad/s.
    fx, fy, fz : float
        Bias-corrected specific force, body FRD, m/s^2.
    dt : float
        Interval, s.

    Returns
    -------
    tuple of 7 float
        ``(qw, qx, qy, qz)`` at the end of the interval (normalised) and the specific force
        ``(f_n, f_e, f_d)`` in NED, m/s^2 (gravity not added).
    """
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
    # velocity increment in the start-of-interval body frame, first-order rotation compensation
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
    return nw * inv, nx * inv, ny * inv, nz * inv, an, ae, ad
