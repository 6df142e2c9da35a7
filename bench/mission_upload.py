"""Times a 500-item mission upload and download through MAVSDK 4.x on loopback, and the full-stack
real-time factor of ``python -m sitl --speed 0`` while MAVSDK receives telemetry, in the same run.

    python bench/mission_upload.py [--items 500] [--instance 50] [--rtf-seconds 10]

Prints figures only (machines are shared and noisy; nothing is asserted).
"""
from __future__ import annotations

import argparse
import asyncio
import math
import os
import signal
import subprocess
import sys
import time

from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.mission_raw import MissionItem, MissionRawAsync
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def start_sitl(instance: int, speed: float) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "sitl", "--instance", str(instance), "--speed", str(speed), "--quiet"],
                            cwd=ROOT, start_new_session=True)


def stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGINT)
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)


def make_items(n: int, lat0: float = 47.397742, lon0: float = 8.545594):
    items = []
    for i in range(n):
        ang = 2 * math.pi * i / n
        items.append(MissionItem(i, 3, 16, 1 if i == 0 else 0, 1, 0.0, 2.0, 0.0, float("nan"),
                                 int((lat0 + 5e-4 * math.cos(ang)) * 1e7), int((lon0 + 5e-4 * math.sin(ang)) * 1e7),
                                 10.0 + (i % 7), 0))
    return items


async def connect(instance: int):
    m = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    await m.add_any_connection(f"udpin://127.0.0.1:{14540 + instance}")
    drone = await m.first_autopilot(timeout_s=20.0)
    if drone is None:
        raise SystemExit("no autopilot found")
    return m, drone


async def bench_transfer(instance: int, n: int) -> tuple[float, float, bool]:
    m, drone = await connect(instance)
    raw = MissionRawAsync(drone)
    items = make_items(n)
    t0 = time.perf_counter()
    await raw.upload_mission(items)
    t_up = time.perf_counter() - t0
    t0 = time.perf_counter()
    back = await raw.download_mission()
    t_down = time.perf_counter() - t0
    same = len(back) == n and all(a.x == b.x and a.y == b.y and abs(a.z - b.z) < 1e-3 for a, b in zip(items, back))
    m.destroy()
    return t_up, t_down, same


async def bench_rtf(instance: int, seconds: float) -> tuple[float, int]:
    """Real-time factor while flying: arm, take off, then time the vehicle clock against the wall clock."""
    from mavsdk.asyncio.plugins.action import ActionAsync
    m, drone = await connect(instance)
    tel = TelemetryAsync(drone)
    act = ActionAsync(drone)
    async for h in tel.subscribe_health():
        if h.is_global_position_ok and h.is_home_position_ok and h.is_armable:
            break
    await act.set_takeoff_altitude(20.0)
    await act.arm()
    await act.takeoff()
    async for in_air in tel.subscribe_in_air():
        if in_air:
            break
    samples = []

    async def pump():
        async for a in tel.subscribe_attitude_euler():
            samples.append((time.monotonic(), a.timestamp_us))
    task = asyncio.create_task(pump())
    await asyncio.sleep(seconds)
    task.cancel()
    await asyncio.gather(task, return_exceptions=True)
    m.destroy()
    if len(samples) < 2:
        return 0.0, len(samples)
    (w0, s0), (w1, s1) = samples[0], samples[-1]
    return (s1 - s0) / 1e6 / (w1 - w0), len(samples)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--items", type=int, default=500)
    ap.add_argument("--instance", type=int, default=50)
    ap.add_argument("--rtf-seconds", type=float, default=10.0)
    a = ap.parse_args()
    proc = start_sitl(a.instance, 1.0)
    try:
        time.sleep(1.0)
        t_up, t_down, same = asyncio.run(bench_transfer(a.instance, a.items))
    finally:
        stop(proc)
    print(f"mission transfer, {a.items} items over MAVSDK MissionRaw on loopback:")
    print(f"  upload   {t_up:6.2f} s  ({a.items / t_up:6.0f} items/s)   target < 3 s")
    print(f"  download {t_down:6.2f} s  ({a.items / t_down:6.0f} items/s)   target < 3 s")
    print(f"  round trip identical: {same}")
    proc = start_sitl(a.instance, 0.0)
    try:
        time.sleep(1.0)
        rtf, n = asyncio.run(bench_rtf(a.instance, a.rtf_seconds))
    finally:
        stop(proc)
    print(f"full stack at --speed 0, flying (EKF, controllers, MAVLink telemetry to MAVSDK): real-time factor {rtf:5.1f}x "
          f"({n} ATTITUDE samples received)   target >= 20x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
