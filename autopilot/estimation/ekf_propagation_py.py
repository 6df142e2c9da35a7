"""The EKF's IMU prediction in Python (a mixin of :class:`autopilot.estimation.ekf.EkfEstimator`, under
:class:`~autopilot.estimation.ekf_propagation.PropagationMixin`): the strapdown and the covariance step when the
kernels run in Python (no numba, ``SITL_NO_NUMBA=1``, or a cold numba cache), the same doubles as the compiled path.
"""
from __future__ import annotations

import math

from autopilot.estimation.ekf_constants import COV_CHECK_EVERY, G_M_S2 as _G, VAR_DIVERGED, VAR_MIN
from autopilot.estimation.ekf_kernel import predict_step

_VAR_MIN_LIST = VAR_MIN.tolist()
_VAR_DIVERGED_LIST = VAR_DIVERGED.tolist()


class PythonPropagationMixin:
    """The Python forms of the nominal-state propagation and the covariance prediction (part of the EKF)."""

    def _propagate_python(self, t: int, dt_us: int, dt: float, ax: float, ay: float, az: float,
                          gx: float, gy: float, gz: float) -> bool:
        """:meth:`_propagate` in Python (no numba, ``SITL_NO_NUMBA=1``, or a cold cache): the same doubles.

        About 90 lines at 250 Hz: the strapdown increment (:func:`autopilot.estimation.strapdown.strapdown_step`,
        shared with the external estimate's propagation) is written out here, the same expressions in the same
        order (``tests/unit/test_ekf_fast.py`` checks the two against each other).

        Parameters
        ----------
        t : int
            Time of the IMU sample, us.
        dt_us : int
            Interval since the previous sample, us (> 0, clamped to 50 ms by the caller).
        dt : float
            The same interval, s (``dt_us * 1e-6``).
        ax, ay, az : float
            Specific force, body FRD, m/s^2 (raw, biases not removed).
        gx, gy, gz : float
            Angular rate, body FRD, rad/s (raw, biases not removed).

        Returns
        -------
        bool
            False if the nominal state became non-finite (the filter was reset, skip the measurements).
        """
        qw, qx, qy, qz, vn, ve, vd, pn, pe, pd, bgx, bgy, bgz, bax, bay, baz = self._x
        wx = gx - bgx
        wy = gy - bgy
        wz = gz - bgz
        fx = ax - bax
        fy = ay - bay
        fz = az - baz
        hdt = 0.5 * dt
        # strapdown_step(qw, qx, qy, qz, wx, wy, wz, fx, fy, fz, dt) written out (the same expressions, in order)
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
        nw, nx, ny, nz = nw * inv, nx * inv, ny * inv, nz * inv
        vn1 = vn + an * dt
        ve1 = ve + ae * dt
        vd1 = vd + (ad + _G) * dt
        pn += (vn + vn1) * hdt
        pe += (ve + ve1) * hdt
        pd += (vd + vd1) * hdt
        if not math.isfinite(nw + nx + ny + nz + vn1 + ve1 + vd1 + pn + pe + pd):
            self._diverge(t, "nominal state not finite")
            return False
        x = [nw, nx, ny, nz, vn1, ve1, vd1, pn, pe, pd, bgx, bgy, bgz, bax, bay, baz]
        self._x = x
        self._rate = (wx, wy, wz)
        self._acc_ned = (an, ae, ad + _G)
        self._hist_py.append((t, pn - self._cpn, pe - self._cpe, pd - self._cpd,
                              vn1 - self._cvn, ve1 - self._cve, vd1 - self._cvd))
        self._dvn += an * dt
        self._dve += ae * dt
        self._dvd += ad * dt
        acc = self._acc_us + dt_us
        if acc + (dt_us >> 1) >= self._predict_us:
            self._acc_us = 0
            self._predict_covariance(acc * 1e-6)
        else:
            self._acc_us = acc
        return True

    def _predict_covariance(self, dt: float) -> None:
        """``P = F P F^T + Q`` over the accumulated interval, symmetrised, floors and ceilings checked.

        The Python path (:meth:`_propagate_python`): the product runs on F's block structure
        (:func:`autopilot.estimation.ekf_kernel.predict_step` on Python lists), symmetrised and with ``q dt^2``
        (kept while ``dt`` repeats) added to the diagonal; every ``COV_CHECK_EVERY``-th prediction the variances
        are checked (floors applied, divergence reported) in the same call.  The compiled path does the same in
        :meth:`_propagate`, in the strapdown's call (:func:`autopilot.estimation.ekf_covariance.propagate_predict`).

        Parameters
        ----------
        dt : float
            Accumulated prediction interval, s.
        """
        inv_dt = 1.0 / dt
        a_n = self._dvn * inv_dt
        a_e = self._dve * inv_dt
        a_d = self._dvd * inv_dt
        self._dvn = self._dve = self._dvd = 0.0
        x = self._x
        if dt != self._q_dt:
            self._set_q(dt)
        self._npred += 1
        check = self._npred >= COV_CHECK_EVERY
        if check:
            self._npred = 0
        P0 = self._kf.P
        P = self._cov_a                 # write into a buffer that is not the current P (two alternate)
        if P is P0:
            P = self._cov_b
        code = predict_step(P0, [0.0] * 225, P, self._q_list, x[0], x[1], x[2], x[3], a_n, a_e, a_d, dt,
                            check, _VAR_MIN_LIST, _VAR_DIVERGED_LIST)
        if code == 2:
            self._diverge(self._t, "covariance diverged")
            return
        self._kf.P = P
        self._pd_of = None              # P was written in place: the cached diagonal is not its
