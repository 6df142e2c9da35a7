"""MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN as PX4's commander answers it, and the crash latch cleared by arming upright."""
from pymavlink.dialects.v20 import common as M

from autopilot.mavlink.vehicle_link import MavlinkVehicle
from autopilot.modes.commander import Commander, Inputs
from autopilot.modes.navigator import Navigator
from autopilot.param_table import build_registry
from sitl.lockstep import SimConfig
from sitl.vehicle import make_vehicle

PEER = ("gcs", ("127.0.0.1", 40001))


def _long(cmd, *p):
    p = list(p) + [0.0] * (7 - len(p))
    msg = M.MAVLink_command_long_message(1, 1, cmd, 0, *p)
    msg._header = M.MAVLink_header(msg.id, 0, 0, 0, 0, 255, 190)
    return msg


def _ack(outs):
    (a,) = [o.msg for o in outs if o.msg.get_type() == "COMMAND_ACK"]
    return a.result


def test_reboot_p1_1_is_accepted_disarmed_and_asks_the_shell_after_the_ack():
    params = build_registry()
    veh = make_vehicle(SimConfig(seed=3), params, truth_control=True)
    v = MavlinkVehicle(veh.stack, params, 1, 1, 13)
    veh.run_for(1.0, on_status=v.on_status)
    # p1 0: nothing to do (ACCEPTED), p1 2/3 (shutdown, bootloader): DENIED; no restart asked for
    for p1, result in ((0, M.MAV_RESULT_ACCEPTED), (2, M.MAV_RESULT_DENIED), (3, M.MAV_RESULT_DENIED)):
        assert _ack(v.handle(_long(M.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, p1), veh.t_us, 1.0, PEER, "gcs")) == result
        assert not v.reboot_requested
    # p1 1 disarmed: ACCEPTED and the shell is asked to rebuild the stack (after sending this ACK)
    assert _ack(v.handle(_long(M.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, 1), veh.t_us, 1.0, PEER, "gcs")) == 0
    assert v.reboot_requested
    v.rebind(veh.stack)
    assert not v.reboot_requested


def test_reboot_denied_while_armed():
    params = build_registry()
    veh = make_vehicle(SimConfig(seed=3), params, truth_control=True)
    v = MavlinkVehicle(veh.stack, params, 1, 1, 13)
    veh.run_for(6.0, on_status=v.on_status)
    assert _ack(v.handle(_long(M.MAV_CMD_COMPONENT_ARM_DISARM, 1), veh.t_us, 1.0, PEER, "gcs")) == 0
    assert _ack(v.handle(_long(M.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, 1), veh.t_us, 1.0, PEER, "gcs")) == \
        M.MAV_RESULT_DENIED
    assert not v.reboot_requested


def _inputs(**kw):
    base = dict(pos_ned_m=(0.0, 0.0, 0.0), vel_ned_m_s=(0.0, 0.0, 0.0), rate_frd_rad_s=(0.0, 0.0, 0.0), yaw_rad=0.0,
                thrust_norm=0.0, hover_thrust=0.5, local_ok=True, global_ok=True, attitude_ok=True,
                estimator_converged=True, sensors_ok=True, origin_lla=(47.0, 8.0, 400.0))
    base.update(kw)
    return Inputs(**base)


def test_a_crash_latches_until_an_arming_upright():
    # Given an armed vehicle whose own estimate flips over (the failure detector, flight termination enabled)
    p = build_registry({"CBRK_FLIGHTTERM": 0})
    c = Commander(p, Navigator(p))
    c.update(0, _inputs(), False)
    assert c.arm(1_000)[0] == 0
    for t in range(10_000, 600_000, 10_000):
        c.update(t, _inputs(roll_rad=1.6, tilt_rad=1.6), False)
    assert c.crashed and not c.armed and c.prearm_reason == "vehicle crashed"
    # When still on its side, Then arming is denied; once upright it arms, and the crash is cleared
    assert c.arm(610_000)[0] != 0
    c.update(620_000, _inputs(tilt_rad=0.05), False)
    assert c.prearm_ok
    assert c.arm(630_000)[0] == 0 and not c.crashed
