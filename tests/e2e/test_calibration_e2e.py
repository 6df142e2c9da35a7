"""End to end: an unmodified MAVSDK 4.x ``calibration`` session against ``python -m sitl --sensor-offsets``.

Gyro, accelerometer (the simulator turns the vehicle to each side the calibration asks for), level horizon
and magnetometer (turned about the vertical on each side) complete with progress reported, and the CAL_* /
SENS_BOARD_* parameters change.  Instance: E2E_CAL_INSTANCE or the first free one of 85..89; speed
E2E_SPEED (default 5).
"""
from __future__ import annotations

import asyncio
import os

import pytest
from mavsdk.asyncio.plugins.calibration import CalibrationAsync
from mavsdk.asyncio.plugins.param import ParamAsync

from gcs_scripts import common as gc
from tests.e2e.mavsdk_flight import free_instance, free_port, mavsdk_system, running_sitl

SPEED = float(os.environ.get("E2E_SPEED", "5"))
pytestmark = pytest.mark.e2e

gc.quiet_mavsdk_log()


NAMES = ["CAL_GYRO0_XOFF", "CAL_GYRO0_YOFF", "CAL_GYRO0_ZOFF", "CAL_ACC0_XOFF", "CAL_ACC0_YOFF", "CAL_ACC0_ZOFF",
         "CAL_ACC0_XSCALE", "CAL_ACC0_YSCALE", "CAL_ACC0_ZSCALE", "CAL_MAG0_XOFF", "CAL_MAG0_YOFF", "CAL_MAG0_ZOFF",
         "SENS_BOARD_X_OFF", "SENS_BOARD_Y_OFF"]


async def _session(api_port: int):
    async with mavsdk_system(api_port) as system:
        return await _calibrate(system)


async def _calibrate(system):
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
    return before, after, progress


def test_mavsdk_calibration(tmp_path):
    n = free_instance("E2E_CAL_INSTANCE", 85, 89)
    api, gcs = free_port(), free_port()
    with running_sitl(n, SPEED, api, gcs, "--sensor-offsets", log_path=tmp_path / "sitl.log"):
        before, after, progress = asyncio.run(_session(api))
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
