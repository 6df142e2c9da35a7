"""The calibration state machine with fake samples: sides, offsets, PX4's exact ``[cal]`` texts; the sensor
pipeline; the MAVLink decoding; the simulator's pose hold and sensor offsets."""
from __future__ import annotations

import math
import random

import pytest

from autopilot.calibration import correction as corr
from autopilot.calibration.routines import Calibrator, Tick
from autopilot.calibration.types import CalibrationKind, Side
from autopilot.constants import GRAVITY_M_S2 as G
from autopilot.frames import euler_to_quat, quat_rotate_inv
from autopilot.messages import ImuSample, MagSample, SensorFrame
from autopilot.param_table import build_registry

SIDE_ACC = {Side.BACK: (G, 0, 0), Side.FRONT: (-G, 0, 0), Side.LEFT: (0, G, 0), Side.RIGHT: (0, -G, 0),
            Side.UP: (0, 0, G), Side.DOWN: (0, 0, -G)}


def run(cal, sample, t_max_s=300.0):
    """Feed 250 Hz ticks from sample(t_us, cal) until the calibration ends; returns (texts, end time us)."""
    t, texts = 0, []
    texts += [x for _, x in cal.drain_texts()]
    while cal.active and t < t_max_s * 1e6:
        cal.update(sample(t, cal))
        texts += [x for _, x in cal.drain_texts()]
        t += 4000
    return texts, t


def tick(t, acc, gyro=(0.0, 0.0, 0.0), mag=None, q=(1.0, 0.0, 0.0, 0.0)):
    return Tick(t, acc, gyro, acc, gyro, mag, q)


@pytest.fixture
def params():
    return build_registry()


def test_accel_six_sides_any_order(params):
    rng = random.Random(3)
    off, gain = (0.3, -0.2, 0.15), (0.98, 1.02, 0.99)
    order = [Side.UP, Side.LEFT, Side.DOWN, Side.FRONT, Side.RIGHT, Side.BACK]
    cal = Calibrator(params)
    cal.start(CalibrationKind.ACCEL)

    def sample(t, c):
        side = next(s for s in order if s in c.pending) if c.pending else Side.DOWN
        if c.pose_request in c.pending and c.pose_request != c.pending[0]:
            side = c.pose_request          # measuring: stay on the detected side
        a = tuple(gain[i] * SIDE_ACC[side][i] + off[i] + rng.gauss(0, 0.05) for i in range(3))
        return tick(t, a)
    texts, _ = run(cal, sample)
    assert texts[:4] == ["[cal] calibration started: 2 accel", "[cal] pending: back front left right up down",
                         "[cal] hold vehicle still on a pending side", "[cal] detected rest position, hold still..."]
    assert texts[4:8] == ["[cal] up orientation detected", "[cal] up orientation detected",
                          "[cal] Hold still, measuring up side", texts[7]]
    assert texts[7].startswith("[cal] up side result: [")
    assert texts[8:11] == ["[cal] progress <17>", "[cal] up side done, rotate to a different side",
                           "[cal] up side done, rotate to a different side"]
    assert texts[11] == "[cal] pending: back front left right down"
    assert [x for x in texts if "progress" in x] == [f"[cal] progress <{p}>" for p in (17, 34, 51, 68, 85, 100)]
    assert texts[-1] == "[cal] calibration done: accel"
    for i, a in enumerate("XYZ"):
        assert params[f"CAL_ACC0_{a}OFF"] == pytest.approx(off[i], abs=0.01)
        assert params[f"CAL_ACC0_{a}SCALE"] == pytest.approx(1 / gain[i], abs=0.003)


def test_accel_without_turning_fails_like_px4(params):
    """Split mode: nobody turns the vehicle; once the resting side is done, five failures end it."""
    cal = Calibrator(params)
    cal.start(CalibrationKind.ACCEL)
    texts, t = run(cal, lambda t, c: tick(t, (0.0, 0.0, -G)))
    assert texts.count("[cal] down side already completed") == 5
    assert texts[-2:] == ["[cal] calibration failed: timeout: no motion", "[cal] calibration failed: accel"]
    assert params["CAL_ACC0_XOFF"] == 0.0
    assert t < 60e6


def test_gyro_offsets_and_progress(params):
    rng = random.Random(1)
    bias = (0.012, -0.02, 0.005)
    cal = Calibrator(params)
    assert cal.start(CalibrationKind.GYRO)
    assert not cal.start(CalibrationKind.ACCEL)           # busy
    texts, t = run(cal, lambda t, c: tick(t, (0.0, 0.0, -G), tuple(b + rng.gauss(0, 0.005) for b in bias)))
    assert texts[0] == "[cal] calibration started: 2 gyro"
    assert texts[1:21] == [f"[cal] progress <{n * 12 * 100 // 250}>" for n in range(1, 21)]
    assert texts[-2:] == ["[cal] progress <100>", "[cal] calibration done: gyro"]
    assert t == pytest.approx(1e6, abs=10_000)
    for i, a in enumerate("XYZ"):
        assert params[f"CAL_GYRO0_{a}OFF"] == pytest.approx(bias[i], abs=0.001)


def test_gyro_motion_fails(params):
    cal = Calibrator(params)
    cal.start(CalibrationKind.GYRO)
    texts, _ = run(cal, lambda t, c: tick(t, (0.0, 0.0, -G), (0.3 * math.sin(t * 1e-5), 0.0, 0.0)))
    assert texts[-1] == "[cal] calibration failed: gyro"
    assert params["CAL_GYRO0_XOFF"] == 0.0


def test_level_trims_board_offsets(params):
    q = euler_to_quat(math.radians(1.2), math.radians(-0.7), 0.3)
    cal = Calibrator(params)
    cal.start(CalibrationKind.LEVEL)
    texts, _ = run(cal, lambda t, c: tick(t, (0.0, 0.0, -G), q=q if t > 1e6 else None))
    assert texts == ["[cal] calibration started: 2 level"] + [f"[cal] progress <{p}>" for p in (0, 20, 40, 60, 80, 100)] \
        + ["[cal] calibration done: level"]
    assert params["SENS_BOARD_X_OFF"] == pytest.approx(1.2, abs=1e-6)
    assert params["SENS_BOARD_Y_OFF"] == pytest.approx(-0.7, abs=1e-6)


def test_mag_hard_iron(params):
    """Each side held, then rotated about the vertical: the sphere fit finds the hard-iron offset."""
    hard = (0.12, -0.08, 0.05)
    field = (0.2, 0.01, 0.43)
    tilt = {Side.DOWN: (0, 0), Side.UP: (math.pi, 0), Side.BACK: (0, math.pi / 2), Side.FRONT: (0, -math.pi / 2),
            Side.LEFT: (-math.pi / 2, 0), Side.RIGHT: (math.pi / 2, 0)}
    state = {"yaw": 0.0}
    rate = math.radians(60)
    cal = Calibrator(params)
    cal.start(CalibrationKind.MAG)

    def sample(t, c):
        side = c.pose_request
        if c.rotate:
            state["yaw"] += rate * 0.004
        r, p = tilt[side]
        q = euler_to_quat(r, p, 0.0)
        qz = euler_to_quat(0.0, 0.0, state["yaw"])
        from autopilot.frames import quat_mul
        qq = quat_mul(qz, q)
        b = quat_rotate_inv(qq, field)
        mag = tuple(b[i] + hard[i] for i in range(3)) if t % 20000 == 0 else None
        gyro = quat_rotate_inv(qq, (0.0, 0.0, rate)) if c.rotate else (0.0, 0.0, 0.0)
        return tick(t, SIDE_ACC[side], gyro, mag)
    texts, _ = run(cal, sample)
    assert texts[0] == "[cal] calibration started: 2 mag"
    assert "[cal] Rotate vehicle around the detected orientation" in texts
    assert any(x.startswith("[cal] back side calibration: progress <") for x in texts)
    assert texts[-1] == "[cal] calibration done: mag"
    for i, a in enumerate("XYZ"):
        assert params[f"CAL_MAG0_{a}OFF"] == pytest.approx(hard[i], abs=0.005)


def test_cancel(params):
    cal = Calibrator(params)
    cal.start(CalibrationKind.ACCEL)
    cal.update(tick(0, (0.0, 0.0, -G)))
    cal.drain_texts()
    assert cal.cancel() and not cal.active and cal.status is None
    assert [x for _, x in cal.drain_texts()] == ["[cal] calibration cancelled"]
    assert not cal.cancel()


def test_correction_identity_and_math(params):
    frame = SensorFrame(4000, ImuSample(4000, (0.1, 0.2, -9.8), (0.01, 0.02, 0.03)), None, None,
                        MagSample(4000, (0.2, 0.0, 0.4)))
    sc = corr.SensorCorrection(params)
    assert sc.apply(frame) is frame
    params.set("CAL_ACC0_XOFF", 0.1)
    params.set("CAL_ACC0_ZSCALE", 1.1)
    params.set("CAL_GYRO0_YOFF", 0.02)
    params.set("CAL_MAG0_ZOFF", 0.1)
    sc.load(params)
    out = sc.apply(frame)
    assert out.imu.accel_frd_m_s2 == pytest.approx((0.0, 0.2, -9.8 * 1.1))
    assert out.imu.gyro_frd_rad_s == pytest.approx((0.01, 0.0, 0.03))
    assert out.mag.field_frd_gauss == pytest.approx((0.2, 0.0, 0.3))
    params.set("SENS_BOARD_X_OFF", 90.0)
    sc.load(params)
    assert sc.apply(frame).imu.gyro_frd_rad_s == pytest.approx((0.01, -0.03, 0.0), abs=1e-12)


def test_stack_command_semantics():
    from autopilot.mav_enums import MavResult
    from autopilot.stack_io import Arm, CancelCalibration, StartCalibration
    from sitl.lockstep import SimConfig
    from sitl.vehicle import make_vehicle
    veh = make_vehicle(SimConfig(seed=2))
    veh.run_for(1.0)
    assert veh.command(StartCalibration(CalibrationKind.GYRO)).result == MavResult.ACCEPTED
    assert veh.command(StartCalibration(CalibrationKind.ACCEL)).result == MavResult.TEMPORARILY_REJECTED
    assert veh.command(Arm()).result == MavResult.DENIED
    texts = []
    veh.run_for(1.2, lambda st: texts.extend(e.text for e in st.events))
    assert texts[0] == "[cal] calibration started: 2 gyro" and "[cal] calibration done: gyro" in texts
    assert veh.status.calibration is None
    veh.command(StartCalibration(CalibrationKind.ACCEL))
    veh.run_for(0.1)
    assert veh.status.calibration.kind == CalibrationKind.ACCEL and veh.status.calibration.pose_request == Side.BACK
    assert veh.command(CancelCalibration()).result == MavResult.ACCEPTED
    veh.run_for(0.1)
    assert veh.status.calibration is None


def test_mavlink_decoding():
    from pymavlink.dialects.v20 import common as M
    from autopilot.mavlink.command_protocol import CommandHandler

    class V:
        sysid, compid = 1, 1
        st = type("S", (), {"armed": False})()

        def __init__(self):
            self.cmds = []

        def command(self, cmd, t_us):
            self.cmds.append(cmd)
            return 0, ""
    v = V()
    h = CommandHandler(v)
    for p, want in (((1, 0, 0, 0, 0, 0, 0), CalibrationKind.GYRO), ((0, 1, 0, 0, 0, 0, 0), CalibrationKind.MAG),
                    ((0, 0, 0, 0, 1, 0, 0), CalibrationKind.ACCEL), ((0, 0, 0, 0, 2, 0, 0), CalibrationKind.LEVEL)):
        assert h._calibration(p, 0)[0] == 0
        assert v.cmds[-1].kind == want
    assert h._calibration((0, 0, 1, 0, 0, 0, 0), 0)[0] == M.MAV_RESULT_UNSUPPORTED        # baro
    assert h._calibration((0, 0, 0, 0, 0, 0, 0), 0)[0] == 0
    assert type(v.cmds[-1]).__name__ == "CancelCalibration"


def test_simulation_pose_and_offsets_default_off():
    from sitl.lockstep import SimConfig, Simulation
    sim = Simulation(SimConfig(seed=1, sensor_preset="ideal"))
    assert sim.sensors.offsets is None
    sim.set_calibration_pose((0.0, 1.0, 0.0, 0.0))          # upside down
    sim.advance()
    assert sim.sample_sensors().imu.accel_frd_m_s2 == pytest.approx((0.0, 0.0, G), abs=1e-9)
    sim.set_calibration_pose((1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 1.0))
    for _ in range(250):
        sim.advance()
    assert sim.truth_state().rate_frd_rad_s == (0.0, 0.0, 1.0)
    sim.set_calibration_pose(None)
    assert sim.truth_state().q_wxyz == pytest.approx(euler_to_quat(0.0, 0.0, 1.0), abs=1e-6)
    sim2 = Simulation(SimConfig(seed=1, sensor_offsets=True))
    o = sim2.sensors.offsets
    assert o is not None and all(abs(v) <= 0.3 for v in o.accel_offset_m_s2)
