"""Speed of the in-process lockstep loop: real-time factor and cost per physics step / control tick.

    PYTHONPATH=. .venv/bin/python bench/sim_speed.py [--seconds 20] [--airframe hexa_x]

Scenarios, all at 1 kHz RK4 physics and 250 Hz control (position 125 Hz), sensor preset px4_gazebo:

* ``hover``  - take off to 10 m and hold;
* ``square`` - a 20 m square at 10 m flown at 5 m/s with successive gotos (mission-like);

each flown on the true state (``truth_control=True``) and, if ``autopilot.estimation.ekf`` imports, also on the
EKF (``truth_control=False``).  The timed part is ``--seconds`` of flight after the takeoff, flown by the bench's
own copy of :meth:`sitl.vehicle.Vehicle.tick` with ``perf_counter`` around each stage: the flight stack
(``FlightStack.step``, once per control tick), the actuators and physics (``Simulation.actuate`` +
``Simulation.advance``: 4 RK4 steps per tick) and the rest (sensor sampling, building the stack input, loop
overhead).
Each scenario runs ``--repeat`` times and the fastest run is reported (the machine is shared).

Two trees side by side (issue 15, deliverable 6)::

    PYTHONPATH=. .venv/bin/python bench/sim_speed.py --compare REV [--compare DIR ...] [--seconds 30] [--repeat 3]

``REV`` is a git revision of this repository (its tree is exported once with ``git archive`` into
``/tmp/simspeed-<sha>``) or a directory holding another checkout.  Every tree's own ``bench/sim_speed.py``
``run()`` is executed in a fresh child process (``PYTHONPATH`` = that tree), interleaved: repeat 1 runs
scenario 1 in this tree, then in each other tree, then scenario 2 ..., so drift in the machine's load hits all
trees alike.  By default the children time on the process's CPU clock (``--clock process``: time other
processes steal from the shared cores is not counted); ``--clock wall`` uses ``perf_counter``.  Prints each
tree's best real-time factor per scenario and the ratios to this tree, with the machine (nproc, CPU, load).

Prints numbers only; it asserts nothing about time.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from autopilot.frames import ned_to_lla                       # noqa: E402
from autopilot.modes.mode_table import Mode                        # noqa: E402
from autopilot.param_table import build_registry                  # noqa: E402
from autopilot.stack_io import Arm, Reposition, Takeoff  # noqa: E402
from sitl.vehicle import _stack_input as stack_input  # noqa: E402  (the StackInput builder Vehicle.tick uses)
from sitl.lockstep import SimConfig                           # noqa: E402
from sitl.vehicle import make_vehicle                         # noqa: E402


def _takeoff(veh, max_s=60.0):
    sim = veh.sim
    t_end = sim.t_us + int(max_s * 1e6)
    veh.run_for(1.0)
    while veh.command(Arm()).result != 0:             # the EKF may need a few seconds to align
        veh.run_for(0.5)
        if sim.t_us > t_end:
            raise RuntimeError("could not arm")
    veh.command(Takeoff())
    while sim.t_us < t_end:
        veh.run_for(0.2)
        st = veh.status
        if st.mode == Mode.HOLD and not st.landed and abs(sim.x[2] + 10.0) < 0.5:
            return
    raise RuntimeError(f"takeoff did not finish (mode {veh.status.mode.name}, pd {sim.x[2]:.2f})")


def _square_driver(veh):
    """Returns a callback that issues the next corner when the current one is reached."""
    sim = veh.sim
    home = sim.cfg.home_lla
    corners = [(20.0, 0.0), (20.0, 20.0), (0.0, 20.0), (0.0, 0.0)]
    state = {"i": -1}

    def next_corner():
        state["i"] = (state["i"] + 1) % 4
        c = corners[state["i"]]
        lat, lon, _ = ned_to_lla(c[0], c[1], 0.0, *home)
        veh.command(Reposition(lat, lon, home[2] + 10.0, float("nan")))
        return c

    target = {"c": next_corner()}

    def tick():
        x = sim.x
        if math.hypot(x[0] - target["c"][0], x[1] - target["c"][1]) < 0.3:
            target["c"] = next_corner()
    return tick


def run(scenario: str, truth: bool, seconds: float, airframe: str):
    p = build_registry()
    p.set("MIS_TAKEOFF_ALT", 10.0)
    p.set("MPC_XY_CRUISE", 5.0)
    veh = make_vehicle(SimConfig(airframe=airframe, seed=1, sensor_preset="px4_gazebo"), p, truth_control=truth)
    _takeoff(veh)
    drive = _square_driver(veh) if scenario == "square" else None
    sim, stack = veh.sim, veh.stack
    ticks = int(round(seconds * 1e6 / sim.control_period_us))
    clock = time.perf_counter
    stack_s = phys_s = 0.0
    t0 = clock()
    for k in range(ticks):
        # Vehicle.tick(), stage by stage: sensors -> flight stack -> actuators + physics
        frame = sim.sample_sensors()
        inp = stack_input(frame, sim.voltage_v, sim.current_a, sim.crashed, sim.truth_state() if truth else None)
        ta = clock()
        status = stack.step(sim.t_us, inp)
        tb = clock()
        sim.actuate(status.motors, status.armed)
        sim.advance()
        tc = clock()
        stack_s += tb - ta
        phys_s += tc - tb
        if drive is not None and k % 25 == 0:
            drive()
    wall = clock() - t0
    sim_s = ticks * sim.control_period_us * 1e-6
    steps = ticks * sim.substeps
    return {
        "scenario": scenario, "control": "truth" if truth else "ekf", "sim_s": sim_s, "wall_s": wall,
        "rtf": sim_s / wall, "us_per_phys_step": phys_s / steps * 1e6,
        "us_per_ctrl_tick": stack_s / ticks * 1e6, "us_per_loop_tick": wall / ticks * 1e6,
        "us_other_per_tick": (wall - phys_s - stack_s) / ticks * 1e6,
        "crashed": sim.crashed, "pos": tuple(round(v, 2) for v in sim.x[:3]),
    }


ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

# run in a child process with PYTHONPATH = one tree: that tree's own bench/sim_speed.py run(), timed on the
# chosen clock (the module's ``time`` is replaced by a namespace whose perf_counter is that clock)
_CHILD = r"""
import importlib.util, json, os, sys, time, types
tree, scenario, control, seconds, airframe, clock = sys.argv[1:7]
spec = importlib.util.spec_from_file_location("sim_speed_tree", os.path.join(tree, "bench", "sim_speed.py"))
mod = importlib.util.module_from_spec(spec)
spec.loader.exec_module(mod)
if clock == "process":
    mod.time = types.SimpleNamespace(perf_counter=time.process_time, time=time.time, sleep=time.sleep)
r = mod.run(scenario, control == "truth", float(seconds), airframe)
print("RESULT " + json.dumps({k: (list(v) if isinstance(v, tuple) else v) for k, v in r.items()}))
"""


def _machine() -> str:
    model = "unknown CPU"
    try:
        with open("/proc/cpuinfo") as f:
            model = next((ln.split(":", 1)[1].strip() for ln in f if ln.startswith("model name")), model)
    except OSError:
        pass
    return f"nproc {os.cpu_count()}, {model}, load average {' '.join(f'{x:.2f}' for x in os.getloadavg())}"


def tree_of(rev: str) -> str:
    """The directory of a tree to compare: ``rev`` itself if it is a directory, else REV's exported tree.

    Parameters
    ----------
    rev : str
        A directory holding a checkout (with ``bench/sim_speed.py``), or a git revision of this repository,
        exported once with ``git archive`` into ``/tmp/simspeed-<12-digit sha>``.

    Returns
    -------
    str
        The tree's root directory.
    """
    if os.path.isdir(rev):
        return os.path.abspath(rev)
    sha = subprocess.run(["git", "-C", ROOT, "rev-parse", "--verify", rev + "^{commit}"], check=True,
                         capture_output=True, text=True).stdout.strip()
    dest = f"/tmp/simspeed-{sha[:12]}"
    if not os.path.isfile(os.path.join(dest, "bench", "sim_speed.py")):
        os.makedirs(dest, exist_ok=True)
        arch = subprocess.run(["git", "-C", ROOT, "archive", sha], check=True, capture_output=True).stdout
        subprocess.run(["tar", "-x", "-C", dest], input=arch, check=True)
    return dest


def run_in_tree(tree: str, scenario: str, control: str, seconds: float, airframe: str, clock: str) -> dict:
    """One scenario flown by ``tree``'s own ``bench/sim_speed.py`` in a fresh child process.

    Parameters
    ----------
    tree : str
        Root directory of the tree (put first on the child's ``PYTHONPATH``).
    scenario : str
        ``"hover"`` or ``"square"``.
    control : str
        ``"truth"`` or ``"ekf"``.
    seconds : float
        Simulated seconds timed, s.
    airframe : str
        Airframe name.
    clock : str
        ``"process"`` (the child's CPU time) or ``"wall"`` (``perf_counter``).

    Returns
    -------
    dict
        That tree's ``run()`` result (``rtf``, ``wall_s``, ``us_per_ctrl_tick``, ...).
    """
    env = dict(os.environ, PYTHONPATH=tree)
    out = subprocess.run([sys.executable, "-c", _CHILD, tree, scenario, control, str(seconds), airframe, clock],
                         cwd=tree, env=env, capture_output=True, text=True)
    line = next((ln for ln in out.stdout.splitlines() if ln.startswith("RESULT ")), None)
    if line is None:
        raise RuntimeError(f"{tree} {scenario}/{control} failed:\n{out.stderr[-2000:]}")
    return json.loads(line[7:])


def compare(revs: list, seconds: float, repeat: int, airframe: str, clock: str, controls=("ekf", "truth"),
            scenarios=("hover", "square")) -> dict:
    """This tree against other trees, interleaved in one run; prints each tree's best RTF and the ratios.

    Parameters
    ----------
    revs : list of str
        Other trees: git revisions or directories (see :func:`tree_of`).
    seconds : float
        Simulated seconds timed per run, s.
    repeat : int
        Rounds; each round flies every scenario in every tree, one after the other.
    airframe : str
        Airframe name.
    clock : str
        ``"process"`` or ``"wall"`` (see :func:`run_in_tree`).
    controls, scenarios : tuple of str
        What to fly.

    Returns
    -------
    dict
        ``{(tree label, scenario, control): [rtf of each round]}``.
    """
    trees = [("this", ROOT)] + [(r, tree_of(r)) for r in revs]
    print(f"side by side, {airframe}, 1000 Hz RK4 physics / 250 Hz control, {seconds:g} s timed per run, "
          f"{repeat} interleaved rounds, clock {clock}, python {sys.version.split()[0]}")
    print("machine before:", _machine())
    rtf: dict = {}
    for _ in range(max(1, repeat)):
        for scenario in scenarios:
            for control in controls:
                for label, tree in trees:
                    r = run_in_tree(tree, scenario, control, seconds, airframe, clock)
                    rtf.setdefault((label, scenario, control), []).append(r["rtf"])
    print("machine after: ", _machine())
    hdr = f"{'tree':24} " + " ".join(f"{s + '/' + c:>13}" for s in scenarios for c in controls)
    print(hdr)
    print("-" * len(hdr))
    for label, tree in trees:
        cells = " ".join(f"{max(rtf[(label, s, c)]):13.2f}" for s in scenarios for c in controls)
        print(f"{label[:24]:24} {cells}")
    for label, _tree in trees[1:]:
        cells = " ".join(f"{max(rtf[('this', s, c)]) / max(rtf[(label, s, c)]):13.3f}"
                         for s in scenarios for c in controls)
        print(f"{('this / ' + label)[:24]:24} {cells}")
    print("(best real-time factor of the rounds; ratio > 1: this tree is faster)")
    return rtf


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=20.0, help="simulated seconds timed per scenario (default 20)")
    ap.add_argument("--repeat", type=int, default=3, help="runs per scenario; the fastest is reported (default 3)")
    ap.add_argument("--airframe", default="hexa_x")
    ap.add_argument("--no-bus", action="store_true", help="skip the zenoh publishing comparison")
    ap.add_argument("--compare", action="append", default=[], metavar="REV",
                    help="also run another tree (git revision or directory), interleaved; may be repeated")
    ap.add_argument("--clock", choices=("process", "wall"), default="process",
                    help="with --compare: time on the child's CPU clock (default) or on the wall clock")
    ap.add_argument("--control", choices=("both", "ekf", "truth"), default="both",
                    help="with --compare: which control source(s) to fly")
    args = ap.parse_args(argv)
    if args.compare:
        controls = ("ekf", "truth") if args.control == "both" else (args.control,)
        compare(args.compare, args.seconds, args.repeat, args.airframe, args.clock, controls)
        return
    try:
        import autopilot.estimation.ekf  # noqa: F401
        modes = (True, False)
    except Exception as e:                      # noqa: BLE001 - any import failure: truth only
        print(f"(autopilot.estimation.ekf does not import: {e!r}; truth control only)")
        modes = (True,)
    print(f"in-process lockstep, {args.airframe}, 1000 Hz RK4 physics / 250 Hz control, "
          f"{args.seconds:g} s timed per scenario (best of {args.repeat}), python {sys.version.split()[0]}")
    hdr = (f"{'scenario':8} {'control':7} {'RTF':>7} {'wall s':>7} {'us/phys step':>12} {'us/ctrl tick':>12} "
           f"{'us/other/tick':>13} {'us/loop tick':>12}")
    print(hdr)
    print("-" * len(hdr))
    res = {}
    for scenario in ("hover", "square"):
        for truth in modes:
            r = min((run(scenario, truth, args.seconds, args.airframe) for _ in range(max(1, args.repeat))),
                    key=lambda r: r["wall_s"])
            res[(scenario, r["control"])] = r
            note = "  CRASHED" if r["crashed"] else ""
            print(f"{r['scenario']:8} {r['control']:7} {r['rtf']:7.1f} {r['wall_s']:7.2f} {r['us_per_phys_step']:12.1f} "
                  f"{r['us_per_ctrl_tick']:12.1f} {r['us_other_per_tick']:13.1f} {r['us_per_loop_tick']:12.1f}{note}")
    print()
    base = res[("hover", "truth")]
    for key, r in res.items():
        if key == ("hover", "truth"):
            continue
        print(f"{key[0]}/{key[1]} vs hover/truth: RTF x{r['rtf'] / base['rtf']:.2f}, "
              f"control tick x{r['us_per_ctrl_tick'] / base['us_per_ctrl_tick']:.2f}, "
              f"physics step x{r['us_per_phys_step'] / base['us_per_phys_step']:.2f}")
    for scenario in ("hover", "square"):
        if (scenario, "ekf") in res:
            t, e = res[(scenario, "truth")], res[(scenario, "ekf")]
            print(f"{scenario}: EKF costs {e['us_per_ctrl_tick'] - t['us_per_ctrl_tick']:.1f} us per control tick; "
                  f"real-time factor truth/ekf = {t['rtf'] / e['rtf']:.2f}")
    if not args.no_bus:
        # the same loop with and without zenoh publishing (every topic subscribed by another process)
        print()
        print("zenoh bus: real-time factor with and without publishing (bench/bus_overhead.py)")
        import runpy
        here = os.path.dirname(os.path.abspath(__file__))
        try:
            mod = runpy.run_path(os.path.join(here, "bus_overhead.py"))
            mod["main"](["--sim-s", str(max(10.0, args.seconds)), "--blocks", "10"])
        except Exception as e:                  # noqa: BLE001 - zenoh missing or port busy: say so
            print(f"(bus comparison skipped: {type(e).__name__}: {e})")


if __name__ == "__main__":
    main()
