"""The EKF localizer's per-tick step: IMU prediction (nominal-state strapdown on every sample, covariance at 125 Hz),
then the dispatch of the tick's GNSS, baro and mag samples.

A mixin of :class:`autopilot.estimation.ekf.EkfEstimator` (it works on the filter's attributes: the
nominal state ``_x``, the filterpy container ``_kf``, the kernels and their buffers).  An aligned filter on the compiled
kernels takes a tick in one compiled call (:mod:`.ekf_strapdown_kernel`, :mod:`.ekf_covariance`); the Python forms
are :mod:`.ekf_propagation_py`.  The discretised error dynamics ``F = I + A dt`` and the process noise follow PX4
``covariance.cpp``; see the formulation in :mod:`autopilot.estimation.ekf`.
"""
from __future__ import annotations

import math

from autopilot.estimation.ekf_constants import COV_CHECK_EVERY
from autopilot.estimation.ekf_gps_checks import (AT_REST_HOLD_US, G_M_S2 as MOVE_G_M_S2, MOVE_ACCEL_M_S2,
                                                 MOVE_GYRO_RAD_S, MOVE_LPF_ALPHA)
from autopilot.estimation.ekf_propagation_py import PythonPropagationMixin
from autopilot.messages import SensorFrame

_sqrt = math.sqrt


class PropagationMixin(PythonPropagationMixin):
    """The per-tick step: nominal-state propagation, covariance prediction, then the fusions (part of the EKF)."""

    def update(self, frame: SensorFrame) -> None:
        """Process one tick's samples: IMU prediction, then the GNSS / baro / mag samples it carries.

        About 100 lines at 250 Hz, on purpose one function.  An aligned filter on the compiled kernels takes a
        tick in one compiled call: the sample check, the motion detector, the strapdown and (when due) the
        covariance step (:func:`.ekf_strapdown_kernel.strapdown_outputs` / :func:`.ekf_covariance.propagate_predict`,
        the same expressions in the same order); every other tick (not aligned, Python kernels, the first sample,
        a repeated time, a sample failing the check) runs the plain sequence, :meth:`_update_checked`.  Then the
        fusions.

        Parameters
        ----------
        frame : SensorFrame
            The IMU sample (``frame.imu.t_us`` is the filter's time, us) and the aux samples that
            arrived with it (None when absent).
        """
        if self._params.version != self._pver:
            self._load_params()
        if not self._en:
            return
        imu = frame.imu
        t = imu.t_us
        self._dirty = True
        ax, ay, az = imu.accel_frd_m_s2
        gx, gy, gz = imu.gyro_frd_rad_s
        last_t = self._t_imu
        if self._fast and t > last_t:
            # _propagate's compiled path with the sample check, the motion detector and the history in the call
            dt_us = t - last_t
            if dt_us > 50000:
                dt_us = 50000
            dt = dt_us * 1e-6
            S = self._sbuf
            if self._x is not self._x_sync:
                S[0:16] = self._x
                S[25:31] = (self._cpn, self._cpe, self._cpd, self._cvn, self._cve, self._cvd)
            if not self._mo_buf:            # (the detector object is newer: ekf_history.HistoryMixin._motion)
                mo = self._mo
                S[34:38] = (mo._g, mo._a, mo._moved_t, mo.at_rest)
                self._mo_buf = True
            acc = self._acc_us + dt_us
            if acc + (dt_us >> 1) >= self._predict_us:
                dtc = acc * 1e-6
                if dtc != self._q_dt:
                    self._set_q(dtc)
                check = self._npred + 1 >= COV_CHECK_EVERY
                P0 = self._kf.P
                P = self._cov_a
                if P is P0:
                    P = self._cov_b
                code, x, rate, acc_ned, va, vv, vp, eph, epv, conv, big = self._cov_kernel(
                    S, P0, P, self._cov_k, t, ax, ay, az, gx, gy, gz, dt, dtc, check)
                if code != -2:
                    self._imu_last = imu
                    self._t_imu = t
                    self._t = t
                    self._acc_us = 0
                    if code == -1:
                        self._diverge(t, "nominal state not finite")
                        return
                    self._rate = rate
                    self._acc_ned = acc_ned
                    self._npred = 0 if check else self._npred + 1
                    self._x = x
                    self._x_sync = x
                    if code == 2:
                        self._diverge(t, "covariance diverged")
                    else:
                        self._kf.P = P
                        self._pd_of = P
                        self._var_att = va
                        self._var_vel = vv
                        self._var_pos = vp
                        self._vars = (vp, vv, va)
                        self._pd_eph = eph
                        self._pd_epv = epv
                        self._pd_conv = conv
                        self._pd_att_big = big
            else:
                code, x, rate, acc_ned = self._prop_kernel(S, t, ax, ay, az, gx, gy, gz, dt)
                if code == 0:
                    self._imu_last = imu
                    self._t_imu = t
                    self._t = t
                    self._rate = rate
                    self._acc_ned = acc_ned
                    self._x = x
                    self._x_sync = x
                    self._acc_us = acc
                elif code == -1:
                    self._imu_last = imu
                    self._t_imu = t
                    self._t = t
                    self._diverge(t, "nominal state not finite")
                    return
            if code == -2 and not self._update_checked(frame, imu, t, ax, ay, az, gx, gy, gz):
                return
        elif not self._update_checked(frame, imu, t, ax, ay, az, gx, gy, gz):
            return
        # the frame's GNSS, baro and mag samples, then the no-aiding checks
        s = frame.gps
        if s is not None:
            self._on_gps(s, t)
        s = frame.baro
        if s is not None:
            self._on_baro(s, t)
        s = frame.mag
        if s is not None:
            self._on_mag(s, t)
        if t >= self._noaid_due:            # (no horizontal aiding, or the GNSS-lost check due: _set_noaid_due)
            self._fake_pos_step(t)

    def _update_checked(self, frame: SensorFrame, imu, t: int, ax: float, ay: float, az: float, gx: float,
                        gy: float, gz: float) -> bool:
        """:meth:`update`'s plain sequence: sample check, motion detector, time checks, alignment or propagation.

        Parameters
        ----------
        frame : SensorFrame
            The tick's samples.
        imu : ImuSample
            ``frame.imu``.
        t : int
            Its time, us.
        ax, ay, az : float
            Specific force, body FRD, m/s^2 (raw).
        gx, gy, gz : float
            Angular rate, body FRD, rad/s (raw).

        Returns
        -------
        bool
            True when the filter propagated and the measurements are to be fused.
        """
        a2 = ax * ax + ay * ay + az * az
        g2 = gx * gx + gy * gy + gz * gz
        # NaN fails every comparison, inf fails "<": one test per vector
        if not (a2 < 40000.0 and g2 < 2500.0):
            self._bad_sample("IMU", t)
            self._accel_err_t = t
            last = self._imu_last
            if last is None:
                return False
            ax, ay, az = last.accel_frd_m_s2
            gx, gy, gz = last.gyro_frd_rad_s
            a2 = ax * ax + ay * ay + az * az
            g2 = gx * gx + gy * gy + gz * gz
        else:
            self._imu_last = imu            # (the frozen sample itself: its values when a bad one follows)
        # self._motion.update(t, ax, ay, az, gx, gy, gz) written out (the same expressions on the same norms)
        mo = self._motion
        g = mo._g
        g += MOVE_LPF_ALPHA * (_sqrt(g2) - g)
        mo._g = g
        a = mo._a
        a += MOVE_LPF_ALPHA * (abs(_sqrt(a2) - MOVE_G_M_S2) - a)
        mo._a = a
        moved = mo._moved_t
        if moved is None or g > MOVE_GYRO_RAD_S or a > MOVE_ACCEL_M_S2:
            mo._moved_t = moved = t
        mo.at_rest = t - moved >= AT_REST_HOLD_US
        last_t = self._t_imu
        if last_t is None:
            self._t_imu = t
            self._t = t
            return False
        dt_us = t - last_t
        if dt_us <= 0:
            return False
        if dt_us > 50000:
            dt_us = 50000
        self._t_imu = t
        self._t = t
        if not self._aligned:
            self._sq = False                # (the alignment's steps: _build_outputs builds the status in full)
            self._align_step(frame, t, ax, ay, az, gx, gy, gz)
            return False
        return self._propagate(t, dt_us, ax, ay, az, gx, gy, gz)

    def _propagate(self, t: int, dt_us: int, ax: float, ay: float, az: float,
                   gx: float, gy: float, gz: float) -> bool:
        """Propagate the nominal state by one IMU sample; predict the covariance when due.

        The strapdown is one compiled call (:func:`.ekf_strapdown_kernel.strapdown_outputs`; with the covariance
        step on a prediction tick, :func:`.ekf_covariance.propagate_predict`), or its Python form
        (:meth:`_propagate_python`, the same doubles) when the kernels run in Python.  The kernel works on the
        packed buffer ``_sbuf``; its nominal state and the corrections are reloaded whenever ``_x`` is another
        sequence than the tuple it returned (after a fusion, a reset or a kernel switch), and it returns the
        values kept here (state tuple, rate, acceleration, history entry, the predicted covariance's variances,
        accuracies and status tests).

        Parameters
        ----------
        t : int
            Time of the IMU sample, us.
        dt_us : int
            Interval since the previous sample, us (> 0, clamped to 50 ms by the caller).
        ax, ay, az : float
            Specific force, body FRD, m/s^2 (raw).
        gx, gy, gz : float
            Angular rate, body FRD, rad/s (raw).

        Returns
        -------
        bool
            False if the nominal state became non-finite (the filter was reset, skip the measurements).
        """
        dt = dt_us * 1e-6
        kern = self._prop_kernel
        if kern is None:
            return self._propagate_python(t, dt_us, dt, ax, ay, az, gx, gy, gz)
        S = self._sbuf
        x = self._x
        if x is not self._x_sync:           # (a fusion, a reset: the corrections change only with a new _x)
            S[0:16] = x
            S[25:31] = (self._cpn, self._cpe, self._cpd, self._cvn, self._cve, self._cvd)
        acc = self._acc_us + dt_us
        if acc + (dt_us >> 1) >= self._predict_us:
            # a prediction tick: the strapdown and the covariance step in one call (_predict_covariance's work)
            self._acc_us = 0
            dtc = acc * 1e-6
            if dtc != self._q_dt:
                self._set_q(dtc)
            check = self._npred + 1 >= COV_CHECK_EVERY
            P0 = self._kf.P
            P = self._cov_a                 # write into a buffer that is not the current P (two alternate)
            if P is P0:
                P = self._cov_b
            # (the motion detector is the caller's object: the kernel's update of the buffer's copy, from stale
            # values, is not used; the next compiled step reloads it from the object)
            code, x, rate, acc_ned, va, vv, vp, eph, epv, conv, big = self._cov_kernel(
                S, P0, P, self._cov_k, t, ax, ay, az, gx, gy, gz, dt, dtc, check)
            if code < 0:
                self._diverge(t, "nominal state not finite")
                return False
            self._rate = rate
            self._acc_ned = acc_ned
            self._npred = 0 if check else self._npred + 1
            self._x = x
            self._x_sync = x
            if code == 2:
                self._diverge(t, "covariance diverged")
            else:
                self._kf.P = P
                self._pd_of = P              # (_p_refresh's values, from the kernel)
                self._var_att = va
                self._var_vel = vv
                self._var_pos = vp
                self._vars = (vp, vv, va)
                self._pd_eph = eph
                self._pd_epv = epv
                self._pd_conv = conv
                self._pd_att_big = big
            return True
        code, x, rate, acc_ned = kern(S, t, ax, ay, az, gx, gy, gz, dt)
        if code != 0:                       # (-2, a sample failing the check, is not finite either)
            self._diverge(t, "nominal state not finite")
            return False
        self._rate = rate
        self._acc_ned = acc_ned
        self._x = x
        self._x_sync = x
        self._acc_us = acc
        return True

    def _dv_accumulated(self) -> tuple:
        """The specific-force increments accumulated since the last covariance prediction (NED, m/s; gravity not
        added): the compiled path keeps them in the strapdown's buffer, the Python path in ``_dvn`` ... ``_dvd``."""
        if self._prop_kernel is not None:
            return tuple(self._sbuf[31:34].tolist())
        return (self._dvn, self._dve, self._dvd)

    def _set_noaid_due(self) -> None:
        """The first time (us) at which :meth:`update` runs :meth:`_fake_pos_step`: ``t - _last_haid > _noaid_tout``
        (ints: ``t >= _last_haid + _noaid_tout + 1``; always without horizontal aiding) or ``_gps_lost_check <= t``.
        Called after every change of the three (their writers), so that the per-tick test is one comparison."""
        lh = self._last_haid
        due = self._gps_lost_check
        if lh is None:
            due = -(1 << 62)
        elif lh + self._noaid_tout + 1 < due:
            due = lh + self._noaid_tout + 1
        self._noaid_due = due

    def _set_q(self, dt: float) -> None:
        """The process noise ``q dt^2`` of a prediction over ``dt`` (s), kept while ``dt`` repeats."""
        self._q_dt = dt
        self._q_step = self._qdiag * (dt * dt)
        self._q_list = self._q_step.tolist()
        self._cov_k[225:240] = self._q_step         # (the compiled step's packed q)
