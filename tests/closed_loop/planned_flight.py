"""In-process flight of a planned mission (test helper): world -> RRT* plan -> ground mission items -> the
stack's mission items (as MAVSDK encodes them) -> a lockstep flight on the EKF, recorded per tick.

The recorded quantities, all world ENU, m: the true position (the simulator's state), the estimate (the
flight stack's state converted through its origin), the leg being flown.  :func:`leg_errors` turns them
into per-leg vertical and cross-track errors, on the estimate and on the truth.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from autopilot.frames import lla_to_ned, ned_to_lla
from autopilot.mav_enums import MavCmd
from autopilot.mavlink.mission_protocol import MissionItem
from autopilot.modes.mode_table import Mode
from autopilot.param_table import build_registry
from autopilot.stack_io import Arm, SetMission, SetMode
from sitl.lockstep import SimConfig
from sitl.vehicle import make_vehicle

NAN = float("nan")


def world_to_lla(home_lla, p_enu):
    """World ENU (m, the sim's local frame origin is ``home_lla``) -> (lat deg, lon deg, alt AMSL m)."""
    return ned_to_lla(float(p_enu[1]), float(p_enu[0]), -float(p_enu[2]), *home_lla)


def stack_items(ground_items, home_lla, land: bool = True):
    """Ground mission items (world ENU in ``.enu``) -> the stack's MISSION_ITEM_INT items, MAVSDK style:
    a DO_CHANGE_SPEED before every item whose speed differs from the previous one, hold 0 for fly-through,
    the item's hold (>= 0.5 s, MAVSDK's stop) otherwise, then a NAV_LAND over the last point."""
    out = []

    def add(cmd, p1=0.0, p2=0.0, p3=0.0, p4=NAN, lat=0.0, lon=0.0, z=0.0, frame=3):
        out.append(MissionItem(seq=len(out), frame=frame, command=int(cmd), current=int(not out), autocontinue=1,
                               param1=p1, param2=p2, param3=p3, param4=p4, x=int(round(lat * 1e7)),
                               y=int(round(lon * 1e7)), z=float(z), mission_type=0))
    speed = None
    for it in ground_items:
        if it.speed != speed:
            add(MavCmd.DO_CHANGE_SPEED, 1.0, float(it.speed), -1.0, 0.0, frame=2)
            speed = it.speed
        lat, lon, _ = world_to_lla(home_lla, it.enu)
        if it.command == MavCmd.NAV_TAKEOFF:
            add(MavCmd.NAV_TAKEOFF, 0.0, 0.0, 0.0, NAN, lat, lon, it.enu[2])
        else:
            hold = 0.0 if it.fly_through else max(0.5, float(it.hold_s))
            add(MavCmd.NAV_WAYPOINT, hold, float(it.acceptance_radius), 0.0, NAN, lat, lon, it.enu[2])
    if land:
        last = ground_items[-1]
        lat, lon, _ = world_to_lla(home_lla, last.enu)
        add(MavCmd.NAV_LAND, 0.0, 0.0, 0.0, NAN, lat, lon, 0.0)
    return tuple(out)


@dataclass
class Flight:
    """A recorded flight (world ENU, m; time s).  ``home_up_m``: the stack's home height in the world (the
    estimate's height at arming): mission altitudes are above it, so ``est`` minus it is the estimate in the
    mission's own frame."""
    t_s: list = field(default_factory=list)
    truth: list = field(default_factory=list)
    est: list = field(default_factory=list)
    ref: list = field(default_factory=list)
    seq: list = field(default_factory=list)
    home_up_m: float = 0.0
    crash: str | None = None
    finished: bool = False
    items: tuple = ()


def fly(world, ground_items, *, seed: int = 1, timeout_s: float = 200.0, sensors: str = "px4_gazebo",
        params=None, land: bool = True, record_dt_s: float = 0.02) -> Flight:
    """Fly ``ground_items`` over ``world`` in process on the EKF; returns the recorded :class:`Flight`."""
    sx, sy = float(world.start[0]), float(world.start[1])
    cfg = SimConfig(seed=seed, sensor_preset=sensors, spawn_ned_m=(sy, sx, 0.0))
    p = params if params is not None else build_registry()
    veh = make_vehicle(cfg, p, truth_control=False, world=world)
    items = stack_items(ground_items, cfg.home_lla, land)
    veh.run_for(6.0)
    assert veh.command(SetMission(items, 1)).result == 0
    assert veh.command(Arm()).result == 0
    assert veh.command(SetMode(Mode.MISSION)).result == 0
    f = Flight(items=items)
    sim = veh.sim
    n = int(round(record_dt_s / 0.004))
    home = cfg.home_lla
    t_end = sim.t_us + int(timeout_s * 1e6)
    while sim.t_us < t_end:
        for _ in range(n):
            st = veh.tick()
        x = sim.x
        f.t_s.append(sim.t_us * 1e-6)
        f.truth.append((x[1], x[0], -x[2]))
        s = st.state
        f.est.append(_to_world(s.pos_ned_m if s is not None else None, st.origin_lla, home))
        f.ref.append(_to_world(st.traj_sp[0] if st.traj_sp is not None else None, st.origin_lla, home))
        f.seq.append(st.nav.mission_cur)
        if st.home is not None and not f.home_up_m:
            f.home_up_m = _to_world(st.home.ned_m, st.origin_lla, home)[2]
        if sim.crashed:
            f.crash = sim.crash_reason
            break
        if st.nav.mission_state == 5 and not st.armed:
            f.finished = True
            break
    return f


def _to_world(p_ned, origin_lla, home_lla):
    """A point of the stack's local NED frame (origin ``origin_lla``) -> world ENU (sim origin ``home_lla``)."""
    if p_ned is None or origin_lla is None or any(v != v for v in p_ned):
        return (NAN, NAN, NAN)
    lat, lon, alt = ned_to_lla(*p_ned, *origin_lla)
    n, e, d = lla_to_ned(lat, lon, alt, *home_lla)
    return (e, n, -d)


def _seg_dist(p, a, b):
    """Horizontal distance of p to the segment a-b and the fraction along it (ENU, m)."""
    ab = b[:2] - a[:2]
    L2 = float(ab @ ab)
    s = 0.0 if L2 < 1e-12 else float(np.clip((p[:2] - a[:2]) @ ab / L2, 0.0, 1.0))
    q = a + s * (b - a)
    return float(np.hypot(*(p[:2] - q[:2]))), s, q


def leg_errors(path, track, start_frac: float = 0.0, mask=None, zones_m=None):
    """Per leg of the polyline ``path``: the samples of ``track`` whose nearest leg it is (beyond the end
    zones of radius ``start_frac`` of the leg length), max cross-track (horizontal distance to the leg, m)
    and max vertical error (height minus the leg's height at the nearest point, m, signed of largest
    magnitude); ``zones_m`` (per vertex, m) excludes the samples horizontally that close to a vertex (the corner
    cut inside an acceptance radius); ``mask`` selects the samples to judge (e.g. not during the takeoff and the landing).  Returns a list of dicts with ``kind`` ("climb", "descent", "level")."""
    P = np.asarray(path, float)
    T = np.asarray(track, float)
    legs = [dict(i=i, a=P[i], b=P[i + 1], xt=0.0, dz=0.0, n=0) for i in range(len(P) - 1)]
    keep = np.ones(len(T), bool) if mask is None else np.asarray(mask, bool)
    for p, k in zip(T, keep):
        if not k or not np.all(np.isfinite(p)):
            continue
        best = min(((_seg_dist(p, L["a"], L["b"]), L) for L in legs), key=lambda t: t[0][0])
        (d, s, q), L = best
        if not (start_frac <= s <= 1.0 - start_frac):
            continue
        if zones_m is not None:
            i = L["i"]
            if (math.hypot(*(p[:2] - L["a"][:2])) < zones_m[i] or math.hypot(*(p[:2] - L["b"][:2])) < zones_m[i + 1]):
                continue
        L["n"] += 1
        L["xt"] = max(L["xt"], d)
        dz = float(p[2] - q[2])
        if abs(dz) > abs(L["dz"]):
            L["dz"] = dz
    for L in legs:
        a, b = L["a"], L["b"]
        h = math.hypot(*(b[:2] - a[:2]))
        slope = (b[2] - a[2]) / max(h, 1e-9)
        L["kind"] = "climb" if slope > 0.05 else ("descent" if slope < -0.05 else "level")
        L["len"] = float(np.linalg.norm(b - a))
    return legs
