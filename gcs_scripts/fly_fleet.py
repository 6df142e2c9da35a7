"""Plan and fly one mission per vehicle of a fleet at once, plot all tracks, report vehicle proximity.

    python -m sitl --count 3 --world sitl/worlds/demo_forest.json --speed 2        # terminal 1
    python -m gcs_scripts.fly_fleet --world sitl/worlds/demo_forest.json --count 3  # terminal 2

Vehicle k of a fleet started with ``--instance N --count K`` is on ``udpin://127.0.0.1:14540+N+k`` (or on the
k-th ``--url``, given once per vehicle, e.g. for a fleet on another host or with its own ``--api-target``).  For
each vehicle, concurrently: connect (MAVSDK), wait until healthy, read its home (its actual spawn point,
converted to the world's ENU frame with ``--home``, the fleet's shared ENU origin = the SITL's ``--home``),
plan with RRT* (``gcs_scripts.planning.plan``) from above the home to its own goal (the world's goal for
vehicle 0, free points around it for the others) in its own altitude layer (``--alt-base + k *
--alt-step``), turn the path into a mission (``path_to_mission``), fly it and land at the goal.

Every vehicle's track (global position -> world ENU) is recorded; at the end a PNG with all tracks
(top view with the obstacles, and altitude over time) is written, and the minimum distance between any two
vehicles is printed, with any "Proximity" STATUSTEXT the vehicles themselves raised (they watch each
other's ground truth on the zenoh bus and report another vehicle within 1 m).  Exit status 1 if a vehicle
failed, crashed, or two vehicles came closer than ``--min-separation``.
"""
from __future__ import annotations

import argparse
import asyncio
import contextlib
import math
import sys
import time

import numpy as np

from .common import (ArgumentParser, ScriptError, connected, retry_on_timeout, run, url_for_instance, wait_disarmed,
                     wait_healthy, wait_until)
from .planning.corridor import flight_margin

DEFAULT_HOME = (47.397742, 8.545594, 488.0)


def parse_home(text: str):
    try:
        lat, lon, alt = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"--home {text!r}: expected LAT,LON,ALT_AMSL") from None
    return lat, lon, alt


def goal_points(world, count: int, spacing: float = 4.0, clearance: float | None = None):
    """The world's goal for vehicle 0, then free points of rings around it (same rule as the spawn points),
    ``clearance`` m from the obstacles (default the world's safety radius; the fleet passes safety + margin)."""
    from sitl.world import ring_offsets
    g0 = [float(v) for v in world.goal]
    pts = [g0]
    for de, dn in ring_offsets(spacing, 64 * count):
        if len(pts) >= count:
            break
        p = [g0[0] + de, g0[1] + dn, g0[2]]
        inner = all(world.bounds[c] + 2.0 <= p[c] <= world.bounds[c + 3] - 2.0 for c in (0, 1))
        if inner and world.contains(np.array(p)) and world.points_clear(np.array(p), world.safety_radius if clearance is None else clearance)[0] \
                and all(math.hypot(p[0] - q[0], p[1] - q[1]) >= spacing * 0.99 for q in pts):
            pts.append(p)
    if len(pts) < count:
        raise ScriptError(f"only {len(pts)} free goal points near the world's goal for {count} vehicles")
    return pts


def layer_altitude(world, k: int, base: float, step: float) -> float:
    zmin, zmax = float(world.bounds[2]), float(world.bounds[5])
    alt = base + k * step
    if not (zmin + 0.5 <= alt <= zmax - 0.5):
        raise ScriptError(f"vehicle {k}: altitude layer {alt:g} m is outside the world's bounds {zmin:g}..{zmax:g} m")
    return alt


class Vehicle:
    def __init__(self, k: int, instance: int, url: str | None = None):
        self.k = k
        self.instance = instance
        self.sysid = instance + 1
        self.url = url_for_instance(instance) if url is None else url
        self.track: list[tuple[float, float, float, float]] = []   # (wall s, e, n, u) in world ENU
        self.status: list[str] = []
        self.in_air = False
        self.path = None
        self.start = self.goal = None
        self.error: str | None = None
        self.done = False
        self.recording = False        # from "healthy" on (before that the global position is not valid)

    def say(self, text: str) -> None:
        print(f"[vehicle {self.k} sysid {self.sysid}] {text}", flush=True)


async def _record(v: Vehicle, tel, origin) -> None:
    from gcs_scripts.planning.mission import lla_to_enu

    async def pos():
        async for p in tel.subscribe_position():
            if v.recording and all(math.isfinite(x) for x in (p.latitude_deg, p.longitude_deg, p.absolute_altitude_m)):
                e, n, u = lla_to_enu(*origin, p.latitude_deg, p.longitude_deg, p.absolute_altitude_m)
                v.track.append((time.monotonic(), e, n, u))

    async def text():
        async for s in tel.subscribe_status_text():
            v.status.append(s.text)
            if "proximity" in s.text.lower() or "crash" in s.text.lower():
                v.say(f"STATUSTEXT: {s.text}")

    async def air():
        async for a in tel.subscribe_in_air():
            v.in_air = bool(a)
    await asyncio.gather(pos(), text(), air())


def plan_layer(world, start, goal, args, k: int):
    """A flyable plan from ``start`` to ``goal`` with the flight margin, as ``fly_planned_mission`` plans.

    :func:`gcs_scripts.planning.flyable.plan_flyable` with ``--margin`` (default
    :func:`~gcs_scripts.planning.corridor.flight_margin`): RRT* keeps the world's safety radius plus the margin,
    the flown corridor is checked (and repaired or refused).  The path is flattened into the vehicle's layer when
    the flat path's corridor passes the same check.

    Parameters
    ----------
    world : World
        Obstacles and safety radius (its own ``start`` is not used).
    start, goal : sequence of 3 float
        Start (above the vehicle's home) and goal, world ENU, m.
    args : argparse.Namespace
        ``plan_time`` (s), ``seed``, ``margin`` (m or None), ``speed`` (cruise, m/s).
    k : int
        Vehicle index (the planner seed is ``seed + k``).

    Returns
    -------
    tuple of (ndarray, float)
        The path (world ENU, m, start first) and the flight margin, m.

    Raises
    ------
    ScriptError
        No flyable plan (the one-line reason).
    """
    import copy

    from gcs_scripts.planning.corridor import check_corridor, corner_parameters_for
    from gcs_scripts.planning.flyable import PlanRefused, plan_flyable
    w = copy.copy(world)
    w.start = np.asarray(start, float).reshape(3)
    try:
        fp = plan_flyable(w, goal, args.plan_time, args.seed + k, margin_m=args.margin, cruise_speed=args.speed)
    except PlanRefused as e:
        raise ScriptError(f"vehicle {k}: no flyable plan: {e}") from None
    flat = np.asarray([[p[0], p[1], start[2]] for p in fp.result.path], float)   # stay in the layer if flyable
    corners = corner_parameters_for(flat, w, margin_m=fp.margin_m, cruise_speed=args.speed)
    if check_corridor(w, flat, corners, margin_m=fp.margin_m).ok:
        return flat, fp.margin_m
    return np.asarray(fp.result.path, float), fp.margin_m


async def fly_one(v: Vehicle, args, world, goal, alt: float) -> None:
    from mavsdk.asyncio.plugins.action import ActionAsync
    from mavsdk.asyncio.plugins.mission import MissionAsync, MissionItem, MissionPlan
    from mavsdk.asyncio.plugins.telemetry import TelemetryAsync

    from gcs_scripts.planning import mission as pm
    origin = args.home
    async with connected(v.url, args.connect_timeout) as (_, drone):
        tel, act, mis = TelemetryAsync(drone), ActionAsync(drone), MissionAsync(drone)
        with contextlib.suppress(Exception):
            await tel.set_rate_position(10.0)
        rec = asyncio.create_task(_record(v, tel, origin))
        try:
            v.say(f"connected on {v.url}; waiting for health")
            await wait_healthy(tel, args.timeout)
            v.recording = True
            home = await tel.home()
            e, n, _ = pm.lla_to_enu(*origin, home.latitude_deg, home.longitude_deg, home.absolute_altitude_m)
            v.start = [e, n, alt]
            v.goal = [goal[0], goal[1], alt]
            v.say(f"home at world ENU ({e:.1f}, {n:.1f}); layer {alt:g} m; goal ({goal[0]:.1f}, {goal[1]:.1f})")
            path, margin = await asyncio.to_thread(plan_layer, world, v.start, v.goal, args, v.k)
            v.path = path.tolist()
            items = pm.path_to_mission(path, origin, world=world, cruise_speed=args.speed, takeoff=False,
                                       end_action=None, safety_radius=world.safety_radius + margin)
            plan_items = [MissionItem(latitude_deg=it.lat, longitude_deg=it.lon, relative_altitude_m=it.rel_alt,
                                      speed_m_s=it.speed, is_fly_through=it.fly_through,
                                      acceptance_radius_m=it.acceptance_radius) for it in items]
            # first item: straight above home (vertical climb into the layer before going anywhere)
            plan_items[0] = MissionItem(latitude_deg=home.latitude_deg, longitude_deg=home.longitude_deg,
                                        relative_altitude_m=alt, speed_m_s=args.speed, is_fly_through=False,
                                        acceptance_radius_m=1.0)
            length = float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())
            v.say(f"path {length:.1f} m (flight margin {margin:.2f} m), {len(plan_items)} waypoints; uploading")
            await mis.set_return_to_launch_after_mission(False)
            await mis.upload_mission(MissionPlan(plan_items))
            await asyncio.sleep(args.stagger * v.k)
            await retry_on_timeout(act.arm, say=v.say)
            await retry_on_timeout(mis.start_mission, say=v.say)
            v.say("mission started")
            await wait_until(mis.is_mission_finished, args.timeout * 5, "the mission to finish", poll=0.3)
            v.say("at the goal; landing")
            await retry_on_timeout(act.land, say=v.say)
            await wait_disarmed(tel, args.timeout * 2)
            v.say("landed and disarmed")
            v.done = True
        finally:
            await asyncio.sleep(0.3)
            rec.cancel()
            await asyncio.gather(rec, return_exceptions=True)


def min_separation(vehicles, dt: float = 0.1):
    """(distance, time, i, j) of the closest approach between any two recorded tracks (linear interpolation)."""
    best = (math.inf, None, None, None)
    tr = [np.asarray(v.track, float) for v in vehicles]
    for i in range(len(tr)):
        for j in range(i + 1, len(tr)):
            a, b = tr[i], tr[j]
            if len(a) < 2 or len(b) < 2:
                continue
            t0, t1 = max(a[0, 0], b[0, 0]), min(a[-1, 0], b[-1, 0])
            if t1 <= t0:
                continue
            ts = np.arange(t0, t1, dt)
            pa = np.stack([np.interp(ts, a[:, 0], a[:, c]) for c in (1, 2, 3)], 1)
            pb = np.stack([np.interp(ts, b[:, 0], b[:, c]) for c in (1, 2, 3)], 1)
            d = np.linalg.norm(pa - pb, axis=1)
            m = int(np.argmin(d))
            if d[m] < best[0]:
                best = (float(d[m]), float(ts[m]), i, j)
    return best


def plot(vehicles, world, path: str, t0: float, closest) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle, Rectangle
    fig, (ax, az) = plt.subplots(1, 2, figsize=(14, 6.5), gridspec_kw={"width_ratios": [1.2, 1]})
    b = world.bounds
    for c in world.to_dict().get("obstacles", []):
        if c.get("type") == "cylinder":
            ax.add_patch(Circle(c["center"], c["radius"], color="0.6"))
        elif c.get("type") == "box":
            (x0, y0, _), (x1, y1, _) = c["min"], c["max"]
            ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, color="0.75"))
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for v in vehicles:
        col = colors[v.k % len(colors)]
        T = np.asarray(v.track, float)
        if v.path:
            P = np.asarray(v.path, float)
            ax.plot(P[:, 0], P[:, 1], "--", color=col, lw=0.8, alpha=0.6)
        if len(T):
            ax.plot(T[:, 1], T[:, 2], "-", color=col, lw=1.6, label=f"vehicle {v.k} (sysid {v.sysid})")
            ax.plot(T[0, 1], T[0, 2], "o", color=col)
            az.plot(T[:, 0] - t0, T[:, 3], color=col, label=f"vehicle {v.k}")
        if v.goal:
            ax.plot(v.goal[0], v.goal[1], "*", color=col, ms=12)
    d, tc, i, j = closest
    if tc is not None:
        az.axvline(tc - t0, color="r", lw=0.8, ls=":")
        ax.set_title(f"fleet tracks (ENU); closest approach {d:.2f} m (vehicles {i} and {j})")
    else:
        ax.set_title("fleet tracks (ENU)")
    ax.set_xlim(b[0], b[3])
    ax.set_ylim(b[1], b[4])
    ax.set_aspect("equal")
    ax.set_xlabel("east [m]")
    ax.set_ylabel("north [m]")
    ax.legend(loc="upper left", fontsize=8)
    az.set_xlabel("wall time [s]")
    az.set_ylabel("altitude above home [m]")
    az.grid(True, alpha=0.3)
    az.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


async def main(args) -> int:
    from sitl.world import load_world
    try:
        world = load_world(args.world)
    except (OSError, ValueError) as e:
        raise ScriptError(str(e)) from None
    margin = flight_margin() if args.margin is None else args.margin
    goals = goal_points(world, args.count, clearance=world.safety_radius + margin)
    urls = args.url or [None] * args.count
    vehicles = [Vehicle(k, args.instance + k, urls[k]) for k in range(args.count)]
    alts = [layer_altitude(world, k, args.alt_base, args.alt_step) for k in range(args.count)]
    t0 = time.monotonic()
    results = await asyncio.gather(*(fly_one(v, args, world, goals[v.k], alts[v.k]) for v in vehicles),
                                   return_exceptions=True)
    from .common import describe_error
    for v, r in zip(vehicles, results):
        if isinstance(r, BaseException):
            v.error = describe_error(r)
            v.say(f"FAILED: {v.error}")
    closest = min_separation(vehicles)
    plot(vehicles, world, args.png, t0, closest)
    print(f"tracks written to {args.png}")
    d, tc, i, j = closest
    if tc is not None:
        print(f"minimum distance between vehicles: {d:.2f} m (vehicles {i} and {j}, t={tc - t0:.1f} s)")
    prox = [(v.k, s) for v in vehicles for s in v.status if "proximity" in s.lower()]
    for k, s in prox:
        print(f"vehicle {k} reported: {s}")
    crashed = [(v.k, s) for v in vehicles for s in v.status if "crash" in s.lower()]
    for k, s in crashed:
        print(f"vehicle {k} reported: {s}")
    ok = all(v.done for v in vehicles) and not crashed and not (d < args.min_separation)
    if d < args.min_separation:
        print(f"COLLISION RISK: vehicles {i} and {j} came within {d:.2f} m (< {args.min_separation:g} m)")
    print("fleet mission " + ("complete" if ok else "FAILED"))
    return 0 if ok else 1


def parse_args(argv=None):
    ap = ArgumentParser(prog="python -m gcs_scripts.fly_fleet", description=__doc__.splitlines()[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    ap.add_argument("--world", required=True, help="the world JSON the fleet was started with")
    ap.add_argument("--count", type=int, default=None, help="vehicles (default 3, or one per --url)")
    ap.add_argument("--instance", type=int, default=0, help="instance of vehicle 0 (python -m sitl --instance)")
    ap.add_argument("--url", action="append", default=None, metavar="URL",
                    help="MAVSDK connection URL of the next vehicle (repeat once per vehicle, in order; default "
                         "udpin://127.0.0.1:14540+N+k); the system id shown is still --instance + k + 1")
    ap.add_argument("--home", type=parse_home, default=DEFAULT_HOME,
                    help="the fleet's --home (ENU origin of the world), LAT,LON,ALT_AMSL")
    ap.add_argument("--alt-base", type=float, default=4.0, help="altitude layer of vehicle 0, m above home")
    ap.add_argument("--alt-step", type=float, default=3.0, help="altitude between the layers, m")
    ap.add_argument("--speed", type=float, default=4.0, help="cruise speed, m/s")
    ap.add_argument("--plan-time", type=float, default=2.0, help="RRT* time budget per vehicle, s")
    ap.add_argument("--margin", type=float, default=None,
                    help="flight margin added to the world's safety radius, m (default: the measured one, as "
                         "fly_planned_mission)")
    ap.add_argument("--stagger", type=float, default=1.0, help="wall seconds between the vehicles' starts")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--min-separation", type=float, default=1.0, help="fail if two vehicles come closer, m")
    ap.add_argument("--png", default="fleet_tracks.png", help="output plot")
    ap.add_argument("--timeout", type=float, default=60.0, help="wall seconds allowed per step")
    ap.add_argument("--connect-timeout", type=float, default=30.0)
    ap.add_argument("--verbose", action="store_true", help="show MAVSDK's own log lines")
    args = ap.parse_args(argv)
    if args.count is None:
        args.count = len(args.url) if args.url else 3
    if args.url and len(args.url) != args.count:
        ap.error(f"--url given {len(args.url)} times for --count {args.count}: give one per vehicle")
    if args.count < 1:
        ap.error("--count must be >= 1")
    if args.margin is not None and not (args.margin >= 0 and math.isfinite(args.margin)):
        ap.error(f"--margin must be >= 0, got {args.margin}")
    return args


if __name__ == "__main__":
    sys.exit(run(main, parse_args()))
