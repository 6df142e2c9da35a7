"""Fixed constants of the EKF localizer (:mod:`autopilot.estimation.ekf`): sample limits, timeouts, rates.

Shared by the filter's parts (propagation, GNSS, baro, mag, alignment, status); tunables that a user may
change are parameters (:mod:`autopilot.estimation.ekf_params`), not constants.
"""
from __future__ import annotations

import numpy as np

from autopilot.constants import GRAVITY_M_S2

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

G_M_S2 = GRAVITY_M_S2
# per-group variance floors / divergence ceilings (theta, v, p, bg, ba)
VAR_MIN = np.array([1e-9] * 3 + [1e-6] * 3 + [1e-6] * 3 + [1e-12] * 3 + [1e-10] * 3)
VAR_DIVERGED = np.array([10.0] * 3 + [1e6] * 3 + [1e10] * 3 + [1.0] * 3 + [10.0] * 3)

#: The attributes of :class:`~autopilot.estimation.ekf.EkfEstimator` (its ``__slots__``): with about 130 of them the
#: instance dictionary is no shared-key dictionary, so each ``self._x`` is a hashed lookup; a slot is read at a fixed
#: offset (about 15 ns less per access, some 200 accesses per tick).  Attributes not named here (a test's, a
#: profiler's wrapper) still go to the instance dictionary the mixins provide.
EKF_SLOTS = (
    "_H_hdg", "_H_pd", "_I15", "_abias_init", "_abl_lim", "_acc_ned", "_acc_us", "_accel_err_t", "_al_a", "_al_an",
    "_al_an2", "_al_g", "_al_gmax", "_al_m", "_al_mn", "_al_n", "_al_retries", "_al_start_t", "_align_t", "_aligned",
    "_angerr_init", "_baro_alt", "_baro_b", "_baro_ctrl", "_baro_fuse_t", "_baro_gate", "_baro_gps_hgt", "_baro_n",
    "_baro_noise", "_baro_sum", "_baro_t", "_cov_a", "_cov_b", "_cov_k", "_cov_kernel", "_cpd", "_cpe", "_cpn",
    "_cvd", "_cve", "_cvn", "_decl", "_decl_param", "_decl_table", "_decl_type", "_diag", "_dirty", "_diverged",
    "_diverged_t", "_dvd", "_dve", "_dvn", "_en", "_fake_pos", "_fake_t", "_fast", "_gbias_init", "_glitch",
    "_glitch_reported", "_gnss", "_gps_checks_passed", "_gps_ctrl", "_gps_delay_us", "_gps_ever_fused",
    "_gps_lost_check", "_gps_lost_reported", "_gps_ok_since", "_gps_p_gate", "_gps_p_noise", "_gps_req",
    "_gps_v_gate", "_gps_v_noise", "_h_rows", "_hist_py", "_hdg_gate", "_hdg_kernel", "_head_noise", "_hgt_ref", "_hgt_rej_since",
    "_imu_last", "_in_air", "_inj_kernel", "_innov", "_innov_new", "_kf", "_last_baro_fuse",
    "_last_gps_hgt_fuse", "_last_gps_t", "_last_haid", "_last_hpos_fuse", "_last_vel_fuse", "_mag_fuse_t", "_mag_n",
    "_mag_sum", "_mag_type", "_mo", "_mo_buf", "_noaid_due", "_noaid_noise", "_noaid_reported", "_noaid_tout", "_npred",
    "_origin",
    "_origin_fixes", "_params", "_pd", "_pd_att_big", "_pd_conv", "_pd_eph", "_pd_epv", "_pd_of", "_predict_us",
    "_prop_kernel", "_pver", "_q_dt", "_q_list", "_q_step", "_qdiag", "_r1", "_r_hgt", "_r_mag", "_r_pos", "_r_vel",
    "_rate", "_ref_alt", "_reported", "_req_eph", "_req_epv", "_req_gps_h_us", "_req_nsats", "_sbuf", "_state",
    "_sq", "_sq_pre", "_sq_until", "_status", "_t", "_t_imu", "_var_att", "_var_pos", "_var_vel", "_vars",
    "_wmm_check_t", "_x", "_x_sync", "_yaw_aligned",
    "_z1", "bad_samples", "events", "gps_rejected_count"
)
