"""A live terminal view of the vehicle's telemetry, refreshed about twice a second.

    python -m gcs_scripts.telemetry_monitor [--url URL | --instance N] [--duration S]
"""
from __future__ import annotations

import asyncio
import contextlib
import math
import sys
import time

from mavsdk.asyncio.plugins.mission_raw import MissionRawAsync
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync

from .common import ArgumentParser, add_connection_args, connected, resolve_url, run

STREAMS = ("flight_mode", "armed", "in_air", "position", "position_velocity_ned", "attitude_euler", "battery",
           "gps_info", "status_text")


def fmt(v, spec=".1f", unit=""):
    return "--" if v is None or (isinstance(v, float) and not math.isfinite(v)) else f"{v:{spec}}{unit}"


def render(latest: dict, progress, elapsed: float, url: str) -> list[str]:
    g = latest.get
    pos, pv, att, bat, gps, st = (g(k) for k in ("position", "position_velocity_ned", "attitude_euler", "battery",
                                                 "gps_info", "status_text"))
    mode = g("flight_mode")
    lines = [f"telemetry {url}   t+{elapsed:5.1f} s",
             f"  mode      {mode.name if mode is not None else '--':<18} armed {fmt(g('armed'), '')!s:<6} "
             f"in_air {fmt(g('in_air'), '')}"]
    if pos:
        lines.append(f"  position  lat {pos.latitude_deg:.7f}  lon {pos.longitude_deg:.7f}  "
                     f"rel alt {fmt(pos.relative_altitude_m, '.2f', ' m')}  "
                     f"AMSL {fmt(pos.absolute_altitude_m, '.1f', ' m')}")
    else:
        lines.append("  position  --")
    if pv:
        p, v = pv.position, pv.velocity
        lines.append(f"  NED       N {p.north_m:7.2f}  E {p.east_m:7.2f}  D {p.down_m:7.2f} m   "
                     f"v {v.north_m_s:5.2f} {v.east_m_s:5.2f} {v.down_m_s:5.2f} m/s")
    else:
        lines.append("  NED       --")
    lines.append(f"  attitude  roll {fmt(att and att.roll_deg, '6.1f')}  "
                 f"pitch {fmt(att and att.pitch_deg, '6.1f')}  yaw {fmt(att and att.yaw_deg, '6.1f')} deg")
    lines.append(f"  battery   {fmt(bat and bat.voltage_v, '.2f', ' V')}  "
                 f"{fmt(bat and bat.remaining_percent, '.0f', ' %')}")
    lines.append(f"  GPS       fix {gps.fix_type.name if gps else '--'}  satellites {gps.num_satellites if gps else '--'}")
    lines.append(f"  mission   {f'{progress.current}/{progress.total}' if progress else '--'}")
    lines.append(f"  status    {f'[{st.type.name}] {st.text}' if st else '--'}")
    return lines


async def pump(tel, name: str, latest: dict) -> None:
    async for v in getattr(tel, "subscribe_" + name)():
        latest[name] = v


async def main(args) -> int:
    url = resolve_url(args)
    print(f"connecting to {url} ...")
    async with connected(url, args.connect_timeout) as (_, drone):
        tel, raw = TelemetryAsync(drone), MissionRawAsync(drone)
        latest: dict = {}
        state = {"progress": None}

        async def progress():
            async for p in raw.subscribe_mission_progress():
                state["progress"] = p
        tasks = [asyncio.create_task(pump(tel, n, latest)) for n in STREAMS] + [asyncio.create_task(progress())]
        tty = sys.stdout.isatty()
        t0 = time.monotonic()
        shown = 0
        try:
            while args.duration is None or time.monotonic() - t0 < args.duration:
                lines = render(latest, state["progress"], time.monotonic() - t0, url)
                if tty:
                    out = ("\x1b[%dF" % shown if shown else "") + "".join(l + "\x1b[K\n" for l in lines)
                    sys.stdout.write(out)
                    shown = len(lines)
                else:
                    sys.stdout.write("\n".join(lines) + "\n\n")
                sys.stdout.flush()
                await asyncio.sleep(1.0 / args.rate)
        finally:
            for t in tasks:
                t.cancel()
            with contextlib.suppress(Exception):
                await asyncio.gather(*tasks, return_exceptions=True)
    return 0


def parse_args(argv=None):
    ap = ArgumentParser(prog="python -m gcs_scripts.telemetry_monitor", description=__doc__.splitlines()[0])
    add_connection_args(ap)
    ap.add_argument("--duration", type=float, default=None,
                    help="exit after this many seconds (default: run until Ctrl-C)")
    ap.add_argument("--rate", type=float, default=2.0, help="refresh rate, Hz")
    args = ap.parse_args(argv)
    return args


if __name__ == "__main__":
    sys.exit(run(main, parse_args()))
