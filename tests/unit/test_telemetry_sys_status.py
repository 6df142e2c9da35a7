"""SYS_STATUS's health bits, written out in :func:`autopilot.mavlink.telemetry.sys_status`, against
:func:`autopilot.stack_io.sensor_health` (the rule they replaced in the builder): random sensor snapshots (a
non-finite or huge IMU value, stale or missing samples, GPS fix types, IMU vectors that are not tuples)."""
from __future__ import annotations

import dataclasses
import math
import random

import numpy as np

from autopilot.mavlink import telemetry as tm
from autopilot.param_table import build_registry
from autopilot.stack_io import sensor_health
from sitl.lockstep import SimConfig
from sitl.vehicle import make_vehicle


def _reference_health(status, t_us):
    """The health word as the builder computed it from sensor_health (before it was written out)."""
    h = sensor_health(status.sensors, t_us)
    health = tm.S_BATTERY | tm.S_RATE_CTRL | tm.S_ATT_CTRL | tm.S_XY_CTRL | tm.S_Z_CTRL
    if not status.motor_failure_mask:
        health |= tm.S_MOTORS
    if status.failsafe is not tm.FailsafeReason.GEOFENCE and not status.geofence_breached:
        health |= tm.S_GEOFENCE
    for flag, bit in ((h.gyro, tm.S_GYRO), (h.accel, tm.S_ACCEL), (h.mag, tm.S_MAG), (h.baro, tm.S_BARO)):
        if flag:
            health |= bit
    est = status.estimator
    if h.gps and (est.global_position_valid if est is not None else True):
        health |= tm.S_GPS
    if est.attitude_valid if est is not None else True:
        health |= tm.S_AHRS
    if status.prearm_ok:
        health |= tm.S_PREARM
    return health


def test_sys_status_health_equals_the_sensor_health_rule():
    # Given a real status and random variations of its sensor snapshot, When SYS_STATUS is built,
    # Then its health word equals the one sensor_health gives, for every variation
    params = build_registry()
    veh = make_vehicle(SimConfig(seed=2), params)
    for _ in range(1500):
        veh.tick()
    base = veh.stack.status
    t0 = veh.sim.t_us
    rng = random.Random(4)
    specials = (math.nan, math.inf, -math.inf, 999.0, 1000.0, -1e3, 0.0)
    seen = set()
    for k in range(600):
        s = base.sensors
        imu = s.imu
        if rng.random() < 0.1:
            imu = None
        else:
            a, w = list(imu.accel_frd_m_s2), list(imu.gyro_frd_rad_s)
            if rng.random() < 0.4:
                (a if rng.random() < 0.5 else w)[rng.randrange(3)] = rng.choice(specials)
            if rng.random() < 0.2:
                a, w = np.array(a), np.array(w)        # not tuples: the builder asks sensor_health
            else:
                a, w = tuple(a), tuple(w)
            imu = dataclasses.replace(imu, accel_frd_m_s2=a, gyro_frd_rad_s=w)
        gps = s.gps
        if gps is not None and rng.random() < 0.3:
            gps = dataclasses.replace(gps, fix_type=rng.choice((0, 1, 2, 3, 4)))
        if rng.random() < 0.1:
            gps = None
        t_us = t0 + rng.choice((0, 400_000, 600_000, 1_100_000, 3_000_000))
        sens = s._replace(imu=imu, gps=gps, mag_t_us=t0 - rng.choice((0, 499_999, 500_000)),
                          baro_t_us=t0 - rng.choice((0, 600_000)), gps_t_us=t0 - rng.choice((0, 999_999, 1_000_000)))
        status = base._replace(sensors=sens)
        got = tm.sys_status(status, t_us)
        want = _reference_health(status, t_us)
        assert got.onboard_control_sensors_health == want, k
        seen.add(want)
    print(f"{len(seen)} distinct health words")
    assert len(seen) >= 8
