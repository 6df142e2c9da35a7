"""End to end: unmodified MAVSDK 4.1 ``action.do_orbit`` and ``follow_me`` against ``python -m sitl``, judged on
ground truth.

A QGC-like pymavlink station on the GCS link asks for HIL_STATE_QUATERNION with SET_MESSAGE_INTERVAL (ground
truth is not streamed unasked, as PX4) and records it with ORBIT_EXECUTION_STATUS and SYSTEM_TIME.

* ``do_orbit`` radius 10 m, 3 m/s about a point 15 m north: after the approach the true position stays within
  1 m of the circle; ORBIT_EXECUTION_STATUS reports the radius and centre;
* ``follow_me``: ``set_config`` (8 m behind, 10 m up) and ``set_target_location`` of a target driving east at
  2 m/s: the true horizontal distance stays within 8 +- 2 m;
* SYSTEM_TIME (asked for on the GCS link) carries a 2026 Unix time (the simulated GPS time).

Instance: E2E_ORBIT_INSTANCE or the first free one of 125..129; speed E2E_SPEED (default 5).
"""
from __future__ import annotations

import asyncio
import datetime
import math
import os
import socket
import subprocess
import sys
import threading
import time

import pytest
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.action import ActionAsync, OrbitYawBehavior
from mavsdk.asyncio.plugins.follow_me import Config, FollowMeAsync, TargetLocation
from mavsdk.plugins.follow_me.follow_me import FollowMeError, FollowMeResult
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync
from pymavlink.dialects.v20 import common as M

from autopilot.frames import lla_to_ned, ned_to_lla
from gcs_scripts import common as gc
from tests.e2e.mavsdk_flight import free_instance

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
SPEED = float(os.environ.get("E2E_SPEED", "5"))
pytestmark = pytest.mark.e2e
gc.quiet_mavsdk_log()


def _instance() -> int:
    return free_instance("E2E_ORBIT_INSTANCE", 125, 129)


class Station:
    """A pymavlink ground station on its own UDP port: 1 Hz heartbeat, asks for ground truth, keeps what arrives."""

    def __init__(self, vehicle_port: int):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.1)
        self.port = self.sock.getsockname()[1]
        self.dest = ("127.0.0.1", vehicle_port)
        self.mav = M.MAVLink(None, srcSystem=255, srcComponent=190)
        self.truth = []            # (time_usec, lat, lon, alt m)
        self.orbit = []
        self.system_time = []
        self._stop = False
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def send(self, msg) -> None:
        self.sock.sendto(msg.pack(self.mav), self.dest)

    def _run(self) -> None:
        parser = M.MAVLink(None)
        next_hb = 0.0
        while not self._stop:
            if time.monotonic() >= next_hb:
                next_hb = time.monotonic() + 1.0
                self.send(M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3))
                # ground truth at 25 Hz: PX4 streams it only when asked
                self.send(M.MAVLink_command_long_message(0, 0, M.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                                                         M.MAVLINK_MSG_ID_HIL_STATE_QUATERNION, 40000, 0, 0, 0, 0, 0))
                # SYSTEM_TIME is an onboard-link stream (PX4): ask for it here too
                self.send(M.MAVLink_command_long_message(0, 0, M.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                                                         M.MAVLINK_MSG_ID_SYSTEM_TIME, 1e6, 0, 0, 0, 0, 0))
            try:
                data = self.sock.recv(65535)
            except OSError:
                continue
            for m in parser.parse_buffer(data) or []:
                t = m.get_type()
                if t == "HIL_STATE_QUATERNION":
                    self.truth.append((m.time_usec, m.lat * 1e-7, m.lon * 1e-7, m.alt * 1e-3))
                elif t == "ORBIT_EXECUTION_STATUS":
                    self.orbit.append(m)
                elif t == "SYSTEM_TIME":
                    self.system_time.append(m)

    def sim_us(self) -> int:
        return self.truth[-1][0] if self.truth else 0

    def close(self) -> None:
        self._stop = True
        self._thread.join(2)
        self.sock.close()


async def _wait_sim(gcs: Station, sim_s: float) -> None:
    t0 = gcs.sim_us()
    end = time.monotonic() + sim_s / SPEED * 3 + 10
    while gcs.sim_us() - t0 < sim_s * 1e6 and time.monotonic() < end:
        await asyncio.sleep(0.05)


async def _flight(api_port: int, gcs: Station) -> dict:
    res: dict = {}
    async with Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION)) as m:
        await m.add_any_connection(f"udpin://127.0.0.1:{api_port}")
        system = await m.first_autopilot(timeout_s=30.0)
        assert system is not None
        tel, act, fm = TelemetryAsync(system), ActionAsync(system), FollowMeAsync(system)
        await gc.wait_healthy(tel, 60)
        await act.set_takeoff_altitude(10.0)
        await act.arm()
        await act.takeoff()
        await gc.wait_altitude(tel, 10.0, tol=0.7, timeout=30 / SPEED + 30)
        home = await tel.home()
        h = (home.latitude_deg, home.longitude_deg, home.absolute_altitude_m)
        # --- orbit: radius 10 m, 3 m/s, about a point 15 m north of home, 10 m up
        c_lat, c_lon, _ = ned_to_lla(15.0, 0.0, 0.0, *h)
        await act.do_orbit(10.0, 3.0, OrbitYawBehavior.HOLD_FRONT_TO_CIRCLE_CENTER, c_lat, c_lon, h[2] + 10.0)
        await _wait_sim(gcs, 20.0)                      # approach and spin up
        n0 = len(gcs.truth)
        await _wait_sim(gcs, 25.0)
        res["orbit_truth"] = [lla_to_ned(la, lo, al, c_lat, c_lon, h[2]) for _, la, lo, al in gcs.truth[n0:]]
        res["orbit_status"] = list(gcs.orbit)
        # --- follow me: 8 m behind, 10 m up, target driving east at 2 m/s from 10 m east of home
        await fm.set_config(Config(10.0, 8.0, 0.1, Config.FollowAltitudeMode.CONSTANT, 8.0, 180.0))
        t_start = gcs.sim_us()

        def target_at(t_us):
            east = 10.0 + 2.0 * (t_us - t_start) * 1e-6
            lat, lon, alt = ned_to_lla(0.0, east, 0.0, *h)
            return east, TargetLocation(lat, lon, alt, 0.0, 2.0, 0.0)
        await fm.start()
        dists = []
        end_us = t_start + 60_000_000
        wall_end = time.monotonic() + 60 / SPEED * 3 + 20
        while gcs.sim_us() < end_us and time.monotonic() < wall_end:
            t_us, la, lo, al = gcs.truth[-1]
            east, loc = target_at(t_us)
            try:
                await fm.set_target_location(loc)
            except FollowMeError as e:           # NOT_ACTIVE until MAVSDK has seen FOLLOW_ME in a heartbeat
                if e.result != FollowMeResult.NOT_ACTIVE:
                    raise
            if t_us - t_start > 35_000_000:
                n, e, _ = lla_to_ned(la, lo, al, *h)
                dists.append(math.hypot(n, e - east))
            await asyncio.sleep(0.2 / SPEED)
        res["follow_dists"] = dists
        await fm.stop()
        await act.land()
    return res


def test_mavsdk_orbit_and_follow_me(tmp_path):
    n = _instance()
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        api = s.getsockname()[1]
    gcs = Station(18570 + n)
    cmd = [sys.executable, "-m", "sitl", "--speed", f"{SPEED:g}", "--quiet", "--no-zenoh", "--instance", str(n),
           "--api-target", f"127.0.0.1:{api}", "--gcs-target", f"127.0.0.1:{gcs.port}"]
    with open(tmp_path / "sitl.log", "wb") as log:
        proc = subprocess.Popen(cmd, cwd=ROOT, stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT,
                                start_new_session=True)
    try:
        res = asyncio.run(asyncio.wait_for(_flight(api, gcs), 240))
    finally:
        proc.terminate()
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
        gcs.close()
    radial = [abs(math.hypot(p[0], p[1]) - 10.0) for p in res["orbit_truth"]]
    assert len(radial) > 100 and max(radial) < 1.0, (len(radial), max(radial, default=None))
    st = res["orbit_status"]
    assert st and abs(st[-1].radius - 10.0) < 1e-3 and st[-1].frame == M.MAV_FRAME_GLOBAL
    d = res["follow_dists"]
    assert len(d) > 20 and max(abs(x - 8.0) for x in d) < 2.0, (min(d, default=None), max(d, default=None))
    unix = [m.time_unix_usec for m in gcs.system_time if m.time_unix_usec]
    assert unix and datetime.datetime.fromtimestamp(unix[-1] / 1e6, datetime.timezone.utc).year == 2026
