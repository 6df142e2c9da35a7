"""Measure how planned missions are flown: the numbers behind the flight margin (gcs_scripts/planning/corridor.py).

    PYTHONPATH=. python bench/plans_tracking.py [--seeds 1 2 3] [--cruise 4]

In process, lockstep, on the EKF (px4_gazebo sensor noise, calm air, controllers on the estimate), judged against
the simulator's truth.  Two kinds of mission, both made by gcs_scripts.planning.mission.path_to_mission with the
corner radii of the flown corridor (corridor.corner_parameters_for, MAX_ACCEPTANCE_M):

* ``legs``: a 210 m path of level legs, 1:3 climbs and descents and 90 deg fly-through corners, no obstacles;
* ``bug_trap``: RRT* paths (flight margin on) through sitl/worlds/bug_trap.json (a U-shaped wall).

Per flight: the max cross-track of the estimate from the leg (outside the corner zones: the acceptance radius
around each waypoint, at least 1 m), the max vertical error of the estimate (relative to home) per leg kind, the
horizontal and vertical estimator error (estimate - truth, in the air), and the truth's minimum obstacle clearance.
"""
from __future__ import annotations

import argparse
import json
import os
import sys

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

from tests.closed_loop.planned_flight import fly, leg_errors  # noqa: E402

from gcs_scripts.planning.corridor import MAX_ACCEPTANCE_M, flight_margin  # noqa: E402
from gcs_scripts.planning.flyable import plan_flyable  # noqa: E402
from gcs_scripts.planning.mission import path_to_mission  # noqa: E402
from sitl.world import World, load_world  # noqa: E402

LEGS = [[10, 10, 5], [40, 10, 5], [70, 10, 15], [70, 40, 15], [40, 40, 5], [10, 40, 5], [10, 70, 12], [40, 70, 3]]


def legs_world() -> World:
    """An empty world around :data:`LEGS`."""
    return World(bounds=[0, 0, 1, 100, 100, 30], start=LEGS[0], goal=LEGS[-1], goal_radius=1, safety_radius=0.5,
                 max_edge=10)


def measure(world, path, seed: int, cruise: float) -> dict:
    """Fly ``path`` over ``world`` and return the flight's numbers (see the module docstring)."""
    items = path_to_mission(path, (0, 0, 0), world=world, cruise_speed=cruise, takeoff=True, end_action=None,
                            max_acceptance=MAX_ACCEPTANCE_M,
                            safety_radius=world.safety_radius + (flight_margin() if world.n_obstacles else 0.0))
    f = fly(world, items, seed=seed)
    T, E = np.array(f.truth), np.array(f.est)
    E[:, 2] -= f.home_up_m
    seq = np.array(f.seq)
    mask = (seq >= 2) & (seq < len(f.items) - 1)       # after the takeoff item, before the landing
    zones = [max(1.0, it.acceptance_radius) for it in items]
    legs = leg_errors(path, E, mask=mask, zones_m=zones)
    worst = max(legs, key=lambda L: L["xt"])
    air = T[:, 2] > 1.0
    eh = np.hypot(*(T[air, :2] - E[air, :2]).T)
    ez = np.abs(T[air, 2] - E[air, 2])
    out = {"crash": f.crash, "finished": f.finished, "xt": worst["xt"], "xt_leg": worst["i"],
           "est_h_max": float(eh.max()), "est_h_p99": float(np.percentile(eh, 99)), "est_v_max": float(ez.max()),
           "clearance": float(world.distance(T[air]).min()) if world.n_obstacles else float("inf")}
    for kind in ("level", "climb", "descent"):
        v = [abs(L["dz"]) for L in legs if L["kind"] == kind and L["n"]]
        out[f"dz_{kind}"] = max(v) if v else float("nan")
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    ap.add_argument("--cruise", type=float, default=4.0)
    ap.add_argument("--only", choices=("legs", "bug_trap"), default=None)
    ap.add_argument("--save", default=None, help="write each bug-trap plan here (bug_trap_seedN.json: the path, "
                                                 "world ENU m) so that an outlier can be flown again")
    a = ap.parse_args(argv)
    rows = []
    for seed in a.seeds:
        if a.only in (None, "legs"):
            rows.append(("legs", seed, measure(legs_world(), LEGS, seed, a.cruise)))
            print("measured", rows[-1], flush=True)
        if a.only in (None, "bug_trap"):
            w = load_world(os.path.join(ROOT, "sitl", "worlds", "bug_trap.json"))
            fp = plan_flyable(w, None, 1.0, seed, cruise_speed=a.cruise)
            if a.save:          # RRT* runs on a wall-clock budget: the plan is not reproducible from the seed
                os.makedirs(a.save, exist_ok=True)
                with open(os.path.join(a.save, f"bug_trap_seed{seed}.json"), "w") as fh:
                    json.dump({"path": np.asarray(fp.result.path, float).tolist()}, fh)
            rows.append(("bug_trap", seed, measure(w, fp.result.path, seed, a.cruise)))
            print("measured", rows[-1], flush=True)
    print(f"{'mission':9s} seed  crash  xt_est (leg)  dz_level dz_climb dz_desc  est_h_max est_h_p99 est_v_max  clearance")
    for kind, s, m in rows:
        print(f"{kind:9s} {s:4d}  {'yes' if m['crash'] else 'no ':5s}  {m['xt']:6.2f} ({m['xt_leg']:2d})  {m['dz_level']:8.2f} "
              f"{m['dz_climb']:8.2f} {m['dz_descent']:7.2f}  {m['est_h_max']:9.2f} {m['est_h_p99']:9.2f} "
              f"{m['est_v_max']:9.2f}  {m['clearance']:9.2f}", flush=True)
    ms = [m for _, _, m in rows]
    print(f"max cross-track {max(m['xt'] for m in ms):.2f} m (median of maxima {np.median([m['xt'] for m in ms]):.2f});"
          f" max vertical {np.nanmax([m[k] for m in ms for k in ('dz_level', 'dz_climb', 'dz_descent')]):.2f} m;"
          f" estimator horizontal max {max(m['est_h_max'] for m in ms):.2f} m, vertical max "
          f"{max(m['est_v_max'] for m in ms):.2f} m")
    return 0


if __name__ == "__main__":
    sys.exit(main())
