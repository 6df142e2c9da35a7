"""Upload and fly a waypoint mission, then return to launch (or land, or hold).

    python -m gcs_scripts.fly_mission --waypoints "20,0,10;20,20,10;0,20,10" [--end rtl|land|hold]
    python -m gcs_scripts.fly_mission --file mission.plan          # a QGroundControl .plan (MissionRaw)

Waypoints are NORTH,EAST,ALT in metres relative to home (ALT above home).
"""
from __future__ import annotations

import argparse
import asyncio
import sys

from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.mission import MissionAsync, MissionItem, MissionPlan
from mavsdk.asyncio.plugins.mission_raw import MissionRawAsync
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync

from gcs_scripts.planning.mission import enu_to_lla

from .common import (ArgumentParser, ScriptError, add_connection_args, connected, resolve_url, run, wait_disarmed,
                     wait_healthy, wait_until)


def parse_waypoints(text: str) -> list[tuple[float, float, float]]:
    out = []
    for k, part in enumerate(p for p in text.split(";") if p.strip()):
        try:
            n, e, a = (float(v) for v in part.split(","))
        except ValueError:
            raise argparse.ArgumentTypeError(f"--waypoints item {k + 1} {part.strip()!r}: expected N,E,ALT") from None
        out.append((n, e, a))
    if not out:
        raise argparse.ArgumentTypeError("--waypoints: no waypoints given")
    return out


async def show_progress(plugin) -> None:
    last = None
    async for p in plugin.subscribe_mission_progress():
        if (p.current, p.total) != last:
            last = (p.current, p.total)
            print(f"  mission progress: {p.current}/{p.total}")


async def main(args) -> int:
    url = resolve_url(args)
    print(f"connecting to {url} ...")
    async with connected(url, args.connect_timeout) as (_, drone):
        tel, act = TelemetryAsync(drone), ActionAsync(drone)
        print("waiting for the vehicle to be healthy ...")
        await wait_healthy(tel, args.timeout)
        home = await tel.home()
        print(f"home {home.latitude_deg:.7f}, {home.longitude_deg:.7f}, {home.absolute_altitude_m:.1f} m AMSL")

        if args.file:
            plugin = MissionRawAsync(drone)
            data = await plugin.import_qgroundcontrol_mission(args.file)
            items = data.mission_items
            if not items:
                raise ScriptError(f"{args.file}: no mission items")
            print(f"uploading {len(items)} items from {args.file} (MissionRaw)")
            await plugin.upload_mission(items)
        else:
            plugin = MissionAsync(drone)
            items = []
            for n, e, alt in args.waypoints:
                lat, lon, _ = enu_to_lla(home.latitude_deg, home.longitude_deg, home.absolute_altitude_m, e, n, alt)
                items.append(MissionItem(latitude_deg=lat, longitude_deg=lon, relative_altitude_m=alt,
                                         speed_m_s=args.speed, is_fly_through=False, acceptance_radius_m=1.0))
            await plugin.set_return_to_launch_after_mission(args.end == "rtl")
            print(f"uploading {len(items)} waypoints (end: {args.end})")
            await plugin.upload_mission(MissionPlan(items))

        print("arming and starting the mission")
        await act.arm()
        progress = asyncio.create_task(show_progress(plugin))
        try:
            await plugin.start_mission()
            await wait_until(plugin.is_mission_finished, args.timeout * 5, "the mission to finish", poll=0.3)
            print("mission finished")
            if args.end == "land":
                print("landing")
                await act.land()
            elif args.end == "rtl" and args.file and items[-1].command not in (20, 21):
                print("returning to launch")      # the .plan has no RTL/LAND item of its own
                await act.return_to_launch()
            if args.end != "hold":
                await wait_disarmed(tel, args.timeout * 3)
                print("landed and disarmed")
        finally:
            progress.cancel()
            await asyncio.gather(progress, return_exceptions=True)
    return 0


def parse_args(argv=None):
    ap = ArgumentParser(prog="python -m gcs_scripts.fly_mission", description=__doc__.splitlines()[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    add_connection_args(ap)
    src = ap.add_mutually_exclusive_group(required=True)
    src.add_argument("--waypoints", type=parse_waypoints, help='"N,E,ALT;N,E,ALT;..." metres relative to home')
    src.add_argument("--file", help="QGroundControl .plan file (uploaded with MissionRaw)")
    ap.add_argument("--end", choices=("rtl", "land", "hold"), default="rtl",
                    help="after the last waypoint: return to launch (default), land there, or hover")
    ap.add_argument("--speed", type=float, default=5.0, help="cruise speed, m/s (waypoint missions)")
    ap.add_argument("--timeout", type=float, default=60.0, help="wall seconds allowed per step")
    args = ap.parse_args(argv)
    return args


if __name__ == "__main__":
    sys.exit(run(main, parse_args()))
