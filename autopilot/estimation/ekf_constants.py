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
