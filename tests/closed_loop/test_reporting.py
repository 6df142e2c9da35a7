"""What a ground station can check over MAVLink: the estimate (LOCAL_POSITION_NED, relative to GPS_GLOBAL_ORIGIN)
against the simulator's truth (HIL_STATE_QUATERNION), and health bits that follow the estimator's state.

In-process, sans-I/O: the vehicle's MAVLink side is polled with the simulation clock (no sockets).
"""
import math

from autopilot.frames import lla_to_ned
from autopilot.mavlink.vehicle_link import MavlinkVehicle
from autopilot.param_table import build_registry
from autopilot.stack_io import Arm, Takeoff
from sitl.lockstep import SimConfig
from sitl.vehicle import make_vehicle

GPS_BIT = 0x20


def _run(veh, v, seconds, sink):
    """Tick ``seconds`` (s), handing each status to the link and polling it on sim time; messages into ``sink``."""
    sim = veh.sim
    for _ in range(int(seconds * 250)):
        v.on_status(veh.tick())
        v.truth = sim.ground_truth()
        for o in v.poll(sim.t_us, sim.t_us / 1e6):
            sink.append(o.msg)


def test_estimate_matches_truth_over_mavlink_and_health_follows_the_estimator():
    # Given a vehicle flying on its EKF, hovering 8 m up
    params = build_registry({"MIS_TAKEOFF_ALT": 8.0})
    veh = make_vehicle(SimConfig(seed=11), params, truth_control=False)
    v = MavlinkVehicle(veh.stack, params, 1, 1, 13)
    # ground truth is streamed only when asked for (PX4): SET_MESSAGE_INTERVAL(HIL_STATE_QUATERNION, 25 Hz)
    assert v.set_interval("gcs", 115, 40_000)
    msgs = []
    _run(veh, v, 6.0, msgs)
    assert veh.command(Arm()).result == 0 and veh.command(Takeoff()).result == 0
    msgs.clear()
    _run(veh, v, 20.0, msgs)
    # When a ground station pairs each LOCAL_POSITION_NED with the latest HIL_STATE_QUATERNION
    origin = [m for m in msgs if m.get_type() == "GPS_GLOBAL_ORIGIN"]
    assert origin, "GPS_GLOBAL_ORIGIN is streamed"
    o = (origin[-1].latitude * 1e-7, origin[-1].longitude * 1e-7, origin[-1].altitude * 1e-3)
    truth, errs = None, []
    for m in msgs:
        if m.get_type() == "HIL_STATE_QUATERNION":
            truth = lla_to_ned(m.lat * 1e-7, m.lon * 1e-7, m.alt * 1e-3, *o)
        elif m.get_type() == "LOCAL_POSITION_NED" and truth is not None:
            errs.append(math.dist((m.x, m.y, m.z), truth))
    # Then the estimate agrees with the truth (3-D RMS well under a metre; the receiver's correlated error,
    # 0.2 m horizontal / 0.4 m vertical per axis, is what remains: 0.60 m measured with seed 11)
    rms = math.sqrt(sum(e * e for e in errs) / len(errs))
    assert len(errs) > 200 and rms < 0.9, (len(errs), rms)
    sys_ok = [m for m in msgs if m.get_type() == "SYS_STATUS"][-1]
    assert sys_ok.onboard_control_sensors_health & GPS_BIT
    # When the GPS fails, Then after the dead-reckoning time-out the GPS/global-position health bit goes false
    veh.sim.sensors.inject("gps", "off")
    msgs.clear()
    _run(veh, v, 8.0, msgs)
    last = [m for m in msgs if m.get_type() == "SYS_STATUS"][-1]
    assert not (last.onboard_control_sensors_health & GPS_BIT)
    est = [m for m in msgs if m.get_type() == "ESTIMATOR_STATUS"][-1]
    assert not (est.flags & 16)          # ESTIMATOR_POS_HORIZ_ABS no longer set
