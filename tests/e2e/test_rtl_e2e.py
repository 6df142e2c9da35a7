"""End to end: rally points and RTL through unmodified MAVSDK 4.x plus a QGC-like pymavlink ground station,
judged on ground truth (HIL_STATE_QUATERNION, asked for with SET_MESSAGE_INTERVAL).

MAVSDK has no rally plugin, so the ground station uploads the rally point as QGroundControl does
(MISSION_COUNT with mission_type 2 = RALLY, MISSION_REQUEST_INT / MISSION_ITEM_INT, MISSION_ACK) on the
GCS link.  MAVSDK (API link) takes off to 10 m, flies 35 m north and commands RTL: with RTL_TYPE 0 the
vehicle goes to the rally point (11 m away, home 35 m), climbs to RTL_RETURN_ALT (15 m; the point is
beyond RTL_MIN_DIST, so no cone) and lands on it.  Instance: E2E_RTL_INSTANCE or the first free one of
110..114; speed E2E_SPEED (default 10).
"""
from __future__ import annotations

import asyncio
import math
import os
import threading
import time

import pytest
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as M

from autopilot.frames import lla_to_ned, ned_to_lla
from gcs_scripts import common as gc
from tests.e2e.mavsdk_flight import free_instance, free_port, mavsdk_system, running_sitl

SPEED = float(os.environ.get("E2E_SPEED", "10"))
HOME = (47.397742, 8.545594, 488.0)
RALLY_NE = (30.0, 10.0)
GOTO_NE = (35.0, 0.0)
pytestmark = pytest.mark.e2e

gc.quiet_mavsdk_log()


class Gcs:
    """A QGC-like ground station on the GCS link: heartbeats, the rally upload, the truth it asked for."""

    def __init__(self, port: int):
        self.conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255, source_component=190,
                                               dialect="common")
        self.truth: list = []           # (time_usec, north m, east m, altitude above home m)
        self.texts: list = []
        self._stop = False
        self._lock = threading.Lock()

    def upload_rally(self, lat_deg: float, lon_deg: float, timeout_s: float = 10.0) -> int:
        c = self.conn
        c.mav.mission_count_send(c.target_system, c.target_component, 1, M.MAV_MISSION_TYPE_RALLY)
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            m = c.recv_match(type=["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"], blocking=True, timeout=0.5)
            if m is None or getattr(m, "mission_type", 0) != M.MAV_MISSION_TYPE_RALLY:
                continue
            if m.get_type() == "MISSION_ACK":
                return m.type
            c.mav.mission_item_int_send(c.target_system, c.target_component, m.seq,
                                        M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, M.MAV_CMD_NAV_RALLY_POINT, 0, 1,
                                        0, 0, 0, 0, round(lat_deg * 1e7), round(lon_deg * 1e7), 0.0,
                                        M.MAV_MISSION_TYPE_RALLY)
        return -1

    def ask_truth(self) -> None:
        c = self.conn
        c.mav.command_long_send(c.target_system, c.target_component, M.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                                M.MAVLINK_MSG_ID_HIL_STATE_QUATERNION, 50_000, 0, 0, 0, 0, 0)

    def pump(self) -> None:
        """Background: 1 Hz heartbeat, record truth and status texts."""
        c, next_hb = self.conn, 0.0
        while not self._stop:
            if time.monotonic() >= next_hb:
                c.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
                next_hb = time.monotonic() + 1.0
            m = c.recv_match(type=["HIL_STATE_QUATERNION", "STATUSTEXT"], blocking=True, timeout=0.1)
            if m is None:
                continue
            with self._lock:
                if m.get_type() == "STATUSTEXT":
                    self.texts.append(m.text)
                else:
                    n, e, d = lla_to_ned(m.lat * 1e-7, m.lon * 1e-7, m.alt * 1e-3, *HOME)
                    self.truth.append((m.time_usec, n, e, -d))

    def stop(self) -> None:
        self._stop = True


async def _fly(api_port: int, gcs: Gcs):
    async with mavsdk_system(api_port) as system:
        return await _goto_and_return(system, gcs)


async def _goto_and_return(system, gcs: Gcs):
    tel, act = TelemetryAsync(system), ActionAsync(system)
    await gc.wait_healthy(tel, 60.0)
    await act.set_takeoff_altitude(10.0)
    await act.set_return_to_launch_altitude(15.0)
    await act.arm()
    await act.takeoff()
    await gc.wait_altitude(tel, 10.0, tol=0.5, timeout=40.0 / SPEED + 20.0)
    lat, lon, _ = ned_to_lla(GOTO_NE[0], GOTO_NE[1], 0.0, *HOME)
    await act.goto_location(lat, lon, HOME[2] + 10.0, 0.0)

    def here():
        with gcs._lock:
            return gcs.truth[-1] if gcs.truth else None

    async def near_goto():
        while True:
            s = here()
            if s is not None and math.hypot(s[1] - GOTO_NE[0], s[2] - GOTO_NE[1]) < 1.0:
                return
            await asyncio.sleep(0.05)
    await asyncio.wait_for(near_goto(), 40.0 / SPEED + 20.0)
    await asyncio.sleep(2.0 / SPEED)
    t_rtl = here()[0]
    await act.return_to_launch()
    await gc.wait_disarmed(tel, 90.0 / SPEED + 30.0)
    return t_rtl


def _rally_flight(gcs: Gcs, api: int) -> int:
    """Upload the rally point on the GCS link, ask for truth, fly with MAVSDK; the truth time of the RTL, us."""
    pump = None
    try:
        assert gcs.conn.wait_heartbeat(timeout=30) is not None, "no heartbeat on the GCS link"
        rlat, rlon, _ = ned_to_lla(RALLY_NE[0], RALLY_NE[1], 0.0, *HOME)
        assert gcs.upload_rally(rlat, rlon) == M.MAV_MISSION_ACCEPTED
        gcs.ask_truth()
        pump = threading.Thread(target=gcs.pump, daemon=True)
        pump.start()
        t_rtl = asyncio.run(_fly(api, gcs))
        time.sleep(0.5)
        return t_rtl
    finally:
        gcs.stop()
        if pump is not None:
            pump.join(2.0)


def test_rtl_lands_at_the_rally_point(tmp_path):
    n = free_instance("E2E_RTL_INSTANCE", 110, 114)
    api, gcs_port = free_port(), free_port()
    gcs = Gcs(gcs_port)
    with running_sitl(n, SPEED, api, gcs_port, "--home", ",".join(f"{v}" for v in HOME),
                      log_path=tmp_path / "sitl.log"):
        t_rtl = _rally_flight(gcs, api)
    track = [s for s in gcs.truth if s[0] >= t_rtl]
    assert track, "no ground truth after RTL"
    _, n_end, e_end, alt_end = track[-1]
    miss = math.hypot(n_end - RALLY_NE[0], e_end - RALLY_NE[1])
    top = max(s[3] for s in track)
    print(f"\nlanded {miss:.2f} m from the rally point ({n_end:.2f}, {e_end:.2f}), "
          f"{math.hypot(n_end, e_end):.1f} m from home; highest {top:.2f} m; texts {gcs.texts}")
    assert miss <= 1.0, (n_end, e_end)
    assert abs(alt_end) < 0.5
    assert 14.0 <= top <= 16.5, top
    assert any(t.startswith("RTL: start return at") for t in gcs.texts), gcs.texts
