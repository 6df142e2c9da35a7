"""Outputs, validity and faults of the EKF localizer (a mixin of :class:`autopilot.estimation.ekf.EkfEstimator`).

The status follows PX4's ``estimator_status``: ``ESTIMATOR_STATUS_FLAGS`` (MAVLink common.xml), the
squared test ratios of the last innovations, eph/epv from the covariance, and the validity the commander
and the telemetry use (attitude, local and global position, converged, diverged).  Faults: absurd input
samples are rejected and counted (one STATUSTEXT per sensor kind); a numerical failure keeps the last
good nominal state and resets the covariance (``status.diverged``).
"""
from __future__ import annotations

import math
from dataclasses import replace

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


class StatusMixin:
    """VehicleState / EstimatorStatus outputs, bad-sample and divergence handling (part of the EKF)."""

    # ------------------------------------------------------------------ faults
    def _bad_sample(self, kind: str, t: int) -> None:
        """Count a rejected input sample; one warning per sensor ``kind`` ("IMU", "GPS", "baro", "mag")."""
        self.bad_samples += 1
        if kind not in self._reported:
            self._reported.add(kind)
            self.events.add(t, SEV_WARNING, f"EKF: bad {kind} sample rejected")

    def _diverge(self, t: int, why: str) -> None:
        """Numerical failure: keep the last good nominal state, reset the covariance."""
        self._diverged = True
        self._diverged_t = t
        self.events.add(t, SEV_CRITICAL, f"EKF: {why}, filter reset")
        good = self._good_x
        if not all(math.isfinite(v) for v in good):
            good = [1.0, 0.0, 0.0, 0.0] + [0.0] * 12
        self._x = list(good)
        self._init_covariance(self._gbias_init)
        P = self._kf.P
        P[6, 6] = P[7, 7] = max(self._noaid_noise, 1.0) ** 2
        self._pd_of = None
        self._acc_us = 0
        self._dvn = self._dve = self._dvd = 0.0

    def _note_innovations(self, **values) -> None:
        """Record the innovation, variance and test ratio of a fusion (``EkfInnovations`` field names);
        reporting only, never read by the filter.  Collected until the next status build, which makes
        one new ``EkfInnovations`` of them (the same value as one ``replace`` per fusion)."""
        self._innov_new.update(values)

    def _p_diag(self) -> list:
        """The covariance's diagonal as floats (the variances, error-state order), converted once per ``P``.

        Every change of ``P`` assigns a new array (filterpy's updates, the prediction, the block resets);
        the one in-place edit (:meth:`_diverge`) drops the cached list.
        """
        P = self._kf.P
        if P is not self._pd_of:
            self._pd_of = P
            self._pd = P.diagonal().tolist()
        return self._pd

    # ------------------------------------------------------------------ outputs
    def _build_outputs(self) -> None:
        """Rebuild :attr:`state` and :attr:`status` from the filter (lazily, after an update)."""
        self._dirty = False
        t = self._t
        x = self._x
        aligned = self._aligned
        if aligned:
            st = VehicleState(t, (x[7], x[8], x[9]), (x[4], x[5], x[6]), (x[0], x[1], x[2], x[3]),
                              self._rate, self._acc_ned)
            self._state = st
        else:
            old = self._state
            self._state = VehicleState(t, old.pos_ned_m, old.vel_ned_m_s, old.q_wxyz, old.rate_frd_rad_s,
                                       old.accel_ned_m_s2)
        self._status = self._build_status(t, aligned)

    def _build_status(self, t: int, aligned: bool) -> EstimatorStatus:
        """The EstimatorStatus at ``t`` (us): flags, ratios, accuracies, validity; clears ``diverged``
        once the filter has been converged again for 1 s."""
        d = self._p_diag()                          # the variances as floats (one conversion per P)
        if self._innov_new:
            self._innov = replace(self._innov, **self._innov_new)
            self._innov_new.clear()
        if aligned:
            eph = math.sqrt(d[6] + d[7])
            epv = math.sqrt(d[8])
        else:
            eph = epv = 1e3
        noaid = self._noaid_tout
        haid = aligned and self._last_haid is not None and t - self._last_haid <= noaid
        hgt_t = max(self._last_baro_fuse or -10 ** 15, self._last_gps_hgt_fuse or -10 ** 15)
        zvalid = aligned and t - hgt_t <= noaid
        xy_valid = haid and self._origin is not None
        flags = self._flags(t, aligned, haid, zvalid, xy_valid)
        att_valid = aligned and not (self._diverged and d[0] > 0.01)
        converged = (aligned and xy_valid and zvalid and self._yaw_aligned
                     and t - self._align_t >= 1_000_000
                     and eph < self._req_eph and epv < self._req_epv
                     and d[0] < 0.01 and d[1] < 0.01 and d[2] < 0.04)
        if converged and self._diverged and t - self._diverged_t >= 1_000_000:
            self._diverged = False
        return EstimatorStatus(
            t, flags, float(self._r_vel), float(self._r_pos), float(self._r_hgt), float(self._r_mag), eph, epv,
            bool(att_valid), bool(xy_valid and zvalid), bool(xy_valid and zvalid and self._origin is not None),
            bool(converged), self._diverged, self.gps_rejected_count, self.bad_samples, self._innov,
            self._gnss.masked(self._gps_req["mask"]), self._gnss.drift_m_s)

    def _flags(self, t: int, aligned: bool, haid: bool, zvalid: bool, xy_valid: bool) -> int:
        """ESTIMATOR_STATUS_FLAGS bitmask at ``t`` (us) from the validity computed by the caller."""
        flags = 0
        if aligned:
            flags |= FLAG_ATTITUDE
        if haid:
            flags |= FLAG_VELOCITY_HORIZ
        if zvalid or haid:
            flags |= FLAG_VELOCITY_VERT
        if xy_valid:
            flags |= FLAG_POS_HORIZ_REL | FLAG_POS_HORIZ_ABS
        if zvalid:
            flags |= FLAG_POS_VERT_ABS
        if aligned and not haid:
            flags |= FLAG_CONST_POS_MODE
        if xy_valid or (aligned and self._gps_ok_since is not None
                        and t - self._gps_ok_since >= self._req_gps_h_us):
            flags |= FLAG_PRED_POS_HORIZ_REL | FLAG_PRED_POS_HORIZ_ABS
        if self._glitch:
            flags |= FLAG_GPS_GLITCH
        if self._accel_err_t is not None and t - self._accel_err_t < 1_000_000:
            flags |= FLAG_ACCEL_ERROR
        return flags
