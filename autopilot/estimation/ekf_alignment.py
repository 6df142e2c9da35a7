"""Initial alignment of the EKF localizer (a mixin of :class:`autopilot.estimation.ekf.EkfEstimator`).

Averages ``ALIGN_SAMPLES`` IMU samples (0.4 s): tilt from the mean specific force, heading from the mean
magnetometer field rotated level (plus ``EKF2_MAG_DECL``), gyro bias from the mean rate when the window
was stationary (|f| within 1 m/s^2 of g, small variance, rates below 0.25 rad/s).  A non-stationary
window is retried up to ``ALIGN_MAX_RETRIES`` times, then accepted with zero gyro bias.  While aligning,
baro samples set the height reference and GNSS samples start the ``EKF2_REQ_GPS_H`` checks.
"""
from __future__ import annotations

import math

import numpy as np

from autopilot.estimation.ekf_constants import (ALIGN_MAG_SAMPLES, ALIGN_MAG_WAIT_US, ALIGN_MAX_RETRIES,
                                                ALIGN_SAMPLES, FAKE_POS_NOISE_GROUND_M, G_M_S2 as _G,
                                                GPS_LOST_US, MAG_MAX_GAUSS, MAG_MIN_GAUSS, VAR_MIN)
from autopilot.frames import euler_to_quat, quat_rotate
from autopilot.messages import SEV_INFO, SensorFrame


class AlignmentMixin:
    """Stationary coarse alignment and the initial covariance (part of the EKF)."""

    def _al_reset(self) -> None:
        """Start a new alignment window (clear the sums)."""
        self._al_n = 0
        self._al_a = [0.0, 0.0, 0.0]
        self._al_g = [0.0, 0.0, 0.0]
        self._al_an = 0.0
        self._al_an2 = 0.0
        self._al_gmax = 0.0
        self._al_mn = 0
        self._al_m = [0.0, 0.0, 0.0]

    def _init_covariance(self, gyro_bias_std: float) -> None:
        """Initial diagonal covariance after alignment (or a divergence reset); zero error state.

        Parameters
        ----------
        gyro_bias_std : float
            1-sigma gyro bias uncertainty, rad/s.
        """
        tilt = 0.02
        var = [tilt * tilt, tilt * tilt, self._angerr_init ** 2] + [0.5 ** 2] * 3 \
            + [FAKE_POS_NOISE_GROUND_M ** 2] * 2 + [max(self._baro_noise, 0.5) ** 2] \
            + [gyro_bias_std ** 2] * 3 + [self._abias_init ** 2] * 3
        self._kf.P = np.diag(np.maximum(np.array(var), VAR_MIN))
        self._kf.x = np.zeros((15, 1))

    def _align_step(self, frame: SensorFrame, t: int, ax, ay, az, gx, gy, gz) -> None:
        """Add one IMU sample (and the frame's aux samples) to the window; align when it is complete.

        Parameters
        ----------
        frame : SensorFrame
            The tick's samples (baro, mag, GNSS are used here too).
        t : int
            IMU sample time, us.
        ax, ay, az : float
            Specific force, body FRD, m/s^2.
        gx, gy, gz : float
            Angular rate, body FRD, rad/s.
        """
        if self._al_start_t is None:
            self._al_start_t = t
        a = self._al_a
        g = self._al_g
        a[0] += ax
        a[1] += ay
        a[2] += az
        g[0] += gx
        g[1] += gy
        g[2] += gz
        an = math.sqrt(ax * ax + ay * ay + az * az)
        self._al_an += an
        self._al_an2 += an * an
        gn = gx * gx + gy * gy + gz * gz
        if gn > self._al_gmax:
            self._al_gmax = gn
        self._al_n += 1
        self._align_aux(frame, t)
        n = self._al_n
        if n < ALIGN_SAMPLES:
            return
        use_mag = self._mag_type != 5
        if use_mag and self._al_mn < ALIGN_MAG_SAMPLES and t - self._al_start_t < ALIGN_MAG_WAIT_US:
            return
        mean_an = self._al_an / n
        var_an = max(0.0, self._al_an2 / n - mean_an * mean_an)
        stationary = abs(mean_an - _G) < 1.0 and var_an < 0.25 and self._al_gmax < 0.25 ** 2
        if not stationary and self._al_retries < ALIGN_MAX_RETRIES:
            self._al_retries += 1
            self._al_reset()
            return
        self._align_init(t, n, stationary, use_mag, gx, gy, gz)

    def _align_aux(self, frame: SensorFrame, t: int) -> None:
        """During alignment: sum the mag field, keep the latest baro altitude, run the GNSS checks."""
        m = frame.mag
        if m is not None:
            mx, my, mz = m.field_frd_gauss
            m2 = mx * mx + my * my + mz * mz
            if MAG_MIN_GAUSS ** 2 < m2 < MAG_MAX_GAUSS ** 2:
                mm = self._al_m
                mm[0] += mx
                mm[1] += my
                mm[2] += mz
                self._al_mn += 1
            else:
                self._bad_sample("mag", t)
        b = frame.baro
        if b is not None:
            if -1000.0 < b.alt_amsl_m < 100000.0:
                self._baro_alt = b.alt_amsl_m
                self._baro_t = t
            else:
                self._bad_sample("baro", t)
        if frame.gps is not None:
            if self._gps_valid(frame.gps):
                self._gps_checks(frame.gps, t)
                if frame.gps.fix_type >= 3:
                    self._last_gps_t = t
                    self._gps_lost_check = t + GPS_LOST_US + 1
                    self._set_noaid_due()
            else:
                self._bad_sample("GPS", t)

    def _align_init(self, t: int, n: int, stationary: bool, use_mag: bool, gx, gy, gz) -> None:
        """Set the nominal state and covariance from the window's means; the filter is aligned.

        Parameters
        ----------
        t : int
            Time, us.
        n : int
            Samples in the window.
        stationary : bool
            Whether the window was still (gyro bias taken from the mean rate).
        use_mag : bool
            Whether the heading may come from the magnetometer.
        gx, gy, gz : float
            Latest angular rate, body FRD, rad/s (the first output rate).
        """
        a = self._al_a
        g = self._al_g
        fx, fy, fz = a[0] / n, a[1] / n, a[2] / n
        roll = math.atan2(-fy, -fz)
        pitch = math.atan2(fx, math.sqrt(fy * fy + fz * fz))
        yaw = 0.0
        yaw_ok = False
        if use_mag and self._al_mn > 0:
            k = 1.0 / self._al_mn
            mb = (self._al_m[0] * k, self._al_m[1] * k, self._al_m[2] * k)
            mn, me, _ = quat_rotate(euler_to_quat(roll, pitch, 0.0), mb)
            if mn * mn + me * me > 0.0025:
                yaw = self._decl - math.atan2(me, mn)
                yaw_ok = True
        q = euler_to_quat(roll, pitch, yaw)
        if stationary:
            bg = [min(0.05, max(-0.05, gi / n)) for gi in g]
            bg_std = min(self._gbias_init, 0.01)
        else:
            bg = [0.0, 0.0, 0.0]
            bg_std = self._gbias_init
        self._x = [q[0], q[1], q[2], q[3], 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, bg[0], bg[1], bg[2], 0.0, 0.0, 0.0]
        if self._baro_alt is not None:
            self._ref_alt = self._baro_alt
        self._baro_b = 0.0
        self._init_covariance(bg_std)
        self._aligned = True
        self._fast = self._prop_kernel is not None      # (update's compiled path)
        self._yaw_aligned = yaw_ok
        self._align_t = t
        self._hist_clear()
        self._acc_us = 0
        self._dvn = self._dve = self._dvd = 0.0
        self._sbuf[31:34] = 0.0           # (the compiled path's accumulators)
        self._rate = (gx - bg[0], gy - bg[1], gz - bg[2])
        how = "tilt + mag heading" if yaw_ok else "tilt only, heading unknown"
        self.events.add(t, SEV_INFO, f"EKF: aligned ({how})")
