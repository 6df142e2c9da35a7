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
import time

import pytest
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.failure import FailureAsync, FailureType, FailureUnit
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync

from gcs_scripts import common as gc
from tests.e2e.mavsdk_flight import free_instance, free_port, mavsdk_system, running_sitl

SPEED = float(os.environ.get("E2E_SPEED", "5"))
pytestmark = pytest.mark.e2e
gc.quiet_mavsdk_log()


def _vehicle(instance: int, api_port: int, log_path, *params: str):
    """The vehicle with ground truth streamed, ``--param`` for each of ``params``; stderr to ``log_path``."""
    extra = ["--stream-truth", "--duration", "400"]
    for p in params:
        extra += ["--param", p]
    return running_sitl(instance, SPEED, api_port, free_port(), *extra, log_path=log_path, quiet=False,
                        stderr_only=True)


def _dist_m(a, b) -> float:
    dn = (b.latitude_deg - a.latitude_deg) * 111_320.0
    de = (b.longitude_deg - a.longitude_deg) * 111_320.0 * math.cos(math.radians(a.latitude_deg))
    return math.hypot(dn, de)


async def _fly(api_port: int, motor: int, expect_denied: bool = False) -> dict:
    async with mavsdk_system(api_port) as system:
        return await _motor_off(system, motor, expect_denied)


async def _motor_off(system, motor: int, expect_denied: bool) -> dict:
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


def test_mavsdk_failure_plugin_stops_a_motor_and_the_hexa_lands_on_five(tmp_path):
    instance, api = free_instance("E2E_MOTOR_INSTANCE", 100, 109), free_port()
    log_path = tmp_path / "sitl.log"
    with _vehicle(instance, api, log_path, "SYS_FAILURE_EN=1", "FD_ACT_EN=1", "CA_FAILURE_MODE=1"):
        r = asyncio.run(asyncio.wait_for(_fly(api, motor=3), 150))
    err = log_path.read_text(errors="replace")
    print(f"\n[e2e motor 3 off at 10 m, speed {SPEED:g}] alt loss {r['alt_loss']:.2f} m, "
          f"land error {r['land_err']:.2f} m; texts {[t for t in r['texts'] if 'otor' in t]}")
    assert "CRASH" not in err and "plant fault at" in err, err[-2000:]
    assert any("Motor failure detected" in t for t in r["texts"])
    assert r["alt_loss"] < 0.3                   # in process: 0.08 m (target < 1 m)
    assert r["land_err"] < 1.0                   # in process: 0.23-0.34 m (target < 2 m)


def test_mavsdk_failure_injection_is_denied_without_sys_failure_en():
    instance, api = free_instance("E2E_MOTOR_INSTANCE", 100, 109), free_port()
    with _vehicle(instance, api, None, "CA_FAILURE_MODE=1"):
        r = asyncio.run(asyncio.wait_for(_fly(api, motor=1, expect_denied=True), 120))
    assert "DISABLED" in r["error"]               # MAVSDK: MAV_RESULT_DENIED -> FailureResult.DISABLED
