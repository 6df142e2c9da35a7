"""A MAVSDK session for the e2e tests: latest telemetry values, waits measured in vehicle time.

Shared by the split-mode and external-localizer flights (each test keeps its own process handling).
"""
from __future__ import annotations

import asyncio
import contextlib
import math
import time

import pytest
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync

STREAMS = ("position", "armed", "in_air", "attitude_euler")


class Flight:
    def __init__(self, tel, act, speed: float, wall_slack_s: float):
        self.tel, self.act = tel, act
        self.speed, self.slack = speed, wall_slack_s
        self.latest: dict = {}

    def rel_alt(self) -> float:
        p = self.latest.get("position")
        return p.relative_altitude_m if p is not None else math.nan

    def sim_s(self) -> float:
        """The vehicle's clock (ATTITUDE time_boot_ms), seconds."""
        a = self.latest.get("attitude_euler")
        return a.timestamp_us / 1e6 if a is not None else math.nan

    async def wait_sim(self, cond, sim_timeout: float) -> bool:
        t_end = time.monotonic() + sim_timeout / self.speed + self.slack
        while time.monotonic() < t_end:
            if cond():
                return True
            await asyncio.sleep(0.02)
        return False

    async def wait_healthy(self, wall_timeout: float, what: str) -> None:
        end = time.monotonic() + wall_timeout
        while time.monotonic() < end:
            h = await self.tel.health()
            if h.is_global_position_ok and h.is_home_position_ok and h.is_armable:
                return
            await asyncio.sleep(0.2)
        pytest.fail(f"{what} within {wall_timeout:g} s")


@contextlib.asynccontextmanager
async def flight(instance: int, speed: float, *, connect_timeout_s: float, wall_slack_s: float):
    """Connect MAVSDK to instance N's API port, keep the latest of STREAMS, yield a :class:`Flight`."""
    config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(config) as m:
        await m.add_any_connection(f"udpin://127.0.0.1:{14540 + instance}")
        system = await m.first_autopilot(timeout_s=connect_timeout_s)
        assert system is not None, "no autopilot on the API port"
        f = Flight(TelemetryAsync(system), ActionAsync(system), speed, wall_slack_s)

        async def pump(name):
            async for v in getattr(f.tel, "subscribe_" + name)():
                f.latest[name] = v
        tasks = [asyncio.create_task(pump(x)) for x in STREAMS]
        try:
            yield f
        finally:
            for t in tasks:
                t.cancel()
            await asyncio.gather(*tasks, return_exceptions=True)
