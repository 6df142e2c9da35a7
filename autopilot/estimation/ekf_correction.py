"""Measurement updates and error injection of the EKF localizer (a mixin of
:class:`autopilot.estimation.ekf.EkfEstimator`).

After every filterpy update the 15-element error state is injected into the nominal state and reset to
zero (the reset Jacobian ``I - [dtheta/2]x`` is neglected, as in PX4).  Every velocity/position
correction is also added to a cumulative correction offset (``_cpn`` ... ``_cvd``) so the delayed GNSS
innovation can be formed against the stored past state (:mod:`autopilot.estimation.ekf_gps`).
"""
from __future__ import annotations

import math

import numpy as np


class CorrectionMixin:
    """Scalar/vector fusion, error injection, state shifts and covariance block resets (part of the EKF)."""

    def _fuse_scalar(self, y: float, r_var: float, H: np.ndarray) -> None:
        """One scalar measurement update (Joseph form, filterpy) followed by the error injection.

        Parameters
        ----------
        y : float
            Innovation (measured minus predicted), in the measurement's unit.
        r_var : float
            Measurement noise variance, unit^2.
        H : numpy.ndarray, shape (1, 15)
            Measurement Jacobian with respect to the error state.
        """
        # (no status input changes here: the status reads the covariance's values fresh; the callers clear the
        # status repeat where their fusion changes one, see StatusMixin._build_outputs)
        z1 = self._z1
        r1 = self._r1
        # z and R as 1x1 arrays: filterpy then skips reshaping a scalar and eye(1) * R (the same doubles); two
        # preallocated ones, rewritten per call (filterpy reads their values and keeps no reference to them)
        z1[0, 0] = y
        r1[0, 0] = r_var
        self._kf.update_sequential(0, z1, r1, H)
        self._inject()

    def _inject(self) -> None:
        """Move the error state ``kf.x`` into the nominal state (biases clamped) and zero it.

        On the compiled kernels one call on the strapdown's buffer
        (:func:`autopilot.estimation.ekf_strapdown_kernel.inject_kernel`, the same expressions; the buffer then holds
        the new state, so the next propagation needs no reload); else the Python lines below.
        """
        kern = self._inj_kernel          # (the state is no status input; a non-finite correction: _diverge)
        if kern is not None:
            S = self._sbuf
            x = self._x
            if x is not self._x_sync:
                S[0:16] = x
                S[25:31] = (self._cpn, self._cpe, self._cpd, self._cvn, self._cve, self._cvd)
            ok, x, c = kern(S, self._kf.x, self._abl_lim)
            if not ok:
                self._x_sync = None         # (the buffer's state is not _x after the reset)
                self._diverge(self._t, "non-finite correction")
                return
            self._cpn, self._cpe, self._cpd, self._cvn, self._cve, self._cvd = c
            self._x = x
            self._x_sync = x
            return
        kf = self._kf
        d = kf.x[:, 0].tolist()
        kf.x = np.zeros((15, 1))
        if not math.isfinite(sum(d)):
            self._diverge(self._t, "non-finite correction")
            return
        qw, qx, qy, qz, vn, ve, vd, pn, pe, pd, bgx, bgy, bgz, bax, bay, baz = self._x
        # q <- exp(dtheta) (x) q   (NED-frame error)
        ex, ey, ez = 0.5 * d[0], 0.5 * d[1], 0.5 * d[2]
        ew = 1.0
        nw = ew * qw - ex * qx - ey * qy - ez * qz
        nx = ew * qx + ex * qw + ey * qz - ez * qy
        ny = ew * qy - ex * qz + ey * qw + ez * qx
        nz = ew * qz + ex * qy - ey * qx + ez * qw
        inv = 1.0 / math.sqrt(nw * nw + nx * nx + ny * ny + nz * nz)
        self._cvn += d[3]
        self._cve += d[4]
        self._cvd += d[5]
        self._cpn += d[6]
        self._cpe += d[7]
        self._cpd += d[8]
        lim_a = self._abl_lim
        nlim_a = -lim_a
        # the biases clamped: min(lim, max(-lim, b + d)) as conditionals (the same picks, NaN included), written out
        b = bgx + d[9]
        m = b if b > -0.5 else -0.5
        bgx = m if m < 0.5 else 0.5
        b = bgy + d[10]
        m = b if b > -0.5 else -0.5
        bgy = m if m < 0.5 else 0.5
        b = bgz + d[11]
        m = b if b > -0.5 else -0.5
        bgz = m if m < 0.5 else 0.5
        b = bax + d[12]
        m = b if b > nlim_a else nlim_a
        bax = m if m < lim_a else lim_a
        b = bay + d[13]
        m = b if b > nlim_a else nlim_a
        bay = m if m < lim_a else lim_a
        b = baz + d[14]
        m = b if b > nlim_a else nlim_a
        baz = m if m < lim_a else lim_a
        x = [nw * inv, nx * inv, ny * inv, nz * inv,
             vn + d[3], ve + d[4], vd + d[5], pn + d[6], pe + d[7], pd + d[8], bgx, bgy, bgz, bax, bay, baz]
        self._x = x

    def _shift_state(self, dv=None, dp=None) -> None:
        """Reset: move velocity/position by a delta (bookkept as a correction).

        Parameters
        ----------
        dv : tuple of 3 float, optional
            Velocity step, NED, m/s.
        dp : tuple of 3 float, optional
            Position step, NED, m.
        """
        self._sq = False                # (the status's inputs change: _build_outputs builds it in full)
        x = list(self._x)
        if dv is not None:
            for i in range(3):
                x[4 + i] += dv[i]
            self._cvn += dv[0]
            self._cve += dv[1]
            self._cvd += dv[2]
        if dp is not None:
            for i in range(3):
                x[7 + i] += dp[i]
            self._cpn += dp[0]
            self._cpe += dp[1]
            self._cpd += dp[2]
        self._x = x

    def _reset_cov_block(self, idx, var) -> None:
        """Decorrelate error-state components and set their variances.

        Parameters
        ----------
        idx : sequence of int
            Error-state indices (0..14).
        var : sequence of float
            New variance of each, in the component's unit squared.
        """
        self._sq = False                # (the status's inputs change: _build_outputs builds it in full)
        P = self._kf.P.copy()
        for i, v in zip(idx, var):
            P[i, :] = 0.0
            P[:, i] = 0.0
            P[i, i] = v
        self._kf.P = P
