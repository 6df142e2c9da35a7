"""Motor failure in the flight stack: PX4's ESC-current detector, the allocator dropping a motor, the
COM_ACT_FAIL_ACT action, MAV_CMD_INJECT_FAILURE routing (pure parts; the flights are in
tests/closed_loop/test_motor_failure.py)."""
import numpy as np
import pytest
from pymavlink.dialects.v20 import common as M

from autopilot.airframe_file import load_airframe
from autopilot.mavlink.vehicle_link import MavlinkVehicle
from autopilot.messages import EscSample
from autopilot.mixer import Mixer
from autopilot.modes.failsafe import Failsafe, FailsafeAction, FailsafeFlags, FailsafeReason, FailsafeState
from autopilot.modes.failsafe_actions import ClearCondition, actuator_failure_options
from autopilot.modes.motor_failure import ESC_TIMEOUT_US, MotorFailureDetector
from autopilot.modes.mode_table import Mode
from autopilot.param_table import build_registry
from sitl.faults import FaultKind, MotorFault, faults_for_command
from sitl.lockstep import SimConfig
from sitl.vehicle import make_vehicle

A = FailsafeAction
N = 6
HEALTHY_A = 2.4          # a hexa_x rotor's ESC current at hover, A (u = 0.49)


def _esc(t_us, currents):
    return EscSample(t_us, tuple(700.0 for _ in currents), tuple(currents))


def _feed(fd, t0_us, t1_us, currents, cmd, armed=True, period_us=4000):
    """Run the detector from t0 to t1 (us) on constant telemetry; returns the first time the mask was set."""
    first = None
    for t in range(t0_us, t1_us, period_us):
        if fd.update(t, armed, _esc(t, currents), cmd) and first is None:
            first = t
    return first


# ----------------------------------------------------------------------------- detector
def test_under_current_is_flagged_after_fd_act_mot_tout_and_latched_until_disarm():
    fd = MotorFailureDetector(build_registry())
    cmd = (0.6,) * N
    assert _feed(fd, 0, 1_000_000, [HEALTHY_A] * N, cmd) is None
    dead = [HEALTHY_A] * N
    dead[2] = 0.0
    first = _feed(fd, 1_000_000, 1_300_000, dead, cmd)
    assert first == 1_100_000                      # FD_ACT_MOT_TOUT 100 ms of consecutive low current
    assert fd.mask == 0b100 and fd.detected_us == {2: 1_100_000}
    assert fd.newly_failed() == [2] and fd.newly_failed() == []
    # the allocator stops the motor (command 0) and the current comes back: still failed (PX4 latches)
    _feed(fd, 1_300_000, 1_500_000, [HEALTHY_A] * N, (0.6, 0.6, 0.0, 0.6, 0.6, 0.6))
    assert fd.mask == 0b100
    fd.update(1_500_000, False, None, (0.0,) * N)  # disarmed: cleared
    assert fd.mask == 0


def test_a_short_dip_or_a_low_command_is_not_a_failure():
    p = build_registry()
    fd = MotorFailureDetector(p)
    _feed(fd, 0, 500_000, [HEALTHY_A] * N, (0.6,) * N)
    dip = [HEALTHY_A] * N
    dip[0] = 0.1
    assert _feed(fd, 500_000, 596_000, dip, (0.6,) * N) is None      # 96 ms < FD_ACT_MOT_TOUT
    assert _feed(fd, 596_000, 700_000, [HEALTHY_A] * N, (0.6,) * N) is None
    assert _feed(fd, 700_000, 2_000_000, dip, (0.15,) * N) is None   # below FD_ACT_MOT_THR 0.2
    p.set("FD_ACT_EN", 0)
    assert _feed(fd, 2_000_000, 3_000_000, dip, (0.6,) * N) is None   # check disabled


def test_esc_telemetry_timeout_is_a_failure_but_silent_escs_are_never_checked():
    fd = MotorFailureDetector(build_registry())
    cmd = (0.6,) * N
    # ESCs that never reported a current are not checked (PX4: wait for a non-zero current)
    assert _feed(fd, 0, 1_000_000, [0.0] * N, cmd) is None
    _feed(fd, 1_000_000, 1_100_000, [HEALTHY_A] * N, cmd)
    t_last = 1_096_000
    for t in range(1_100_000, 1_500_000, 4000):
        fd.update(t, True, None, cmd)              # telemetry stops
        if fd.mask:
            break
    assert fd.mask == (1 << N) - 1 and t == t_last + ESC_TIMEOUT_US + 4000


# ----------------------------------------------------------------------------- allocation
@pytest.mark.parametrize("failed", range(N))
def test_hover_is_feasible_on_the_other_five_and_the_failed_motor_is_stopped(failed):
    af = load_airframe("hexa_x")
    mixer = Mixer(af.geometry())
    hover = af.mass_kg * 9.80665 / mixer.thrust_max_n
    mixer.set_failed_motors(1 << failed | 1 << ((failed + 1) % N))   # PX4: only the first failed motor
    assert mixer.failed_index == min(failed, (failed + 1) % N)
    mixer.set_failed_motors(1 << failed)
    a = mixer.allocate(0.0, 0.0, 0.0, hover)
    u = np.array(a.motors)
    assert u[failed] == 0.0 and u.min() >= 0.0 and u.max() <= 1.0
    wrench = mixer.B @ u                          # N m, N m, N m, N with the healthy effectiveness
    assert wrench[3] == pytest.approx(af.mass_kg * 9.80665, rel=1e-6)
    assert np.abs(wrench[:3]).max() < 1e-6        # roll, pitch and yaw torque all zero: hover holds
    print(f"motor {failed + 1} failed: hover commands {np.round(u, 3)}")


@pytest.mark.parametrize("failed", range(N))
def test_yaw_gives_way_before_roll_and_pitch_after_a_failure(failed):
    af = load_airframe("hexa_x")
    mixer = Mixer(af.geometry())
    hover = af.mass_kg * 9.80665 / mixer.thrust_max_n
    mixer.set_failed_motors(1 << failed)
    to_norm = np.diag(1.0 / np.r_[mixer.torque_per_unit, mixer.thrust_max_n])
    given_up = 0
    for roll, pitch in ((0.1, 0.1), (0.1, -0.1), (-0.1, 0.1), (-0.1, -0.1)):
        for yaw in (0.5, -0.5):
            a = mixer.allocate(roll, pitch, yaw, hover)
            got = to_norm @ mixer.B @ np.array(a.motors)
            # roll and pitch are flown exactly; the yaw demand is cut to what the five rotors leave
            assert got[0] == pytest.approx(roll, abs=1e-3) and got[1] == pytest.approx(pitch, abs=1e-3)
            assert a.motors[failed] == 0.0 and abs(got[2]) <= abs(yaw) + 1e-9
            given_up += abs(got[2]) < abs(yaw) - 0.1
    assert given_up >= 4                          # most directions have little yaw left
    mixer.set_failed_motors(0)                    # restored: the full allocation again
    assert mixer.failed_index is None and mixer.allocate(0.0, 0.0, 0.0, hover).motors[failed] > 0.3


def test_airmode_parameters():
    p = build_registry()
    assert p["MC_AIRMODE"] == 0 and p["CA_FAILURE_MODE"] == 0 and p["COM_ACT_FAIL_ACT"] == 0
    p.set("MC_AIRMODE", 1)
    p.set("CA_FAILURE_MODE", 1)
    assert (p["FD_ACT_EN"], p["FD_ACT_MOT_THR"], p["FD_ACT_MOT_C2T"], p["FD_ACT_MOT_TOUT"]) == (1, 0.2, 2.0, 100)


# ----------------------------------------------------------------------------- action
@pytest.mark.parametrize("value, action, clear", [
    (0, A.WARN, ClearCondition.WHEN_CONDITION_CLEARS), (1, A.HOLD, ClearCondition.WHEN_CONDITION_CLEARS),
    (2, A.LAND, ClearCondition.ON_MODE_CHANGE_OR_DISARM), (3, A.RTL, ClearCondition.ON_MODE_CHANGE_OR_DISARM),
    (4, A.TERMINATE, ClearCondition.NEVER)])
def test_com_act_fail_act_decoding(value, action, clear):
    o = actuator_failure_options(value)
    assert (o.action, o.clear, o.cause) == (action, clear, FailsafeReason.MOTOR_FAILURE)


def test_motor_failure_with_com_act_fail_act_return_flies_rtl_after_the_hold_delay():
    fs = Failsafe(build_registry({"COM_ACT_FAIL_ACT": 3, "COM_FAIL_ACT_T": 1.0}))
    st = FailsafeState(armed=True, user_mode=Mode.MISSION)
    r = fs.update(0, st, FailsafeFlags(manual_control_lost=False))
    assert r.mode == Mode.MISSION
    r = fs.update(100_000, st, FailsafeFlags(manual_control_lost=False, motor_failure=True))
    assert r.mode == Mode.HOLD and r.delayed_action == A.RTL
    r = fs.update(1_200_000, st, FailsafeFlags(manual_control_lost=False, motor_failure=True))
    assert r.mode == Mode.RTL and r.cause == FailsafeReason.MOTOR_FAILURE


# ----------------------------------------------------------------------------- MAV_CMD_INJECT_FAILURE
def _long(cmd, *p):
    p = list(p) + [0.0] * (7 - len(p))
    msg = M.MAVLink_command_long_message(1, 1, cmd, 0, *p)
    msg._header = M.MAVLink_header(msg.id, 0, 0, 0, 0, 255, 190)
    return msg


def _inject(v, veh, *p):
    outs = v.handle(_long(M.MAV_CMD_INJECT_FAILURE, *p), veh.t_us, 1.0, ("gcs", ("127.0.0.1", 40001)), "gcs")
    (ack,) = [o.msg for o in outs if o.msg.get_type() == "COMMAND_ACK"]
    return ack.result


def test_inject_failure_motor_is_routed_to_the_hook_and_denied_without_sys_failure_en():
    params = build_registry()
    veh = make_vehicle(SimConfig(seed=3), params, truth_control=True)
    v = MavlinkVehicle(veh.stack, params, 1, 1, 13)
    calls = []
    v.motor_failure_hook = lambda motor, kind, frac: calls.append((motor, kind, frac)) or motor <= 6
    assert _inject(v, veh, 101, 1, 3) == M.MAV_RESULT_DENIED and calls == []     # SYS_FAILURE_EN = 0
    params.set("SYS_FAILURE_EN", 1)
    assert _inject(v, veh, 101, 1, 3) == M.MAV_RESULT_ACCEPTED
    assert _inject(v, veh, 101, 2, 1) == M.MAV_RESULT_ACCEPTED
    assert _inject(v, veh, 101, 4, 2, 0.3) == M.MAV_RESULT_ACCEPTED              # WRONG: partial thrust p4
    assert _inject(v, veh, 101, 4, 2) == M.MAV_RESULT_ACCEPTED                   # no fraction given: 0.5
    assert _inject(v, veh, 101, 0, 0) == M.MAV_RESULT_ACCEPTED                   # all motors ok
    assert _inject(v, veh, 101, 1, 9) == M.MAV_RESULT_DENIED                     # no motor 9
    assert _inject(v, veh, 101, 3, 1) == M.MAV_RESULT_UNSUPPORTED                # garbage
    assert calls == [(3, "off", 0.5), (1, "stuck", 0.5), (2, "partial", pytest.approx(0.3)), (2, "partial", 0.5),
                     (0, "ok", 0.5), (9, "off", 0.5)]


def test_command_faults_for_the_plant():
    assert faults_for_command(6, 3, "off") == [MotorFault(2, FaultKind.OFF)]
    assert faults_for_command(6, 2, "partial", 0.4) == [MotorFault(1, FaultKind.PARTIAL, 0.4)]
    assert [f.index0 for f in faults_for_command(4, 0, "ok")] == [0, 1, 2, 3]
    assert faults_for_command(4, 5, "off") is None


def test_split_mode_applies_a_motor_failure_at_the_output_stage():
    # python -m autopilot --simulator ...: the injection acts on the HIL_ACTUATOR_CONTROLS sent to the simulator
    from types import SimpleNamespace

    from autopilot.shell.hil_client import HilClient
    c = HilClient.__new__(HilClient)
    c.geom = load_airframe("hexa_x").geometry()
    c.motor_faults, c.cfg, c.t_us, c.hitl = {}, SimpleNamespace(quiet=True, instance=0), 0, None
    c.last_out = SimpleNamespace(motors=(0.5, 0.6, 0.7, 0.5, 0.5, 0.5), armed=True)
    sent = []
    c._send_sim = sent.append
    assert c.inject_motor(3, "off", 0.5) and c.inject_motor(2, "stuck", 0.5) and c.inject_motor(4, "partial", 0.4)
    assert not c.inject_motor(7, "off", 0.5)
    c.last_out = SimpleNamespace(motors=(0.9,) * 6, armed=True)
    c._send_controls(4000)
    assert [round(u, 3) for u in sent[-1].controls[:6]] == [0.9, 0.6, 0.0, 0.36, 0.9, 0.9]
    c.inject_motor(0, "ok", 0.5)
    c._send_controls(8000)
    assert list(sent[-1].controls[:6]) == [pytest.approx(0.9)] * 6
