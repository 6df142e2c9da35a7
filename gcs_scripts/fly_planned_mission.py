"""Plan a collision-free path with RRT* through an obstacle world and fly it as a MAVSDK mission.

    python -m gcs_scripts.fly_planned_mission --world sitl/worlds/demo_forest.json [--goal X,Y,Z]
        [--time-budget 1.0] [--seed K] [--url URL | --instance N] [--out DIR]

The SITL must run with the same world (``python -m sitl --world W``): the vehicle then sits on the ground
below the world's start, so its home is the world ENU point (start_x, start_y, 0).  The mission takes off
to the start altitude, flies the planned path and lands at the goal (no RTL: it would fly straight home
through the obstacles).  Written to --out: <name>.png (top and side views: obstacles, RRT* tree, planned
path, flown track), <name>.plan (QGroundControl) and <name>_track.csv.
"""
from __future__ import annotations

import argparse
import asyncio
import csv
import json
import math
import os
import sys
import time
from dataclasses import dataclass, field

import numpy as np
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.mission import MissionAsync, MissionItem, MissionPlan
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync

from gcs_scripts.planning.corridor import DEFAULT_ALLOWANCE, MAX_ACCEPTANCE_M, VEHICLE_RADIUS_M, flight_margin
from gcs_scripts.planning.flyable import PlanRefused, plan_flyable
from gcs_scripts.planning.mission import (MAV_CMD_NAV_TAKEOFF, enu_to_lla, lla_to_enu, path_to_mission,
                                          to_qgc_plan)
from sitl.world import WorldError, load_world

from .common import (ArgumentParser, ScriptError, add_connection_args, connected, describe_error, resolve_url,
                     retry_on_timeout, wait_healthy)

MAV_CMD_NAV_LAND = 21


class UsageError(ValueError):
    """Bad arguments or input files: one line, exit status 2."""


@dataclass
class FlightResult:
    world: object
    plan: object
    home: tuple
    items: list
    track: np.ndarray                   # (N, 3) flown positions (the estimate), world ENU
    track_t: np.ndarray                 # (N,) vehicle time, s
    truth: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))   # (M, 3) true positions, world ENU
    status: list = field(default_factory=list)
    crash: str | None = None
    finished: bool = False
    landed: bool = False
    flight_time_s: float = math.nan     # vehicle seconds from takeoff to touchdown (or to the end)
    wall_s: float = math.nan
    files: dict = field(default_factory=dict)

    @property
    def planned_length(self) -> float:
        return path_len(self.plan.path)

    @property
    def flown_length(self) -> float:
        return path_len(self.track)

    @property
    def min_clearance(self) -> float:
        """Smallest obstacle distance of the vehicle centre, m: on ground truth (HIL_STATE_QUATERNION) when
        the vehicle streams it, else on the estimated track."""
        T = self.truth if len(self.truth) else self.track
        return float(np.min(self.world.distance(T))) if len(T) else math.nan

    @property
    def min_clearance_estimate(self) -> float:
        return float(np.min(self.world.distance(self.track))) if len(self.track) else math.nan

    @property
    def ok(self) -> bool:
        return self.finished and self.crash is None and self.min_clearance >= VEHICLE_RADIUS_M


def path_len(p) -> float:
    p = np.asarray(p, float).reshape(-1, 3)
    return float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum()) if len(p) > 1 else 0.0


def parse_point(text: str) -> list[float]:
    try:
        v = [float(x) for x in text.split(",")]
        if len(v) != 3 or not all(math.isfinite(x) for x in v):
            raise ValueError
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected X,Y,Z (ENU metres), got {text!r}") from None
    return v


# ------------------------------------------------------------------------------------------ planning
def make_plan(world, goal, budget: float, seed: int, margin: float | None = None, cruise_speed: float = 4.0):
    """A flyable RRT* plan (:func:`gcs_scripts.planning.flyable.plan_flyable`): planned with the world's safety
    radius plus the flight margin (default :func:`~gcs_scripts.planning.corridor.flight_margin`), its flown
    corridor checked and repaired.  Returns the PlanResult, with ``stats["margin_m"]`` and ``stats["flyable"]``;
    raises ScriptError("refusing to upload: <reason>") when no flyable mission exists."""
    goal = world.goal if goal is None else np.asarray(goal, float)
    try:
        fp = plan_flyable(world, goal, budget, seed, margin_m=margin, cruise_speed=cruise_speed)
    except PlanRefused as e:
        raise ScriptError(f"refusing to upload: {e}") from None
    res = fp.result
    res.stats["margin_m"] = fp.margin_m
    res.stats["flyable"] = fp
    return res


def build_mission(world, res, home, cruise_speed: float, margin: float | None = None):
    """Planner items (world ENU, lat/lon from the vehicle home at ENU (start_x, start_y, 0)) + a LAND; the
    corners' acceptance radii keep the world's safety radius plus the flight margin (``res.stats["margin_m"]``)."""
    sx, sy = float(world.start[0]), float(world.start[1])
    margin = res.stats.get("margin_m", flight_margin()) if margin is None else margin

    def conv(hl, ho, ha, e, n, u):      # world ENU -> geodetic: home is at (sx, sy, 0)
        return enu_to_lla(hl, ho, ha, e - sx, n - sy, u)

    items = path_to_mission(res.path, home, world=world, cruise_speed=cruise_speed, takeoff=True, end_action=None,
                            converter=conv, safety_radius=world.safety_radius + margin, max_acceptance=MAX_ACCEPTANCE_M)
    mavsdk_items = []
    for it in items:
        takeoff = it.command == MAV_CMD_NAV_TAKEOFF
        mavsdk_items.append(MissionItem(
            latitude_deg=it.lat, longitude_deg=it.lon, relative_altitude_m=it.rel_alt, speed_m_s=it.speed,
            is_fly_through=it.fly_through, acceptance_radius_m=it.acceptance_radius,
            vehicle_action=MissionItem.VehicleAction.TAKEOFF if takeoff else MissionItem.VehicleAction.NONE))
    last = items[-1]
    mavsdk_items.append(MissionItem(latitude_deg=last.lat, longitude_deg=last.lon, relative_altitude_m=last.rel_alt,
                                    speed_m_s=min(cruise_speed, 2.0), is_fly_through=False,
                                    vehicle_action=MissionItem.VehicleAction.LAND))
    return items, mavsdk_items


def qgc_plan(items, home, cruise_speed: float) -> dict:
    d = to_qgc_plan(items, home, cruise_speed=cruise_speed, firmware_type=12)
    last = items[-1]
    d["mission"]["items"].append({"AMSLAltAboveTerrain": None, "Altitude": 0.0, "AltitudeMode": 1,
                                  "autoContinue": True, "command": MAV_CMD_NAV_LAND,
                                  "doJumpId": len(d["mission"]["items"]) + 1, "frame": 3,
                                  "params": [0.0, 0.0, 0.0, None, float(last.lat), float(last.lon), 0.0],
                                  "type": "SimpleItem"})
    return d


# ------------------------------------------------------------------------------------------ flying
class Recorder:
    """Background telemetry: global position -> world ENU track (with vehicle time), status texts, state."""

    def __init__(self, tel, home, origin):
        self.tel, self.home, self.origin = tel, home, origin
        self.pts: list = []
        self.t: list = []
        self.truth: list = []
        self._truth0 = None
        self.status: list[str] = []
        self.vehicle_s = math.nan
        self.armed = None
        self.in_air = None
        self.t_airborne = None
        self.t_touchdown = None
        self._tasks = []

    async def start(self):
        for setter, hz in ((self.tel.set_rate_position, 10.0), (self.tel.set_rate_attitude_euler, 10.0),
                           (self.tel.set_rate_ground_truth, 25.0)):
            try:
                await setter(hz)
            except Exception:
                pass
        self._tasks = [asyncio.create_task(f()) for f in (self._pos, self._clock, self._text, self._armed,
                                                            self._air, self._truth)]

    async def stop(self):
        for t in self._tasks:
            t.cancel()
        await asyncio.gather(*self._tasks, return_exceptions=True)

    async def _pos(self):
        hl, ho, ha = self.home
        async for p in self.tel.subscribe_position():
            if not (math.isfinite(p.latitude_deg) and math.isfinite(p.relative_altitude_m)):
                continue
            e, n, _ = lla_to_enu(hl, ho, ha, p.latitude_deg, p.longitude_deg, ha)
            self.pts.append((e + self.origin[0], n + self.origin[1], p.relative_altitude_m))
            self.t.append(self.vehicle_s)

    async def _truth(self):
        """HIL_STATE_QUATERNION (the simulator's truth; PX4 SITL streams it on request): world ENU, referenced
        to the first sample, taken on the ground at the world's start (x, y, 0)."""
        async for g in self.tel.subscribe_ground_truth():
            if not (math.isfinite(g.latitude_deg) and math.isfinite(g.absolute_altitude_m)):
                continue
            if self._truth0 is None:
                self._truth0 = (g.latitude_deg, g.longitude_deg, g.absolute_altitude_m)
            e, n, u = lla_to_enu(*self._truth0, g.latitude_deg, g.longitude_deg, g.absolute_altitude_m)
            self.truth.append((e + self.origin[0], n + self.origin[1], u))

    async def _clock(self):
        async for a in self.tel.subscribe_attitude_euler():
            if a.timestamp_us:
                self.vehicle_s = a.timestamp_us / 1e6

    async def _text(self):
        async for s in self.tel.subscribe_status_text():
            self.status.append(s.text)
            print(("\n" if sys.stdout.isatty() else "") + f"  vehicle: [{s.type.name}] {s.text}", flush=True)

    async def _armed(self):
        async for a in self.tel.subscribe_armed():
            self.armed = a

    async def _air(self):
        async for a in self.tel.subscribe_in_air():
            if a and not self.in_air and self.t_airborne is None:
                self.t_airborne = self.vehicle_s
            if self.in_air and not a:
                self.t_touchdown = self.vehicle_s
            self.in_air = a

    def crash(self):
        return next((s for s in self.status if "crash" in s.lower()), None)


def progress_bar(frac: float, width: int = 30) -> str:
    k = int(round(max(0.0, min(1.0, frac)) * width))
    return "[" + "#" * k + "." * (width - k) + "]"


class Refused(ScriptError):
    """No upload: the mission is not flyable or its rehearsal failed (one line, exit status 1)."""


def describe_margin(world, margin: float | None) -> str:
    """The line printed about the flight margin (``margin`` None: the measured default)."""
    m = flight_margin() if margin is None else margin
    if margin is None:
        a = DEFAULT_ALLOWANCE
        how = (f"vehicle radius {VEHICLE_RADIUS_M:g} + tracking allowance {a.horizontal_m:.2f} m (cross-track "
               f"{a.cross_track_m:g} + estimator {a.estimator_m:g}, measured; --margin to override)")
    else:
        how = "--margin"
    return (f"flight margin {m:.2f} m ({how}): planning clearance {world.safety_radius + m:.2f} m "
            f"(world safety radius {world.safety_radius:g} m)")


async def rehearsal_gate(world, home, mitems, rehearse: dict) -> None:
    """Run the rehearsal campaign (``rehearse``: runs, seed, wind, gusts, workers, scheduler, thresholds,
    fly_anyway) and raise :class:`Refused` on a no-go unless ``fly_anyway``."""
    from gcs_scripts.rehearsal import ProgressBar
    from gcs_scripts.rehearsal_gate import GateThresholds, judge, rehearse_items
    n = int(rehearse["runs"])
    print(f"rehearsing the mission: {n} in-process flights (wind {rehearse.get('wind', (0, 0))} m/s, gusts "
          f"{rehearse.get('gusts', (0, 0))} m/s) before uploading ...", flush=True)
    kw = {k: rehearse[k] for k in ("seed", "wind", "gusts", "workers", "scheduler") if k in rehearse}
    result = await asyncio.get_running_loop().run_in_executor(
        None, lambda: rehearse_items(mitems, home, world, n, progress=ProgressBar(), **kw))
    verdict = judge(result, rehearse.get("thresholds") or GateThresholds())
    for line in verdict.lines:
        print(line)
    if not verdict.go:
        if rehearse.get("fly_anyway"):
            print(f"warning: {verdict.reason}; flying anyway (--fly-anyway)")
        else:
            raise Refused(f"refusing to fly: {verdict.reason} (--fly-anyway to override)")


async def fly(url: str, world, goal=None, budget: float = 1.0, seed: int = 1, out: str = "out",
              cruise_speed: float = 4.0, end: str = "land", connect_timeout: float = 30.0,
              timeout: float = 600.0, name: str | None = None, margin: float | None = None,
              rehearse: dict | None = None) -> FlightResult:
    """The whole flow: connect, plan (with the flight margin; refused when not flyable), rehearse (``rehearse``
    given: see :func:`rehearsal_gate`), upload, fly, record (estimate and ground truth), write the outputs.
    Returns a FlightResult; raises :class:`Refused` (a ScriptError) with a one-line reason before uploading."""
    print(f"connecting to {url} ...")
    async with connected(url, connect_timeout) as (_, drone):
        tel, act, mis = TelemetryAsync(drone), ActionAsync(drone), MissionAsync(drone)
        print("waiting for the vehicle to be healthy ...")
        await wait_healthy(tel, 60.0)
        h = await tel.home()
        home = (h.latitude_deg, h.longitude_deg, h.absolute_altitude_m)
        origin = (float(world.start[0]), float(world.start[1]), 0.0)
        print(f"home {home[0]:.7f}, {home[1]:.7f}, {home[2]:.1f} m AMSL = world ENU ({origin[0]:g}, {origin[1]:g}, 0)")

        g = world.goal if goal is None else np.asarray(goal, float)
        print(describe_margin(world, margin))
        print(f"planning RRT* from {list(map(float, world.start))} to {list(map(float, g))} ({budget:g} s budget) ...")
        try:
            res = await asyncio.get_running_loop().run_in_executor(None, make_plan, world, g, budget, seed, margin,
                                                                   cruise_speed)
        except ScriptError as e:
            raise Refused(str(e)) from None
        fp = res.stats["flyable"]
        for line in fp.log:
            print(f"  {line}")
        print(f"  path {res.cost:.1f} m, {len(res.path)} waypoints, {res.iterations} iterations, "
              f"{len(res.nodes)} tree nodes, first solution after {res.t_first_s:.3f} s")
        n_stop = sum(not c["fly_through"] for c in fp.corners[1:-1])
        print(f"  flown corridor checked: legs >= {fp.check.min_leg_clearance_m:.2f} m from the obstacles, "
              f"{len(fp.corners) - 2 - n_stop} fly-through corners, {n_stop} stops")
        items, mitems = build_mission(world, res, home, cruise_speed)
        if rehearse and rehearse.get("runs", 0) > 0:
            await rehearsal_gate(world, home, mitems, rehearse)

        rec = Recorder(tel, home, origin)
        await rec.start()
        result = FlightResult(world, res, home, items, np.zeros((0, 3)), np.zeros(0))
        t_wall0 = time.monotonic()
        try:
            print(f"uploading {len(mitems)} mission items (takeoff, {len(items) - 1} waypoints, land at the goal)")
            await mis.set_return_to_launch_after_mission(False)
            await mis.clear_mission()
            await mis.upload_mission(MissionPlan(mitems))
            print("arming and starting the mission")
            await retry_on_timeout(act.arm, say=print)
            await retry_on_timeout(mis.start_mission, say=print)
            result.finished, result.landed = await watch(mis, rec, len(mitems), timeout, end)
        finally:
            result.wall_s = time.monotonic() - t_wall0
            await rec.stop()
        result.status, result.crash = list(rec.status), rec.crash()
        result.track = np.asarray(rec.pts, float).reshape(-1, 3)
        result.track_t = np.asarray(rec.t, float)
        result.truth = np.asarray(rec.truth, float).reshape(-1, 3)
        t_end = rec.t_touchdown if rec.t_touchdown is not None else rec.vehicle_s
        if rec.t_airborne is not None:
            result.flight_time_s = t_end - rec.t_airborne
    result.files = write_outputs(result, out, name or (os.path.splitext(os.path.basename(world.source))[0]
                                                       if world.source else "planned_mission"))
    return result


async def watch(mis, rec: Recorder, n_items: int, timeout: float, end: str):
    """Progress bar until the mission is finished and (end == "land") the vehicle is disarmed."""
    tty = sys.stdout.isatty()
    t0 = time.monotonic()
    finished = landed = False
    last_line = ""
    while time.monotonic() - t0 < timeout:
        if rec.crash():
            break
        try:
            p = await mis.mission_progress()
            cur, total = p.current, max(p.total, 1)
        except Exception:
            cur, total = 0, n_items
        if not finished:
            finished = await mis.is_mission_finished()
        z = rec.pts[-1][2] if rec.pts else math.nan
        state = "landed" if finished and rec.armed is False else ("finished, landing" if finished else "flying")
        line = f"  {progress_bar(cur / total)} item {cur}/{total}  alt {z:5.1f} m  {state}"
        if tty:
            print("\r" + line + "\x1b[K", end="", flush=True)
        elif line.split("alt")[0] != last_line.split("alt")[0]:
            print(line, flush=True)
        last_line = line
        if finished and (end != "land" or rec.armed is False):
            landed = rec.armed is False
            break
        if rec.armed is False and rec.t_airborne is not None and not finished:
            break                                  # disarmed in flight without finishing
        await asyncio.sleep(0.25)
    if tty:
        print()
    return finished, landed


# ------------------------------------------------------------------------------------------ outputs
def write_outputs(r: FlightResult, out: str, name: str) -> dict:
    os.makedirs(out, exist_ok=True)
    files = {"plan": os.path.join(out, f"{name}.plan"), "png": os.path.join(out, f"{name}.png"),
             "track": os.path.join(out, f"{name}_track.csv")}
    with open(files["plan"], "w") as f:
        json.dump(qgc_plan(r.items, r.home, cruise_speed=float(r.items[0].speed)), f, indent=2)
        f.write("\n")
    with open(files["track"], "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["t_vehicle_s", "x_east_m", "y_north_m", "z_up_m", "clearance_m"])
        clr = r.world.distance(r.track) if len(r.track) else []
        for t, p, c in zip(r.track_t, r.track, clr):
            w.writerow([f"{t:.3f}", f"{p[0]:.3f}", f"{p[1]:.3f}", f"{p[2]:.3f}", f"{c:.3f}"])
    if len(r.truth):
        files["truth"] = os.path.join(out, f"{name}_truth.csv")
        with open(files["truth"], "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(["x_east_m", "y_north_m", "z_up_m", "clearance_m"])
            for p, c in zip(r.truth, r.world.distance(r.truth)):
                w.writerow([f"{p[0]:.3f}", f"{p[1]:.3f}", f"{p[2]:.3f}", f"{c:.3f}"])
    plot(r, files["png"], name)
    return files


def plot(r: FlightResult, path: str, title: str) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import LineCollection
    from matplotlib.patches import Circle, Rectangle

    w, res = r.world, r.plan
    lo, hi = w.lo, w.hi
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(14, 6.5), gridspec_kw={"width_ratios": [1, 1.15]})
    # obstacles
    for o in w.obstacles:
        if o["type"] == "cylinder":
            (cx, cy), rad = o["center"], o["radius"]
            ax.add_patch(Circle((cx, cy), rad, color="0.45", zorder=2))
            ax.add_patch(Circle((cx, cy), rad + w.safety_radius, fill=False, ls=":", color="0.5", lw=0.7, zorder=2))
            bx.add_patch(Rectangle((cx - rad, o["zmin"]), 2 * rad, o["zmax"] - o["zmin"], color="0.45", alpha=0.2,
                                   lw=0, zorder=1))
        else:
            (x0, y0, z0), (x1, y1, z1) = o["min"], o["max"]
            ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, color="saddlebrown", alpha=0.8, zorder=2))
            bx.add_patch(Rectangle((x0, z0), x1 - x0, z1 - z0, color="saddlebrown", alpha=0.35, lw=0, zorder=1))
    # RRT* tree
    nodes, parents = np.asarray(res.nodes), np.asarray(res.parents)
    if len(nodes) > 1:
        k = parents >= 0
        segs = np.stack([nodes[k], nodes[parents[k]]], axis=1)
        ax.add_collection(LineCollection(segs[:, :, :2], colors="tab:blue", linewidths=0.4, alpha=0.18, zorder=1,
                                         label=f"RRT* tree ({len(nodes)} nodes)"))
        bx.add_collection(LineCollection(segs[:, :, [0, 2]], colors="tab:blue", linewidths=0.4, alpha=0.12,
                                         zorder=1))
    P = np.asarray(res.path, float)
    T = r.truth if len(r.truth) else r.track
    for a, (i, j) in ((ax, (0, 1)), (bx, (0, 2))):
        a.plot(P[:, i], P[:, j], "-o", color="tab:green", lw=2, ms=3.5, zorder=4,
               label=f"planned path ({r.planned_length:.1f} m)")
        if len(T):
            a.plot(T[:, i], T[:, j], "-", color="tab:red", lw=1.3, zorder=5,
                   label=f"flown track{' (truth)' if len(r.truth) else ''} ({path_len(T):.1f} m, "
                         f"min clearance {r.min_clearance:.2f} m)")
        a.plot(*w.start[[i, j]], "^", color="k", ms=9, zorder=6, label="start")
        a.plot(*w.goal[[i, j]], "*", color="gold", mec="k", ms=14, zorder=6, label="goal")
    ax.set(xlim=(lo[0], hi[0]), ylim=(lo[1], hi[1]), xlabel="x east (m)", ylabel="y north (m)", aspect="equal",
           title="top view (x-y)")
    bx.axhspan(lo[2], hi[2], color="tab:green", alpha=0.05, lw=0)
    bx.axhline(0.0, color="k", lw=1)
    bx.set(xlim=(lo[0], hi[0]), ylim=(-0.5, hi[2] + 2), xlabel="x east (m)", ylabel="z up (m)",
           title="side view (x-z); shaded band = planning bounds")
    handles, labels = ax.get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=5, fontsize=9, frameon=False)
    status = "CRASH" if r.crash else ("ok" if r.ok else "incomplete")
    fig.suptitle(f"{title}: RRT* {r.plan.iterations} iterations, flight time {r.flight_time_s:.1f} s, {status}")
    fig.tight_layout(rect=(0, 0.05, 1, 1))
    fig.savefig(path, dpi=110)
    plt.close(fig)


def summarize(r: FlightResult) -> None:
    print(f"planned path length {r.planned_length:.1f} m; flown track {r.flown_length:.1f} m "
          f"({len(r.track)} samples)")
    print(f"flight time {r.flight_time_s:.1f} s (vehicle time, takeoff to touchdown), {r.wall_s:.1f} s wall")
    src = "ground truth" if len(r.truth) else "the estimate (no ground truth streamed)"
    print(f"minimum clearance to obstacles along the flown track: {r.min_clearance:.2f} m on {src} "
          f"(estimate {r.min_clearance_estimate:.2f} m; vehicle radius {VEHICLE_RADIUS_M:g} m, world safety "
          f"radius {r.world.safety_radius:g} m)")
    for k in ("png", "plan", "track", "truth"):
        if k in r.files:
            print(f"wrote {r.files[k]}")


def check(r: FlightResult) -> str | None:
    """None if the flight is a success, otherwise the one-line reason."""
    if r.crash:
        return f"vehicle crashed: {r.crash}"
    if not len(r.track):
        return "no position telemetry recorded"
    if r.min_clearance < VEHICLE_RADIUS_M:
        return (f"flown track touched an obstacle (clearance {r.min_clearance:.2f} m < vehicle radius "
                f"{VEHICLE_RADIUS_M:g} m)")
    if not r.finished:
        return "mission did not finish"
    return None


async def main(args) -> int:
    try:
        world = load_world(args.world)
        if args.goal is not None and not world.contains(np.asarray(args.goal)):
            raise UsageError(f"--goal {args.goal} is outside the world bounds")
    except (WorldError, UsageError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    try:
        r = await fly(resolve_url(args), world, args.goal, args.time_budget, args.seed, args.out,
                      cruise_speed=args.cruise_speed, end=args.end, connect_timeout=args.connect_timeout,
                      timeout=args.timeout, margin=args.margin, rehearse=rehearse_options(args))
    except UsageError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    except Refused as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    summarize(r)
    err = check(r)
    if err:
        print(f"error: {err}", file=sys.stderr)
        return 1
    print("success: mission flown, no contact with obstacles")
    return 0


def build_parser() -> argparse.ArgumentParser:
    ap = ArgumentParser(prog="python -m gcs_scripts.fly_planned_mission",
                                 description=__doc__.splitlines()[0])
    add_connection_args(ap)
    ap.add_argument("--world", required=True, help="world JSON (the SITL must run with the same --world)")
    ap.add_argument("--goal", type=parse_point, default=None, help="X,Y,Z world ENU (default: the world's goal)")
    ap.add_argument("--time-budget", type=float, default=1.0, help="RRT* planning time, s")
    ap.add_argument("--seed", type=int, default=1, help="planner random seed")
    ap.add_argument("--out", default="out", help="output directory (default ./out)")
    ap.add_argument("--cruise-speed", type=float, default=4.0, help="m/s")
    ap.add_argument("--end", choices=("land", "hover"), default="land",
                    help="land at the goal (default) or hover there and exit when the mission finishes")
    ap.add_argument("--timeout", type=float, default=600.0, help="wall seconds allowed for the flight")
    ap.add_argument("--margin", type=float, default=None,
                    help=f"flight margin added to the world's safety radius, m (default {flight_margin():.2f}: "
                         f"vehicle radius + measured tracking allowance)")
    g = ap.add_argument_group("rehearse, then fly")
    g.add_argument("--rehearse", type=int, default=0, metavar="N",
                   help="fly N in-process rehearsals of the mission first; upload only if they pass")
    g.add_argument("--rehearse-wind", default="0", help="rehearsal mean wind MIN:MAX or V, m/s")
    g.add_argument("--rehearse-gusts", default="0", help="rehearsal gust standard deviation MIN:MAX or V, m/s")
    g.add_argument("--rehearse-seed", type=int, default=0, help="first rehearsal seed")
    g.add_argument("--workers", type=int, default=None, help="rehearsal worker processes (default: cores)")
    g.add_argument("--scheduler", default=None, help="rehearse on this Dask scheduler (tcp://HOST:PORT)")
    g.add_argument("--min-success", type=float, default=1.0, help="smallest rehearsal success rate, 0..1 (1)")
    g.add_argument("--min-clearance", type=float, default=VEHICLE_RADIUS_M,
                   help=f"smallest true clearance over the rehearsals, m (default the vehicle radius "
                        f"{VEHICLE_RADIUS_M:g})")
    g.add_argument("--fly-anyway", action="store_true", help="fly even when the rehearsal says no")
    return ap


def rehearse_options(args) -> dict | None:
    """The ``rehearse`` argument of :func:`fly` from the command line (None without --rehearse)."""
    if not args.rehearse:
        return None
    from gcs_scripts.rehearsal.conditions import parse_range
    from gcs_scripts.rehearsal_gate import GateThresholds
    return {"runs": args.rehearse, "seed": args.rehearse_seed, "workers": args.workers, "scheduler": args.scheduler,
            "wind": parse_range(args.rehearse_wind, "--rehearse-wind"),
            "gusts": parse_range(args.rehearse_gusts, "--rehearse-gusts"),
            "thresholds": GateThresholds(args.min_success, args.min_clearance), "fly_anyway": args.fly_anyway}


def parse_args(argv=None):
    ap = build_parser()
    args = ap.parse_args(argv)
    if not (args.time_budget > 0 and math.isfinite(args.time_budget)):
        ap.error(f"--time-budget must be > 0, got {args.time_budget}")
    if args.margin is not None and not (args.margin >= 0 and math.isfinite(args.margin)):
        ap.error(f"--margin must be >= 0, got {args.margin}")
    if args.rehearse < 0 or not (0.0 <= args.min_success <= 1.0):
        ap.error("--rehearse must be >= 0 and --min-success in 0..1")
    try:
        rehearse_options(args)
    except ValueError as e:
        ap.error(str(e))
    return args


def run_main(argv=None) -> int:
    args = parse_args(argv)
    try:
        return asyncio.run(main(args))
    except KeyboardInterrupt:
        print("error: interrupted", file=sys.stderr)
        return 130
    except Exception as e:
        print(f"error: {describe_error(e)}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(run_main())
