"""End to end: data-link loss through unmodified MAVSDK 4.1 and a pymavlink ground station, then a reboot.

MAVSDK (API link) sets NAV_DLL_ACT 2 (Return), takes off and flies 20 m north, while a QGC-like pymavlink
ground station on ``--gcs-target`` sends its 1 Hz HEARTBEAT (from a thread); then every ground station
goes silent (MAVSDK closed, the pymavlink GCS on ``--gcs-target`` stops its HEARTBEAT).  Judged on ground
truth (HIL_STATE_QUATERNION, asked for with SET_MESSAGE_INTERVAL): the vehicle returns, lands at home and
disarms; when the GCS heartbeat resumes it arms again within 1 s of vehicle time (real PX4 in this
simulator: 0.6 s).  Then MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN p1=1 is ACCEPTED, heartbeats continue and the
parameters are kept.  A failure prints the ground station's record (mode/armed changes, STATUSTEXTs, truth
altitude once per vehicle second) and the vehicle's log.  Instance: E2E_FAILSAFE_INSTANCE or the first free
one of 96..100 (reserved across processes); speed E2E_SPEED (default 5).
"""
from __future__ import annotations

import asyncio
import math
import os
import struct
import threading
import time

import pytest
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.param import ParamAsync
from mavsdk.asyncio.plugins.telemetry import FlightMode, TelemetryAsync
from pymavlink import mavutil

from gcs_scripts import common as gc
from tests.e2e.mavsdk_flight import free_instance, free_port, mavsdk_system, running_sitl

SPEED = float(os.environ.get("E2E_SPEED", "5"))
M = mavutil.mavlink
RTL_MODE = (4 << 16) | (5 << 24)
pytestmark = pytest.mark.e2e
gc.quiet_mavsdk_log()


async def _mavsdk_takeoff(api_port: int):
    async with mavsdk_system(api_port) as system:
        tel, act, par = TelemetryAsync(system), ActionAsync(system), ParamAsync(system)
        end = time.monotonic() + 60
        while not (await tel.health()).is_armable:
            assert time.monotonic() < end, "not armable"
            await asyncio.sleep(0.2)
        await par.set_param_int("NAV_DLL_ACT", 2)
        await act.set_takeoff_altitude(10.0)
        await act.arm()
        await act.takeoff()
        home = await tel.home()
        # waits on the vehicle's own progress (a loaded machine runs the simulation slower than --speed):
        # the climb is over when the takeoff hands over to Hold
        await gc.wait_altitude(tel, 10.0, tol=0.5, timeout=14.0 / SPEED + 30.0)
        await gc.first(tel.subscribe_flight_mode(), lambda fm: fm == FlightMode.HOLD, 14.0 / SPEED + 30.0, "Hold")
        lat = home.latitude_deg + 20.0 / 111_320.0
        await act.goto_location(lat, home.longitude_deg, home.absolute_altitude_m + 10.0, 0.0)
        await gc.first(tel.subscribe_position(),
                       lambda p: _dist_m(lat, home.longitude_deg, p.latitude_deg, p.longitude_deg) < 1.0,
                       12.0 / SPEED + 30.0, "at the goto target")
    return home.latitude_deg, home.longitude_deg, home.absolute_altitude_m


class Gcs:
    """A minimal QGC-like pymavlink ground station on the vehicle's GCS target port."""

    def __init__(self, port: int, vehicle_port: int):
        self.c = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255, source_component=190)
        self.vehicle = ("127.0.0.1", vehicle_port)
        self.heartbeat = True
        self._next_hb = 0.0
        self.truth = self.last_hb = self.ack = None
        self.t_boot_s = 0.0
        self.events = []
        self._alt_us = 0
        self._hb_key = None

    def send(self, msg) -> None:
        self.c.mav.srcSystem, self.c.mav.srcComponent = 255, 190
        self.c.port.sendto(msg.pack(self.c.mav), self.vehicle)

    def pump(self, wall_s: float) -> None:
        end = time.monotonic() + wall_s
        while time.monotonic() < end:
            if self.heartbeat and time.monotonic() >= self._next_hb:
                self.send(M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3))
                self._next_hb = time.monotonic() + 1.0
            self._recv(0.02)

    def _recv(self, timeout_s: float) -> None:
        m = self.c.recv_match(blocking=True, timeout=timeout_s)
        if m is not None and m.get_srcSystem() != 255:
            t = m.get_type()
            if t == "HIL_STATE_QUATERNION":
                if m.time_usec - self._alt_us >= 1_000_000:          # the truth altitude once per vehicle s
                    self._alt_us = m.time_usec
                    self.events.append((time.monotonic(), self.t_boot_s, "alt", round(m.alt / 1000.0, 2)))
                self.truth = m
            elif t == "STATUSTEXT":
                self.events.append((time.monotonic(), self.t_boot_s, "text", m.text))
            elif t == "HEARTBEAT" and m.get_srcComponent() == 1:
                key = (m.custom_mode, m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED, m.system_status)
                if self.last_hb is None or key != self._hb_key:
                    self._hb_key = key
                    self.events.append((time.monotonic(), self.t_boot_s, "hb", key))
                self.last_hb = (time.monotonic(), m)
            elif t == "COMMAND_ACK":
                self.ack = m
            elif t == "ATTITUDE":
                self.t_boot_s = m.time_boot_ms / 1000.0

    def wait(self, cond, sim_s: float) -> bool:
        """Pump until ``cond()`` or ``sim_s`` of vehicle time (ATTITUDE time_boot_ms) have passed (wall cap 180 s)."""
        t0, end = self.t_boot_s, time.monotonic() + 180.0
        while not cond():
            if self.t_boot_s - t0 > sim_s or time.monotonic() > end:
                return False
            self.pump(0.05)
        return True

    def command(self, cmd: int, *p, wall_timeout=3.0):
        self.ack = None
        p = list(p) + [0.0] * (7 - len(p))
        self.send(M.MAVLink_command_long_message(1 + INSTANCE[0], 1, cmd, 0, *p))
        end = time.monotonic() + wall_timeout
        while time.monotonic() < end and (self.ack is None or self.ack.command != cmd):
            self.pump(0.05)
        return self.ack.result if self.ack is not None and self.ack.command == cmd else None


INSTANCE = [0]


def _dist_m(lat1, lon1, lat2, lon2):
    dn = (lat2 - lat1) * 111_320.0
    de = (lon2 - lon1) * 111_320.0 * math.cos(math.radians(lat1))
    return math.hypot(dn, de)


def test_link_loss_return_rearm_and_reboot(tmp_path):
    n = free_instance("E2E_FAILSAFE_INSTANCE", 96, 100)
    INSTANCE[0] = n
    api, gport = free_port(), free_port()
    gcs = Gcs(gport, 18570 + n)
    try:
        with running_sitl(n, SPEED, api, gport, log_path=tmp_path / "sitl.log", quiet=False):
            try:
                _fly(gcs, api, n)
            except BaseException:
                _print_record(gcs, tmp_path / "sitl.log")
                raise
    finally:
        gcs.c.close()


def _print_record(gcs: Gcs, log_path) -> None:
    """On a failure: the ground station's record (wall s, vehicle s, what) and the vehicle's log (stdout)."""
    gcs.pump(1.0)
    t0 = gcs.events[0][0] if gcs.events else 0.0
    print("ground station record (wall s, vehicle s, kind, value; hb = custom_mode, armed, system_status):")
    rec = [(round(w - t0, 2), round(tb, 1), k, v) for w, tb, k, v in gcs.events]
    print(rec if len(rec) <= 120 else rec[:60] + ["..."] + rec[-60:])
    print("vehicle log:\n" + "\n".join(log_path.read_text(errors="replace").splitlines()[:60]))


def _fly(gcs: Gcs, api: int, n: int) -> None:
    """Take off with MAVSDK, lose every link, return, re-arm, reboot: the flight of the test above."""
    end = time.monotonic() + 30.0
    while gcs.last_hb is None and time.monotonic() < end:
        gcs.pump(0.2)
    assert gcs.last_hb is not None, "no heartbeat on the GCS link"
    assert gcs.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, 115, 100_000) == M.MAV_RESULT_ACCEPTED
    # The ground station stays on the air while MAVSDK flies (heartbeat at 1 Hz, receiving): until "every ground
    # station goes silent" below, two GCS heartbeat sources keep the data link, as QGC + MAVSDK would.  (With
    # MAVSDK's 1 Hz heartbeat alone, one heartbeat 0.2 s late on a loaded machine is a real loss at --speed 5:
    # COM_DL_LOSS_T 5 s of vehicle time is 1 s of wall time, and the wall-time floor is 1.2 s.)
    stop = threading.Event()
    beating = threading.Thread(target=lambda: [gcs.pump(0.05) for _ in iter(stop.is_set, True)], daemon=True)
    beating.start()
    try:
        home_lat, home_lon, home_alt = asyncio.run(_mavsdk_takeoff(api))
    finally:
        stop.set()
        beating.join()
    gcs.pump(0.5)
    assert gcs.truth is not None and _dist_m(home_lat, home_lon, gcs.truth.lat / 1e7, gcs.truth.lon / 1e7) > 15
    # When every ground station goes silent (MAVSDK closed, the GCS stops its heartbeat)
    gcs.heartbeat = False
    # Then RTL within COM_DL_LOSS_T (5 s) + COM_FAIL_ACT_T (1 s) + slack
    assert gcs.wait(lambda: gcs.last_hb[1].custom_mode == RTL_MODE, 12.0)
    assert gcs.wait(lambda: not gcs.last_hb[1].base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED, 90.0)
    gcs.pump(0.5)
    tr = gcs.truth
    assert _dist_m(home_lat, home_lon, tr.lat / 1e7, tr.lon / 1e7) < 1.5 and abs(tr.alt / 1000.0 - home_alt) < 0.5
    # When the GCS heartbeat resumes, Then arming is accepted within 1 s of vehicle time
    gcs.heartbeat = True
    t0, t_ok = gcs.t_boot_s, None
    for _ in range(40):
        if gcs.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1, wall_timeout=1.0) == M.MAV_RESULT_ACCEPTED:
            t_ok = gcs.t_boot_s - t0
            break
        gcs.pump(0.05)
    assert t_ok is not None and t_ok <= 1.0 + 0.2, t_ok
    assert gcs.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 0) == M.MAV_RESULT_ACCEPTED
    # When rebooted over MAVLink, Then it answers, heartbeats continue and NAV_DLL_ACT is still 2
    gcs.pump(0.5)
    assert gcs.command(M.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, 1) == M.MAV_RESULT_ACCEPTED
    t_cmd = time.monotonic()
    gcs.pump(2.0)
    assert gcs.last_hb and gcs.last_hb[0] > t_cmd
    gcs.send(M.MAVLink_param_request_read_message(1 + n, 1, b"NAV_DLL_ACT", -1))
    got = None
    end = time.monotonic() + 3.0
    while got is None and time.monotonic() < end:
        m = gcs.c.recv_match(type="PARAM_VALUE", blocking=True, timeout=0.1)
        if m is not None and m.param_id == "NAV_DLL_ACT":
            got = m
    assert got is not None and got.param_type == M.MAV_PARAM_TYPE_INT32
    assert struct.unpack("<i", struct.pack("<f", got.param_value))[0] == 2     # PX4 bytewise INT32
