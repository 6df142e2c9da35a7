"""Rehearse a mission: N seeded lockstep flights through the flight stack, in parallel on Dask distributed.

    python -m gcs_scripts.rehearse (--plan FILE.plan [--world W] | --world W [--goal X,Y,Z]) --runs N [--wind MIN:MAX]
        [--gusts MIN:MAX] [--sensors PRESET] [--fail motor:random@random] [--seed K]
        [--workers K | --scheduler ADDRESS] [--out DIR]

No sockets and no running SITL: every run builds the simulator and the flight stack in a worker process, uploads
the mission through the vehicle's MAVLink mission protocol (MISSION_COUNT / MISSION_ITEM_INT), arms, starts it
(COMMAND_LONG) and flies it to the end.  With ``--world`` the path is planned with RRT* first, exactly as
``fly_planned_mission`` plans and converts it (the vehicle stands at the world's start).  Each run is a function
of its seed (seed K, K+1, ...): the wind speed (uniform in --wind) and direction (uniform), the gust strength
(uniform in --gusts), the simulator's noise seed and the motor failure.  Prints a table and the success rate; with
--out writes campaign.json, campaign.csv and campaign.png there.  Ctrl-C keeps (and writes) the finished runs.
Exit status: 0 every run completed, 1 some did not, 2 bad arguments or an unreachable goal, 130 interrupted (Ctrl-C:
the runs finished before it are printed and written; a second Ctrl-C while the cluster shuts down leaves at once).
"""
from __future__ import annotations

import argparse
import math
import sys

from gcs_scripts.rehearsal import (Conditions, MissionError, ProgressBar, mission_from_plan_file, mission_from_world,
                                   parse_fault_request, parse_range, run_campaign, summary_lines, table,
                                   write_outputs)
from gcs_scripts.rehearsal.conditions import SENSOR_PRESETS
from gcs_scripts.rehearsal.record import Outcome
from sitl.world import WorldError, load_world


def _point(text: str) -> list[float]:
    try:
        v = [float(x) for x in text.split(",")]
        if len(v) != 3 or not all(math.isfinite(x) for x in v):
            raise ValueError
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected X,Y,Z (world ENU metres), got {text!r}") from None
    return v


def _param(text: str) -> tuple[str, float]:
    name, sep, value = text.partition("=")
    try:
        if not sep or not name:
            raise ValueError
        return name.strip().upper(), float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected NAME=VALUE, got {text!r}") from None


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see --help)\n")


def build_parser() -> argparse.ArgumentParser:
    """The command line (see the module docstring).

    Returns
    -------
    argparse.ArgumentParser
    """
    ap = _Parser(prog="python -m gcs_scripts.rehearse", description=__doc__.splitlines()[0])
    ap.add_argument("--plan", help="QGroundControl .plan file to rehearse (with --world: flown in that world, "
                                   "from its start)")
    ap.add_argument("--world", help="obstacle world JSON; without --plan: plan with RRT* from its start to --goal")
    ap.add_argument("--goal", type=_point, default=None, help="X,Y,Z world ENU, m (default: the world's goal)")
    ap.add_argument("--runs", type=int, required=True, help="number of flights")
    ap.add_argument("--wind", default="0", help="mean wind speed MIN:MAX or V, m/s (direction uniform)")
    ap.add_argument("--gusts", default="0", help="gust standard deviation MIN:MAX or V, m/s")
    ap.add_argument("--gust-tau", type=float, default=2.0, help="gust correlation time, s (default 2)")
    ap.add_argument("--sensors", default="px4_gazebo", choices=SENSOR_PRESETS, help="sensor noise preset")
    ap.add_argument("--fail", default=None, help="motor failure per run: motor:(N|random)[:off|stuck|partial=F]"
                                                 "@(T|random), T in s after MissionStart")
    ap.add_argument("--seed", type=int, default=0, help="first run seed (runs K..K+N-1)")
    where = ap.add_mutually_exclusive_group()
    where.add_argument("--workers", type=int, default=None, help="LocalCluster worker processes (default: cores)")
    where.add_argument("--scheduler", default=None, help="address of a running Dask scheduler (tcp://HOST:PORT)")
    ap.add_argument("--out", default=None, help="write campaign.json, campaign.csv, campaign.png here")
    ap.add_argument("--time-budget", type=float, default=1.0, help="RRT* planning time with --world, s")
    ap.add_argument("--plan-seed", type=int, default=1, help="planner seed with --world")
    ap.add_argument("--cruise-speed", type=float, default=4.0, help="leg speed of the planned mission, m/s")
    ap.add_argument("--time-limit", type=float, default=None,
                    help="vehicle seconds per run after MissionStart (default 60 + 1 per mission metre)")
    ap.add_argument("--param", type=_param, action="append", default=[], help="flight-stack parameter NAME=VALUE")
    ap.add_argument("--truth-control", action="store_true", help="fly on the true state (default: the EKF)")
    return ap


def _conditions(args) -> Conditions:
    fault = parse_fault_request(args.fail) if args.fail else None
    if not (args.gust_tau > 0 and math.isfinite(args.gust_tau)):
        raise ValueError(f"--gust-tau must be > 0, got {args.gust_tau}")
    if args.time_limit is not None and not (args.time_limit > 0 and math.isfinite(args.time_limit)):
        raise ValueError(f"--time-limit must be > 0, got {args.time_limit}")
    return Conditions(wind_m_s=parse_range(args.wind, "--wind"), gust_std_m_s=parse_range(args.gusts, "--gusts"),
                      gust_tau_s=args.gust_tau, sensors=args.sensors, fault=fault, time_limit_s=args.time_limit,
                      truth_control=args.truth_control, params=tuple(args.param))


def _mission(args):
    if args.plan:
        world = load_world(args.world) if args.world else None
        return mission_from_plan_file(args.plan, world)
    world = load_world(args.world)
    print(f"planning RRT* through {world.name or args.world} ({args.time_budget:g} s budget) ...", flush=True)
    m = mission_from_world(world, args.goal, budget_s=args.time_budget, seed=args.plan_seed,
                           cruise_speed_m_s=args.cruise_speed)
    print(f"  mission: {m.n_items} items, {m.length_m:.1f} m", flush=True)
    return m


def main(argv=None) -> int:
    """Run the command line; returns the exit status.

    Parameters
    ----------
    argv : list of str or None
        Arguments (default ``sys.argv[1:]``).

    Returns
    -------
    int
    """
    args = build_parser().parse_args(argv)
    try:
        if args.runs < 1 or args.seed < 0 or (args.workers is not None and args.workers < 1):
            raise ValueError("--runs and --workers must be >= 1, --seed >= 0")
        if not (args.plan or args.world):
            raise ValueError("give --plan FILE.plan or --world W [--goal X,Y,Z]")
        if args.goal is not None and (args.plan or not args.world):
            raise ValueError("--goal goes with --world (without --plan)")
        cond = _conditions(args)
        mission = _mission(args)
    except (ValueError, OSError, WorldError, MissionError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("error: interrupted", file=sys.stderr)
        return 130
    where = f"scheduler {args.scheduler}" if args.scheduler else f"a LocalCluster ({args.workers or 'one per core'})"
    print(f"rehearsing {args.runs} runs (seeds {args.seed}..{args.seed + args.runs - 1}) on {where}", flush=True)
    try:
        result = run_campaign(mission, args.runs, seed=args.seed, conditions=cond, workers=args.workers,
                              scheduler=args.scheduler, progress=ProgressBar())
    except (OSError, TimeoutError) as e:
        print(f"error: Dask scheduler {args.scheduler}: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:                   # a second Ctrl-C while the cluster shut down: nothing to keep
        print("error: interrupted", file=sys.stderr)
        return 130
    print(table(result))
    for line in summary_lines(result):
        print(line)
    if args.out:
        for k, path in write_outputs(result, args.out).items():
            print(f"wrote {path}")
    if result.interrupted:
        return 130
    return 0 if result.count(Outcome.COMPLETED) == len(result.records) else 1


if __name__ == "__main__":
    sys.exit(main())
