"""End to end: auto-mode trajectories through unmodified MAVSDK 4.1, judged on ground truth.

* ``mission``: five collinear fly-through waypoints 20 m apart; the horizontal speed through the three middle
  waypoints holds >= 0.9 x MPC_XY_CRUISE (PX4 position smoothing; it dipped to 3.1 m/s before).
* ``action``: goto_location 100 m north, hold() 3 s later: the vehicle stops within PX4's braking distance
  ``v (v / 2 MPC_ACC_HOR + 0.6)`` (+1 m: it brakes on its estimate) of where HOLD was commanded and stays
  within 1 m for 10 s; a new goto_location from HOLD reaches its target within 1 m.

Ground truth is HIL_STATE_QUATERNION, asked for with SET_MESSAGE_INTERVAL by a pymavlink listener on the GCS
link.  Instance E2E_TRAJ_INSTANCE (default: one of 100..109, reserved) for both, one after the other; speed
E2E_SPEED (default 10).
"""
from __future__ import annotations

import asyncio
import math
import os
import socket
import subprocess
import sys
import threading
import time

import pytest
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.mission import MissionAsync, MissionItem, MissionPlan
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as M

from gcs_scripts import common as gc
from tests.e2e.vehicle_procs import reserve_instance

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
SPEED = float(os.environ.get("E2E_SPEED", "10"))
CRUISE = 5.0                    # MPC_XY_CRUISE default
ACC_HOR, JERK = 3.0, 4.0        # MPC_ACC_HOR, MPC_JERK_AUTO defaults
R_EARTH = 6371000.0
NAN = float("nan")
pytestmark = pytest.mark.e2e

gc.quiet_mavsdk_log()


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Truth(threading.Thread):
    """GCS-link listener: heartbeats, asks for HIL_STATE_QUATERNION at 25 Hz, keeps every sample."""

    def __init__(self, port: int):
        super().__init__(daemon=True)
        self.conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255, source_component=190)
        self.samples: list = []       # (t_s, lat_deg, lon_deg, alt_m, vn_m_s, ve_m_s)
        self.stop = False

    def run(self):
        last_hb = last_ask = 0.0
        while not self.stop:
            now = time.monotonic()
            m = self.conn.recv_match(blocking=True, timeout=0.05)
            if m is not None and m.get_type() == "HIL_STATE_QUATERNION" and m.get_srcSystem() == self.conn.target_system:
                self.samples.append((m.time_usec * 1e-6, m.lat * 1e-7, m.lon * 1e-7, m.alt * 1e-3,
                                     m.vx * 1e-2, m.vy * 1e-2))
            if self.conn.target_system and now - last_hb > 1.0:
                last_hb = now
                self.conn.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            if self.conn.target_system and now - last_ask > 1.0 and (not self.samples or now - last_ask > 5.0):
                last_ask = now
                self.conn.mav.command_long_send(self.conn.target_system, 1, M.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                                                M.MAVLINK_MSG_ID_HIL_STATE_QUATERNION, 40000, 0, 0, 0, 0, 0)

    def t(self) -> float:
        return self.samples[-1][0] if self.samples else math.nan

    def ned(self, s, ref):
        """Sample -> (north m, east m) from the reference (lat, lon)."""
        return (math.radians(s[1] - ref[0]) * R_EARTH,
                math.radians(s[2] - ref[1]) * R_EARTH * math.cos(math.radians(ref[0])))


def offset(lat, lon, n, e):
    return (lat + math.degrees(n / R_EARTH), lon + math.degrees(e / (R_EARTH * math.cos(math.radians(lat)))))


async def wait_sim(truth: Truth, cond, sim_s: float) -> bool:
    t_end = time.monotonic() + sim_s / SPEED + 10.0
    while time.monotonic() < t_end:
        if truth.samples and cond():
            return True
        await asyncio.sleep(0.01)
    return False


async def sleep_sim(truth: Truth, sim_s: float) -> None:
    t0 = truth.t()
    await wait_sim(truth, lambda: truth.t() - t0 >= sim_s, sim_s)


def _run(instance: int, tmp_path, body):
    api, gcs = _free_port(), _free_port()
    truth = Truth(gcs)
    truth.start()
    cmd = [sys.executable, "-m", "sitl", "--speed", f"{SPEED:g}", "--quiet", "--no-zenoh", "--instance",
           str(instance), "--api-target", f"127.0.0.1:{api}", "--gcs-target", f"127.0.0.1:{gcs}"]
    with open(tmp_path / "sitl.log", "wb") as log:
        proc = subprocess.Popen(cmd, cwd=ROOT, stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT,
                                start_new_session=True)
    try:
        async def session():
            return await _with_vehicle(api, truth, lambda system, tel, home: body(system, tel, home, truth))
        return asyncio.run(asyncio.wait_for(session(), 90.0))
    finally:
        truth.stop = True
        proc.terminate()
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()


async def _with_vehicle(api: int, truth: Truth, body):
    """Connect MAVSDK (kept alive around ``body(system, tel, home)``), wait for health and ground truth."""
    async with Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION)) as m:
        await m.add_any_connection(f"udpin://127.0.0.1:{api}")
        system = await m.first_autopilot(timeout_s=30.0)
        assert system is not None, "no autopilot"
        tel = TelemetryAsync(system)
        await gc.wait_healthy(tel, 30.0)
        assert await wait_sim(truth, lambda: True, 5.0), "no ground truth (HIL_STATE_QUATERNION)"
        home = await tel.home()
        result = await body(system, tel, home)
        del system, tel
        return result


_HELD: list[int] = []


def _instance() -> int:
    """E2E_TRAJ_INSTANCE, else one of 100..109 reserved for this process (the two flights run one after the other
    on it; the motor-failure tests reserve from the same range)."""
    if os.environ.get("E2E_TRAJ_INSTANCE"):
        return int(os.environ["E2E_TRAJ_INSTANCE"])
    if not _HELD:
        k = reserve_instance(100, 109)
        if k is None:
            pytest.skip("no free instance in 100..109")
        _HELD.append(k)
    return _HELD[0]


def test_mavsdk_mission_collinear_waypoints_hold_cruise(tmp_path):
    async def body(system, tel, home, truth):
        mis, act = MissionAsync(system), ActionAsync(system)
        ref = (home.latitude_deg, home.longitude_deg)
        wps = [(20.0 * (i + 1), 0.0) for i in range(5)]
        items = [MissionItem(latitude_deg=offset(*ref, n, e)[0], longitude_deg=offset(*ref, n, e)[1],
                             relative_altitude_m=10.0, is_fly_through=True) for n, e in wps]
        await mis.set_return_to_launch_after_mission(False)
        await mis.upload_mission(MissionPlan(items))
        await act.arm()
        i0 = len(truth.samples)
        await mis.start_mission()
        done = False
        t_end = time.monotonic() + 80.0 / SPEED + 20.0
        while time.monotonic() < t_end and not done:
            done = await mis.is_mission_finished()
            await asyncio.sleep(0.1)
        track = [(*truth.ned(s, ref), math.hypot(s[4], s[5])) for s in truth.samples[i0:]]
        return done, wps, track

    done, wps, track = _run(_instance(), tmp_path, body)
    assert done, "mission did not finish"
    mins = [min(v for n, e, v in track if math.hypot(n - w[0], e - w[1]) < 3.0) for w in wps[1:4]]
    print(f"\n[e2e mission] ground-truth min speed within 3 m of the middle waypoints "
          f"{[round(v, 2) for v in mins]} m/s (cruise {CRUISE})")
    assert min(mins) >= 0.9 * CRUISE


def test_mavsdk_goto_hold_brakes_and_a_new_goto_flies(tmp_path):
    async def body(system, tel, home, truth):
        act = ActionAsync(system)
        ref = (home.latitude_deg, home.longitude_deg)
        await act.set_takeoff_altitude(10.0)
        await act.arm()
        await act.takeoff()
        assert await wait_sim(truth, lambda: truth.samples[-1][3] - home.absolute_altitude_m > 9.5, 40.0)
        await sleep_sim(truth, 2.0)
        lat, lon = offset(*ref, 100.0, 0.0)
        await act.goto_location(lat, lon, home.absolute_altitude_m + 10.0, NAN)
        await sleep_sim(truth, 3.0)
        await act.hold()
        i_hold = len(truth.samples) - 1
        await sleep_sim(truth, 15.0)
        hold_track = [(*truth.ned(s, ref), math.hypot(s[4], s[5])) for s in truth.samples[i_hold:]]
        hold_t = [s[0] for s in truth.samples[i_hold:]]
        n, e = truth.ned(truth.samples[-1], ref)
        lat2, lon2 = offset(*ref, n, e + 30.0)
        await act.goto_location(lat2, lon2, home.absolute_altitude_m + 10.0, NAN)
        miss = lambda: math.hypot(*(a - b for a, b in zip(truth.ned(truth.samples[-1], ref), (n, e + 30.0))))
        reached = await wait_sim(truth, lambda: miss() < 1.0, 30.0)
        return hold_track, hold_t, reached, miss()

    hold_track, hold_t, reached, miss = _run(_instance(), tmp_path, body)
    n0, e0, v0 = hold_track[0]
    allowed = v0 * (v0 / (2 * ACC_HOR) + 0.6 * JERK / JERK)
    furthest = max(math.hypot(n - n0, e - e0) for n, e, _ in hold_track)
    t_last = hold_t[-1]
    last10 = [p for p, t in zip(hold_track, hold_t) if t >= t_last - 10.0]
    drift = max(math.hypot(n - last10[0][0], e - last10[0][1]) for n, e, _ in last10)
    print(f"\n[e2e goto+hold] {v0:.2f} m/s at hold(): went on {furthest:.2f} m (allowed {allowed:.2f} + 1 m), "
          f"held within {drift:.2f} m for 10 s; new goto {'reached' if reached else 'missed'} ({miss:.2f} m)")
    assert v0 > 4.0
    assert furthest <= allowed + 1.0
    assert drift <= 1.0
    assert reached and miss < 1.0
