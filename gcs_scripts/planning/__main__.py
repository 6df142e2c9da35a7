"""CLI: ``python -m gcs_scripts.planning --scenario S.json --time-budget T --seed K --out path.json``.

Writes {"path": [[x,y,z],...], "path_raw": [...], "t_first": s, "cost": m, "iterations": n} (ENU metres).
Bad input files give a one-line error on stderr and exit status 2; no path found gives exit status 1.
"""
from __future__ import annotations

import argparse
import json
import math
import sys

import numpy as np


def main(argv=None) -> int:
    """Run the planner CLI (see the module docstring).

    Parameters
    ----------
    argv : list of str, optional
        Command-line arguments (default ``sys.argv[1:]``).

    Returns
    -------
    int
        Exit status: 0 path found, 1 no path within the budget, 2 bad input or unwritable output.
    """
    ap = argparse.ArgumentParser(prog="python -m gcs_scripts.planning", description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", required=True, help="world/scenario JSON (ENU)")
    ap.add_argument("--time-budget", type=float, default=1.0, help="seconds (default 1)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--algorithm", choices=("rrt_star", "rrt"), default="rrt_star")
    ap.add_argument("--out", required=True, help="output JSON path")
    a = ap.parse_args(argv)
    from sitl.world import WorldError, load_world

    from .core import PlanningError, plan
    try:
        world = load_world(a.scenario)
        if not (a.time_budget > 0 and math.isfinite(a.time_budget)):
            raise PlanningError(f"--time-budget must be > 0, got {a.time_budget}")
        res = plan(world, None, None, a.time_budget, np.random.default_rng(a.seed), algorithm=a.algorithm)
    except (WorldError, PlanningError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    out = {"path": res.path, "path_raw": res.path_raw, "t_first": res.t_first_s,
           "cost": res.cost if res.success else None, "iterations": res.iterations}
    try:
        with open(a.out, "w") as f:
            json.dump(out, f)
            f.write("\n")
    except OSError as e:
        print(f"error: {a.out}: cannot write: {e.strerror}", file=sys.stderr)
        return 2
    if not res.success:
        print(f"no path found within {a.time_budget:g} s ({res.iterations} iterations)", file=sys.stderr)
        return 1
    print(f"cost {res.cost:.2f} m, {len(res.path)} waypoints, first solution {res.t_first_s:.3f} s, "
          f"{res.iterations} iterations -> {a.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
