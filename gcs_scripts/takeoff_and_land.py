"""Take off to an altitude, hold a few seconds, land and wait until disarmed.

    python -m gcs_scripts.takeoff_and_land [--url URL | --instance N] [--alt 5] [--hold 3]
"""
from __future__ import annotations

import asyncio
import sys

from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync

from .common import (ArgumentParser, add_connection_args, connected, land_and_wait_disarmed, resolve_url, run,
                     wait_altitude, wait_healthy, wait_in_air)


async def main(args) -> int:
    url = resolve_url(args)
    print(f"connecting to {url} ...")
    async with connected(url, args.connect_timeout) as (_, drone):
        tel, act = TelemetryAsync(drone), ActionAsync(drone)
        print("waiting for the vehicle to be healthy (global position, home, armable) ...")
        await wait_healthy(tel, args.timeout)
        print(f"arming and taking off to {args.alt:g} m")
        await act.set_takeoff_altitude(args.alt)
        await act.arm()
        await act.takeoff()
        await wait_in_air(tel, args.timeout)
        p = await wait_altitude(tel, args.alt, 0.5, args.timeout)
        print(f"at {p.relative_altitude_m:.2f} m; holding {args.hold:g} s")
        await asyncio.sleep(args.hold)
        await land_and_wait_disarmed(act, tel, args.timeout * 2)
    return 0


def parse_args(argv=None):
    ap = ArgumentParser(prog="python -m gcs_scripts.takeoff_and_land", description=__doc__.splitlines()[0])
    add_connection_args(ap)
    ap.add_argument("--alt", type=float, default=5.0, help="takeoff altitude above home, m")
    ap.add_argument("--hold", type=float, default=3.0, help="wall seconds to hover before landing")
    ap.add_argument("--timeout", type=float, default=60.0, help="wall seconds allowed for each step")
    args = ap.parse_args(argv)
    return args


if __name__ == "__main__":
    sys.exit(run(main, parse_args()))
