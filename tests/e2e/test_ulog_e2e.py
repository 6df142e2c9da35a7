"""End to end: ``python -m sitl --log-dir DIR`` writes one PX4 ULog per arming (issue 13 item 1-2, 7).

One vehicle on instance 72 (reserved: ``tests.e2e.vehicle_procs.hold_instance``; loopback only: its GCS and API
targets are free ports of this test, nothing goes to 14550) flies two takeoff/land cycles driven by pymavlink on the
API link. Then DIR holds ``log/YYYY-MM-DD/HH_MM_SS.ulg`` twice, pyulog reads each with PX4's topics, pyulog's
``ulog_info`` and ``ulog2csv`` run on them, and there is one tlog per link.
"""
from __future__ import annotations

import contextlib
import glob
import os
import signal
import socket
import subprocess
import sys
import time

import pytest
from pymavlink import mavutil
from pyulog import ULog

from tests.e2e.vehicle_procs import hold_instance, udp_free

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
INSTANCE = 72
SYSID = INSTANCE + 1
pytestmark = pytest.mark.e2e
M = mavutil.mavlink
TOPICS = ("vehicle_attitude", "vehicle_local_position", "vehicle_global_position", "vehicle_gps_position",
          "sensor_combined", "vehicle_attitude_setpoint", "vehicle_rates_setpoint", "trajectory_setpoint",
          "actuator_motors", "vehicle_status", "vehicle_land_detected", "estimator_status", "battery_status",
          "estimator_innovations", "vehicle_local_position_groundtruth", "vehicle_attitude_groundtruth",
          "vehicle_global_position_groundtruth")


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _ports_free() -> bool:
    return udp_free(14580 + INSTANCE, 18570 + INSTANCE)


@pytest.fixture
def vehicle(tmp_path):
    if not hold_instance(INSTANCE) or not _ports_free():
        pytest.skip(f"instance {INSTANCE} is held by another test process or its ports are taken")
    gcs_port, api_port = _free_port(), _free_port()
    log = open(tmp_path / "sitl.log", "wb")
    cmd = [sys.executable, "-m", "sitl", "--instance", str(INSTANCE), "--no-zenoh", "--speed", "2",
           "--log-dir", str(tmp_path / "logs"), "--gcs-target", f"127.0.0.1:{gcs_port}",
           "--api-target", f"127.0.0.1:{api_port}"]
    p = subprocess.Popen(cmd, cwd=ROOT, stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT,
                         start_new_session=True)
    yield p, api_port, tmp_path / "logs"
    for sig, t in ((signal.SIGINT, 10), (signal.SIGKILL, 5)):
        with contextlib.suppress(ProcessLookupError):
            p.send_signal(sig)
        try:
            p.wait(t)
            break
        except subprocess.TimeoutExpired:
            continue
    log.close()


def drain(conn, max_s=1.0):
    """Read away what the socket holds (at PX4's API-link rates, ~600 msg/s, a second without reading fills
    the UDP receive buffer and the next COMMAND_ACK would be dropped by the kernel)."""
    end = time.monotonic() + max_s
    while time.monotonic() < end and conn.recv_match(blocking=False) is not None:
        pass


def command(conn, cmd, *p, timeout=6.0):
    """Send COMMAND_LONG (after draining the socket); the COMMAND_ACK for it, or None."""
    p = list(p) + [0.0] * (7 - len(p))
    drain(conn)
    conn.mav.command_long_send(SYSID, 1, cmd, 0, *p)
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        m = conn.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.2)
        if m is not None and m.command == cmd:
            return m
    return None


def wait(conn, pred, types, timeout):
    """Receive until ``pred(msg)`` holds for a message of ``types`` from the vehicle; True if it did."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        m = conn.recv_match(type=types, blocking=True, timeout=0.5)
        if m is not None and m.get_srcSystem() == SYSID and pred(m):
            return True
    return False


def fly_once(conn):
    """Arm (retrying while the estimator converges), take off, climb above 2 m, land, wait for the disarm."""
    nan = float("nan")
    end, ack = time.monotonic() + 60, None
    while time.monotonic() < end:       # the estimator may still be converging: retry the arm
        ack = command(conn, M.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)
        if ack is not None and ack.result == M.MAV_RESULT_ACCEPTED:
            break
        time.sleep(1.0)
    assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED, f"arm: {ack}"
    assert command(conn, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, nan, nan, nan, nan).result == M.MAV_RESULT_ACCEPTED
    assert wait(conn, lambda m: m.relative_alt > 2000, "GLOBAL_POSITION_INT", 40), "did not climb"
    assert command(conn, M.MAV_CMD_NAV_LAND).result == M.MAV_RESULT_ACCEPTED
    assert wait(conn, lambda m: not m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED, "HEARTBEAT", 60), "no disarm"


def test_one_ulog_per_arming(vehicle, tmp_path):
    p, api_port, log_dir = vehicle
    conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{api_port}", source_system=245, source_component=190)
    try:
        assert conn.wait_heartbeat(timeout=30) is not None
        # Given two takeoff/land cycles
        fly_once(conn)
        fly_once(conn)
    finally:
        conn.close()
    p.send_signal(signal.SIGINT)
    assert p.wait(15) == 0
    # Then two ULogs in PX4's layout, and one tlog per link
    logs = sorted(glob.glob(str(log_dir / "log" / "*" / "*.ulg")))
    assert len(logs) == 2, (logs, (tmp_path / "sitl.log").read_text()[-800:])
    for path in logs:
        assert os.path.basename(path)[:8].count("_") == 2           # HH_MM_SS
        u = ULog(path)
        names = {d.name for d in u.data_list}
        assert set(TOPICS) <= names, set(TOPICS) - names
        st = u.get_dataset("vehicle_status").data
        assert st["arming_state"][0] == 2 and st["arming_state"][-1] == 1        # arm to disarm
        assert st["system_id"][0] == SYSID
        assert u.get_dataset("vehicle_local_position").data["z"].min() < -1.5
        assert "SDLOG_MODE" in u.initial_parameters and u.msg_info_dict["sys_name"]
        assert any("Takeoff detected" in m.message for m in u.logged_messages)
    # pyulog's console tools run on them
    bindir = os.path.dirname(sys.executable)
    info = subprocess.run([os.path.join(bindir, "ulog_info"), logs[0]], capture_output=True, text=True, timeout=60)
    assert info.returncode == 0 and "vehicle_attitude" in info.stdout
    out = tmp_path / "csv"
    out.mkdir()
    csv = subprocess.run([os.path.join(bindir, "ulog2csv"), "-o", str(out), logs[0]], capture_output=True,
                         text=True, timeout=120)
    assert csv.returncode == 0, csv.stderr
    assert any(f.endswith("_vehicle_local_position_0.csv") for f in os.listdir(out))
    tlogs = sorted(os.path.basename(t) for t in glob.glob(str(log_dir / "*.tlog")))
    assert len(tlogs) == 2 and tlogs[0].endswith("_api.tlog") and tlogs[1].endswith("_gcs.tlog")
