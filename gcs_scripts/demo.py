"""The demo: start the SITL in the demo forest, plan a path with RRT*, fly it with MAVSDK, plot it.

    python -m gcs_scripts.demo [--instance 7] [--speed 4] [--time-budget 1.0] [--seed 1] [--out out]

Starts ``python -m sitl --world sitl/worlds/demo_forest.json --speed 4 --instance 7 --quiet``, runs the
fly_planned_mission flow against udpin://127.0.0.1:14540+instance, writes the PNG, the .plan and the track
to ./out, and stops the SITL (SIGINT) whatever happens.
"""
from __future__ import annotations

import asyncio
import os
import signal
import subprocess
import sys
import tempfile

from sitl.world import WorldError, load_world

from . import fly_planned_mission as fpm
from .common import ArgumentParser, ScriptError, describe_error, url_for_instance

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DEMO_WORLD = os.path.join(ROOT, "sitl", "worlds", "demo_forest.json")


def start_sitl(world: str, speed: float, instance: int, log_path: str) -> subprocess.Popen:
    cmd = [sys.executable, "-m", "sitl", "--world", world, "--speed", f"{speed:g}", "--instance", str(instance),
           "--quiet"]
    print(f"starting the SITL: {' '.join(cmd[1:])}  (log {log_path})")
    log = open(log_path, "wb")
    try:
        return subprocess.Popen(cmd, cwd=ROOT, stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT,
                                start_new_session=True)
    finally:
        log.close()


def stop_sitl(proc: subprocess.Popen) -> None:
    if proc.poll() is not None:
        return
    for sig, wait_s in ((signal.SIGINT, 10.0), (signal.SIGTERM, 5.0), (signal.SIGKILL, 5.0)):
        try:
            proc.send_signal(sig)
            proc.wait(wait_s)
            return
        except subprocess.TimeoutExpired:
            continue
        except ProcessLookupError:
            return


async def fly_while_running(proc: subprocess.Popen, args, world):
    """Run the flight; give up at once if the SITL process dies."""
    flight = asyncio.create_task(fpm.fly(url_for_instance(args.instance), world, None, args.time_budget, args.seed,
                                         args.out, connect_timeout=30.0, timeout=args.timeout))
    while not flight.done():
        if proc.poll() is not None:
            flight.cancel()
            await asyncio.gather(flight, return_exceptions=True)
            raise ScriptError(f"the SITL exited early with status {proc.returncode}")
        await asyncio.sleep(0.2)
    return flight.result()


def tail(path: str, n: int = 5) -> str:
    try:
        with open(path, errors="replace") as f:
            return " | ".join(line.strip() for line in f.readlines()[-n:])
    except OSError:
        return ""


def main(argv=None) -> int:
    ap = ArgumentParser(prog="python -m gcs_scripts.demo", description=__doc__.splitlines()[0])
    ap.add_argument("--world", default=DEMO_WORLD, help="world JSON (default: the demo forest)")
    ap.add_argument("--instance", type=int, default=7, help="SITL instance (MAVSDK on udp 14540+N)")
    ap.add_argument("--speed", type=float, default=4.0, help="SITL speed factor")
    ap.add_argument("--time-budget", type=float, default=1.0, help="RRT* planning time, s")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--out", default="out", help="output directory (default ./out)")
    ap.add_argument("--timeout", type=float, default=600.0, help="wall seconds allowed for the flight")
    ap.add_argument("--verbose", action="store_true", help="show MAVSDK's own log lines")
    args = ap.parse_args(argv)
    try:
        world = load_world(args.world)
    except WorldError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    os.makedirs(args.out, exist_ok=True)
    log_path = os.path.join(args.out, "sitl.log") if os.access(args.out, os.W_OK) else \
        os.path.join(tempfile.gettempdir(), "demo_sitl.log")
    proc = start_sitl(args.world, args.speed, args.instance, log_path)
    try:
        r = asyncio.run(fly_while_running(proc, args, world))
    except KeyboardInterrupt:
        print("error: interrupted", file=sys.stderr)
        return 130
    except Exception as e:
        extra = f" (SITL log: {tail(log_path)})" if proc.poll() is not None else ""
        print(f"error: {describe_error(e)}{extra}", file=sys.stderr)
        return 1
    finally:
        stop_sitl(proc)
        print(f"SITL stopped (exit status {proc.returncode})")
    fpm.summarize(r)
    err = fpm.check(r)
    if err:
        print(f"error: {err}", file=sys.stderr)
        return 1
    print(f"\ndemo done: the plot is {os.path.abspath(r.files['png'])}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
