"""The real MAVSDK 4.1.0 client against MissionServer / ParamServer, over loopback UDP.

A tiny fake vehicle (a thread in this test) plays the rest of the autopilot: HEARTBEAT from 1/1
(type 13, autopilot 12, CUSTOM_MODE_ENABLED) every 0.5 s, COMMAND_ACK + AUTOPILOT_VERSION
(MISSION_INT | MAVLINK2 | COMMAND_INT | PARAM_ENCODE_BYTEWISE) on REQUEST_MESSAGE(148), and routes
mission and parameter messages into the servers under test.  Optionally it drops a fraction of
datagrams each way, as the acceptance suite's lossy relay does.  Loopback and random ports only.
"""
from __future__ import annotations

import asyncio
import math
import os
import random
import select
import socket
import threading
import time

import pytest

mavsdk_asyncio = pytest.importorskip("mavsdk.asyncio")

from mavsdk.asyncio import ComponentType, Configuration, Mavsdk  # noqa: E402
from mavsdk.asyncio.plugins.mission_raw import MissionItem as RawItem  # noqa: E402
from mavsdk.asyncio.plugins.mission_raw import MissionRawAsync  # noqa: E402
from mavsdk.asyncio.plugins.param import ParamAsync  # noqa: E402
from pymavlink.dialects.v20 import common as mavlink  # noqa: E402

from autopilot.mavlink.codec import Codec, Parser, px4_custom_mode  # noqa: E402
from autopilot.mavlink.mission_protocol import MissionServer  # noqa: E402
from autopilot.mavlink.param_protocol import ParamServer  # noqa: E402
from autopilot.params import INT32, ParamDef, ParamStore  # noqa: E402

CAPS = (mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT | mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2
        | mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT | mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE)
MISSION_TYPES = {"MISSION_COUNT", "MISSION_ITEM_INT", "MISSION_ITEM", "MISSION_REQUEST_LIST", "MISSION_REQUEST_INT",
                 "MISSION_REQUEST", "MISSION_ACK", "MISSION_CLEAR_ALL", "MISSION_SET_CURRENT"}
PARAM_TYPES = {"PARAM_REQUEST_LIST", "PARAM_REQUEST_READ", "PARAM_SET", "FILE_TRANSFER_PROTOCOL"}


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def make_params() -> list[ParamDef]:
    defs = [ParamDef("MIS_TAKEOFF_ALT", 2.5, 0.0, 80.0, "m"), ParamDef("SYS_AUTOSTART", 4001, 0, 9999999, type=INT32),
            ParamDef("RTL_RETURN_ALT", 60.0, 0.0, 500.0, "m"), ParamDef("CAL_ACC0_ID", 1310988, -2**31, 2**31 - 1,
                                                                        type=INT32)]
    defs += [ParamDef(f"TST_F{i:02d}", i * 0.5, -100.0, 100.0) for i in range(20)]
    defs += [ParamDef(f"TST_I{i:02d}", -i * 1000, -2**31, 2**31 - 1, type=INT32) for i in range(10)]
    return defs


class FakeVehicle:
    def __init__(self, client_port: int, drop: float = 0.0, seed: int = 1):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.client = ("127.0.0.1", client_port)
        self.codec = Codec(1, 1)
        self.parser = Parser()
        self.missions = MissionServer(1, 1)
        self.store = ParamStore(make_params())
        self.params = ParamServer(self.store, 1, 1)
        self.drop = drop
        self.rng = random.Random(seed)
        self.lock = threading.Lock()
        self.counts = {"in": 0, "out": 0, "dropped": 0}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def __enter__(self):
        self._thread.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self._thread.join(timeout=2)
        self.sock.close()

    def _lost(self) -> bool:
        if self.drop and self.rng.random() < self.drop:
            self.counts["dropped"] += 1
            return True
        return False

    def send(self, msg, addr=None) -> None:
        data = self.codec.encode(msg)
        if self._lost():
            return
        self.counts["out"] += 1
        try:
            self.sock.sendto(data, addr or self.client)
        except OSError:
            pass

    def _run(self) -> None:
        next_hb = 0.0
        while not self._stop.is_set():
            now = time.monotonic()
            now_us = int(now * 1e6)
            if now >= next_hb:
                next_hb = now + 0.5
                self.send(mavlink.MAVLink_heartbeat_message(13, 12, 1, px4_custom_mode(4, 3), 3, 3))
            with self.lock:
                outs = self.missions.poll(now_us) + self.params.poll(now_us)
            for o in outs:
                self.send(o.msg, o.peer)
            ready, _, _ = select.select([self.sock], [], [], 0.01)
            if not ready:
                continue
            try:
                data, addr = self.sock.recvfrom(65535)
            except OSError:
                continue
            if self._lost():
                continue
            self.counts["in"] += 1
            for msg in self.parser.feed(data):
                self._dispatch(msg, addr, now_us)

    def _dispatch(self, msg, addr, now_us: int) -> None:
        t = msg.get_type()
        with self.lock:
            if t in MISSION_TYPES:
                outs = self.missions.handle(msg, now_us, addr)
            elif t in PARAM_TYPES:
                outs = self.params.handle(msg, now_us, addr)
            elif t == "COMMAND_LONG" and msg.target_system in (0, 1):
                outs = []
                ok = msg.command in (511,) or (msg.command == 512 and msg.param1 == 148)
                ack = mavlink.MAVLink_command_ack_message(msg.command, 0 if ok else 3, 0, 0,
                                                          msg.get_srcSystem(), msg.get_srcComponent())
                self.send(ack, addr)
                if msg.command == 512 and msg.param1 == 148:
                    self.send(mavlink.MAVLink_autopilot_version_message(
                        CAPS, 0x010F0000, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, 1), addr)
            else:
                outs = []
        for o in outs:
            self.send(o.msg, o.peer)


def grid(n: int, alt: float) -> list:
    lat0, lon0 = 473977420, 85455940
    return [RawItem(seq=i, frame=3, command=16, current=int(i == 0), autocontinue=1, param1=0.0, param2=1.0,
                    param3=0.0, param4=float("nan"), x=lat0 + 900 * (i % 10), y=lon0 + 1300 * (i // 10),
                    z=alt + (i % 7), mission_type=0) for i in range(n)]


def same(a, b) -> bool:
    def f(v):
        return "nan" if math.isnan(v) else v
    return ((a.frame, a.command, a.autocontinue, a.x, a.y) == (b.frame, b.command, b.autocontinue, b.x, b.y)
            and all(f(getattr(a, k)) == f(getattr(b, k)) for k in ("param1", "param2", "param3", "param4", "z")))


async def connect(port: int):
    mavsdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    await mavsdk.add_any_connection(f"udpin://127.0.0.1:{port}")
    drone = await mavsdk.first_autopilot(timeout_s=10.0)
    assert drone is not None, "MAVSDK did not find the fake vehicle"
    return mavsdk, drone


def run(coro):
    return asyncio.run(asyncio.wait_for(coro, 120))


def test_mavsdk_mission_raw_upload_download_clear():
    port = free_udp_port()

    async def main(v: FakeVehicle):
        mavsdk, drone = await connect(port)
        try:
            raw = MissionRawAsync(drone)
            # Given a 100-item plan, When uploaded and downloaded by MAVSDK
            items = grid(100, 10.0)
            await raw.upload_mission(items)
            assert len(v.missions.mission) == 100
            back = await raw.download_mission()
            # Then it comes back identical
            assert len(back) == 100 and all(same(a, b) for a, b in zip(items, back))
            # And a second, different plan replaces it
            items2 = grid(5, 30.0)
            await raw.upload_mission(items2)
            back = await raw.download_mission()
            assert len(back) == 5 and all(same(a, b) for a, b in zip(items2, back))
            await raw.clear_mission()
            assert v.missions.mission == ()
            assert await raw.download_mission() == []
        finally:
            mavsdk.destroy()

    with FakeVehicle(port) as v:
        run(main(v))


def test_mavsdk_mission_raw_rejects_invalid_plan_keeps_old():
    port = free_udp_port()

    async def main(v: FakeVehicle):
        from mavsdk.asyncio.plugins.mission_raw import MissionRawError
        mavsdk, drone = await connect(port)
        try:
            raw = MissionRawAsync(drone)
            good = grid(3, 10.0)
            await raw.upload_mission(good)
            bad = grid(3, 12.0)
            bad[1] = RawItem(seq=1, frame=3, command=16, current=0, autocontinue=1, param1=0.0, param2=1.0,
                             param3=0.0, param4=float("nan"), x=950000000, y=85455940, z=10.0, mission_type=0)
            with pytest.raises(MissionRawError):
                await raw.upload_mission(bad)
            back = await raw.download_mission()
            assert len(back) == 3 and all(same(a, b) for a, b in zip(good, back))
        finally:
            mavsdk.destroy()

    with FakeVehicle(port) as v:
        run(main(v))


def test_mavsdk_params():
    port = free_udp_port()

    async def main(v: FakeVehicle):
        from mavsdk.asyncio.plugins.param import ParamError as MavsdkParamError
        mavsdk, drone = await connect(port)
        try:
            par = ParamAsync(drone)
            allp = await par.get_all_params()
            names = {p.name for p in allp.int_params} | {p.name for p in allp.float_params}
            assert names == set(v.store.names)
            ints = {p.name: p.value for p in allp.int_params}
            assert ints["SYS_AUTOSTART"] == 4001 and ints["TST_I09"] == -9000 and ints["CAL_ACC0_ID"] == 1310988
            await par.set_param_float("MIS_TAKEOFF_ALT", 7.5)
            assert await par.get_param_float("MIS_TAKEOFF_ALT") == 7.5
            await par.set_param_int("SYS_AUTOSTART", 4002)
            assert await par.get_param_int("SYS_AUTOSTART") == 4002
            await par.set_param_int("CAL_ACC0_ID", -5000000)       # a signalling-NaN bit pattern
            assert await par.get_param_int("CAL_ACC0_ID") == -5000000
            with pytest.raises(MavsdkParamError):
                await par.set_param_float("ZZ_NO_SUCH_PRM", 1.0)
            assert await par.get_param_float("MIS_TAKEOFF_ALT") == 7.5
            assert v.store["MIS_TAKEOFF_ALT"] == 7.5 and v.store["SYS_AUTOSTART"] == 4002
        finally:
            mavsdk.destroy()

    with FakeVehicle(port) as v:
        run(main(v))


@pytest.mark.skipif(not os.environ.get("PROTOCOL_SLOW"), reason="15-60 s; set PROTOCOL_SLOW=1")
@pytest.mark.parametrize("n_items", [20, 100])
def test_mavsdk_lossy_link(n_items):
    """20 % loss each way, as robustness (a): with 250 ms re-requests the transfer gets through
    (retried as an operator would, like the suite, since MAVSDK alone cannot always succeed)."""
    port = free_udp_port()

    async def main(v: FakeVehicle):
        mavsdk, drone = await connect(port)
        try:
            raw = MissionRawAsync(drone)
            items = grid(n_items, 20.0)
            for attempt in range(10):
                try:
                    await raw.upload_mission(items)
                    break
                except Exception:
                    await asyncio.sleep(0.5)
            # the upload may have succeeded even if MAVSDK lost our final ACK
            assert len(v.missions.mission) == n_items
            back = None
            for attempt in range(10):
                try:
                    back = await raw.download_mission()
                    break
                except Exception:
                    await asyncio.sleep(0.5)
            assert back is not None and len(back) == n_items and all(same(a, b) for a, b in zip(items, back))
        finally:
            mavsdk.destroy()

    with FakeVehicle(port, drop=0.2, seed=7) as v:
        run(main(v))
