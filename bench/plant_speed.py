"""The plant's cost, two trees interleaved: CPU time per physics step and the in-process real-time factor.

    PYTHONPATH=. .venv/bin/python bench/plant_speed.py --old /tmp/old_tree [--rounds 3] [--seconds 10]

Each round runs, one after the other, a child process per variant: the old tree (``--old``), this tree with
the numba kernel and this tree with ``SITL_NO_NUMBA=1``.  A child takes off to 10 m (hexa_x, seed 1,
px4_gazebo sensors) on the EKF and holds, and times ``--seconds`` of flight with ``time.process_time`` (CPU
time of the process: less sensitive to other jobs on a shared machine than wall time): the physics
(``Simulation.actuate`` + ``Simulation.advance``, 4 RK4 steps per control tick) and the whole loop.  The
ratios to the old tree are taken within a round and their median printed.  Prints numbers only.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time

CHILD = r"""
import json, sys, time
from autopilot.modes.mode_table import Mode
from autopilot.param_table import build_registry
from autopilot.stack_io import Arm, StackInput, Takeoff
from sitl.lockstep import SimConfig
from sitl.vehicle import make_vehicle
seconds = float(sys.argv[1])
p = build_registry()
p.set("MIS_TAKEOFF_ALT", 10.0)
veh = make_vehicle(SimConfig(seed=1, sensor_preset="px4_gazebo"), p, truth_control=False)
sim, stack = veh.sim, veh.stack
veh.run_for(1.0)
while veh.command(Arm()).result != 0:
    veh.run_for(0.5)
veh.command(Takeoff())
veh.run_for(15.0)
ticks = int(round(seconds * 1e6 / sim.control_period_us))
clock = time.process_time
phys = 0.0
t0 = clock()
for _ in range(ticks):
    frame = sim.sample_sensors()
    status = stack.step(sim.t_us, StackInput(frame, sim.voltage_v, sim.current_a, sim.crashed, None))
    ta = clock()
    sim.actuate(status.motors, status.armed)
    sim.advance()
    phys += clock() - ta
cpu = clock() - t0
print(json.dumps({"us_phys_step": phys / (ticks * sim.substeps) * 1e6, "rtf_cpu": ticks * sim.control_period_us * 1e-6 / cpu,
                  "alt_m": -sim.x[2], "crashed": sim.crashed}))
"""


def run_child(tree: str, no_numba: bool, seconds: float) -> dict:
    env = dict(os.environ, PYTHONPATH=tree)
    env.pop("SITL_NO_NUMBA", None)
    if no_numba:
        env["SITL_NO_NUMBA"] = "1"
    out = subprocess.run([sys.executable, "-c", CHILD, str(seconds)], env=env, cwd=tree, capture_output=True,
                         text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--old", required=True, help="root of the tree to compare against (e.g. a git archive)")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--seconds", type=float, default=10.0, help="simulated seconds timed per run")
    args = ap.parse_args(argv)
    here = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    variants = (("old", args.old, False), ("new", here, False), ("new-fallback", here, True))
    ratios = {k: {"phys": [], "rtf": []} for k, _, _ in variants[1:]}
    print(f"nproc {os.cpu_count()}, load {os.getloadavg()[0]:.2f}; {args.seconds:g} s EKF hover timed per run")
    for r in range(args.rounds):
        res = {}
        for name, tree, no_numba in variants:
            res[name] = run_child(tree, no_numba, args.seconds)
            x = res[name]
            print(f"round {r + 1} {name:13} {x['us_phys_step']:7.1f} us/physics step (CPU), RTF {x['rtf_cpu']:5.1f} (CPU), "
                  f"alt {x['alt_m']:.2f} m{' CRASHED' if x['crashed'] else ''}  [{time.strftime('%H:%M:%S')}, "
                  f"load {os.getloadavg()[0]:.2f}]", flush=True)
        for name in ratios:
            ratios[name]["phys"].append(res[name]["us_phys_step"] / res["old"]["us_phys_step"])
            ratios[name]["rtf"].append(res[name]["rtf_cpu"] / res["old"]["rtf_cpu"])
    for name, rr in ratios.items():
        print(f"{name} / old: physics step x{statistics.median(rr['phys']):.3f}, RTF x{statistics.median(rr['rtf']):.3f} "
              f"(median of {args.rounds} rounds; per round {[round(v, 3) for v in rr['rtf']]})")


if __name__ == "__main__":
    main()
