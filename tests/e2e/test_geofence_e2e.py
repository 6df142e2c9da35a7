"""End to end: geofences uploaded by an unmodified MAVSDK 4.x ``geofence`` plugin and by a QGC-like pymavlink
ground station, enforced by ``python -m sitl``; judged on ground truth (HIL_STATE_QUATERNION on the GCS link).

* MAVSDK (API link): a polygon inclusion square and an exclusion circle upload and download with the
  ``geofence`` plugin, a polygon with a radius-0 placeholder circle with ``mission_raw`` (the plugin refuses
  radius 0 before sending); arming inside an exclusion area is denied;
  a goto straight through the exclusion circle ends in HOLD (GF_ACTION 2) or RTL (GF_ACTION 3) with the
  vehicle never deeper than 2 m inside the circle.
* pymavlink (GCS link, QGroundControl's way): AUTOPILOT_VERSION advertises MISSION_FENCE and MISSION_RALLY;
  a fence uploads with the MAVLink mission protocol (MISSION_TYPE_FENCE) and downloads intact; arming inside
  its exclusion circle gets COMMAND_ACK DENIED with the reason in STATUSTEXT.

Instances: E2E_GF_INSTANCE or the first free one of 105..109, run as ``--instance 5..9 --bind 127.0.1.1`` (the
CLI caps --instance at 100; a loopback address of their own keeps the ports apart); speed E2E_SPEED (default 5).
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
from mavsdk.asyncio.plugins.action import ActionAsync, ActionError
from mavsdk.asyncio.plugins.geofence import Circle, FenceType, GeofenceAsync, GeofenceData, Point, Polygon
from mavsdk.asyncio.plugins.mission_raw import MissionItem as RawItem
from mavsdk.asyncio.plugins.mission_raw import MissionRawAsync
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as M

from autopilot.frames import lla_to_ned, ned_to_lla
from gcs_scripts import common as gc

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
SPEED = float(os.environ.get("E2E_SPEED", "5"))
pytestmark = pytest.mark.e2e
CIRCLE_N_M, CIRCLE_R_M = 35.0, 8.0          # exclusion circle: centre north of home, radius

gc.quiet_mavsdk_log()


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


BIND = "127.0.1.1"       # a loopback address of its own: instances 105..109 are 5..9 here (--instance caps at 100)


def _instance() -> int:
    if os.environ.get("E2E_GF_INSTANCE"):
        return int(os.environ["E2E_GF_INSTANCE"]) % 100
    for k in range(5, 10):
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            try:
                s.bind((BIND, 14580 + k))
                s2 = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                s2.bind((BIND, 18570 + k))
                s2.close()
                return k
            except OSError:
                continue
    pytest.skip("no free instance in 105..109")


class Sitl:
    """``python -m sitl`` on loopback ports chosen here; ``api``/``gcs`` are the ports it sends to."""

    def __init__(self, log_path, *params: str):
        self.api, self.gcs = _free_port(), _free_port()
        cmd = [sys.executable, "-m", "sitl", "--speed", f"{SPEED:g}", "--quiet", "--no-zenoh",
               "--instance", str(_instance()), "--bind", BIND, "--api-target", f"127.0.0.1:{self.api}",
               "--gcs-target", f"127.0.0.1:{self.gcs}"]
        for p in params:
            cmd += ["--param", p]
        self.log = open(log_path, "wb")
        self.proc = subprocess.Popen(cmd, cwd=ROOT, stdin=subprocess.DEVNULL, stdout=self.log,
                                     stderr=subprocess.STDOUT, start_new_session=True)

    def stop(self) -> None:
        self.proc.terminate()
        try:
            self.proc.wait(10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
        self.log.close()


def _assemble(chunks: dict, msg) -> str | None:
    """A whole STATUSTEXT from its 50-character chunks (MAVLink 2 ``id``/``chunk_seq``), None while incomplete."""
    if not msg.id:
        return msg.text
    chunks[msg.id] = chunks.get(msg.id, "") + msg.text
    return chunks.pop(msg.id) if len(msg.text) < 50 else None


class GcsLink:
    """A QGC-like pymavlink link on the GCS port: ground truth at 20 Hz and every STATUSTEXT, read in a thread."""

    def __init__(self, port: int):
        self.m = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255, source_component=190)
        hb = self.m.wait_heartbeat(timeout=30)
        assert hb is not None, "no heartbeat on the GCS link"
        self.sysid = self.m.target_system
        self.truth = None                      # (lat deg, lon deg) of the last HIL_STATE_QUATERNION
        self.texts: list[str] = []
        self._chunks: dict = {}
        self._stop = False
        self.m.mav.command_long_send(self.sysid, 1, M.MAV_CMD_SET_MESSAGE_INTERVAL, 0, 115, 50_000, 0, 0, 0, 0, 0)
        self._t = threading.Thread(target=self._run, daemon=True)
        self._t.start()

    def _run(self):
        next_hb = 0.0
        while not self._stop:
            if time.monotonic() > next_hb:
                self.m.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
                next_hb = time.monotonic() + 1.0
            msg = self.m.recv_match(type=["HIL_STATE_QUATERNION", "STATUSTEXT"], blocking=True, timeout=0.2)
            if msg is None:
                continue
            if msg.get_type() == "STATUSTEXT":
                text = _assemble(self._chunks, msg)
                if text is not None:
                    self.texts.append(text)
            else:
                self.truth = (msg.lat * 1e-7, msg.lon * 1e-7)

    def close(self):
        self._stop = True
        self._t.join(2)
        self.m.close()


def _near(lat, lon, dn, de):
    la, lo, _ = ned_to_lla(dn, de, 0.0, lat, lon, 0.0)
    return la, lo


async def _connect(api_port):
    m = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    await m.add_any_connection(f"udpin://127.0.0.1:{api_port}")
    system = await m.first_autopilot(timeout_s=30.0)
    assert system is not None
    tel = TelemetryAsync(system)
    end = time.monotonic() + 60
    while time.monotonic() < end:
        h = await tel.health()
        if h.is_global_position_ok and h.is_home_position_ok:
            break
        await asyncio.sleep(0.2)
    return m, system, tel


async def _fly_into_exclusion(sitl: Sitl, link: GcsLink, expect_mode: str):
    m, system, tel = await _connect(sitl.api)
    fence, act = GeofenceAsync(system), ActionAsync(system)
    home = await tel.home()
    lat0, lon0 = home.latitude_deg, home.longitude_deg
    # arming inside an exclusion area is denied
    await fence.upload_geofence(GeofenceData(polygons=[], circles=[Circle(Point(lat0, lon0), 15.0,
                                                                          FenceType.EXCLUSION)]))
    await asyncio.sleep(0.5)
    with pytest.raises(ActionError):
        await act.arm()
    # a polygon plus a radius-0 placeholder circle is stored (PX4 stores it); MAVSDK 4.1's geofence plugin refuses
    # radius 0 itself (INVALID_ARGUMENT, never sent), so it goes through mission_raw as MISSION_ITEM_INTs
    corners = [_near(lat0, lon0, dn, de) for dn, de in ((-80, -80), (80, -80), (80, 80), (-80, 80))]
    raw = MissionRawAsync(system)
    items = [RawItem(i, 0, 5001, 0, 1, 4.0, 0, 0, 0, int(round(la * 1e7)), int(round(lo * 1e7)), 0.0, 1)
             for i, (la, lo) in enumerate(corners)]
    items.append(RawItem(4, 0, 5003, 0, 1, 0.0, 0, 0, 0, int(round(lat0 * 1e7)), int(round(lon0 * 1e7)), 0.0, 1))
    await raw.upload_geofence(items)
    assert [(it.command, it.param1) for it in await raw.download_geofence()] == [(5001, 4.0)] * 4 + [(5003, 0.0)]
    # the flight's fence, with the geofence plugin: the inclusion square, an exclusion circle on the way north
    cn = _near(lat0, lon0, CIRCLE_N_M, 0.0)
    data = GeofenceData(polygons=[Polygon([Point(*c) for c in corners], FenceType.INCLUSION)],
                        circles=[Circle(Point(*cn), CIRCLE_R_M, FenceType.EXCLUSION)])
    await fence.upload_geofence(data)
    back = await fence.download_geofence()
    assert len(back.polygons) == 1 and len(back.polygons[0].points) == 4 and len(back.circles) == 1
    assert back.circles[0].radius == CIRCLE_R_M
    await act.set_takeoff_altitude(10.0)
    try:
        await act.arm()
    except ActionError as e:
        raise AssertionError(f"{e}: {link.texts}") from None
    await act.takeoff()
    end = time.monotonic() + 30.0 / SPEED + 20
    while (await tel.position()).relative_altitude_m < 9.0 and time.monotonic() < end:
        await asyncio.sleep(0.1)
    tgt = _near(lat0, lon0, 2 * CIRCLE_N_M, 0.0)
    await act.goto_location(tgt[0], tgt[1], home.absolute_altitude_m + 10.0, float("nan"))
    deepest, modes = -math.inf, set()
    end = time.monotonic() + 30.0 / SPEED + 10
    while time.monotonic() < end:
        if link.truth is not None:
            n, e, _ = lla_to_ned(link.truth[0], link.truth[1], 0.0, cn[0], cn[1], 0.0)
            deepest = max(deepest, CIRCLE_R_M - math.hypot(n, e))
        modes.add((await tel.flight_mode()).name)
        await asyncio.sleep(0.05)
    m.destroy()
    return deepest, modes


@pytest.mark.parametrize("gf_action, mode", [pytest.param(2, "HOLD", marks=pytest.mark.slow), (3, "RETURN_TO_LAUNCH")])
def test_mavsdk_geofence_goto_through_an_exclusion_circle(tmp_path, gf_action, mode):
    sitl = Sitl(tmp_path / "sitl.log", f"GF_ACTION={gf_action}")
    link = None
    try:
        link = GcsLink(sitl.gcs)
        deepest, modes = asyncio.run(asyncio.wait_for(_fly_into_exclusion(sitl, link, mode), 150))
    finally:
        if link is not None:
            link.close()
        sitl.stop()
    texts = link.texts
    assert any(t == "Arming denied: inside a geofence exclusion area" for t in texts), texts
    assert "Geofence violation: approaching or outside geofence" in texts, texts
    assert deepest <= 2.0, deepest                 # never deeper than 2 m inside the exclusion circle
    assert deepest > -6.0, deepest                 # and it did fly up to it
    assert mode in modes, modes


def _upload_fence(m, sysid, items, mission_type=M.MAV_MISSION_TYPE_FENCE):
    m.mav.mission_count_send(sysid, 1, len(items), mission_type)
    end = time.monotonic() + 10
    while time.monotonic() < end:
        msg = m.recv_match(type=["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"], blocking=True, timeout=1)
        if msg is None:
            continue
        if msg.get_type() == "MISSION_ACK":
            return msg.type
        it = items[msg.seq]
        m.mav.mission_item_int_send(sysid, 1, msg.seq, M.MAV_FRAME_GLOBAL, it[0], 0, 1, it[1], 0, 0, 0,
                                    int(round(it[2] * 1e7)), int(round(it[3] * 1e7)), 0.0, mission_type)
    raise AssertionError("no MISSION_ACK")


def _download_fence(m, sysid):
    m.mav.mission_request_list_send(sysid, 1, M.MAV_MISSION_TYPE_FENCE)
    cnt = m.recv_match(type="MISSION_COUNT", blocking=True, timeout=5)
    out = []
    for seq in range(cnt.count):
        m.mav.mission_request_int_send(sysid, 1, seq, M.MAV_MISSION_TYPE_FENCE)
        it = m.recv_match(type="MISSION_ITEM_INT", blocking=True, timeout=5)
        out.append((it.command, it.param1, it.x, it.y))
    m.mav.mission_ack_send(sysid, 1, M.MAV_MISSION_ACCEPTED, M.MAV_MISSION_TYPE_FENCE)
    return out


def test_qgc_like_fence_upload_and_prearm(tmp_path):
    sitl = Sitl(tmp_path / "sitl.log")
    try:
        m = mavutil.mavlink_connection(f"udpin:127.0.0.1:{sitl.gcs}", source_system=255, source_component=190)
        assert m.wait_heartbeat(timeout=30) is not None
        sysid = m.target_system
        m.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        # QGC reads the capabilities before it offers the fence and rally editors
        m.mav.command_long_send(sysid, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, 148, 0, 0, 0, 0, 0, 0)
        av = m.recv_match(type="AUTOPILOT_VERSION", blocking=True, timeout=10)
        need = M.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE | M.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY
        assert av is not None and av.capabilities & need == need, av
        gpo = m.recv_match(type="GLOBAL_POSITION_INT", blocking=True, timeout=20,
                           condition="GLOBAL_POSITION_INT.lat != 0")
        lat0, lon0 = gpo.lat * 1e-7, gpo.lon * 1e-7
        # a polygon inclusion (4 vertices, vertex count in param1) and an exclusion circle around the vehicle
        poly = [(5001, 4.0, *_near(lat0, lon0, dn, de)) for dn, de in ((-50, -50), (50, -50), (50, 50), (-50, 50))]
        items = poly + [(5004, 12.0, lat0, lon0), (5003, 0.0, lat0, lon0)]     # + a radius-0 placeholder
        assert _upload_fence(m, sysid, items) == M.MAV_MISSION_ACCEPTED
        got = _download_fence(m, sysid)
        assert [(c, p) for c, p, _, _ in got] == [(c, p) for c, p, _, _ in items]
        assert [(x, y) for _, _, x, y in got] == [(int(round(a * 1e7)), int(round(b * 1e7))) for _, _, a, b in items]
        # arming inside the exclusion circle: DENIED, and the reason in STATUSTEXT (asked again each second until
        # the vehicle has settled: before that it answers TEMPORARILY_REJECTED / "not ready")
        ack, texts, chunks, next_try = None, [], {}, 0.0
        end = time.monotonic() + 20.0 / SPEED + 15
        while time.monotonic() < end and not (ack == M.MAV_RESULT_DENIED and texts):
            if time.monotonic() > next_try:
                m.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
                m.mav.command_long_send(sysid, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
                next_try = time.monotonic() + 1.0
            msg = m.recv_match(type=["COMMAND_ACK", "STATUSTEXT"], blocking=True, timeout=0.2)
            if msg is None:
                continue
            if msg.get_type() == "STATUSTEXT":
                text = _assemble(chunks, msg)
                if text is not None and text.startswith("Arming denied") and "not ready" not in text:
                    texts.append(text)
            elif msg.command == M.MAV_CMD_COMPONENT_ARM_DISARM:
                ack = msg.result
        assert ack == M.MAV_RESULT_DENIED, (ack, texts)
        assert texts and texts[0] == "Arming denied: inside a geofence exclusion area", texts
        m.close()
    finally:
        sitl.stop()
