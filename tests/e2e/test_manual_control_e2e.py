"""End to end: MAVSDK 4.x ``manual_control`` against ``python -m sitl``, judged on ground truth.

Sticks go out with ``set_manual_control_input`` at 20 Hz (wall).  Armed and taken off in HOLD; then
``start_position_control`` (POSCTL holds the position with centred sticks), ``start_altitude_control``
(ALTCTL: a half-forward pitch stick accelerates the vehicle north at constant altitude); then the sticks stop:
after ``COM_RC_LOSS_T`` the stick-loss action ``NAV_RCL_ACT`` (2: Return) fires after ``COM_FAIL_ACT_T`` of
Hold, with PX4's "Manual control lost" and "Failsafe activated: entering Hold for 1 seconds".  Ground truth is HIL_STATE_QUATERNION (asked for
with ``set_rate_ground_truth``, received through MAVSDK's MavlinkDirect).  Instance: E2E_MANUAL_INSTANCE or
the first free one of 96..100; speed E2E_SPEED (default 5).
"""
from __future__ import annotations

import asyncio
import json
import math
import os
import time

import pytest
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.manual_control import ManualControlAsync
from mavsdk.asyncio.plugins.telemetry import FlightMode, TelemetryAsync
from mavsdk.plugins.mavlink_direct import MavlinkDirect

from autopilot.frames import lla_to_ned
from gcs_scripts import common as gc
from tests.e2e.mavsdk_flight import free_instance, free_port, mavsdk_system, running_sitl

SPEED = float(os.environ.get("E2E_SPEED", "5"))
pytestmark = pytest.mark.e2e

gc.quiet_mavsdk_log()


class Truth:
    """HIL_STATE_QUATERNION samples (sim s, lat, lon, alt AMSL) and STATUSTEXTs (sim s, text)."""

    def __init__(self, sysid: int):
        self.sysid = sysid
        self.samples: list[tuple] = []
        self.texts: list[tuple] = []

    def on_state(self, msg, _ud=None) -> None:
        if msg.system_id == self.sysid:
            f = json.loads(msg.fields_json)
            self.samples.append((f["time_usec"] / 1e6, f["lat"] * 1e-7, f["lon"] * 1e-7, f["alt"] / 1000.0))

    def on_text(self, msg, _ud=None) -> None:
        if msg.system_id == self.sysid:
            self.texts.append((self.sim_s(), json.loads(msg.fields_json).get("text", "")))

    def sim_s(self) -> float:
        return self.samples[-1][0] if self.samples else math.nan

    def ned(self, origin) -> tuple:
        s = self.samples[-1]
        return lla_to_ned(s[1], s[2], s[3], *origin)


async def _wait_sim(truth: Truth, cond, sim_s: float) -> bool:
    t0, end = truth.sim_s(), time.monotonic() + sim_s / SPEED * 3 + 10
    while time.monotonic() < end and not truth.sim_s() - t0 > sim_s:
        if cond():
            return True
        await asyncio.sleep(0.02)
    return cond()


async def _session(api_port: int, sysid: int) -> dict:
    async with mavsdk_system(api_port) as system:
        return await _sticks_flight(system, sysid)


async def _sticks_flight(system, sysid: int) -> dict:
    tel, act, man = TelemetryAsync(system), ActionAsync(system), ManualControlAsync(system)
    direct = MavlinkDirect(system._system)
    truth, mode, res = Truth(sysid), {}, {}
    subs = [direct.subscribe_message("HIL_STATE_QUATERNION", truth.on_state),
            direct.subscribe_message("STATUSTEXT", truth.on_text)]
    await tel.set_rate_ground_truth(50.0)

    async def pump_mode():
        async for fm in tel.subscribe_flight_mode():
            mode["now"] = fm
    sticks = {"xyzr": (0.0, 0.0, 0.5, 0.0), "on": True}

    async def pump_sticks():
        while sticks["on"]:
            await man.set_manual_control_input(*sticks["xyzr"])
            await asyncio.sleep(0.05)
    tasks = [asyncio.create_task(pump_mode()), asyncio.create_task(pump_sticks())]
    try:
        await gc.wait_healthy(tel, 60)
        o = await tel.get_gps_global_origin()
        origin = (o.latitude_deg, o.longitude_deg, o.altitude_m)
        await act.set_takeoff_altitude(5.0)
        await act.arm()
        await act.takeoff()
        await gc.wait_altitude(tel, 5.0, 0.5, 60 / SPEED + 20)
        await _wait_sim(truth, lambda: False, 2.0)
        # POSCTL with centred sticks: holds
        await man.start_position_control()
        await _wait_sim(truth, lambda: mode.get("now") == FlightMode.POSCTL, 2.0)
        p0 = truth.ned(origin)
        await _wait_sim(truth, lambda: False, 3.0)
        res["posctl_drift_m"] = math.dist(truth.ned(origin), p0)
        res["posctl_mode"] = mode.get("now")
        # ALTCTL, half-forward pitch stick for 2 s: accelerates north at constant altitude
        await man.start_altitude_control()
        await _wait_sim(truth, lambda: mode.get("now") == FlightMode.ALTCTL, 2.0)
        res["altctl_mode"] = mode.get("now")
        p1 = truth.ned(origin)
        sticks["xyzr"] = (0.5, 0.0, 0.5, 0.0)
        dz = []
        await _wait_sim(truth, lambda: dz.append(abs(truth.ned(origin)[2] - p1[2])) and False, 2.0)
        sticks["xyzr"] = (0.0, 0.0, 0.5, 0.0)
        p2 = truth.ned(origin)
        res["altctl_north_m"], res["altctl_dz_max_m"] = p2[0] - p1[0], max(dz)
        # sticks stop: the stick-loss action fires after COM_RC_LOSS_T
        t_stop = truth.sim_s()
        sticks["on"] = False
        ok = await _wait_sim(truth, lambda: mode.get("now") == FlightMode.RETURN_TO_LAUNCH, 10.0)
        res["rtl"], res["rtl_after_s"] = ok, truth.sim_s() - t_stop
        z_rtl = truth.ned(origin)[2]
        await _wait_sim(truth, lambda: False, 3.0)
        res["rtl_climb_m"] = z_rtl - truth.ned(origin)[2]
        res["texts"] = [t for _, t in truth.texts]
    finally:
        sticks["on"] = False
        for t in tasks:
            t.cancel()
        await asyncio.gather(*tasks, return_exceptions=True)
        for s in subs:
            direct.unsubscribe_message(s)
    return res


def test_mavsdk_manual_control(tmp_path):
    n = free_instance("E2E_MANUAL_INSTANCE", 96, 100)       # (python -m sitl took instances 0..100 only)
    api, gcs = free_port(), free_port()
    with running_sitl(n, SPEED, api, gcs, log_path=tmp_path / "sitl.log"):
        res = asyncio.run(asyncio.wait_for(_session(api, n + 1), 150))
    print(res)
    assert res["posctl_mode"] == FlightMode.POSCTL and res["altctl_mode"] == FlightMode.ALTCTL
    assert res["posctl_drift_m"] < 0.5, res
    assert res["altctl_north_m"] > 3.0 and res["altctl_dz_max_m"] < 0.5, res
    # COM_RC_LOSS_T 0.5 s of vehicle time, and at least 0.3 s of wall time (a joystick's cadence is wall time),
    # then COM_FAIL_ACT_T (1 s) of Hold before the Return, as PX4: the RC-loss action is delayable and PX4's
    # modeCanRun leaves the manual-control requirement out, so ALTCTL without sticks is no immediate fallback
    # (PX4 failsafe_test.cpp "General": manual control lost in POSCTL -> Hold, then RTL after the delay)
    delay_s = 1.0
    assert res["rtl"] and 0.45 + delay_s <= res["rtl_after_s"] <= 0.5 + delay_s + 0.3 * SPEED + 1.0, res
    assert "Manual control lost" in res["texts"], res["texts"]
    assert "Failsafe activated: entering Hold for 1 seconds" in res["texts"], res["texts"]
    assert "Failsafe activated: Return (manual control lost)" in res["texts"], res["texts"]
    assert res["rtl_climb_m"] > 1.0, res                   # Return climbs to RTL_RETURN_ALT: judged on truth
