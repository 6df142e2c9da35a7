#!/usr/bin/env python3
"""Soak: hours of simulated flight with MAVSDK connected (issue 12, item 6).

    python bench/soak.py [--sim-hours 2] [--speed 0] [--instance 64]

Starts ``python -m sitl --no-zenoh --speed 0`` (as fast as it goes) with its GCS target on a loopback
socket this bench watches and its API target on the port MAVSDK listens on (nothing goes to 14550).
MAVSDK 4.1 (``mavsdk.asyncio``) connects, subscribes to position, attitude, battery, flight mode and
status text, uploads a mission of four waypoints (a 40 m square at 15 m), arms and flies it again and
again (``set_current_mission_item(0)`` + ``start_mission`` after each lap; the mission is uploaded again
every 10 laps) until the vehicle clock has advanced ``--sim-hours``.

Reported: laps, sim time reached, wall time and real-time factor, heartbeats on the GCS target port and
the missed ones (gaps > 1.5 s wall, timed by the kernel), the longest gap, the vehicle's resident memory
(VmRSS) after warm-up and at the end and its growth (target < 10 %), and telemetry counts.
"""
from __future__ import annotations

import argparse
import asyncio
import math
import os
import sys
import tempfile
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from sitl_probe import HEARTBEAT_LIMIT_S, HeartbeatWatcher, VehicleProcess, free_udp_port, machine   # noqa: E402

SQUARE = ((0.0, 0.0), (40.0, 0.0), (40.0, 40.0), (0.0, 40.0))     # north, east from home, m
ALT_M, SPEED_M_S = 15.0, 8.0


class Telemetry:
    """The latest values and a count of every subscribed stream."""

    STREAMS = ("position", "attitude_euler", "battery", "flight_mode", "status_text", "in_air", "armed")

    def __init__(self, tel):
        self.tel = tel
        self.latest, self.count = {}, {s: 0 for s in self.STREAMS}
        self.texts: list[str] = []
        self.tasks = []

    def start(self) -> None:
        self.tasks = [asyncio.create_task(self._pump(s)) for s in self.STREAMS]

    async def _pump(self, name: str) -> None:
        async for v in getattr(self.tel, "subscribe_" + name)():
            self.latest[name] = v
            self.count[name] += 1
            if name == "status_text" and len(self.texts) < 200:
                self.texts.append(v.text)

    def sim_s(self) -> float:
        a = self.latest.get("attitude_euler")
        return a.timestamp_us / 1e6 if a is not None else math.nan

    async def stop(self) -> None:
        for t in self.tasks:
            t.cancel()
        await asyncio.gather(*self.tasks, return_exceptions=True)


def mission_plan(home):
    from mavsdk.asyncio.plugins.mission import MissionItem, MissionPlan
    k_lat = 1.0 / 111320.0
    k_lon = 1.0 / (111320.0 * math.cos(math.radians(home.latitude_deg)))
    items = [MissionItem(latitude_deg=home.latitude_deg + n * k_lat, longitude_deg=home.longitude_deg + e * k_lon,
                         relative_altitude_m=ALT_M, speed_m_s=SPEED_M_S, is_fly_through=False,
                         acceptance_radius_m=2.0) for n, e in SQUARE]
    return MissionPlan(items)


async def retry(what: str, fn, tries: int = 10):
    for k in range(tries):
        try:
            return await fn()
        except Exception as e:            # MAVSDK raises on timeouts/denials: try again
            if k == tries - 1:
                raise RuntimeError(f"{what}: {e}") from e
            await asyncio.sleep(1.0)


async def fly(api_port: int, sim_target_s: float, warmup_sim_s: float, veh: VehicleProcess, watcher, out: dict,
              max_wall_s: float, progress) -> None:
    """Connect MAVSDK, fly laps until the vehicle clock reaches ``sim_target_s``; fill ``out``.

    One coroutine (about 65 lines) on purpose: the MAVSDK session, the lap loop and the samples share
    one connection and one ``out`` dict; split up they would pass six handles around.
    """
    from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
    from mavsdk.asyncio.plugins.action import ActionAsync
    from mavsdk.asyncio.plugins.mission import MissionAsync
    from mavsdk.asyncio.plugins.telemetry import TelemetryAsync
    async with Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION)) as m:
        await m.add_any_connection(f"udpin://127.0.0.1:{api_port}")
        system = await m.first_autopilot(timeout_s=60)
        if system is None:
            raise RuntimeError("MAVSDK: no autopilot")
        tel, act, mis = TelemetryAsync(system), ActionAsync(system), MissionAsync(system)
        t = Telemetry(tel)
        t.start()
        try:
            end_wall = time.monotonic() + 120
            while time.monotonic() < end_wall:
                h = await tel.health()
                if h.is_global_position_ok and h.is_home_position_ok and h.is_armable:
                    break
                await asyncio.sleep(0.5)
            home = await tel.home()
            plan = mission_plan(home)
            await retry("set RTL after mission", lambda: mis.set_return_to_launch_after_mission(False))
            await retry("upload", lambda: mis.upload_mission(plan))
            await retry("arm", act.arm)
            await retry("start mission", mis.start_mission)
            t0_wall = time.monotonic()
            out.update(laps=0, uploads=1, rss_warm_kib=None, warm_sim_s=None, samples=[])
            next_report = sim_target_s / 10
            while True:
                await asyncio.sleep(0.5)
                sim = t.sim_s()
                if not veh.alive():
                    raise RuntimeError("the vehicle process died")
                if out["rss_warm_kib"] is None and sim >= warmup_sim_s:
                    out["rss_warm_kib"], out["warm_sim_s"] = veh.rss_kib(), sim
                    watcher.reset()
                if sim >= next_report:
                    next_report += sim_target_s / 10
                    gaps = watcher.gaps()
                    out["samples"].append((sim, time.monotonic() - t0_wall, veh.rss_kib()))
                    progress(f"sim {sim / 3600:5.2f} h, wall {(time.monotonic() - t0_wall) / 60:5.1f} min, laps "
                             f"{out['laps']}, RSS {veh.rss_kib()} KiB, GCS heartbeats {watcher.count['gcs']} "
                             f"missed {watcher.missed['gcs']} longest gap {gaps['gcs']:.2f} s")
                if sim >= sim_target_s or time.monotonic() - t0_wall > max_wall_s:
                    break
                if await mis.is_mission_finished():
                    out["laps"] += 1
                    if out["laps"] % 10 == 0:
                        await retry("upload", lambda: mis.upload_mission(plan))
                        out["uploads"] += 1
                    else:
                        await retry("set current", lambda: mis.set_current_mission_item(0))
                    armed = t.latest.get("armed")
                    if armed is False:                   # should not happen; keep the soak flying
                        out["rearms"] = out.get("rearms", 0) + 1
                        await retry("arm", act.arm)
                    await retry("start mission", mis.start_mission)
            out["sim_s"], out["wall_s"] = t.sim_s(), time.monotonic() - t0_wall
            out["rss_end_kib"] = veh.rss_kib()
            out["telemetry"] = dict(t.count)
            out["texts"] = t.texts
        finally:
            await t.stop()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    ap.add_argument("--sim-hours", type=float, default=2.0)
    ap.add_argument("--speed", type=float, default=0.0, help="the vehicle's --speed (0 = as fast as possible)")
    ap.add_argument("--instance", type=int, default=64)
    ap.add_argument("--warmup-sim-s", type=float, default=600.0, help="RSS baseline at this vehicle time")
    ap.add_argument("--max-wall-hours", type=float, default=4.0)
    ap.add_argument("--log-dir", default=None)
    a = ap.parse_args(argv)
    log_dir = a.log_dir or tempfile.mkdtemp(prefix="soak-")
    os.makedirs(log_dir, exist_ok=True)
    print(f"machine: {machine()}", flush=True)
    watcher = HeartbeatWatcher(a.instance + 1, names=("gcs",)).start()
    api_port = free_udp_port()
    veh = VehicleProcess(a.instance, {"gcs": watcher.ports["gcs"], "api": api_port}, ["--speed", f"{a.speed:g}"],
                         os.path.join(log_dir, f"sitl{a.instance}-soak.log"))
    out: dict = {}
    t_start = time.monotonic()
    error = None
    try:
        asyncio.run(fly(api_port, a.sim_hours * 3600.0, a.warmup_sim_s, veh, watcher, out, a.max_wall_hours * 3600,
                        lambda text: print(text, flush=True)))
    except Exception as e:
        error = f"{type(e).__name__}: {e}"
    gaps = watcher.gaps()
    alive = veh.alive()
    code = veh.stop()
    watcher.close()
    counters = veh.counters()
    sim_s, wall_s = out.get("sim_s", math.nan), out.get("wall_s", math.nan)
    warm, end = out.get("rss_warm_kib"), out.get("rss_end_kib")
    growth = 100.0 * (end - warm) / warm if warm and end else math.nan
    print(f"soak: {sim_s / 3600:.3f} h simulated ({sim_s:.0f} s) in {wall_s / 60:.1f} min wall, RTF "
          f"{sim_s / wall_s:.2f}, {out.get('laps', 0)} laps (mission uploaded {out.get('uploads', 0)} times)"
          + (f", re-armed {out['rearms']} times" if out.get("rearms") else ""))
    print(f"  heartbeats on the GCS target port after warm-up: {watcher.count['gcs']}, missed (gap > "
          f"{HEARTBEAT_LIMIT_S} s) {watcher.missed['gcs']}, longest gap {gaps['gcs']:.2f} s")
    print(f"  vehicle RSS after warm-up ({out.get('warm_sim_s') or 0:.0f} sim-s) {warm} KiB, at the end {end} KiB: "
          f"growth {growth:+.1f} % (target < 10 %)")
    print("  RSS samples (sim h, wall min, KiB): " + ", ".join(f"({s / 3600:.2f}, {w / 60:.1f}, {r})"
                                                          for s, w, r in out.get("samples", [])))
    print(f"  telemetry received: {out.get('telemetry')}; status texts (first 8): {out.get('texts', [])[:8]}")
    print(f"  vehicle {counters['line'] if counters else 'wrote no link: line'}; process "
          f"{'up' if alive else 'DEAD'} until stopped, exit status {code}; total wall "
          f"{(time.monotonic() - t_start) / 60:.1f} min")
    print(f"machine after: {machine()}")
    ok = (error is None and alive and code == 0 and watcher.missed["gcs"] == 0 and growth < 10.0
          and sim_s >= a.sim_hours * 3600 * 0.999)
    print("PASS" if ok else f"FAIL{': ' + error if error else ''}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
