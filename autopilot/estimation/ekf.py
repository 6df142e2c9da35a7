"""EKF2-like localizer: error-state EKF on filterpy 2.x (IMU prediction; GNSS, baro, mag heading fusion).

Formulation
-----------
*Nominal state* (plain Python floats, propagated on every IMU sample): quaternion ``q`` (w, x, y, z),
body FRD -> NED; velocity and position NED (position relative to :attr:`Estimator.origin`); gyro bias
``bg`` (rad/s) and accelerometer bias ``ba`` (m/s^2).

*Error state* (15, the Kalman filter's ``x``; always zero between updates):
``[dtheta(0:3), dv(3:6), dp(6:9), dbg(9:12), dba(12:15)]``.  The attitude error is a rotation vector
in the **NED frame**: ``q_true = exp(dtheta) (x) q``, which makes the heading error simply
``dtheta_z`` for small tilts.  Linearised continuous dynamics (``a = R(q)(f - ba)``, specific force
in NED)::

    dtheta' = -R dbg          dv' = -[a]x dtheta - R dba        dp' = dv       dbg' = dba' = noise

discretised as ``F = I + A dt`` at the covariance prediction rate (``EKF2_PREDICT_US``, every second
250 Hz sample = 125 Hz).  Process noise follows PX4's ``covariance.cpp``: ``(dt*EKF2_GYR_NOISE)^2``
per attitude axis, ``(dt*EKF2_ACC_NOISE)^2`` per velocity axis, ``(dt*EKF2_*_B_NOISE)^2`` for the
biases.  After every measurement update the error is injected into the nominal state and reset to
zero (the small reset Jacobian ``I - [dtheta/2]x`` is neglected, as in PX4).

filterpy usage: :class:`filterpy.kalman.KalmanFilter` (linear) is the container for ``x``/``P``
and does the measurement updates with our own error-state Jacobians (``update()`` for the GNSS
vector, ``update_sequential()`` for the scalar baro / heading / fake-position updates; both use the
Joseph form).  ``ExtendedKalmanFilter`` was not used because its ``update`` wants ``HJacobian``/``Hx``
callables evaluated on ``x`` and its ``predict`` propagates ``x`` -- in an error-state filter ``x``
is identically zero and the nonlinear model lives in the nominal state, so the linear filter with
explicit ``H`` is the exact fit and cheaper.  The covariance prediction ``P = F P F^T + Q`` is done
here with numpy on the preallocated ``F`` (filterpy's ``predict`` would also propagate the zero
``x`` and copy priors; ~2x the cost).

Delay handling (GNSS)
---------------------
``GpsSample.t_us`` is the time of validity; the sample arrives ~120 ms later.  Every IMU step pushes
the nominal position/velocity into a short history (a ``deque``, >= 2 x ``EKF2_GPS_DELAY`` deep).
The innovation is ``z(t_valid) - x_hat(t_valid)`` with ``x_hat(t_valid)`` interpolated from the
history *plus every correction applied since it was stored* (kept as a cumulative correction offset,
O(1) per update), and the correction is applied to the current state with the current covariance --
the "stored-state innovation" method of ArduPilot's EKF1, cheaper than PX4's delayed fusion horizon
plus output predictor and equivalent when the error is nearly constant over the delay.

Gating and test ratios
----------------------
PX4 semantics: ``test_ratio = innovation^2 / (gate^2 * S)`` (squared form, as
``setEstimatorAidStatusTestRatio``), ``S = H P H^T + R``; a ratio > 1 rejects the measurement.
Horizontal GNSS position is accepted/rejected as a pair (ratio = max of N, E), velocity as a triple.

GNSS glitch / loss
------------------
Rejected horizontal position for longer than ``GPS_RESET_TIMEOUT_US`` (5 s) while samples keep
coming -> reset position to GNSS ("EKF: GPS glitch, reset"), likewise velocity and GNSS height.
Without GNSS the filter dead-reckons (IMU + baro + heading); after ``EKF2_NOAID_TOUT`` without
horizontal aiding the horizontal position is declared invalid and a fake position (noise
``EKF2_NOAID_NOISE``) is fused to keep the covariance bounded (``CONST_POS_MODE``, as PX4).  When
GNSS returns after that the position and velocity are reset to it.

Numerical hygiene: ``P`` is symmetrised after every prediction, its diagonal clamped from below;
non-finite values or variances above ``_VAR_DIVERGED`` -> ``status.diverged``, STATUSTEXT and a
covariance reset keeping the last good nominal state.  Input samples with NaN/inf/absurd values are
rejected, counted in ``status.bad_samples`` and reported once per sensor kind.

Pure code: no clocks, threads, RNG or I/O; time is the samples' ``t_us``.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import replace

import numpy as np
from filterpy.kalman import KalmanFilter

from autopilot.estimation.strapdown import strapdown_step
from autopilot.frames import GRAVITY_M_S2, euler_to_quat, lla_to_ned, quat_rotate, quat_to_dcm
from autopilot.messages import (SEV_CRITICAL, SEV_INFO, SEV_WARNING, EstimatorStatus, Events,
                                SensorFrame, VehicleState)
from autopilot.params import ParamStore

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

# limits for rejecting absurd samples
ACCEL_MAX_M_S2 = 200.0
GYRO_MAX_RAD_S = 50.0
MAG_MAX_GAUSS = 10.0
MAG_MIN_GAUSS = 0.01

GPS_RESET_TIMEOUT_US = 5_000_000     # persistent GNSS rejection -> reset to GNSS
HGT_RESET_TIMEOUT_US = 5_000_000
ORIGIN_AVG_FIXES = 10                # GNSS fixes averaged into the local origin (2 s at 5 Hz)
GPS_LOST_US = 1_000_000              # no GNSS sample for this long -> "GPS lost" notice
FAKE_POS_PERIOD_US = 200_000         # fake position fusion rate when not aided
FAKE_POS_NOISE_GROUND_M = 0.5        # before the first GNSS fusion (PX4: 0.5 m when landed)
ALIGN_SAMPLES = 100                  # 0.4 s of 250 Hz IMU
ALIGN_MAG_SAMPLES = 3
ALIGN_MAG_WAIT_US = 2_000_000        # align without mag (yaw 0) if none arrives
ALIGN_MAX_RETRIES = 12               # accept a non-stationary alignment after this many windows
BARO_OFFSET_TAU_S = 10.0             # baro offset tracking time constant (GNSS height reference)
HISTORY_LEN = 256
BARO_FUSE_PERIOD_US = 100_000        # baro / heading innovations are averaged and fused at 10 Hz
MAG_FUSE_PERIOD_US = 100_000         # (R / n: same information as n sequential updates, 1/n the cost)
COV_CHECK_EVERY = 5                  # covariance bound/finite check every 5th prediction (25 Hz)

_G = GRAVITY_M_S2
# per-group variance floors / divergence ceilings (theta, v, p, bg, ba)
_VAR_MIN = np.array([1e-9] * 3 + [1e-6] * 3 + [1e-6] * 3 + [1e-12] * 3 + [1e-10] * 3)
_VAR_DIVERGED = np.array([10.0] * 3 + [1e6] * 3 + [1e10] * 3 + [1.0] * 3 + [10.0] * 3)


class Estimator:
    """The localizer.  Call :meth:`update` once per control tick (250 Hz) with the sensor frame."""

    def __init__(self, params: ParamStore):
        self._params = params
        self._pver = None
        self.events = Events()
        kf = KalmanFilter(dim_x=15, dim_z=6)
        kf.P = np.eye(15)
        self._kf = kf
        self._F = np.eye(15)
        self._I15 = np.eye(15)
        self._diag = np.diag_indices(15)
        self._H_pd = self._I15[8:9].copy()
        self._H_hdg = np.zeros((1, 15))
        self._H_hdg[0, 2] = 1.0
        self._npred = 0
        self._reported: set[str] = set()
        self.bad_samples = 0
        self.gps_rejected_count = 0
        self._load_params()
        self._reset_all()

    # ------------------------------------------------------------------ parameters
    def _load_params(self) -> None:
        p = self._params
        g = p.get
        self._pver = p.version
        self._en = int(g("EKF2_EN", 1))
        self._predict_us = int(g("EKF2_PREDICT_US", 10000))
        gn, an = g("EKF2_GYR_NOISE", 0.015), g("EKF2_ACC_NOISE", 0.35)
        gbn, abn = g("EKF2_GYR_B_NOISE", 0.001), g("EKF2_ACC_B_NOISE", 0.003)
        self._qdiag = np.array([gn * gn] * 3 + [an * an] * 3 + [0.0] * 3 + [gbn * gbn] * 3 + [abn * abn] * 3)
        self._gbias_init = g("EKF2_GBIAS_INIT", 0.1)
        self._abias_init = g("EKF2_ABIAS_INIT", 0.2)
        self._angerr_init = g("EKF2_ANGERR_INIT", 0.1)
        self._abl_lim = g("EKF2_ABL_LIM", 0.4)
        self._gps_ctrl = int(g("EKF2_GPS_CTRL", 7))
        self._gps_p_noise = g("EKF2_GPS_P_NOISE", 0.5)
        self._gps_v_noise = g("EKF2_GPS_V_NOISE", 0.3)
        self._gps_p_gate = max(1.0, g("EKF2_GPS_P_GATE", 5.0))
        self._gps_v_gate = max(1.0, g("EKF2_GPS_V_GATE", 5.0))
        self._gps_delay_us = int(g("EKF2_GPS_DELAY", 110.0) * 1000.0)
        self._req_eph = g("EKF2_REQ_EPH", 3.0)
        self._req_epv = g("EKF2_REQ_EPV", 5.0)
        self._req_nsats = int(g("EKF2_REQ_NSATS", 6))
        self._req_gps_h_us = int(g("EKF2_REQ_GPS_H", 1.0) * 1e6)
        self._hgt_ref = int(g("EKF2_HGT_REF", 1))
        self._baro_ctrl = int(g("EKF2_BARO_CTRL", 1))
        self._baro_noise = g("EKF2_BARO_NOISE", 3.5)
        self._baro_gate = max(1.0, g("EKF2_BARO_GATE", 5.0))
        self._mag_type = int(g("EKF2_MAG_TYPE", 0))
        self._head_noise = g("EKF2_HEAD_NOISE", 0.3)
        self._hdg_gate = max(1.0, g("EKF2_HDG_GATE", 2.6))
        self._decl = math.radians(g("EKF2_MAG_DECL", 3.0))
        self._noaid_tout = int(g("EKF2_NOAID_TOUT", 5000000))
        self._noaid_noise = g("EKF2_NOAID_NOISE", 10.0)

    # ------------------------------------------------------------------ (re)initialisation
    def _reset_all(self) -> None:
        self._t = 0
        self._t_imu = None
        self._imu_last = None           # last good (ax, ay, az, gx, gy, gz)
        self._aligned = False
        self._align_t = 0
        self._al_reset()
        self._al_retries = 0
        self._al_start_t = None
        self._x = [1.0, 0.0, 0.0, 0.0] + [0.0] * 12
        self._good_x = self._x
        self._rate = (0.0, 0.0, 0.0)
        self._acc_ned = (0.0, 0.0, 0.0)
        self._acc_us = 0
        self._dvn = self._dve = self._dvd = 0.0
        self._hist: deque = deque(maxlen=HISTORY_LEN)
        self._cpn = self._cpe = self._cpd = self._cvn = self._cve = self._cvd = 0.0
        self._origin = None
        self._origin_fixes: list = []
        self._ref_alt = 0.0             # local frame z = -(alt - ref_alt); equals origin alt once set
        self._baro_b = 0.0              # baro_alt = ref_alt - p_d + baro_b
        self._baro_alt = None
        self._baro_t = 0
        self._baro_sum = 0.0
        self._baro_n = 0
        self._baro_fuse_t = 0
        self._baro_gps_hgt = False
        self._mag_sum = 0.0
        self._mag_n = 0
        self._mag_fuse_t = 0
        self._gps_ok_since = None
        self._gps_ever_fused = False
        self._last_gps_t = None
        self._gps_lost_reported = False
        self._gps_lost_check = 1 << 62
        self._last_hpos_fuse = 0
        self._last_vel_fuse = 0
        self._last_haid = None          # last horizontal aiding (GNSS pos or vel fused / reset)
        self._last_gps_hgt_fuse = None
        self._last_baro_fuse = None
        self._hgt_rej_since = None
        self._glitch = False
        self._glitch_reported = False
        self._noaid_reported = False
        self._fake_pos = None           # held (n, e) in constant-position mode
        self._fake_t = 0
        self._yaw_aligned = False
        self._accel_err_t = None
        self._diverged = False
        self._diverged_t = 0
        self._r_vel = self._r_pos = self._r_hgt = self._r_mag = 0.0
        self._dirty = True
        self._state = VehicleState(0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
        self._status = None

    def _al_reset(self) -> None:
        self._al_n = 0
        self._al_a = [0.0, 0.0, 0.0]
        self._al_g = [0.0, 0.0, 0.0]
        self._al_an = 0.0
        self._al_an2 = 0.0
        self._al_gmax = 0.0
        self._al_mn = 0
        self._al_m = [0.0, 0.0, 0.0]

    def _init_covariance(self, gyro_bias_std: float) -> None:
        tilt = 0.02
        var = [tilt * tilt, tilt * tilt, self._angerr_init ** 2] + [0.5 ** 2] * 3 \
            + [FAKE_POS_NOISE_GROUND_M ** 2] * 2 + [max(self._baro_noise, 0.5) ** 2] \
            + [gyro_bias_std ** 2] * 3 + [self._abias_init ** 2] * 3
        self._kf.P = np.diag(np.maximum(np.array(var), _VAR_MIN))
        self._kf.x = np.zeros((15, 1))

    # ------------------------------------------------------------------ public API
    @property
    def origin(self) -> tuple[float, float, float] | None:
        return self._origin

    @property
    def aligned(self) -> bool:
        return self._aligned

    @property
    def state(self) -> VehicleState:
        if self._dirty:
            self._build_outputs()
        return self._state

    @property
    def status(self) -> EstimatorStatus:
        if self._dirty:
            self._build_outputs()
        return self._status

    def position_covariance_ned(self) -> tuple[float, float, float]:
        P = self._kf.P
        return (float(P[6, 6]), float(P[7, 7]), float(P[8, 8]))

    def velocity_covariance_ned(self) -> tuple[float, float, float]:
        P = self._kf.P
        return (float(P[3, 3]), float(P[4, 4]), float(P[5, 5]))

    def attitude_covariance(self) -> tuple[float, float, float]:
        """Variances of the attitude error about the NED axes (~roll, pitch, yaw when level), rad^2."""
        P = self._kf.P
        return (float(P[0, 0]), float(P[1, 1]), float(P[2, 2]))

    def covariance(self) -> np.ndarray:
        """A copy of the 15x15 error-state covariance (for tests and logging)."""
        return self._kf.P.copy()

    # ------------------------------------------------------------------ main step
    def update(self, frame: SensorFrame) -> None:
        if self._params.version != self._pver:
            self._load_params()
        if not self._en:
            return
        imu = frame.imu
        t = imu.t_us
        self._dirty = True
        ax, ay, az = imu.accel_frd_m_s2
        gx, gy, gz = imu.gyro_frd_rad_s
        # NaN fails every comparison, inf fails "<": one test per vector
        if not (ax * ax + ay * ay + az * az < 40000.0 and gx * gx + gy * gy + gz * gz < 2500.0):
            self._bad_sample("IMU", t)
            self._accel_err_t = t
            last = self._imu_last
            if last is None:
                return
            ax, ay, az, gx, gy, gz = last
        else:
            self._imu_last = (ax, ay, az, gx, gy, gz)
        last_t = self._t_imu
        if last_t is None:
            self._t_imu = t
            self._t = t
            return
        dt_us = t - last_t
        if dt_us <= 0:
            return
        if dt_us > 50000:
            dt_us = 50000
        self._t_imu = t
        self._t = t
        if not self._aligned:
            self._align_step(frame, t, ax, ay, az, gx, gy, gz)
            return
        dt = dt_us * 1e-6

        # ---- nominal state propagation (plain floats)
        qw, qx, qy, qz, vn, ve, vd, pn, pe, pd, bgx, bgy, bgz, bax, bay, baz = self._x
        wx = gx - bgx
        wy = gy - bgy
        wz = gz - bgz
        fx = ax - bax
        fy = ay - bay
        fz = az - baz
        hdt = 0.5 * dt
        nw, nx, ny, nz, an, ae, ad = strapdown_step(qw, qx, qy, qz, wx, wy, wz, fx, fy, fz, dt)
        vn1 = vn + an * dt
        ve1 = ve + ae * dt
        vd1 = vd + (ad + _G) * dt
        pn += (vn + vn1) * hdt
        pe += (ve + ve1) * hdt
        pd += (vd + vd1) * hdt
        if not math.isfinite(nw + nx + ny + nz + vn1 + ve1 + vd1 + pn + pe + pd):
            self._diverge(t, "nominal state not finite")
            return
        x = [nw, nx, ny, nz, vn1, ve1, vd1, pn, pe, pd, bgx, bgy, bgz, bax, bay, baz]
        self._x = x
        self._good_x = x
        self._rate = (wx, wy, wz)
        self._acc_ned = (an, ae, ad + _G)
        self._hist.append((t, pn - self._cpn, pe - self._cpe, pd - self._cpd,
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

        # ---- measurements
        if frame.gps is not None:
            self._on_gps(frame.gps, t)
        if frame.baro is not None:
            self._on_baro(frame.baro, t)
        if frame.mag is not None:
            self._on_mag(frame.mag, t)
        lh = self._last_haid
        if lh is None or t - lh > self._noaid_tout or self._gps_lost_check <= t:
            self._fake_pos_step(t)

    # ------------------------------------------------------------------ covariance prediction
    def _predict_covariance(self, dt: float) -> None:
        inv_dt = 1.0 / dt
        a_n = self._dvn * inv_dt
        a_e = self._dve * inv_dt
        a_d = self._dvd * inv_dt
        self._dvn = self._dve = self._dvd = 0.0
        x = self._x
        F = self._F
        mR = np.array(quat_to_dcm((x[0], x[1], x[2], x[3])))
        mR *= -dt
        F[0:3, 9:12] = mR
        F[3:6, 12:15] = mR
        F[3:6, 0:3] = ((0.0, a_d * dt, -a_e * dt), (-a_d * dt, 0.0, a_n * dt), (a_e * dt, -a_n * dt, 0.0))
        F[6, 3] = F[7, 4] = F[8, 5] = dt
        P = F @ self._kf.P @ F.T
        P[self._diag] += self._qdiag * (dt * dt)
        P += P.T
        P *= 0.5
        self._npred += 1
        if self._npred >= COV_CHECK_EVERY:
            self._npred = 0
            d = P.diagonal()
        else:
            d = None
        if d is not None and not ((d > _VAR_MIN) & (d < _VAR_DIVERGED)).all():
            if not np.isfinite(P).all() or (d >= _VAR_DIVERGED).any():
                self._diverge(self._t, "covariance diverged")
                return
            lo = d < _VAR_MIN
            idx = np.nonzero(lo)[0]
            P[idx, idx] = _VAR_MIN[idx]
        self._kf.P = P

    # ------------------------------------------------------------------ fusion helpers
    def _fuse_scalar(self, y: float, r_var: float, H: np.ndarray) -> None:
        kf = self._kf
        kf.update_sequential(0, y, r_var, H)
        self._inject()

    def _inject(self) -> None:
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
        lim_g = 0.5
        lim_a = self._abl_lim
        x = [nw * inv, nx * inv, ny * inv, nz * inv,
             vn + d[3], ve + d[4], vd + d[5], pn + d[6], pe + d[7], pd + d[8],
             min(lim_g, max(-lim_g, bgx + d[9])), min(lim_g, max(-lim_g, bgy + d[10])),
             min(lim_g, max(-lim_g, bgz + d[11])),
             min(lim_a, max(-lim_a, bax + d[12])), min(lim_a, max(-lim_a, bay + d[13])),
             min(lim_a, max(-lim_a, baz + d[14]))]
        self._x = x
        self._good_x = x

    def _shift_state(self, dv=None, dp=None) -> None:
        """Reset: move velocity/position by a delta (bookkept as a correction)."""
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
        self._good_x = x

    def _reset_cov_block(self, idx, var) -> None:
        P = self._kf.P.copy()
        for i, v in zip(idx, var):
            P[i, :] = 0.0
            P[:, i] = 0.0
            P[i, i] = v
        self._kf.P = P

    def _past_state(self, t_valid: int):
        """Nominal (p, v) at t_valid from the history, with the corrections applied since."""
        hist = self._hist
        c = (self._cpn, self._cpe, self._cpd, self._cvn, self._cve, self._cvd)
        if not hist:
            x = self._x
            return (x[7], x[8], x[9], x[4], x[5], x[6])
        newer = None
        for e in reversed(hist):
            if e[0] <= t_valid:
                if newer is None:
                    return tuple(e[i + 1] + c[i] for i in range(6))
                span = newer[0] - e[0]
                w = (t_valid - e[0]) / span if span > 0 else 0.0
                return tuple(e[i + 1] + w * (newer[i + 1] - e[i + 1]) + c[i] for i in range(6))
            newer = e
        e = hist[0]   # older than the history: best available
        return tuple(e[i + 1] + c[i] for i in range(6))

    # ------------------------------------------------------------------ GNSS
    def _gps_quality_ok(self, s) -> bool:
        return (s.fix_type >= 3 and s.eph_m <= self._req_eph and s.epv_m <= self._req_epv
                and s.satellites >= self._req_nsats)

    def _gps_valid(self, s) -> bool:
        v = s.vel_ned_m_s
        try:
            vv = v[0] * v[0] + v[1] * v[1] + v[2] * v[2]
            return (-90.0 <= s.lat_deg <= 90.0 and -180.0 <= s.lon_deg <= 180.0
                    and -1000.0 < s.alt_amsl_m < 100000.0 and vv < 250000.0
                    and 0.0 <= s.eph_m < 1e6 and 0.0 <= s.epv_m < 1e6)
        except TypeError:
            return False

    def _gps_checks(self, s, t: int) -> bool:
        """Start-up quality checks with the EKF2_REQ_GPS_H persistence."""
        if self._gps_quality_ok(s):
            if self._gps_ok_since is None:
                self._gps_ok_since = t
            return t - self._gps_ok_since >= self._req_gps_h_us
        self._gps_ok_since = None
        return False

    def _on_gps(self, s, t: int) -> None:
        if not self._gps_valid(s):
            self._bad_sample("GPS", t)
            return
        if s.fix_type < 3:
            return
        self._last_gps_t = t
        self._gps_lost_check = t + GPS_LOST_US + 1
        if self._gps_lost_reported:
            self._gps_lost_reported = False
            self.events.add(t, SEV_INFO, "EKF: GPS regained")
        checks = self._gps_checks(s, t)
        ctrl = self._gps_ctrl
        if self._origin is None:
            if checks and ctrl & 1:
                # average the first fixes while (nearly) still: one fix carries the full GNSS noise
                # (0.5-0.7 m) into the origin, and the baro then holds the height at that error
                fixes = self._origin_fixes
                fixes.append(s)
                moving = math.sqrt(sum(v * v for v in s.vel_ned_m_s)) > 0.5
                if moving or len(fixes) >= ORIGIN_AVG_FIXES:
                    k = len(fixes)
                    avg = replace(s, lat_deg=sum(f.lat_deg for f in fixes) / k,
                                  lon_deg=sum(f.lon_deg for f in fixes) / k,
                                  alt_amsl_m=sum(f.alt_amsl_m for f in fixes) / k) if not moving else s
                    self._origin_fixes = []
                    self._set_origin(avg, t)
            return
        n, e, d = lla_to_ned(s.lat_deg, s.lon_deg, s.alt_amsl_m, *self._origin)
        ppn, ppe, ppd, pvn, pve, pvd = self._past_state(s.t_us)
        gvn, gve, gvd = s.vel_ned_m_s
        haid = self._last_haid is not None and t - self._last_haid <= self._noaid_tout
        if not haid:
            # (re)start of horizontal aiding: reset to GNSS
            if not checks:
                return
            self._reset_h_to_gps(t, n - ppn, e - ppe, gvn - pvn, gve - pve, gvd - pvd, s)
            self.events.add(t, SEV_INFO, "EKF: GPS aiding started, position reset")
            return
        P = self._kf.P
        idx: list[int] = []
        ys: list[float] = []
        rs: list[float] = []
        # velocity (3D)
        if ctrl & 4:
            rv = self._gps_v_noise ** 2
            yv = (gvn - pvn, gve - pve, gvd - pvd)
            gate2 = self._gps_v_gate ** 2
            ratio = max(yv[i] * yv[i] / (gate2 * (P[3 + i, 3 + i] + rv)) for i in range(3))
            self._r_vel = ratio
            if ratio <= 1.0:
                idx += [3, 4, 5]
                ys += yv
                rs += [rv, rv, rv]
                self._last_vel_fuse = t
            else:
                self.gps_rejected_count += 1
                if t - self._last_vel_fuse > GPS_RESET_TIMEOUT_US:
                    self._shift_state(dv=yv)
                    self._reset_cov_block((3, 4, 5), (rv, rv, rv))
                    self._last_vel_fuse = t
                    self.events.add(t, SEV_WARNING, "EKF: GPS velocity reset")
                    P = self._kf.P
        # horizontal position (pair)
        if ctrl & 1:
            rp = max(s.eph_m, self._gps_p_noise) ** 2
            yn, ye = n - ppn, e - ppe
            gate2 = self._gps_p_gate ** 2
            ratio = max(yn * yn / (gate2 * (P[6, 6] + rp)), ye * ye / (gate2 * (P[7, 7] + rp)))
            self._r_pos = ratio
            if ratio <= 1.0:
                idx += [6, 7]
                ys += [yn, ye]
                rs += [rp, rp]
                self._last_hpos_fuse = t
                self._glitch = False
                self._glitch_reported = False
            else:
                self.gps_rejected_count += 1
                self._glitch = True
                if not self._glitch_reported:
                    self._glitch_reported = True
                    self.events.add(t, SEV_WARNING, "EKF: GPS glitch, position rejected")
                if t - self._last_hpos_fuse > GPS_RESET_TIMEOUT_US:
                    self._shift_state(dp=(yn, ye, 0.0))
                    self._reset_cov_block((6, 7), (rp, rp))
                    self._last_hpos_fuse = t
                    self._glitch = False
                    self._glitch_reported = False
                    self.events.add(t, SEV_WARNING, "EKF: GPS glitch, reset")
                    P = self._kf.P
        # GNSS height
        if ctrl & 2 and self._hgt_ref == 1:
            rh = max(s.epv_m, 1.5 * self._gps_p_noise) ** 2
            yd = d - ppd
            ratio = yd * yd / (self._baro_gate ** 2 * (P[8, 8] + rh))
            self._r_hgt = ratio
            if ratio <= 1.0:
                idx.append(8)
                ys.append(yd)
                rs.append(rh)
                self._last_gps_hgt_fuse = t
                self._hgt_rej_since = None
            else:
                if self._hgt_rej_since is None:
                    self._hgt_rej_since = t
                elif t - self._hgt_rej_since > HGT_RESET_TIMEOUT_US:
                    self._shift_state(dp=(0.0, 0.0, yd))
                    self._reset_cov_block((8,), (rh,))
                    self._hgt_rej_since = None
                    self._last_gps_hgt_fuse = t
                    self.events.add(t, SEV_WARNING, "EKF: GPS height reset")
        if (3 in idx) or (6 in idx):
            self._last_haid = t
            self._gps_ever_fused = True
            self._fake_pos = None
            self._noaid_reported = False
        if idx:
            kf = self._kf
            kf.update(np.array(ys).reshape(-1, 1), np.diag(rs), self._I15[idx])
            self._inject()

    def _set_origin(self, s, t: int) -> None:
        """First good fix: the local frame's origin.  z stays continuous (origin alt from the fix)."""
        ppn, ppe, ppd, pvn, pve, pvd = self._past_state(s.t_us)
        origin_alt = s.alt_amsl_m + ppd      # keep the current local z: alt = origin_alt - p_d
        self._origin = (s.lat_deg, s.lon_deg, origin_alt)
        # baro model baro = ref - p_d + b: keep it consistent across the reference change
        self._baro_b += self._ref_alt - origin_alt
        self._ref_alt = origin_alt
        gvn, gve, gvd = s.vel_ned_m_s
        self._reset_h_to_gps(t, -ppn, -ppe, gvn - pvn, gve - pve, gvd - pvd, s)
        self.events.add(t, SEV_INFO, f"EKF: GPS origin set ({s.lat_deg:.7f}, {s.lon_deg:.7f}, {origin_alt:.1f} m)")

    def _reset_h_to_gps(self, t, dpn, dpe, dvn, dve, dvd, s) -> None:
        rp = max(s.eph_m, self._gps_p_noise) ** 2
        rv = self._gps_v_noise ** 2
        self._shift_state(dv=(dvn, dve, dvd), dp=(dpn, dpe, 0.0))
        self._reset_cov_block((3, 4, 5, 6, 7), (rv, rv, rv, rp, rp))
        self._last_haid = t
        self._last_hpos_fuse = t
        self._last_vel_fuse = t
        self._gps_ever_fused = True
        self._fake_pos = None
        self._glitch = False
        self._noaid_reported = False

    # ------------------------------------------------------------------ baro
    def _on_baro(self, s, t: int) -> None:
        alt = s.alt_amsl_m
        if not (-1000.0 < alt < 100000.0):
            self._bad_sample("baro", t)
            return
        dtb = (t - self._baro_t) * 1e-6 if self._baro_alt is not None else 0.0
        self._baro_alt = alt
        self._baro_t = t
        if not self._baro_ctrl:
            return
        pd = self._x[9]
        gps_hgt = (self._hgt_ref == 1 and self._last_gps_hgt_fuse is not None
                   and t - self._last_gps_hgt_fuse < 1_000_000)
        self._baro_gps_hgt = gps_hgt
        if gps_hgt and dtb > 0.0:
            # GNSS is the height reference: track the baro offset slowly
            k = min(1.0, dtb / BARO_OFFSET_TAU_S)
            self._baro_b += k * ((alt - self._ref_alt + pd) - self._baro_b)
        # innovation of this sample (measured p_d minus predicted), averaged until the fusion time
        self._baro_sum += -(alt - self._ref_alt - self._baro_b) - pd
        self._baro_n += 1
        if t - self._baro_fuse_t < BARO_FUSE_PERIOD_US:
            return
        self._baro_fuse_t = t
        nb = self._baro_n
        y = self._baro_sum / nb
        self._baro_sum = 0.0
        self._baro_n = 0
        r = self._baro_noise ** 2 / nb      # the average of nb samples: same information as nb updates
        S = self._kf.P[8, 8] + r
        ratio = y * y / (self._baro_gate ** 2 * S)
        if not gps_hgt:
            self._r_hgt = ratio
        if ratio <= 1.0:
            self._fuse_scalar(y, r, self._H_pd)
            self._last_baro_fuse = t
            if not gps_hgt:
                self._hgt_rej_since = None
        elif not gps_hgt:
            if self._hgt_rej_since is None:
                self._hgt_rej_since = t
            elif t - self._hgt_rej_since > HGT_RESET_TIMEOUT_US:
                self._shift_state(dp=(0.0, 0.0, y))
                self._reset_cov_block((8,), (self._baro_noise ** 2,))
                self._hgt_rej_since = None
                self._last_baro_fuse = t
                self.events.add(t, SEV_WARNING, "EKF: baro height reset")

    # ------------------------------------------------------------------ magnetometer heading
    def _on_mag(self, s, t: int) -> None:
        mx, my, mz = s.field_frd_gauss
        m2 = mx * mx + my * my + mz * mz
        if not (MAG_MIN_GAUSS ** 2 < m2 < MAG_MAX_GAUSS ** 2):
            self._bad_sample("mag", t)
            return
        mt = self._mag_type
        if mt == 5 or mt == 6:
            return
        x = self._x
        q = (x[0], x[1], x[2], x[3])
        mn, me, _ = quat_rotate(q, (mx, my, mz))
        if mn * mn + me * me < 0.0025:      # < 0.05 G horizontal: heading meaningless
            return
        # tilt-compensated heading innovation: psi_meas - psi = decl - azimuth(R(q) m)
        y = self._decl - math.atan2(me, mn)
        y = (y + math.pi) % (2.0 * math.pi) - math.pi
        if self._mag_n:
            y0 = self._mag_sum / self._mag_n
            y = y0 + ((y - y0 + math.pi) % (2.0 * math.pi) - math.pi)
        self._mag_sum += y
        self._mag_n += 1
        if t - self._mag_fuse_t < MAG_FUSE_PERIOD_US:
            return
        self._mag_fuse_t = t
        nm = self._mag_n
        y = self._mag_sum / nm
        self._mag_sum = 0.0
        self._mag_n = 0
        R = quat_to_dcm(q)
        r00, r10, r20 = R[0][0], R[1][0], R[2][0]
        dd = r00 * r00 + r10 * r10
        if dd < 0.1:
            return
        # d(psi)/d(dtheta) for the NED-frame attitude error
        h0 = -r20 * r00 / dd
        h1 = -r20 * r10 / dd
        P = self._kf.P
        r = self._head_noise ** 2 / nm
        S = (h0 * h0 * P[0, 0] + h1 * h1 * P[1, 1] + P[2, 2]
             + 2.0 * (h0 * h1 * P[0, 1] + h0 * P[0, 2] + h1 * P[1, 2])) + r
        ratio = y * y / (self._hdg_gate ** 2 * S)
        self._r_mag = float(ratio)
        if ratio <= 1.0:
            H = self._H_hdg
            H[0, 0] = h0
            H[0, 1] = h1
            self._fuse_scalar(y, r, H)
            self._yaw_aligned = True

    # ------------------------------------------------------------------ no aiding
    def _fake_pos_step(self, t: int) -> None:
        lg = self._last_gps_t
        if lg is not None:
            self._gps_lost_check = lg + GPS_LOST_US + 1
            if not self._gps_lost_reported and t - lg > GPS_LOST_US:
                self._gps_lost_reported = True
                self.events.add(t, SEV_WARNING, "EKF: GPS lost, dead reckoning")
                self._gps_lost_check = 1 << 62
        haid = self._last_haid is not None and t - self._last_haid <= self._noaid_tout
        if haid:
            return
        if self._gps_ever_fused and not self._noaid_reported:
            self._noaid_reported = True
            self.events.add(t, SEV_WARNING, "EKF: no horizontal aiding, position invalid")
        x = self._x
        if self._fake_pos is None:
            self._fake_pos = (x[7], x[8])
            self._fake_t = t
            return
        if t - self._fake_t < FAKE_POS_PERIOD_US:
            return
        self._fake_t = t
        noise = self._noaid_noise if self._gps_ever_fused else FAKE_POS_NOISE_GROUND_M
        r = noise * noise
        P = self._kf.P
        gate2 = self._gps_p_gate ** 2
        for i in (0, 1):
            y = self._fake_pos[i] - self._x[7 + i]
            if y * y > gate2 * (P[6 + i, 6 + i] + r):
                self._fake_pos = (self._x[7], self._x[8])   # moving: re-anchor
                return
        for i in (0, 1):
            y = self._fake_pos[i] - self._x[7 + i]
            self._fuse_scalar(y, r, self._I15[6 + i:7 + i])

    # ------------------------------------------------------------------ alignment
    def _align_step(self, frame: SensorFrame, t: int, ax, ay, az, gx, gy, gz) -> None:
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
            else:
                self._bad_sample("GPS", t)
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
        self._good_x = self._x
        if self._baro_alt is not None:
            self._ref_alt = self._baro_alt
        self._baro_b = 0.0
        self._init_covariance(bg_std)
        self._aligned = True
        self._yaw_aligned = yaw_ok
        self._align_t = t
        self._hist.clear()
        self._acc_us = 0
        self._dvn = self._dve = self._dvd = 0.0
        self._rate = (gx - bg[0], gy - bg[1], gz - bg[2])
        how = "tilt + mag heading" if yaw_ok else "tilt only, heading unknown"
        self.events.add(t, SEV_INFO, f"EKF: aligned ({how})")

    # ------------------------------------------------------------------ faults
    def _bad_sample(self, kind: str, t: int) -> None:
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
        self._acc_us = 0
        self._dvn = self._dve = self._dvd = 0.0

    # ------------------------------------------------------------------ outputs
    def _build_outputs(self) -> None:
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
        P = self._kf.P
        if aligned:
            eph = math.sqrt(float(P[6, 6] + P[7, 7]))
            epv = math.sqrt(float(P[8, 8]))
        else:
            eph = epv = 1e3
        noaid = self._noaid_tout
        haid = aligned and self._last_haid is not None and t - self._last_haid <= noaid
        hgt_t = max(self._last_baro_fuse or -10 ** 15, self._last_gps_hgt_fuse or -10 ** 15)
        zvalid = aligned and t - hgt_t <= noaid
        xy_valid = haid and self._origin is not None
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
        att_valid = aligned and not (self._diverged and P[0, 0] > 0.01)
        converged = (aligned and xy_valid and zvalid and self._yaw_aligned
                     and t - self._align_t >= 1_000_000
                     and eph < self._req_eph and epv < self._req_epv
                     and P[0, 0] < 0.01 and P[1, 1] < 0.01 and P[2, 2] < 0.04)
        if converged and self._diverged and t - self._diverged_t >= 1_000_000:
            self._diverged = False
        self._status = EstimatorStatus(
            t, flags, float(self._r_vel), float(self._r_pos), float(self._r_hgt), float(self._r_mag), eph, epv,
            bool(att_valid), bool(xy_valid and zvalid), bool(xy_valid and zvalid and self._origin is not None),
            bool(converged), self._diverged, self.gps_rejected_count, self.bad_samples)
