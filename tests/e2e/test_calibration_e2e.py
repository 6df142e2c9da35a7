"""End to end: an unmodified MAVSDK 4.x ``calibration`` session against ``python -m sitl --sensor-offsets``.

Gyro, accelerometer (the simulator turns the vehicle to each side the calibration asks for), level horizon
and magnetometer (turned about the vertical on each side) complete with progress reported, and the CAL_* /
SENS_BOARD_* parameters change.  Instance: E2E_CAL_INSTANCE or the first free one of 85..89; speed
E2E_SPEED (default 5).
"""
from __future__ import annotations

import asyncio
import os
import socket
import subprocess
import sys

import pytest
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.calibration import CalibrationAsync
from mavsdk.asyncio.plugins.param import ParamAsync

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
    if os.environ.get("E2E_CAL_INSTANCE"):
        return int(os.environ["E2E_CAL_INSTANCE"])
    for k in range(85, 90):
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            try:
                s.bind(("127.0.0.1", 14580 + k))
                return k
            except OSError:
                continue
    pytest.skip("no free instance in 85..89")


NAMES = ["CAL_GYRO0_XOFF", "CAL_GYRO0_YOFF", "CAL_GYRO0_ZOFF", "CAL_ACC0_XOFF", "CAL_ACC0_YOFF", "CAL_ACC0_ZOFF",
         "CAL_ACC0_XSCALE", "CAL_ACC0_YSCALE", "CAL_ACC0_ZSCALE", "CAL_MAG0_XOFF", "CAL_MAG0_YOFF", "CAL_MAG0_ZOFF",
         "SENS_BOARD_X_OFF", "SENS_BOARD_Y_OFF"]


async def _session(api_port: int):
    m = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    await m.add_any_connection(f"udpin://127.0.0.1:{api_port}")
    system = await m.first_autopilot(timeout_s=30.0)
    assert system is not None
    cal, par = CalibrationAsync(system), ParamAsync(system)
    before = {n: await par.get_param_float(n) for n in NAMES}
    progress = {}
    for name, gen, sim_s in (("gyro", cal.calibrate_gyro, 10), ("accel", cal.calibrate_accelerometer, 120),
                             ("level", cal.calibrate_level_horizon, 20), ("mag", cal.calibrate_magnetometer, 150)):
        seen = []

        async def run():
            async for _result, data in gen():
                if data.has_progress:
                    seen.append(data.progress)
        await asyncio.wait_for(run(), 2.0 * sim_s / SPEED + 20.0)
        progress[name] = seen
    after = {n: await par.get_param_float(n) for n in NAMES}
    m.destroy()
    return before, after, progress


def test_mavsdk_calibration(tmp_path):
    n = _instance()
    api, gcs = _free_port(), _free_port()
    cmd = [sys.executable, "-m", "sitl", "--speed", f"{SPEED:g}", "--quiet", "--no-zenoh", "--instance", str(n),
           "--sensor-offsets", "--api-target", f"127.0.0.1:{api}", "--gcs-target", f"127.0.0.1:{gcs}"]
    with open(tmp_path / "sitl.log", "wb") as log:
        proc = subprocess.Popen(cmd, cwd=ROOT, stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT,
                                start_new_session=True)
    try:
        before, after, progress = asyncio.run(_session(api))
    finally:
        proc.terminate()
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
    for name, seen in progress.items():
        # level's final "[cal] progress <100>" can fall to the link's 1 s (wall) repeat limit for a text when
        # the accelerometer's "[cal] progress <100>" went out less than a wall second before (speed > 1)
        assert seen and seen[-1] >= (0.8 if name == "level" else 0.95), (name, seen)
        assert seen == sorted(seen), (name, seen)
    for k in NAMES:
        assert after[k] != before[k], k
    assert all(abs(after[f"CAL_ACC0_{a}OFF"]) < 0.5 for a in "XYZ")
    assert all(abs(after[f"CAL_ACC0_{a}SCALE"] - 1.0) < 0.06 for a in "XYZ")
    assert all(abs(after[f"CAL_MAG0_{a}OFF"]) < 0.3 for a in "XYZ")
