"""End to end: a motor failure injected by unmodified MAVSDK 4.1's ``failure`` plugin into ``python -m sitl``.

MAVSDK sets nothing but takes off to 10 m and calls ``failure.inject(FailureUnit.SYSTEM_MOTOR, FailureType.OFF,
instance)`` (MAV_CMD_INJECT_FAILURE, unit 101); the vehicle runs with PX4's motor-failure test setup
(``SYS_FAILURE_EN``, ``FD_ACT_EN``, ``CA_FAILURE_MODE`` 1).  The simulator stops that rotor; the flight stack
detects it from its ESC telemetry, says "Motor failure detected", flies on the other five, and lands when told.
Judged on ground truth (HIL_STATE_QUATERNION, ``--stream-truth``, MAVSDK ``ground_truth``): altitude loss
< 1 m, landing within 2 m of the hover point (real PX4 v1.15.3 in this simulator: 0.02-0.03 m, 0.07-0.14 m).
Without SYS_FAILURE_EN the injection is refused.  Instance E2E_MOTOR_INSTANCE or the first free of 100..109.
"""
from __future__ import annotations

import asyncio
import math
import os
import socket
import subprocess
import sys
import time

import pytest
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.failure import FailureAsync, FailureType, FailureUnit
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync

from gcs_scripts import common as gc

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
SPEED = float(os.environ.get("E2E_SPEED", "5"))
pytestmark = pytest.mark.e2e
gc.quiet_mavsdk_log()


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _instance() -> int:
    if os.environ.get("E2E_MOTOR_INSTANCE"):
        return int(os.environ["E2E_MOTOR_INSTANCE"])
    for k in range(100, 110):
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            try:
                s.bind(("127.0.0.1", 14580 + k))
                return k
            except OSError:
                continue
    pytest.skip("no free instance in 100..109")


def _start(instance: int, api_port: int, log, *params: str) -> subprocess.Popen:
    cmd = [sys.executable, "-m", "sitl", "--instance", str(instance), "--speed", str(SPEED), "--no-zenoh",
           "--gcs-target", f"127.0.0.1:{_free_port()}", "--api-target", f"127.0.0.1:{api_port}",
           "--stream-truth", "--duration", "400"]
    for p in params:
        cmd += ["--param", p]
    env = dict(os.environ, PYTHONPATH=ROOT + os.pathsep + os.environ.get("PYTHONPATH", ""))
    return subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=log)


def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def _dist_m(a, b) -> float:
    dn = (b.latitude_deg - a.latitude_deg) * 111_320.0
    de = (b.longitude_deg - a.longitude_deg) * 111_320.0 * math.cos(math.radians(a.latitude_deg))
    return math.hypot(dn, de)


async def _fly(api_port: int, motor: int, expect_denied: bool = False) -> dict:
    m = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    await m.add_any_connection(f"udpin://127.0.0.1:{api_port}")
    system = await m.first_autopilot(timeout_s=30.0)
    assert system is not None, "no autopilot on the API port"
    tel, act, fail = TelemetryAsync(system), ActionAsync(system), FailureAsync(system)
    latest: dict = {"texts": []}

    async def pump(name):
        async for v in getattr(tel, "subscribe_" + name)():
            if name == "status_text":
                latest["texts"].append(v.text)
            else:
                latest[name] = v
    tasks = [asyncio.create_task(pump(n)) for n in ("ground_truth", "armed", "status_text")]

    def sim_us():
        g = latest.get("ground_truth")
        return g.timestamp_us if g is not None else 0

    async def wait(cond, sim_s):
        """Until cond() or sim_s of vehicle time (HIL_STATE_QUATERNION time) passed; wall cap 120 s."""
        t0, end = sim_us(), time.monotonic() + 120.0
        while time.monotonic() < end and (sim_us() == 0 or sim_us() - t0 < sim_s * 1e6):
            if cond():
                return True
            await asyncio.sleep(0.02)
        return cond()
    try:
        end = time.monotonic() + 60
        while not (await tel.health()).is_armable:
            assert time.monotonic() < end, "not armable"
            await asyncio.sleep(0.2)
        assert await wait(lambda: "ground_truth" in latest, 10), "no HIL_STATE_QUATERNION"
        home_alt = latest["ground_truth"].absolute_altitude_m          # on the ground
        await act.set_takeoff_altitude(10.0)
        await act.arm()
        await act.takeoff()
        assert await wait(lambda: "ground_truth" in latest
                          and latest["ground_truth"].absolute_altitude_m - home_alt > 9.7, 30), \
            f"no 10 m hover: home {home_alt}, {latest.get('ground_truth')}"
        await wait(lambda: False, 4.0)
        ref = latest["ground_truth"]
        if expect_denied:
            with pytest.raises(Exception) as e:
                await fail.inject(FailureUnit.SYSTEM_MOTOR, FailureType.OFF, motor)
            return {"error": str(e.value)}
        await fail.inject(FailureUnit.SYSTEM_MOTOR, FailureType.OFF, motor)
        low = ref.absolute_altitude_m

        def track():
            nonlocal low
            low = min(low, latest["ground_truth"].absolute_altitude_m)
            return False
        await wait(track, 8.0)
        await act.land()
        assert await wait(lambda: latest.get("armed") is False, 60), f"did not land and disarm: {latest['texts']}"
        await wait(lambda: False, 1.0)
        return {"alt_loss": ref.absolute_altitude_m - low, "land_err": _dist_m(ref, latest["ground_truth"]),
                "texts": list(latest["texts"])}
    finally:
        for t in tasks:
            t.cancel()
        await asyncio.gather(*tasks, return_exceptions=True)
        m.destroy()


def test_mavsdk_failure_plugin_stops_a_motor_and_the_hexa_lands_on_five(tmp_path):
    instance, api = _instance(), _free_port()
    log_path = tmp_path / "sitl.log"
    with open(log_path, "wb") as log:
        proc = _start(instance, api, log, "SYS_FAILURE_EN=1", "FD_ACT_EN=1", "CA_FAILURE_MODE=1")
        try:
            r = asyncio.run(asyncio.wait_for(_fly(api, motor=3), 150))
        finally:
            _stop(proc)
    err = log_path.read_text(errors="replace")
    print(f"\n[e2e motor 3 off at 10 m, speed {SPEED:g}] alt loss {r['alt_loss']:.2f} m, "
          f"land error {r['land_err']:.2f} m; texts {[t for t in r['texts'] if 'otor' in t]}")
    assert "CRASH" not in err and "plant fault at" in err, err[-2000:]
    assert any("Motor failure detected" in t for t in r["texts"])
    assert r["alt_loss"] < 0.3                   # in process: 0.08 m (target < 1 m)
    assert r["land_err"] < 1.0                   # in process: 0.23-0.34 m (target < 2 m)


def test_mavsdk_failure_injection_is_denied_without_sys_failure_en():
    instance, api = _instance(), _free_port()
    proc = _start(instance, api, subprocess.DEVNULL, "CA_FAILURE_MODE=1")
    try:
        r = asyncio.run(asyncio.wait_for(_fly(api, motor=1, expect_denied=True), 120))
    finally:
        _stop(proc)
    assert "DISABLED" in r["error"]               # MAVSDK: MAV_RESULT_DENIED -> FailureResult.DISABLED
