"""The e2e tests' MAVSDK prologue: an instance and ports, a ``python -m sitl`` process, a MAVSDK connection.

* :func:`free_instance`, :func:`running_sitl` (start a vehicle on loopback, stop it at the end) and
  :func:`mavsdk_system` (connect MAVSDK 4.1 to the API port as a ground station) are the prologue of the
  MAVSDK flights (motor failure, calibration, failsafe, RTL, manual control);
* :func:`flight` is a MAVSDK session with the latest telemetry values and waits measured in vehicle time
  (the split-mode and external-localizer flights, which keep their own process handling).
"""
from __future__ import annotations

import asyncio
import contextlib
import math
import os
import subprocess
import sys
import time

import pytest
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync

from tests.e2e.vehicle_procs import ROOT, free_port, reserve_instance

STREAMS = ("position", "armed", "in_air", "attitude_euler")
__all__ = ["ROOT", "free_port", "free_instance", "running_sitl", "mavsdk_system", "Flight", "flight"]


def free_instance(env_var: str, first: int, last: int) -> int:
    """The vehicle instance of a test: ``$env_var`` if set, else the first of ``first..last`` whose port is free.

    Parameters
    ----------
    env_var : str
        Environment variable that names the instance (e.g. ``E2E_RTL_INSTANCE``).
    first, last : int
        The test's instance range, inclusive; an instance is free when no other process holds it
        (:func:`tests.e2e.vehicle_procs.claim_instance`) and its UDP ports can be bound.

    Returns
    -------
    int
        The instance (the test is skipped when none of the range is free).
    """
    if os.environ.get(env_var):
        return int(os.environ[env_var])
    k = reserve_instance(first, last)       # (a port probe alone races with the other xdist worker's)
    if k is not None:
        return k
    pytest.skip(f"no free instance in {first}..{last}")


@contextlib.contextmanager
def running_sitl(instance: int, speed: float, api_port: int, gcs_port: int, *extra: str, log_path=None,
                 quiet: bool = True, stderr_only: bool = False):
    """Run ``python -m sitl`` on loopback for the ``with`` block (terminated, then killed after 10 s, at exit).

    Parameters
    ----------
    instance : int
        ``--instance`` (from the test's range).
    speed : float
        ``--speed``, vehicle time per wall time.
    api_port, gcs_port : int
        UDP ports on 127.0.0.1 of ``--api-target`` (MAVSDK) and ``--gcs-target`` (never 14550).
    *extra : str
        More command-line arguments (``--param``, ``--home``, ...).
    log_path : path or None
        The process's output goes there (None: discarded).
    quiet : bool
        Pass ``--quiet``.
    stderr_only : bool
        Log only stderr (stdout discarded) instead of both.

    Yields
    ------
    subprocess.Popen
        The vehicle process (``--no-zenoh``, its own session, stdin closed).
    """
    cmd = [sys.executable, "-m", "sitl", "--speed", f"{speed:g}", *(["--quiet"] if quiet else []), "--no-zenoh",
           "--instance", str(instance), "--api-target", f"127.0.0.1:{api_port}",
           "--gcs-target", f"127.0.0.1:{gcs_port}", *extra]
    log = open(log_path, "wb") if log_path is not None else subprocess.DEVNULL
    try:
        proc = subprocess.Popen(cmd, cwd=ROOT, stdin=subprocess.DEVNULL,
                                stdout=subprocess.DEVNULL if stderr_only else log,
                                stderr=log if stderr_only else subprocess.STDOUT, start_new_session=True)
    finally:
        if log_path is not None:
            log.close()
    try:
        yield proc
    finally:
        if proc.poll() is None:
            proc.terminate()
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()


@contextlib.asynccontextmanager
async def mavsdk_system(api_port: int, timeout_s: float = 30.0):
    """MAVSDK 4.1 as a ground station on ``udpin://127.0.0.1:api_port``: the first autopilot (destroyed at exit).

    Parameters
    ----------
    api_port : int
        The vehicle's ``--api-target`` port.
    timeout_s : float
        Wall time to wait for the autopilot's heartbeat, s.

    Yields
    ------
    mavsdk System
        The autopilot (the test fails when none appears); its Mavsdk is destroyed when the block ends.
    """
    m = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    try:
        await m.add_any_connection(f"udpin://127.0.0.1:{api_port}")
        system = await m.first_autopilot(timeout_s=timeout_s)
        assert system is not None, "no autopilot on the API port"
        yield system
    finally:
        m.destroy()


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
async def flight(instance: int, speed: float, *, connect_timeout_s: float, wall_slack_s: float,
                 api_port: int | None = None):
    """Connect MAVSDK to instance N's API port (``api_port``, default 14540+N), keep the latest of STREAMS, yield a
    :class:`Flight`."""
    config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(config) as m:
        await m.add_any_connection(f"udpin://127.0.0.1:{14540 + instance if api_port is None else api_port}")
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
