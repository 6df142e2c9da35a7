"""Outputs, validity and faults of the EKF localizer (a mixin of :class:`autopilot.estimation.ekf.EkfEstimator`).

The status follows PX4's ``estimator_status``: ``ESTIMATOR_STATUS_FLAGS`` (MAVLink common.xml), the
squared test ratios of the last innovations, eph/epv from the covariance, and the validity the commander
and the telemetry use (attitude, local and global position, converged, diverged).  Faults: absurd input
samples are rejected and counted (one STATUSTEXT per sensor kind); a numerical failure keeps the last
good nominal state and resets the covariance (``status.diverged``).
"""
from __future__ import annotations

import math

from autopilot.estimation.ekf_records import innovations_replaced, record_twin
from autopilot.messages import SEV_CRITICAL, SEV_WARNING, EstimatorStatus, VehicleState

# ESTIMATOR_STATUS_FLAGS (MAVLink common.xml)
FLAG_ATTITUDE = 1
FLAG_VELOCITY_HORIZ = 2
FLAG_VELOCITY_VERT = 4
FLAG_POS_HORIZ_REL = 8
FLAG_POS_HORIZ_ABS = 16
FLAG_POS_VERT_ABS = 32
FLAG_POS_VERT_AGL = 64
FLAG_CONST_POS_MODE = 128
FLAG_PRED_POS_HORIZ_REL = 256
FLAG_PRED_POS_HORIZ_ABS = 512
FLAG_GPS_GLITCH = 1024
FLAG_ACCEL_ERROR = 2048
# the aligned filter's flags by horizontal aiding (with / without the origin) or none (with / without height aiding)
_F_HAID_XY = (FLAG_ATTITUDE | FLAG_VELOCITY_HORIZ | FLAG_VELOCITY_VERT | FLAG_POS_HORIZ_REL | FLAG_POS_HORIZ_ABS
              | FLAG_PRED_POS_HORIZ_REL | FLAG_PRED_POS_HORIZ_ABS)
_F_HAID = FLAG_ATTITUDE | FLAG_VELOCITY_HORIZ | FLAG_VELOCITY_VERT
_F_NOAID_Z = FLAG_ATTITUDE | FLAG_VELOCITY_VERT | FLAG_CONST_POS_MODE
_F_NOAID = FLAG_ATTITUDE | FLAG_CONST_POS_MODE

_StateTwin = record_twin(VehicleState)      # the records built in line (ekf_records.record_twin)
_StatusTwin = record_twin(EstimatorStatus)


class StatusMixin:
    """VehicleState / EstimatorStatus outputs, bad-sample and divergence handling (part of the EKF)."""

    _status_skips = True        # False: every status built in full (no repeat of the last one's validity, flags)

    # ------------------------------------------------------------------ faults
    def _bad_sample(self, kind: str, t: int) -> None:
        """Count a rejected input sample; one warning per sensor ``kind`` ("IMU", "GPS", "baro", "mag")."""
        self._sq = False                # (the status's inputs change: _build_outputs builds it in full)
        self.bad_samples += 1
        if kind not in self._reported:
            self._reported.add(kind)
            self.events.add(t, SEV_WARNING, f"EKF: bad {kind} sample rejected")

    def _diverge(self, t: int, why: str) -> None:
        """Numerical failure: keep the last good nominal state, reset the covariance."""
        self._sq = False                # (the status's inputs change: _build_outputs builds it in full)
        self._diverged = True
        self._diverged_t = t
        self.events.add(t, SEV_CRITICAL, f"EKF: {why}, filter reset")
        good = self._x                  # (the last good state: a non-finite step or injection never stores _x)
        if not all(math.isfinite(v) for v in good):
            good = [1.0, 0.0, 0.0, 0.0] + [0.0] * 12
        self._x = list(good)
        self._init_covariance(self._gbias_init)
        P = self._kf.P
        P[6, 6] = P[7, 7] = max(self._noaid_noise, 1.0) ** 2
        self._pd_of = None
        self._acc_us = 0
        self._dvn = self._dve = self._dvd = 0.0
        self._sbuf[31:34] = 0.0           # (the compiled path's accumulators)

    def _note_innovations(self, **values) -> None:
        """Record the innovation, variance and test ratio of a fusion (``EkfInnovations`` field names);
        reporting only, never read by the filter.  Collected until the next status build, which makes
        one new ``EkfInnovations`` of them (the same value as one ``replace`` per fusion)."""
        self._innov_new.update(values)

    def _p_diag(self) -> list:
        """The covariance's diagonal as floats (the variances, error-state order).

        The values derived from it per ``P`` (:meth:`_p_refresh`, or the compiled prediction's own) are cached on
        the array's identity: every change of ``P`` assigns a new array (filterpy's updates, the block resets) or,
        for the prediction, writes a buffer that is not the current ``P``; the one other in-place edit
        (:meth:`_diverge`) drops the cache.
        """
        return self._kf.P.diagonal().tolist()

    def _p_refresh(self, P) -> None:
        """The three variance triples of ``P`` (the filter's covariance), the accuracies (``sqrt(d6 + d7)``,
        ``sqrt(d8)``) and the status's covariance tests (converged, attitude valid); the compiled prediction returns
        the same values (:func:`autopilot.estimation.ekf_covariance.variance_outputs`)."""
        self._pd_of = P
        d = P.diagonal().tolist()
        self._var_att = (d[0], d[1], d[2])
        self._var_vel = (d[3], d[4], d[5])
        self._var_pos = (d[6], d[7], d[8])
        self._vars = (self._var_pos, self._var_vel, self._var_att)     # (variances()' triple, once per P)
        eph = self._pd_eph = math.sqrt(d[6] + d[7])
        epv = self._pd_epv = math.sqrt(d[8])
        # (the covariance's part of converged: _req_eph/_req_epv are parameters, _load_params drops this cache)
        self._pd_conv = (eph < self._req_eph and epv < self._req_epv
                         and d[0] < 0.01 and d[1] < 0.01 and d[2] < 0.04)
        self._pd_att_big = d[0] > 0.01

    # ------------------------------------------------------------------ outputs
    def update_outputs(self, frame) -> tuple:
        """:meth:`update`, then the state, the status and the variances in one call (what the flight stack reads
        every tick: :attr:`state`, :attr:`status`, :meth:`variances`; the same records and tuples).

        Parameters
        ----------
        frame : SensorFrame
            The tick's samples, as :meth:`update`.

        Returns
        -------
        tuple
            ``(state, status, variances)``: :class:`~autopilot.messages.VehicleState`,
            :class:`~autopilot.messages.EstimatorStatus`, and :meth:`variances`' three variance triples
            (position NED m^2, velocity NED (m/s)^2, attitude rad^2).
        """
        self.update(frame)
        if self._dirty:
            self._build_outputs()       # (refreshes the variances of the current P)
        else:
            P = self._kf.P
            if P is not self._pd_of:
                self._p_refresh(P)
        return self._state, self._status, self._vars

    def _build_outputs(self) -> None:
        """Rebuild :attr:`state` and :attr:`status` from the filter (lazily, after an update).

        The status is the EstimatorStatus at the filter's time: flags, ratios, accuracies, validity; it clears
        ``diverged`` once the filter has been converged again for 1 s.  One straight function at 250 Hz (about 130
        lines: the state record, then the validity, the ``ESTIMATOR_STATUS_FLAGS`` bits and the status record, the
        former ``_build_status`` and ``_flags`` written in); the variances, their square roots and the covariance
        tests are taken once per ``P`` (:meth:`_p_refresh`), and both records are built in line
        (:func:`~autopilot.estimation.ekf_records.record_twin`: the same records as their constructors).

        The status's validity and flags are repeated from the last status while ``_sq`` holds (set here after a
        build of an aligned, not diverged filter; cleared by every step that changes one of their inputs other than
        the time and ``P``: the GNSS sample, a baro or heading fusion, a rejected sample, the no-aiding step, the
        plain update path, a divergence, a correction, a parameter reload, a reset) and the time is before
        ``_sq_until``, the first time one of their time tests flips; ``_status_skips = False`` builds every status
        in full (``tests/unit/test_ekf_glue8.py`` compares the two every tick).
        """
        self._dirty = False
        t = self._t
        aligned = self._aligned
        o = _StateTwin()
        o.t_us = t
        if aligned:
            x = self._x
            if x is self._x_sync:           # the compiled kernels' state tuple: slices are tuples of its floats
                o.pos_ned_m = x[7:10]
                o.vel_ned_m_s = x[4:7]
                o.q_wxyz = x[0:4]
            else:                           # (a list: after a reset, on the Python kernels)
                o.pos_ned_m = (x[7], x[8], x[9])
                o.vel_ned_m_s = (x[4], x[5], x[6])
                o.q_wxyz = (x[0], x[1], x[2], x[3])
            o.rate_frd_rad_s = self._rate
            o.accel_ned_m_s2 = self._acc_ned
        else:
            old = self._state
            o.pos_ned_m = old.pos_ned_m
            o.vel_ned_m_s = old.vel_ned_m_s
            o.q_wxyz = old.q_wxyz
            o.rate_frd_rad_s = old.rate_frd_rad_s
            o.accel_ned_m_s2 = old.accel_ned_m_s2
        o.__class__ = VehicleState
        self._state = o
        P = self._kf.P
        if P is not self._pd_of:
            self._p_refresh(P)
        if self._innov_new:
            self._innov = innovations_replaced(self._innov, self._innov_new)
            self._innov_new.clear()
        s = _StatusTwin()
        if self._sq and t < self._sq_until:
            # (aligned, not diverged, the inputs unchanged: the last status's validity and flags)
            old = self._status
            s.t_us = t
            s.flags = old.flags
            s.vel_ratio = self._r_vel
            s.pos_horiz_ratio = self._r_pos
            s.pos_vert_ratio = self._r_hgt
            s.mag_ratio = self._r_mag
            s.pos_horiz_accuracy_m = self._pd_eph
            s.pos_vert_accuracy_m = self._pd_epv
            s.attitude_valid = True         # (not (diverged and _pd_att_big))
            s.local_position_valid = old.local_position_valid
            s.global_position_valid = old.global_position_valid
            s.converged = True if (self._sq_pre and self._pd_conv) else False
            s.diverged = False
            s.gps_rejected_count = self.gps_rejected_count
            s.bad_samples = self.bad_samples
            s.innovations = self._innov
            s.gps_check_fail_flags = old.gps_check_fail_flags
            s.gps_drift_m_s = old.gps_drift_m_s
            s.__class__ = EstimatorStatus
            self._status = s
            return
        diverged = self._diverged
        if aligned:
            noaid = self._noaid_tout
            lh = self._last_haid
            hb = self._last_baro_fuse or -10 ** 15
            hg = self._last_gps_hgt_fuse or -10 ** 15
            hm = hg if hg > hb else hb      # max(hb, hg)
            zvalid = t - hm <= noaid
            # ESTIMATOR_STATUS_FLAGS (the glitch and accel-error bits below)
            if lh is not None and t - lh <= noaid:          # horizontal aiding
                until = lh + noaid + 1                      # (when it ends, the repeat's deadline: see below)
                xy_valid = self._origin is not None
                flags = _F_HAID_XY if xy_valid else _F_HAID
            else:
                until = 1 << 62
                xy_valid = False
                flags = _F_NOAID_Z if zvalid else _F_NOAID
            if zvalid:
                flags |= FLAG_POS_VERT_ABS
            if not xy_valid and self._gps_ok_since is not None and t - self._gps_ok_since >= self._req_gps_h_us:
                flags |= FLAG_PRED_POS_HORIZ_REL | FLAG_PRED_POS_HORIZ_ABS
            s.pos_horiz_accuracy_m = self._pd_eph
            s.pos_vert_accuracy_m = self._pd_epv
            s.attitude_valid = not (diverged and self._pd_att_big)
            pre = xy_valid and zvalid and self._yaw_aligned and t - self._align_t >= 1_000_000
            converged = pre and self._pd_conv
            lp_valid = xy_valid and zvalid
        else:
            s.pos_horiz_accuracy_m = s.pos_vert_accuracy_m = 1e3
            s.attitude_valid = lp_valid = converged = False
            flags = 0
        if self._glitch:
            flags |= FLAG_GPS_GLITCH
        ae = self._accel_err_t
        if ae is not None and t - ae < 1_000_000:
            flags |= FLAG_ACCEL_ERROR
        if converged and diverged and t - self._diverged_t >= 1_000_000:
            diverged = self._diverged = False
        gnss = self._gnss
        s.t_us = t
        s.flags = flags
        s.vel_ratio = self._r_vel
        s.pos_horiz_ratio = self._r_pos
        s.pos_vert_ratio = self._r_hgt
        s.mag_ratio = self._r_mag
        s.local_position_valid = lp_valid
        s.global_position_valid = lp_valid   # (lp_valid, a bool, implies the origin: xy_valid reads it)
        s.converged = True if converged else False
        s.diverged = diverged
        s.gps_rejected_count = self.gps_rejected_count
        s.bad_samples = self.bad_samples
        s.innovations = self._innov
        s.gps_check_fail_flags = gnss.masked(self._gps_req["mask"]) if gnss.fail_flags else 0
        s.gps_drift_m_s = gnss.drift_m_s
        s.__class__ = EstimatorStatus
        self._status = s
        if aligned and not diverged and self._status_skips:
            # the repeat's deadline: the first future time at which a time test above flips (zvalid, the aiding,
            # the predicted-position flags, the 1 s after alignment, the accel-error bit), the inputs unchanged
            if zvalid and hm + noaid + 1 < until:
                until = hm + noaid + 1
            c = self._gps_ok_since
            if not xy_valid and c is not None:
                c += self._req_gps_h_us
                if t < c < until:
                    until = c
            c = self._align_t + 1_000_000
            if t < c < until:
                until = c
            if ae is not None:
                c = ae + 1_000_000
                if t < c < until:
                    until = c
            self._sq_until = until
            self._sq_pre = pre
            self._sq = True
        else:
            self._sq = False
