"""Benchmark our RRT* (gcs_scripts.planning) beside OMPL RRT* on the shared planning scenarios.

    python bench/planner_vs_ompl.py                       # 8 scenarios x budgets 0.2,1.0 x 10 seeds
    python bench/planner_vs_ompl.py --seeds 3 --budgets 0.2 --only 01,04 --md /tmp/bench.md

Run time: the default run (2 planners x 8 scenarios x 2 budgets x 10 seeds) takes about 7 minutes on a
2-vCPU machine (OMPL's set-up on 08_clutter300 and its simplification run outside its budget).

The shared harness (``rrtbench``) is imported from the scenario directory's parent (not copied).  It
validates every returned path independently.  OMPL (pip ``ompl==2.0.1``) is a bench-only dependency; if it
is not importable only our planner runs.
"""
from __future__ import annotations

import argparse
import math
import os
import statistics
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_SCEN = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), os.pardir, "shared", "bench",
                            "planning", "scenarios")
if not os.path.isdir(DEFAULT_SCEN):
    DEFAULT_SCEN = "/work/shared/bench/planning/scenarios"


def t_first_all_ms(rows) -> float:
    """Median time to the first solution over ALL runs of a cell, a failed run counting as infinitely slow.

    The harness's ``t_first_med`` is the median over the successful runs only, which flatters a planner
    that fails often (only its lucky, fast runs count).

    Parameters
    ----------
    rows : list of dict
        Harness rows (``success``, ``t_first`` in s) of one scenario, planner and budget.

    Returns
    -------
    float
        ms; inf when half or more of the runs failed.
    """
    ts = sorted(r["t_first"] if r["success"] and r["t_first"] == r["t_first"] else math.inf for r in rows)
    return statistics.median(ts) * 1e3 if ts else math.nan


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenarios", default=DEFAULT_SCEN, help="scenario directory (its parent holds rrtbench/)")
    ap.add_argument("--budgets", default="0.2,1.0")
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--only", default="", help="comma list of scenario-name substrings")
    ap.add_argument("--md", default=None, help="write the table as Markdown here")
    ap.add_argument("--no-ompl", action="store_true")
    a = ap.parse_args(argv)
    scen_dir = Path(a.scenarios).resolve()
    sys.path.insert(0, str(scen_dir.parent))
    sys.path.insert(0, str(ROOT))
    from rrtbench.harness import aggregate, run_one
    from rrtbench.scenario import World, load_scenarios

    from gcs_scripts.planning.bench_adapter import plan as ours

    planners = {"ours RRT*": ours}
    note = ""
    if not a.no_ompl:
        try:
            from rrtbench.planners_ompl import PLANNERS as OP
            planners["OMPL RRT*"] = OP["ompl_rrtstar"]()
        except Exception as e:  # ImportError, or OMPL failing to load
            note = f"OMPL not importable ({e.__class__.__name__}: {e}); ran ours only."
            print(note, flush=True)
    scen = load_scenarios(scen_dir)
    if a.only:
        keys = [k for k in a.only.split(",") if k]
        scen = [s for s in scen if any(k in s["name"] for k in keys)]
    budgets = [float(b) for b in a.budgets.split(",") if b]
    rows = []
    for sc in scen:
        world = World(sc)
        for pname, fn in planners.items():
            for b in budgets:
                sub = [run_one(pname, fn, sc, b, s, world) for s in range(a.seeds)]
                rows.extend(sub)
                g = aggregate(sub)[0]
                print(f"{sc['name']:16s} {pname:10s} {b:4.1f}s succ {g['successes']:2d}/{g['runs']:<2d} "
                      f"ratio {g['ratio_med']:.3f} t_first {g['t_first_med'] * 1e3:7.1f} ms "
                      f"(all runs {t_first_all_ms(sub):7.1f} ms) "
                      f"wall {g['t_wall_med']:.3f}s it {g['iterations_med']}", flush=True)
    agg = aggregate(rows)
    cells: dict = {}
    for r in rows:
        cells.setdefault((r["scenario"], r["planner"], r["budget_s"]), []).append(r)
    lines = ["# Our RRT* vs OMPL RRT* (shared scenarios)", ""]
    if note:
        lines += [note, ""]
    lines += [f"{a.seeds} seeds per cell; ratio = median final cost / reference cost over the successful runs; "
              "t_first = median time to the first solution over the successful runs (the harness's figure); "
              "t_first all = the median over all runs, a failure counting as infinitely slow; "
              "wall = median wall time of the whole call.", "",
              "| scenario | planner | budget [s] | success | median cost / ref | median t_first [ms] | "
              "t_first all [ms] | wall [s] |",
              "|---|---|---:|---:|---:|---:|---:|---:|"]
    for g in agg:
        lines.append(f"| {g['scenario']} | {g['planner']} | {g['budget_s']:g} | {g['successes']}/{g['runs']} | "
                     f"{g['ratio_med']:.3f} | {g['t_first_med'] * 1e3:.1f} | "
                     f"{t_first_all_ms(cells[(g['scenario'], g['planner'], g['budget_s'])]):.1f} | "
                     f"{g['t_wall_med']:.3f} |")
    lines += ["", "Geometric mean of the median ratio over scenarios with at least one success:", ""]
    for pname in planners:
        for b in budgets:
            rs = [g["ratio_med"] for g in agg if g["planner"] == pname and g["budget_s"] == b
                  and g["ratio_med"] == g["ratio_med"]]
            succ = sum(g["successes"] for g in agg if g["planner"] == pname and g["budget_s"] == b)
            runs = sum(g["runs"] for g in agg if g["planner"] == pname and g["budget_s"] == b)
            gm = math.exp(statistics.fmean(math.log(x) for x in rs)) if rs else math.nan
            lines.append(f"* {pname} @ {b:g} s: {succ}/{runs} successes, geo-mean ratio {gm:.3f}")
    text = "\n".join(lines) + "\n"
    print(text)
    if a.md:
        Path(a.md).write_text(text)
    sys.stdout.flush()
    os._exit(0)  # nanobind (OMPL) prints leak warnings at normal interpreter exit


if __name__ == "__main__":
    sys.exit(main())
