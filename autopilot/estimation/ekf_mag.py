"""Magnetometer heading fusion of the EKF localizer (a mixin of :class:`autopilot.estimation.ekf.EkfEstimator`).

Heading only (no 3-axis field states): the innovation ``decl - atan2(m_e, m_n)`` of the field rotated
into NED, with the Jacobian of the heading with respect to the NED-frame attitude error
``d(psi)/d(dtheta) = (-r20 r00 / dd, -r20 r10 / dd, 1)``, ``dd = r00^2 + r10^2``.
"""
from __future__ import annotations

import math

from autopilot.estimation.ekf_constants import MAG_FUSE_PERIOD_US, MAG_MAX_GAUSS, MAG_MIN_GAUSS
from autopilot.messages import MagSample

_M2_MIN = MAG_MIN_GAUSS ** 2         # squared field limits, G^2 (the same doubles as the expressions, once)
_M2_MAX = MAG_MAX_GAUSS ** 2
_PI = math.pi
_TWO_PI = 2.0 * math.pi
_atan2 = math.atan2


def heading_sample(S, mx, my, mz, decl, msum, mcount):
    """One magnetometer sample's heading innovation on the filter's attitude ``S[0:4]`` (``MagMixin._on_mag``'s
    expressions up to the accumulation, in order; compiled by :func:`autopilot.estimation.ekf_kernel.compiled_heading`).

    Parameters
    ----------
    S : numpy.ndarray, shape (34,)
        The strapdown's packed buffer; ``S[0:4]`` the attitude quaternion (w, x, y, z), body FRD -> NED.
    mx, my, mz : float
        Magnetic field, body FRD, gauss.
    decl : float
        Declination, rad.
    msum : float
        The innovations accumulated in the window, rad.
    mcount : int
        Their number.

    Returns
    -------
    tuple
        ``(code, y)``: ``code`` 0 when the field's magnitude is absurd, 1 when its horizontal part is under 0.05 G
        (no heading), 2 with ``y`` the wrapped innovation ``decl - azimuth(R(q) m)`` (rad, averaged around the
        window's mean); ``y`` is 0.0 for codes 0 and 1.
    """
    m2 = mx * mx + my * my + mz * mz
    if not (_M2_MIN < m2 < _M2_MAX):
        return 0, 0.0
    qw = S[0]
    qx = S[1]
    qy = S[2]
    qz = S[3]
    tx = 2.0 * (qy * mz - qz * my)
    ty = 2.0 * (qz * mx - qx * mz)
    tz = 2.0 * (qx * my - qy * mx)
    mn = mx + qw * tx + (qy * tz - qz * ty)
    me = my + qw * ty + (qz * tx - qx * tz)
    if mn * mn + me * me < 0.0025:
        return 1, 0.0
    y = decl - math.atan2(me, mn)
    y = (y + _PI) % _TWO_PI - _PI
    if mcount:
        y0 = msum / mcount
        y = y0 + ((y - y0 + _PI) % _TWO_PI - _PI)
    return 2, y


class MagMixin:
    """Tilt-compensated magnetic heading fusion (part of the EKF)."""

    def _on_mag(self, s: MagSample, t: int) -> None:
        """Accumulate one tilt-compensated heading innovation (t in us); fuse the average at 10 Hz.

        The innovation is ``psi_meas - psi = decl - azimuth(R(q) m)`` (rad, wrapped, averaged around
        the first sample of the window); ``EKF2_MAG_TYPE`` 5 (none) and 6 (init only) skip fusion.
        """
        mx, my, mz = s.field_frd_gauss
        x = self._x
        kern = self._hdg_kernel
        if kern is not None and x is self._x_sync:     # the buffer holds _x: the sample's lines in one call
            code, y = kern(self._sbuf, mx, my, mz, self._decl, self._mag_sum, self._mag_n)
            if code == 0:
                self._bad_sample("mag", t)
                return
            mt = self._mag_type
            if mt == 5 or mt == 6 or code == 1:
                return
            self._mag_sum += y
            self._mag_n += 1
            if t - self._mag_fuse_t < MAG_FUSE_PERIOD_US:
                return
            self._fuse_heading(t, x[0], x[1], x[2], x[3])      # (x: the state the sample was rotated with)
            return
        m2 = mx * mx + my * my + mz * mz
        if not (_M2_MIN < m2 < _M2_MAX):
            self._bad_sample("mag", t)
            return
        mt = self._mag_type
        if mt == 5 or mt == 6:
            return
        qw, qx, qy, qz = x[0], x[1], x[2], x[3]
        # mn, me, _ = quat_rotate(q, (mx, my, mz)) written out (its first two components, the same expressions)
        tx = 2.0 * (qy * mz - qz * my)
        ty = 2.0 * (qz * mx - qx * mz)
        tz = 2.0 * (qx * my - qy * mx)
        mn = mx + qw * tx + (qy * tz - qz * ty)
        me = my + qw * ty + (qz * tx - qx * tz)
        if mn * mn + me * me < 0.0025:      # < 0.05 G horizontal: heading meaningless
            return
        # tilt-compensated heading innovation: psi_meas - psi = decl - azimuth(R(q) m)
        y = self._decl - _atan2(me, mn)
        y = (y + _PI) % _TWO_PI - _PI
        if self._mag_n:
            y0 = self._mag_sum / self._mag_n
            y = y0 + ((y - y0 + _PI) % _TWO_PI - _PI)
        self._mag_sum += y
        self._mag_n += 1
        if t - self._mag_fuse_t < MAG_FUSE_PERIOD_US:
            return
        self._fuse_heading(t, qw, qx, qy, qz)

    def _fuse_heading(self, t: int, qw: float, qx: float, qy: float, qz: float) -> None:
        """Fuse the window's mean heading innovation (t in us; the attitude the samples were rotated with)."""
        self._mag_fuse_t = t
        nm = self._mag_n
        y = self._mag_sum / nm
        self._mag_sum = 0.0
        self._mag_n = 0
        # R = quat_to_dcm(q)'s first column, written out (its expressions, in order)
        r00 = 1 - 2 * (qy * qy + qz * qz)
        r10 = 2 * (qx * qy + qw * qz)
        r20 = 2 * (qx * qz - qw * qy)
        dd = r00 * r00 + r10 * r10
        if dd < 0.1:
            return
        # d(psi)/d(dtheta) for the NED-frame attitude error
        h0 = -r20 * r00 / dd
        h1 = -r20 * r10 / dd
        Pi = self._kf.P.item                # entries as Python floats (the same doubles as P[i, j])
        r = self._head_noise ** 2 / nm
        S = (h0 * h0 * Pi(0, 0) + h1 * h1 * Pi(1, 1) + Pi(2, 2)
             + 2.0 * (h0 * h1 * Pi(0, 1) + h0 * Pi(0, 2) + h1 * Pi(1, 2))) + r
        ratio = y * y / (self._hdg_gate ** 2 * S)
        self._r_mag = float(ratio)
        n = self._innov_new             # (_note_innovations' stores, without the call and the keywords' dict)
        n["heading_rad"] = float(y)
        n["heading_var_rad2"] = float(S)
        n["heading_ratio"] = float(ratio)
        if ratio <= 1.0:
            H = self._H_hdg
            H[0, 0] = h0
            H[0, 1] = h1
            self._fuse_scalar(y, r, H)
            if not self._yaw_aligned:
                self._sq = False        # (the status's "converged" changes; the ratio and innovations are read fresh)
                self._yaw_aligned = True
