"""EKF2-named parameters of the localizer (:mod:`autopilot.estimation.ekf`).

Names, units and defaults follow PX4 ``src/modules/ekf2/module.yaml`` / ``params_*.yaml``
(anchors.md Part 2 §A.1).  Deviations from PX4, each deliberate:

* ``EKF2_DECL_TYPE``: bit 0 (use the declination table, :mod:`autopilot.estimation.geo_mag_table`, once
  a fix is known) as PX4; bit 1 (save it into ``EKF2_MAG_DECL``) and bit 2 (declination as a 3-axis
  fusion constraint) are accepted but have no effect (no parameter writes from the estimator, heading
  fusion only).
* ``EKF2_GPS_CHECK``: the PDOP bit has no effect (the fixes carry no PDOP; PX4's default leaves it off).
* ``EKF2_REQ_GPS_H`` defaults to 1 s instead of 10 s: the SITL GNSS is good from the first fix and
  the whole stack must run many short scenarios.
* ``EKF2_HGT_REF`` only implements 0 (baro) and 1 (GNSS, the PX4 default).
* ``EKF2_MAG_TYPE``: 0/1 = heading fusion, 5 = none, 6 = init only (PX4's 2 = 3-axis is not
  implemented; heading fusion is what PX4 uses on the ground and for multicopters with
  ``EKF2_MAG_TYPE`` auto when the field is not being learnt).
"""
from __future__ import annotations

from autopilot.params import FLOAT, INT32, ParamDef

PARAMS: tuple[ParamDef, ...] = (
    ParamDef("EKF2_EN", 1, 0, 1, "", "Enable the EKF2 localizer (0 = estimator outputs nothing valid)", INT32),
    ParamDef("EKF2_PREDICT_US", 10000, 1000, 20000, "us",
             "Covariance prediction period; the nominal state is propagated on every IMU sample and the "
             "covariance whenever the accumulated interval is within half an IMU period of this value "
             "(250 Hz IMU -> 125 Hz)", INT32),
    # --- process noise
    ParamDef("EKF2_GYR_NOISE", 0.015, 0.0001, 0.1, "rad/s", "Rate gyro noise for covariance prediction", FLOAT),
    ParamDef("EKF2_ACC_NOISE", 0.35, 0.01, 1.0, "m/s^2", "Accelerometer noise for covariance prediction", FLOAT),
    ParamDef("EKF2_GYR_B_NOISE", 0.001, 0.0, 0.01, "rad/s^2", "Process noise for IMU rate gyro bias prediction", FLOAT),
    ParamDef("EKF2_ACC_B_NOISE", 0.003, 0.0, 0.01, "m/s^3", "Process noise for IMU accelerometer bias prediction",
             FLOAT),
    ParamDef("EKF2_GBIAS_INIT", 0.1, 0.0, 0.2, "rad/s", "1-sigma IMU gyro bias uncertainty at switch on", FLOAT),
    ParamDef("EKF2_ABIAS_INIT", 0.2, 0.0, 0.5, "m/s^2", "1-sigma IMU accelerometer bias uncertainty at switch on",
             FLOAT),
    ParamDef("EKF2_ANGERR_INIT", 0.1, 0.0, 1.0, "rad", "1-sigma initial (heading) angle uncertainty after alignment",
             FLOAT),
    ParamDef("EKF2_ABL_LIM", 0.4, 0.0, 0.8, "m/s^2", "Accelerometer bias learning limit", FLOAT),
    # --- GNSS
    ParamDef("EKF2_GPS_CTRL", 7, 0, 7, "",
             "GNSS aiding bitmask: bit0 lon/lat, bit1 altitude, bit2 3D velocity", INT32),
    ParamDef("EKF2_GPS_P_NOISE", 0.5, 0.01, 10.0, "m", "Measurement noise for GNSS position (lower bound on eph)",
             FLOAT),
    ParamDef("EKF2_GPS_V_NOISE", 0.3, 0.01, 5.0, "m/s", "Measurement noise for GNSS velocity", FLOAT),
    ParamDef("EKF2_GPS_P_GATE", 5.0, 1.0, 10.0, "SD", "Gate size for GNSS position fusion", FLOAT),
    ParamDef("EKF2_GPS_V_GATE", 5.0, 1.0, 10.0, "SD", "Gate size for GNSS velocity fusion", FLOAT),
    ParamDef("EKF2_GPS_DELAY", 110.0, 0.0, 300.0, "ms",
             "GNSS measurement delay relative to the IMU: a fix delivered at t is fused against the state at "
             "t - EKF2_GPS_DELAY", FLOAT),
    ParamDef("EKF2_GPS_CHECK", 245, 0, 511, "",
             "Integer bitmask controlling GPS checks: 0 min sat count (EKF2_REQ_NSATS), 1 max PDOP (no effect), "
             "2 max horizontal position error (EKF2_REQ_EPH), 3 max vertical position error (EKF2_REQ_EPV), "
             "4 max speed error (EKF2_REQ_SACC), 5 max horizontal position rate (EKF2_REQ_HDRIFT), 6 max vertical "
             "position rate (EKF2_REQ_VDRIFT), 7 max horizontal speed (EKF2_REQ_HDRIFT), 8 max vertical velocity "
             "discrepancy (EKF2_REQ_VDRIFT)", INT32),
    ParamDef("EKF2_REQ_SACC", 0.5, 0.5, 5.0, "m/s", "Required speed accuracy to use GPS", FLOAT),
    ParamDef("EKF2_REQ_HDRIFT", 0.1, 0.1, 1.0, "m/s",
             "Maximum horizontal drift speed to use GPS (10 s filtered position change and speed, at rest)",
             FLOAT),
    ParamDef("EKF2_REQ_VDRIFT", 0.2, 0.1, 1.5, "m/s", "Maximum vertical drift speed to use GPS", FLOAT),
    ParamDef("EKF2_REQ_EPH", 3.0, 2.0, 100.0, "m", "Required EPH to use GNSS (and for 'converged')", FLOAT),
    ParamDef("EKF2_REQ_EPV", 5.0, 2.0, 100.0, "m", "Required EPV to use GNSS (and for 'converged')", FLOAT),
    ParamDef("EKF2_REQ_NSATS", 6, 4, 12, "", "Required satellite count to use GNSS", INT32),
    ParamDef("EKF2_REQ_GPS_H", 1.0, 0.1, 100.0, "s", "Required GNSS health time on startup (PX4 default 10 s)", FLOAT),
    # --- height
    ParamDef("EKF2_HGT_REF", 1, 0, 1, "", "Height reference: 0 baro, 1 GNSS (baro offset tracked)", INT32),
    ParamDef("EKF2_BARO_CTRL", 1, 0, 1, "", "Barometric height fusion enable", INT32),
    ParamDef("EKF2_BARO_NOISE", 1.0, 0.01, 15.0, "m", "Measurement noise for barometric altitude (PX4: 3.5; the simulated baro is better)", FLOAT),
    ParamDef("EKF2_BARO_GATE", 5.0, 1.0, 10.0, "SD", "Gate size for barometric and GNSS height fusion", FLOAT),
    # --- magnetometer heading
    ParamDef("EKF2_MAG_TYPE", 0, 0, 6, "", "Magnetometer fusion: 0/1 heading, 5 none, 6 init only", INT32),
    ParamDef("EKF2_HEAD_NOISE", 0.3, 0.01, 1.0, "rad", "Measurement noise for magnetic heading fusion", FLOAT),
    ParamDef("EKF2_HDG_GATE", 2.6, 1.0, 10.0, "SD", "Gate size for magnetic heading fusion", FLOAT),
    ParamDef("EKF2_MAG_DECL", 0.0, -180.0, 180.0, "deg",
             "Magnetic declination (east positive); used unless EKF2_DECL_TYPE bit 0 and a GNSS fix give the "
             "table's value", FLOAT),
    ParamDef("EKF2_DECL_TYPE", 7, 0, 7, "",
             "Integer bitmask controlling handling of magnetic declination: 0 use geo_lookup declination, "
             "1 save EKF2_MAG_DECL on disarm (no effect), 2 use declination as an observation (no effect)", INT32),
    # --- no aiding
    ParamDef("EKF2_NOAID_TOUT", 5000000, 500000, 10000000, "us",
             "Maximum inertial dead-reckoning time; after it the horizontal position is declared invalid", INT32),
    ParamDef("EKF2_NOAID_NOISE", 10.0, 0.5, 50.0, "m",
             "Measurement noise of the fake position fused when there is no horizontal aiding", FLOAT),
)
