"""Sans-I/O tests of the vehicle's command handling: messages in, messages out, time passed in.

A simulated vehicle (in-process, fake clocks: sim time and a made-up wall time) is flown through
MavlinkVehicle.handle() exactly as the UDP shell would, without sockets: every tick's status goes to the
link (``on_status``) so its events reach the next poll.  The stack is read through its status only.
"""
import math

import pytest
from pymavlink.dialects.v20 import common as M

from autopilot.mavlink.vehicle_link import MavlinkVehicle
from autopilot.modes.mode_table import Mode, custom_mode
from autopilot.param_table import build_registry
from sitl.lockstep import SimConfig
from sitl.vehicle import make_vehicle

NAN = float("nan")
PEER = ("api", ("127.0.0.1", 40000))


class _Gcs:
    """Builds messages as MAVSDK would send them (sysid 245, compid 190)."""

    def __init__(self):
        self.mav = M.MAVLink(None, srcSystem=245, srcComponent=190)

    def _stamp(self, msg):
        msg._header = M.MAVLink_header(msg.id, 0, 0, 0, 0, 245, 190)
        return msg

    def long(self, cmd, *p):
        p = list(p) + [NAN] * (7 - len(p))
        return self._stamp(M.MAVLink_command_long_message(1, 1, cmd, 0, *p))

    def int_(self, cmd, frame, p1, p2, p3, p4, x, y, z):
        return self._stamp(M.MAVLink_command_int_message(1, 1, frame, cmd, 0, 0, p1, p2, p3, p4, x, y, z))

    def msg(self, m):
        return self._stamp(m)


@pytest.fixture()
def vehicle():
    params = build_registry({"MIS_TAKEOFF_ALT": 5.0})
    veh = make_vehicle(SimConfig(seed=2, sensor_preset="px4_gazebo"), params, truth_control=True)
    v = MavlinkVehicle(veh.stack, params, 1, 1, 13)
    v.truth = veh.sim.ground_truth()
    veh.run_for(2.0, on_status=v.on_status)
    return veh, v, _Gcs()


def acks(outs, command):
    return [o.msg for o in outs if o.msg.get_type() == "COMMAND_ACK" and o.msg.command == command]


def send(v, veh, msg, wall=100.0):
    return v.handle(msg, veh.t_us, wall, PEER, "api")


def test_arm_then_takeoff_accepted_and_acks_go_to_the_sender(vehicle):
    # Given a healthy vehicle on the ground, When MAVSDK arms it, Then ACCEPTED comes back addressed to 245/190
    veh, v, g = vehicle
    out = send(v, veh, g.long(M.MAV_CMD_COMPONENT_ARM_DISARM, 1))
    (ack,) = acks(out, M.MAV_CMD_COMPONENT_ARM_DISARM)
    assert ack.result == M.MAV_RESULT_ACCEPTED and ack.target_system == 245 and ack.target_component == 190
    assert all(o.peer == PEER for o in out if o.msg.get_type() == "COMMAND_ACK")
    # When takeoff with all-NaN params (PX4-mode MAVSDK), Then ACCEPTED, mode TAKEOFF, climbs to MIS_TAKEOFF_ALT
    (ack,) = acks(send(v, veh, g.long(M.MAV_CMD_NAV_TAKEOFF)), M.MAV_CMD_NAV_TAKEOFF)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    assert veh.stack.status.mode == Mode.TAKEOFF
    veh.run_for(12.0, on_status=v.on_status)
    assert abs(-veh.sim.x[2] - 5.0) < 0.3
    assert veh.stack.status.mode == Mode.HOLD


def test_repeated_command_is_answered_again(vehicle):
    # MAVSDK retransmits after 0.5 s: the duplicate gets the same answer (idempotent)
    veh, v, g = vehicle
    a1 = acks(send(v, veh, g.long(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)), M.MAV_CMD_COMPONENT_ARM_DISARM)
    a2 = acks(send(v, veh, g.long(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)), M.MAV_CMD_COMPONENT_ARM_DISARM)
    assert a1[0].result == a2[0].result == M.MAV_RESULT_ACCEPTED


def test_unknown_command_unsupported(vehicle):
    veh, v, g = vehicle
    (ack,) = acks(send(v, veh, g.long(45678, 1, 2, 3)), 45678)
    assert ack.result == M.MAV_RESULT_UNSUPPORTED


@pytest.mark.parametrize("bad", [NAN, math.inf, -math.inf])
def test_non_finite_arm_parameter_denied(vehicle, bad):
    veh, v, g = vehicle
    (ack,) = acks(send(v, veh, g.long(M.MAV_CMD_COMPONENT_ARM_DISARM, bad)), M.MAV_CMD_COMPONENT_ARM_DISARM)
    assert ack.result == M.MAV_RESULT_DENIED
    assert not veh.stack.status.armed


def test_arming_denied_with_a_reason_while_the_estimate_is_not_ready():
    # Given a vehicle whose EKF has not converged yet (just booted), When arming, Then DENIED plus a STATUSTEXT
    params = build_registry()
    veh = make_vehicle(SimConfig(seed=3), params, truth_control=False)
    v = MavlinkVehicle(veh.stack, params, 1, 1, 13)
    g = _Gcs()
    veh.run_for(0.1, on_status=v.on_status)
    out = send(v, veh, g.long(M.MAV_CMD_COMPONENT_ARM_DISARM, 1))
    (ack,) = acks(out, M.MAV_CMD_COMPONENT_ARM_DISARM)
    assert ack.result == M.MAV_RESULT_DENIED
    texts = [o.msg.text for o in out if o.msg.get_type() == "STATUSTEXT"]
    assert texts and "Arming denied" in texts[0]


def test_do_set_mode_and_set_mode_message_switch_modes_and_heartbeat_shows_it(vehicle):
    veh, v, g = vehicle
    send(v, veh, g.long(M.MAV_CMD_COMPONENT_ARM_DISARM, 1))
    send(v, veh, g.long(M.MAV_CMD_NAV_TAKEOFF))
    veh.run_for(10.0, on_status=v.on_status)
    # DO_SET_MODE p2=4 (AUTO) p3=5 (RTL)
    out = send(v, veh, g.long(M.MAV_CMD_DO_SET_MODE, 129, 4, 5))
    assert acks(out, M.MAV_CMD_DO_SET_MODE)[0].result == M.MAV_RESULT_ACCEPTED
    hb = [o.msg for o in out if o.msg.get_type() == "HEARTBEAT"]
    assert hb and hb[-1].custom_mode == custom_mode(Mode.RTL)
    assert hb[-1].base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED and hb[-1].base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
    # SET_MODE message (QGroundControl): no ACK, the heartbeat follows
    out = send(v, veh, g.msg(M.MAVLink_set_mode_message(1, 129, custom_mode(Mode.HOLD))))
    assert not acks(out, M.MAV_CMD_DO_SET_MODE)
    assert veh.stack.status.mode == Mode.HOLD
    assert [o.msg for o in out if o.msg.get_type() == "HEARTBEAT"][-1].custom_mode == custom_mode(Mode.HOLD)


def test_offboard_needs_streaming_setpoints(vehicle):
    veh, v, g = vehicle
    send(v, veh, g.long(M.MAV_CMD_COMPONENT_ARM_DISARM, 1))
    send(v, veh, g.long(M.MAV_CMD_NAV_TAKEOFF))
    veh.run_for(10.0, on_status=v.on_status)
    # no setpoint yet: TEMPORARILY_REJECTED
    (ack,) = acks(send(v, veh, g.long(M.MAV_CMD_DO_SET_MODE, 129, 6, 0)), M.MAV_CMD_DO_SET_MODE)
    assert ack.result == M.MAV_RESULT_TEMPORARILY_REJECTED
    # a position setpoint (MAVSDK's type mask 0x09F8), then the switch is accepted
    sp = g.msg(M.MAVLink_set_position_target_local_ned_message(0, 1, 1, M.MAV_FRAME_LOCAL_NED, 0x09F8,
                                                               0.0, 0.0, -5.0, 0, 0, 0, 0, 0, 0, 0.0, 0.0))
    send(v, veh, sp)
    (ack,) = acks(send(v, veh, g.long(M.MAV_CMD_DO_SET_MODE, 129, 6, 0)), M.MAV_CMD_DO_SET_MODE)
    assert ack.result == M.MAV_RESULT_ACCEPTED and veh.stack.status.mode == Mode.OFFBOARD
    # NaN in a used field is refused and counted, the vehicle keeps its last setpoint
    bad = g.msg(M.MAVLink_set_position_target_local_ned_message(0, 1, 1, M.MAV_FRAME_LOCAL_NED, 0x09F8,
                                                                NAN, 0.0, -5.0, 0, 0, 0, 0, 0, 0, 0.0, 0.0))
    n0 = v.rejected_setpoints
    send(v, veh, bad)
    assert v.rejected_setpoints == n0 + 1
    veh.run_for(0.008, on_status=v.on_status)     # one position-control step flies the kept setpoint
    assert veh.status.traj_sp[0] == (0.0, 0.0, -5.0)


def test_request_message_acks_then_sends_the_message(vehicle):
    veh, v, g = vehicle
    for _ in range(30):                       # the first home is set once the position has settled
        veh.run_for(0.2, on_status=v.on_status)
        v.poll(veh.t_us, veh.t_us / 1e6)
    out = send(v, veh, g.long(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION))
    types = [o.msg.get_type() for o in out]
    assert types[:2] == ["COMMAND_ACK", "AUTOPILOT_VERSION"]
    av = out[1].msg
    assert av.capabilities & M.MAV_PROTOCOL_CAPABILITY_MISSION_INT and av.capabilities & M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    out = send(v, veh, g.long(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_HOME_POSITION))
    assert [o.msg.get_type() for o in out][:2] == ["COMMAND_ACK", "HOME_POSITION"]
    (ack,) = acks(send(v, veh, g.long(M.MAV_CMD_REQUEST_MESSAGE, 435)), M.MAV_CMD_REQUEST_MESSAGE)
    assert ack.result == M.MAV_RESULT_UNSUPPORTED


def test_set_message_interval_changes_the_stream_rate(vehicle):
    veh, v, g = vehicle
    (ack,) = acks(send(v, veh, g.long(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE, 10000)),
                  M.MAV_CMD_SET_MESSAGE_INTERVAL)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    count = 0
    for _ in range(250):                      # 1 s of sim time, polled every tick
        v.on_status(veh.tick())
        count += sum(1 for o in v.poll(veh.t_us, veh.t_us / 1e6) if o.msg.get_type() == "ATTITUDE" and o.peer == "api")
    assert 90 <= count <= 110


def test_takeoff_altitude_conventions(vehicle):
    # QGC: AMSL p7 while disarmed; MAVProxy: relative p7 (far below home AMSL)
    veh, v, g = vehicle
    for _ in range(30):
        veh.run_for(0.2, on_status=v.on_status)
        v.poll(veh.t_us, veh.t_us / 1e6)
    home = veh.status.home
    assert home is not None
    out = send(v, veh, g.long(M.MAV_CMD_NAV_TAKEOFF, -1, 0, 0, NAN, NAN, NAN, home.alt_amsl_m + 4.0))
    assert acks(out, M.MAV_CMD_NAV_TAKEOFF)[0].result == M.MAV_RESULT_ACCEPTED
    assert veh.stack.status.mode == Mode.TAKEOFF and not veh.stack.status.armed
    send(v, veh, g.long(M.MAV_CMD_COMPONENT_ARM_DISARM, 1))
    veh.run_for(12.0, on_status=v.on_status)
    assert abs(-veh.sim.x[2] - 4.0) < 0.4
    # relative convention: p7 = 6 (metres above home)
    send(v, veh, g.long(M.MAV_CMD_NAV_TAKEOFF, NAN, NAN, NAN, NAN, NAN, NAN, 6.0))
    veh.run_for(8.0, on_status=v.on_status)
    assert abs(-veh.sim.x[2] - 6.0) < 0.4
