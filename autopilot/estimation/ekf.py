"""EKF2-like localizer: error-state EKF on filterpy 2.x (IMU prediction; GNSS, baro, mag heading fusion).

Formulation
-----------
*Nominal state* (plain Python floats, propagated on every IMU sample): quaternion ``q`` (w, x, y, z),
body FRD -> NED; velocity and position NED (position relative to :attr:`EkfEstimator.origin`); gyro bias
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
here on F's block structure (:mod:`~autopilot.estimation.ekf_kernel`, numba-compiled with a Python
fallback; filterpy's ``predict`` would do two dense 15x15 products and also propagate the zero ``x`` and
copy priors).

Delay handling (GNSS)
---------------------
``GpsSample.t_us`` is when the fix arrived, as a receiver delivers it; its time of validity is taken as
``t_us - EKF2_GPS_DELAY`` (PX4's EKF2 does the same with its sensor timestamps).  Every IMU step pushes
the nominal position/velocity into a short history (``HISTORY_LEN`` = 1 s at 250 Hz, covering ``EKF2_GPS_DELAY`` up
to its 300 ms maximum; a ring in the strapdown's buffer, :mod:`~autopilot.estimation.ekf_history`).  The innovation is ``z(t_valid) - x_hat(t_valid)``
with ``x_hat(t_valid)`` interpolated from the history *plus every correction applied since it was
stored* (kept as a cumulative correction offset, O(1) per update), and the correction is applied to the
current state with the current covariance -- the "stored-state innovation" method of ArduPilot's EKF1,
cheaper than PX4's delayed fusion horizon plus output predictor and equivalent when the error is nearly
constant over the delay.

GNSS checks, declination
------------------------
PX4's per-fix GNSS checks (:mod:`~autopilot.estimation.ekf_gps_checks`) gate aiding and each fix and feed
``status.gps_check_fail_flags``; the declination is ``EKF2_MAG_DECL`` or, with ``EKF2_DECL_TYPE`` bit 0,
the estimator's own table at the fix (:mod:`~autopilot.estimation.ekf_gps`).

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

Layout
------
:class:`EkfEstimator` (this module) holds the parameters, the state and the public API and composes one
mixin per concern: :mod:`~autopilot.estimation.ekf_propagation` (the per-tick :meth:`~EkfEstimator.update`: IMU
prediction, covariance, the fusions' dispatch; the compiled kernels are built by
:mod:`~autopilot.estimation.ekf_kernel` from :mod:`~autopilot.estimation.ekf_strapdown_kernel` and
:mod:`~autopilot.estimation.ekf_covariance`, their Python forms are :mod:`~autopilot.estimation.ekf_propagation_py`),
:mod:`~autopilot.estimation.ekf_correction` (updates, error injection, resets),
:mod:`~autopilot.estimation.ekf_gps` (delayed GNSS fusion, gating, glitch reset, origin, no aiding),
:mod:`~autopilot.estimation.ekf_baro`, :mod:`~autopilot.estimation.ekf_mag`,
:mod:`~autopilot.estimation.ekf_alignment` and :mod:`~autopilot.estimation.ekf_status` (outputs, flags,
faults; the records are built by :mod:`~autopilot.estimation.ekf_records`); constants (and the estimator's
``__slots__``) in :mod:`~autopilot.estimation.ekf_constants`.

Pure code: no clocks, threads, RNG or I/O; time is the samples' ``t_us``.
"""
from __future__ import annotations

import math

import numpy as np
from filterpy.kalman import KalmanFilter

from autopilot.estimation import ekf_entry, ekf_kernel
from autopilot.estimation.ekf_alignment import AlignmentMixin
from autopilot.estimation.ekf_baro import BaroMixin
from autopilot.estimation.ekf_constants import EKF_SLOTS, VAR_DIVERGED, VAR_MIN
from autopilot.estimation.ekf_correction import CorrectionMixin
from autopilot.estimation.ekf_gps import GpsMixin
from autopilot.estimation.ekf_gps_checks import GnssChecks, MotionDetector
from autopilot.estimation.ekf_history import HistoryMixin
from autopilot.estimation.ekf_mag import MagMixin
from autopilot.estimation.ekf_propagation import PropagationMixin
from autopilot.estimation.ekf_status import StatusMixin
from autopilot.estimation.ekf_strapdown_kernel import NS
from autopilot.messages import EkfInnovations, EstimatorStatus, Events, VehicleState
from autopilot.params import ParamStore


class EkfEstimator(PropagationMixin, CorrectionMixin, GpsMixin, BaroMixin, MagMixin, AlignmentMixin,
                   StatusMixin, HistoryMixin):
    """The onboard localizer (error-state EKF).  Call :meth:`update` once per control tick (250 Hz).

    Satisfies :class:`autopilot.estimation.interface.Estimator`.

    Parameters
    ----------
    params : ParamStore
        Parameter store with the ``EKF2_*`` parameters (:mod:`autopilot.estimation.ekf_params`); re-read
        whenever its ``version`` changes.
    compiled : bool, optional
        Run the covariance prediction (:mod:`autopilot.estimation.ekf_kernel`) and the nominal-state strapdown
        (:mod:`autopilot.estimation.ekf_strapdown_kernel`) compiled by numba; False: their Python forms (the same
        doubles, slower).  Default: compiled unless ``SITL_NO_NUMBA=1`` or
        numba is missing.

    Attributes
    ----------
    events : Events
        STATUSTEXT-style notices (alignment, GNSS origin/glitch/loss, resets, bad samples).
    bad_samples : int
        Input samples rejected as absurd.
    gps_rejected_count : int
        GNSS velocity/position measurements rejected by the innovation gates.
    source : int
        ``source`` field of vehicle_odometry / estimator_status: 0, the onboard estimator.
    """

    __slots__ = EKF_SLOTS       # (ekf_constants.EKF_SLOTS: fixed-offset attributes; others go to the instance dict)
    source = 0

    def __init__(self, params: ParamStore, *, compiled: bool | None = None):
        self._params = params
        self._pver = None
        self.events = Events()
        kf = KalmanFilter(dim_x=15, dim_z=6)
        kf.P = np.eye(15)
        self._kf = kf
        # the compiled covariance step's packed array: work buffer | q dt^2 | variance floors | ceilings | eph, epv
        self._cov_k = ekf_kernel.pack_constants(np.zeros(15), VAR_MIN, VAR_DIVERGED)
        self._sbuf = np.zeros(NS)       # the compiled strapdown's packed state (ekf_strapdown_kernel)
        self._dvn = self._dve = self._dvd = 0.0
        self._prop_kernel = None
        if compiled is None:
            compiled = ekf_kernel.numba_default()
        self._set_kernels(compiled)
        self._x_sync = None             # the nominal-state list _sbuf[0:16] holds (identity); None: resync
        self._cov_a = np.empty((15, 15))    # the prediction writes P into whichever of the two is not the current P
        self._cov_b = np.empty((15, 15))
        self._I15 = np.eye(15)
        self._diag = np.diag_indices(15)
        self._H_pd = self._I15[8:9].copy()
        self._H_hdg = np.zeros((1, 15))
        self._H_hdg[0, 2] = 1.0
        self._z1 = np.empty((1, 1))     # the scalar fusions' z and R (ekf_correction._fuse_scalar)
        self._r1 = np.empty((1, 1))
        self._h_rows: dict = {}         # the GNSS update's H (rows of I15) by the fused indices (ekf_gps._on_gps)
        self._npred = 0
        self._pd_of = None              # the covariance array _pd holds the diagonal of (identity)
        self._pd: list = []
        self._reported: set[str] = set()
        self.bad_samples = 0
        self.gps_rejected_count = 0
        self._decl_table = None         # declination from the lookup table at the GNSS position, rad
        self._in_air = None             # the land detector's word (set_in_air); None: not given
        self._load_params()
        self._reset_all()

    def set_compiled_kernel(self, on: bool) -> None:
        """Run the covariance prediction and the strapdown compiled (numba) or in Python from the next step on.

        Both give the same doubles (``tests/unit/test_ekf_kernel.py``), so a switch mid-flight changes nothing
        but the speed; the vehicle shell flies on the Python kernel while a cold cache compiles
        (:class:`sitl.kernel_warm_up.EkfKernelWarmUp`).

        Parameters
        ----------
        on : bool
            True: the compiled kernel (loaded from numba's cache, or compiled now); False: the kernel in Python.

        Raises
        ------
        RuntimeError
            ``on`` is True and numba is not installed.
        """
        self._set_kernels(on)

    def _set_kernels(self, on: bool) -> None:
        """The covariance step and the strapdown compiled (``on``) or None (their Python forms).

        The specific-force increments accumulated since the last prediction move along: the compiled path keeps
        them in ``_sbuf[31:34]``, the Python path in ``_dvn``, ``_dve``, ``_dvd``.
        """
        S = self._sbuf
        if self._prop_kernel is not None:
            self._dvn, self._dve, self._dvd = S[31:34].tolist()
        S[31:34] = (self._dvn, self._dve, self._dvd) if on else 0.0
        self._hist_switch(on)           # (the history's form for these kernels: ekf_history.HistoryMixin)
        # the strapdown with the covariance step (prediction ticks), the strapdown alone, the injection, the heading
        # sample, called through their entry points (ekf_entry.filter_kernel); None: in Python
        ekf_entry.set_filter_kernels(self, on)
        self._x_sync = None             # (the compiled strapdown reloads its buffer from _x)

    def __getstate__(self):
        """Pickle without the kernels (process-local entry points): :func:`.ekf_entry.filter_state`."""
        return ekf_entry.filter_state(self)

    def __setstate__(self, state):
        """Restore a pickled filter; its kernels are looked up again (:func:`.ekf_entry.restore_filter_state`)."""
        ekf_entry.restore_filter_state(self, state)

    @property
    def kernel_compiled(self) -> bool:
        """True when the covariance prediction (and the strapdown) run compiled."""
        return self._cov_kernel is not None

    # ------------------------------------------------------------------ parameters

    def _load_params(self) -> None:
        """Read the EKF2_* parameters (on construction and whenever the store's version changes)."""
        p = self._params
        g = p.get
        self._pver = p.version
        self._sq = False                # (the status's inputs change: _build_outputs builds it in full)
        self._en = int(g("EKF2_EN", 1))
        self._predict_us = int(g("EKF2_PREDICT_US", 10000))
        gn, an = g("EKF2_GYR_NOISE", 0.015), g("EKF2_ACC_NOISE", 0.35)
        gbn, abn = g("EKF2_GYR_B_NOISE", 0.001), g("EKF2_ACC_B_NOISE", 0.003)
        self._qdiag = np.array([gn * gn] * 3 + [an * an] * 3 + [0.0] * 3 + [gbn * gbn] * 3 + [abn * abn] * 3)
        self._q_dt = None               # the interval _q_step = _qdiag dt^2 was computed for, s
        self._q_step = None
        self._q_list = None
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
        self._cov_k[-2:] = (self._req_eph, self._req_epv)     # (the compiled prediction's status tests)
        self._pd_of = None              # (the covariance tests of _p_refresh use the two above)
        self._req_nsats = int(g("EKF2_REQ_NSATS", 6))
        self._req_gps_h_us = int(g("EKF2_REQ_GPS_H", 1.0) * 1e6)
        self._gps_req = {"req_nsats": self._req_nsats, "req_eph": self._req_eph, "req_epv": self._req_epv,
                         "req_sacc": g("EKF2_REQ_SACC", 0.5), "req_hdrift": g("EKF2_REQ_HDRIFT", 0.1),
                         "req_vdrift": g("EKF2_REQ_VDRIFT", 0.2), "mask": int(g("EKF2_GPS_CHECK", 245))}
        self._hgt_ref = int(g("EKF2_HGT_REF", 1))
        self._baro_ctrl = int(g("EKF2_BARO_CTRL", 1))
        self._baro_noise = g("EKF2_BARO_NOISE", 3.5)
        self._baro_gate = max(1.0, g("EKF2_BARO_GATE", 5.0))
        self._mag_type = int(g("EKF2_MAG_TYPE", 0))
        self._head_noise = g("EKF2_HEAD_NOISE", 0.3)
        self._hdg_gate = max(1.0, g("EKF2_HDG_GATE", 2.6))
        self._decl_param = math.radians(g("EKF2_MAG_DECL", 0.0))
        self._decl_type = int(g("EKF2_DECL_TYPE", 7))
        self._decl = self._decl_table if (self._decl_type & 1 and self._decl_table is not None) else self._decl_param
        self._noaid_tout = int(g("EKF2_NOAID_TOUT", 5000000))
        if hasattr(self, "_gps_lost_check"):
            self._set_noaid_due()       # (the timeout moves the deadline; the first load precedes _reset_aiding)
        self._noaid_noise = g("EKF2_NOAID_NOISE", 10.0)

    # ------------------------------------------------------------------ (re)initialisation
    def _reset_all(self) -> None:
        """Power-on state: not aligned, no origin, empty history."""
        self._t = 0
        self._t_imu = None
        self._imu_last = None           # the last good IMU sample (ImuSample)
        self._aligned = False
        self._fast = False              # (aligned on the compiled kernels: ekf_entry.set_filter_kernels)
        self._align_t = 0
        self._al_reset()
        self._al_retries = 0
        self._al_start_t = None
        self._x = [1.0, 0.0, 0.0, 0.0] + [0.0] * 12
        self._rate = (0.0, 0.0, 0.0)
        self._acc_ned = (0.0, 0.0, 0.0)
        self._acc_us = 0
        self._dvn = self._dve = self._dvd = 0.0
        self._sbuf[31:34] = 0.0
        self._hist_reset()              # (the delayed-state history: the buffer's ring, or a deque: ekf_history)
        self._cpn = self._cpe = self._cpd = self._cvn = self._cve = self._cvd = 0.0
        self._origin = None
        self._origin_fixes: list = []
        self._gnss = GnssChecks()
        self._gps_checks_passed = False
        self._motion = MotionDetector()
        self._wmm_check_t = None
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
        self._reset_aiding()

    def _reset_aiding(self) -> None:
        """Aiding bookkeeping (GNSS, height, fake position, faults) and the outputs, as after power-on."""
        self._gps_ok_since = None
        self._gps_ever_fused = False
        self._last_gps_t = None
        self._gps_lost_reported = False
        self._gps_lost_check = 1 << 62
        self._last_hpos_fuse = 0
        self._last_vel_fuse = 0
        self._last_haid = None          # last horizontal aiding (GNSS pos or vel fused / reset)
        self._set_noaid_due()           # (_fake_pos_step's deadline from the two above and _noaid_tout)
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
        self._innov = EkfInnovations()  # innovations of the last fusions (estimator_innovations)
        self._innov_new: dict = {}      # innovations noted since the last status build (_note_innovations)
        self._dirty = True
        self._state = VehicleState(0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
        self._status = None
        self._sq = False                # repeat the last status's validity and flags (_build_outputs) ...
        self._sq_until = 0              # ... until this time (us)
        self._sq_pre = False            # (its converged test without the covariance's part)

    # ------------------------------------------------------------------ public API
    @property
    def origin(self) -> tuple[float, float, float] | None:
        """Local frame origin (lat deg, lon deg, alt AMSL m) from the first GNSS fixes, or None."""
        return self._origin

    @property
    def aligned(self) -> bool:
        """Whether the initial alignment is done (the state is meaningful)."""
        return self._aligned

    @property
    def state(self) -> VehicleState:
        """The latest estimate (position/velocity NED relative to :attr:`origin`, attitude, rate, accel)."""
        if self._dirty:
            self._build_outputs()
        return self._state

    @property
    def status(self) -> EstimatorStatus:
        """Flags, test ratios, accuracies and validity of the latest estimate."""
        if self._dirty:
            self._build_outputs()
        return self._status

    def position_covariance_ned(self) -> tuple[float, float, float]:
        """Variances of the position error, NED, m^2."""
        P = self._kf.P
        if P is not self._pd_of:
            self._p_refresh(P)
        return self._var_pos

    def velocity_covariance_ned(self) -> tuple[float, float, float]:
        """Variances of the velocity error, NED, (m/s)^2."""
        P = self._kf.P
        if P is not self._pd_of:
            self._p_refresh(P)
        return self._var_vel

    def attitude_covariance(self) -> tuple[float, float, float]:
        """Variances of the attitude error about the NED axes (~roll, pitch, yaw when level), rad^2."""
        P = self._kf.P
        if P is not self._pd_of:
            self._p_refresh(P)
        return self._var_att

    def variances(self) -> tuple:
        """The three variance triples in one call: :meth:`position_covariance_ned`, :meth:`velocity_covariance_ned`,
        :meth:`attitude_covariance` (the same tuples).

        Returns
        -------
        tuple of 3 tuple of 3 float
            Position error variances NED, m^2; velocity NED, (m/s)^2; attitude about the NED axes, rad^2.
        """
        P = self._kf.P
        if P is not self._pd_of:
            self._p_refresh(P)
        return self._vars               # ((_var_pos, _var_vel, _var_att), built with them once per P)

    def set_in_air(self, in_air: bool) -> None:
        """The land detector's state (PX4 ``vehicle_land_detected``): in the air the GNSS drift checks pass.

        Without it (an estimator on its own, e.g. the localizer process) "in the air" is inferred: the IMU
        not at rest, or the fix reporting more than 0.5 m/s.

        Parameters
        ----------
        in_air : bool
            The vehicle is flying (not landed).
        """
        self._in_air = True if in_air else False     # (bool(in_air), without the call)

    def covariance(self) -> np.ndarray:
        """A copy of the 15x15 error-state covariance (for tests and logging)."""
        return self._kf.P.copy()
