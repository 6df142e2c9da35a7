"""Take off, switch to offboard and fly a square with NED position setpoints, then land.

    python -m gcs_scripts.offboard_square [--url URL | --instance N] [--side 10] [--alt 5]
"""
from __future__ import annotations

import asyncio
import math
import sys
import time

from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.offboard import OffboardAsync, PositionNedYaw
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync

from .common import (ArgumentParser, ScriptError, add_connection_args, connected, land_and_wait_disarmed,
                     resolve_url, run, wait_altitude, wait_healthy, wait_in_air)


async def goto_ned(tel, off, target, tol: float, timeout: float) -> float:
    """Send a NED position setpoint and wait until within ``tol`` m of it; returns the final error."""
    n, e, d, yaw = target
    await off.set_position_ned(PositionNedYaw(n, e, d, yaw))
    end = time.monotonic() + timeout
    async for pv in tel.subscribe_position_velocity_ned():
        p = pv.position
        err = math.dist((p.north_m, p.east_m, p.down_m), (n, e, d))
        if err <= tol:
            return err
        if time.monotonic() > end:
            raise ScriptError(f"offboard setpoint ({n:.1f}, {e:.1f}, {d:.1f}) not reached within {timeout:g} s "
                              f"(error {err:.2f} m)")
    return math.inf


async def main(args) -> int:
    url = resolve_url(args)
    print(f"connecting to {url} ...")
    async with connected(url, args.connect_timeout) as (_, drone):
        tel, act, off = TelemetryAsync(drone), ActionAsync(drone), OffboardAsync(drone)
        print("waiting for the vehicle to be healthy ...")
        await wait_healthy(tel, args.timeout)
        print(f"arming and taking off to {args.alt:g} m")
        await act.set_takeoff_altitude(args.alt)
        await act.arm()
        await act.takeoff()
        await wait_in_air(tel, args.timeout)
        await wait_altitude(tel, args.alt, 0.3, args.timeout)
        await asyncio.sleep(1.0)

        pv = await tel.position_velocity_ned()
        n0, e0, d0 = pv.position.north_m, pv.position.east_m, pv.position.down_m
        print(f"offboard: start at NED ({n0:.1f}, {e0:.1f}, {d0:.1f})")
        await off.set_position_ned(PositionNedYaw(n0, e0, d0, 0.0))   # a setpoint must stream before start
        await off.start()
        s = args.side
        for dn, de in ((s, 0.0), (s, s), (0.0, s), (0.0, 0.0)):
            target = (n0 + dn, e0 + de, d0, 0.0)
            err = await goto_ned(tel, off, target, args.tolerance, args.timeout)
            print(f"  reached ({target[0]:.1f}, {target[1]:.1f}, {target[2]:.1f}) within {err:.2f} m")
            await asyncio.sleep(args.hold)
        print("offboard stop")
        await off.stop()
        await land_and_wait_disarmed(act, tel, args.timeout * 2)
    return 0


def parse_args(argv=None):
    ap = ArgumentParser(prog="python -m gcs_scripts.offboard_square", description=__doc__.splitlines()[0])
    add_connection_args(ap)
    ap.add_argument("--side", type=float, default=10.0, help="side of the square, m")
    ap.add_argument("--alt", type=float, default=5.0, help="altitude above home, m")
    ap.add_argument("--tolerance", type=float, default=0.5, help="corner reached within this distance, m")
    ap.add_argument("--hold", type=float, default=1.0, help="wall seconds to stay at each corner")
    ap.add_argument("--timeout", type=float, default=60.0, help="wall seconds allowed per step")
    args = ap.parse_args(argv)
    return args


if __name__ == "__main__":
    sys.exit(run(main, parse_args()))
