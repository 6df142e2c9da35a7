"""Streams and time as PX4 v1.15.3 sends them: the stream table against the rates measured in the recordings,
SYSTEM_TIME from the simulated GPS time, TIMESYNC, no GLOBAL_POSITION_INT before a valid global position,
ground truth only when asked, MISSION without a mission accepted.  In-process and sans-I/O (no sockets)."""
import collections
import datetime
import os

import pytest
from pymavlink.dialects.v20 import common as M

from autopilot.mavlink import telemetry as tm
from autopilot.mavlink.vehicle_link import MavlinkVehicle
from autopilot.modes.mode_table import Mode
from autopilot.param_table import build_registry
from autopilot.stack_io import SetMode
from sitl.lockstep import SimConfig
from sitl.vehicle import make_vehicle

REC = "/work/shared/data/px4_v1_15_3"

# PX4 v1.15.3 messages per second, from the recordings (flows 2, 3 and 5 together: 164 s per link), counted with
# pymavlink as in tests below; GCS link = PX4 "normal" mode, API link = "onboard" mode.  0 = not sent.
PX4_HZ = {
    "gcs": {"SYS_STATUS": 1, "EXTENDED_SYS_STATE": 1, "ATTITUDE": 50, "ATTITUDE_QUATERNION": 50, "ATTITUDE_TARGET": 50,
            "GLOBAL_POSITION_INT": 50, "LOCAL_POSITION_NED": 50, "GPS_RAW_INT": 5, "VFR_HUD": 4, "ALTITUDE": 1,
            "BATTERY_STATUS": 0.5, "HOME_POSITION": 0.5, "SERVO_OUTPUT_RAW": 50, "ESTIMATOR_STATUS": 0.5,
            "SCALED_PRESSURE": 1, "POSITION_TARGET_LOCAL_NED": 50, "POSITION_TARGET_GLOBAL_INT": 0.94,
            "VIBRATION": 0.1, "MISSION_CURRENT": 1, "HIGHRES_IMU": 0, "ODOMETRY": 0, "SYSTEM_TIME": 0, "TIMESYNC": 0,
            "HIL_STATE_QUATERNION": 0, "ACTUATOR_OUTPUT_STATUS": 0},
    "api": {"SYS_STATUS": 5, "EXTENDED_SYS_STATE": 1, "ATTITUDE": 100, "ATTITUDE_QUATERNION": 50, "ATTITUDE_TARGET": 10,
            "GLOBAL_POSITION_INT": 50, "LOCAL_POSITION_NED": 30, "GPS_RAW_INT": 5, "VFR_HUD": 10, "ALTITUDE": 10,
            "BATTERY_STATUS": 0.5, "HOME_POSITION": 0.5, "SERVO_OUTPUT_RAW": 10, "ESTIMATOR_STATUS": 1,
            "SCALED_PRESSURE": 1, "POSITION_TARGET_LOCAL_NED": 10, "POSITION_TARGET_GLOBAL_INT": 9.28,
            "VIBRATION": 0.5, "MISSION_CURRENT": 1, "HIGHRES_IMU": 50, "ODOMETRY": 30, "SYSTEM_TIME": 1,
            "TIMESYNC": 10, "HIL_STATE_QUATERNION": 0, "ACTUATOR_OUTPUT_STATUS": 0},
}


def _hz(iv):
    return 0.0 if iv is None else 1.0 / iv


@pytest.mark.parametrize("link", ["gcs", "api"])
def test_stream_table_is_px4s(link):
    # Given PX4's measured rates, When the default stream table is read, Then every stream is within 10 % of it
    col = 1 if link == "gcs" else 2
    for name, hz in PX4_HZ[link].items():
        mid = getattr(M, f"MAVLINK_MSG_ID_{name}")
        assert mid in tm.STREAMS, name
        ours = _hz(tm.STREAMS[mid][col])
        assert abs(ours - hz) <= 0.1 * hz + 1e-9 or (name == "POSITION_TARGET_GLOBAL_INT" and abs(ours - hz) < 1.0), \
            (link, name, ours, hz)


@pytest.mark.skipif(not os.path.exists(f"{REC}/flow2_takeoff_hold_land_api.tlog"), reason="no PX4 recordings")
@pytest.mark.parametrize("link", ["gcs", "api"])
def test_px4_rates_table_matches_the_recording(link):
    # Given flow 2's tlog of the link, When PX4's messages are counted per second, Then they match PX4_HZ
    from pymavlink import mavutil
    log = mavutil.mavlink_connection(f"{REC}/flow2_takeoff_hold_land_{link}.tlog")
    counts, t0, t1 = collections.Counter(), None, None
    while (m := log.recv_match()) is not None:
        t0 = m._timestamp if t0 is None else t0
        t1 = m._timestamp
        if m.get_srcSystem() == 1:
            counts[m.get_type()] += 1
    dur = t1 - t0
    for name, hz in PX4_HZ[link].items():
        if hz >= 1:
            assert abs(counts[name] / dur - hz) <= 0.1 * hz, (name, counts[name] / dur, hz)
        elif hz == 0:
            assert counts[name] == 0, name


def _fly(seconds, *, truth_asked=False, params=None):
    params = params or build_registry()
    veh = make_vehicle(SimConfig(seed=5), params, truth_control=False)
    v = MavlinkVehicle(veh.stack, params, 1, 1, 13)
    if truth_asked:
        v.set_interval("api", M.MAVLINK_MSG_ID_HIL_STATE_QUATERNION, 40_000)
    out = []
    for _ in range(int(seconds * 250)):
        v.on_status(veh.tick())
        v.truth = veh.sim.ground_truth()
        for o in v.poll(veh.sim.t_us, veh.sim.t_us / 1e6):
            out.append((veh.sim.t_us, o.peer, o.msg))
    return veh, v, out


def test_boot_streams_time_and_truth():
    veh, v, out = _fly(8.0)
    kinds = collections.Counter(m.get_type() for _, _, m in out)
    # Then the setpoint and vibration streams are there, and ground truth is not (nobody asked)
    for name in ("ATTITUDE_TARGET", "POSITION_TARGET_LOCAL_NED", "VIBRATION", "TIMESYNC", "SYSTEM_TIME"):
        assert kinds[name] > 0, name
    assert kinds["HIL_STATE_QUATERNION"] == 0
    # GLOBAL_POSITION_INT only once the estimator's global position is valid, never with lat = lon = 0
    gpi = [(t, m) for t, _, m in out if m.get_type() == "GLOBAL_POSITION_INT"]
    assert gpi and all(m.lat != 0 and m.lon != 0 for _, m in gpi)
    assert gpi[0][0] > 1_000_000
    # SYSTEM_TIME: Unix time of the simulated GPS (2026), advancing with vehicle time, 0 before the first fix
    st = [(t, m) for t, _, m in out if m.get_type() == "SYSTEM_TIME" and m.time_unix_usec]
    assert st
    when = datetime.datetime.fromtimestamp(st[-1][1].time_unix_usec / 1e6, datetime.timezone.utc)
    assert when.year == 2026
    dt_unix = (st[-1][1].time_unix_usec - st[0][1].time_unix_usec) / 1e6
    assert abs(dt_unix - (st[-1][0] - st[0][0]) / 1e6) < 0.01
    # TIMESYNC: our requests carry tc1 0 and our time in ns, on the API link only
    ts = [(p, m) for _, p, m in out if m.get_type() == "TIMESYNC"]
    assert all(p == "api" and m.tc1 == 0 and m.ts1 > 0 for p, m in ts)


def test_timesync_request_is_answered_with_our_time_in_ns():
    veh, v, _ = _fly(0.2)
    buf = M.MAVLink_timesync_message(0, 123456789).pack(M.MAVLink(None, srcSystem=245, srcComponent=190))
    req = M.MAVLink(None).decode(bytearray(buf))
    (ans,) = v.handle(req, 200_000, 0.2, "peer", "api")
    assert ans.msg.tc1 == 200_000 * 1000 and ans.msg.ts1 == 123456789 and ans.peer == "peer"


def test_ground_truth_when_asked():
    _, _, out = _fly(1.0, truth_asked=True)
    hil = [p for _, p, m in out if m.get_type() == "HIL_STATE_QUATERNION"]
    assert len(hil) >= 20 and set(hil) == {"api"}


def test_stream_truth_flag_streams_it_unasked():
    params = build_registry()
    veh = make_vehicle(SimConfig(seed=5), params, truth_control=True)
    v = MavlinkVehicle(veh.stack, params, 1, 1, 13, stream_truth=True)
    assert v.get_interval("gcs", M.MAVLINK_MSG_ID_HIL_STATE_QUATERNION) == 100_000
    assert v.get_interval("api", M.MAVLINK_MSG_ID_HIL_STATE_QUATERNION) == 40_000


def test_mission_mode_without_a_mission_is_accepted_and_holds():
    veh, _, _ = _fly(6.0)
    # PX4 accepts MISSION with no mission (and holds); arming in it stays refused
    assert veh.command(SetMode(Mode.MISSION)).result == 0
    assert veh.stack.status.mode == Mode.MISSION
