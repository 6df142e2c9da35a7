"""Closed loop, in process: with ``SimConfig(sensor_offsets=True)`` the EKF's attitude and heading errors at
rest shrink once gyro, accelerometer, level and magnetometer calibration (driven by the typed command and
the simulated user, :class:`sitl.calibration_poser.CalibrationPoser`) have run."""
from __future__ import annotations

import math

from autopilot.calibration.types import CalibrationKind
from autopilot.frames import quat_to_euler
from autopilot.stack_io import StartCalibration
from sitl.calibration_poser import CalibrationPoser
from sitl.lockstep import SimConfig
from sitl.vehicle import make_vehicle


def _errors_deg(veh, on, secs=5.0):
    """Mean |roll|, |pitch|, |yaw| error of the estimate against the truth over ``secs`` of rest, deg."""
    acc, n = [0.0, 0.0, 0.0], 0
    end = veh.sim.t_us + int(secs * 1e6)
    while veh.sim.t_us < end:
        veh.run_for(0.1, on)
        e = quat_to_euler(veh.status.state.q_wxyz)
        t = quat_to_euler(veh.sim.truth_state().q_wxyz)
        for i in range(3):
            acc[i] += abs(math.degrees((e[i] - t[i] + math.pi) % (2 * math.pi) - math.pi))
        n += 1
    return [a / n for a in acc]


def test_calibration_reduces_attitude_and_heading_error():
    veh = make_vehicle(SimConfig(seed=1, sensor_offsets=True))
    poser = CalibrationPoser()
    texts = []

    def on(st):
        poser.update(veh.sim, st)
        texts.extend(e.text for e in st.events)
    veh.run_for(25.0, on)
    before = _errors_deg(veh, on)
    for kind in (CalibrationKind.GYRO, CalibrationKind.ACCEL, CalibrationKind.LEVEL, CalibrationKind.MAG):
        assert veh.command(StartCalibration(kind)).result == 0
        t0 = veh.sim.t_us
        while veh.status.calibration is not None and veh.sim.t_us - t0 < 200e6:
            veh.run_for(0.1, on)
        assert f"[cal] calibration done: {kind.value}" in texts, texts[-5:]
        veh.run_for(2.0, on)
    veh.run_for(30.0, on)
    after = _errors_deg(veh, on)
    assert max(after[:2]) < 0.3 < max(before[:2]), (before, after)
    assert after[2] < 2.0 < 10.0 < before[2], (before, after)
