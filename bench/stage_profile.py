"""Where a control tick's time goes: per-stage timers around the in-process loop (issue 15, deliverable 1).

    PYTHONPATH=. .venv/bin/python bench/stage_profile.py [--seconds 20] [--scenario square] [--truth]

Flies the scenario of ``bench/sim_speed.py`` (takeoff to 10 m, then ``hover`` or the 20 m ``square`` of
gotos, EKF unless ``--truth``) and wraps the stages of one tick with ``perf_counter`` timers (instance
attributes shadow the methods; nothing in the tree is changed): sensors, the estimator's ``update`` and
its ``state``/``status`` reads, the commander (its geofence check, manual-control monitor, failsafe, land
and failure detectors inside it), the navigator, the position, attitude and rate controllers, the mixer,
the status build, the actuators and the physics.  Nested stages are included in their parent's figure.
A wrapper costs about 0.2 us (``--clock process``: ~1 us); the empty-wrapper cost is measured and
subtracted.  Prints us per control
tick and the share of the loop, with the machine.  Asserts nothing about time.
"""
from __future__ import annotations

import argparse
import collections
import os
import sys
import threading
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import sim_speed                                              # noqa: E402
from autopilot.flight_stack import FlightStack                 # noqa: E402
from autopilot.param_table import build_registry              # noqa: E402
from sitl.lockstep import SimConfig                           # noqa: E402
from sitl.vehicle import make_vehicle                         # noqa: E402

clock = time.perf_counter      # --clock process: time.process_time (this process's CPU time only)


class Stage:
    """A timer around one callable; ``total_s`` accumulates the time spent inside, ``calls`` counts.

    Parameters
    ----------
    name : str
        Label printed in the table.
    fn : callable
        The wrapped callable (a bound method).
    """

    def __init__(self, name: str, fn):
        self.name, self.fn, self.total_s, self.calls = name, fn, 0.0, 0

    def __call__(self, *a, **kw):
        t0 = clock()
        r = self.fn(*a, **kw)
        self.total_s += clock() - t0
        self.calls += 1
        return r


def _wrap(obj, attr: str, name: str, stages: list) -> None:
    s = Stage(name, getattr(obj, attr))
    setattr(obj, attr, s)
    stages.append(s)


def _wrapper_cost_s(n: int = 200_000) -> float:
    s = Stage("empty", lambda: None)
    t0 = clock()
    for _ in range(n):
        s()
    t1 = clock()
    f = s.fn
    for _ in range(n):
        f()
    return max(0.0, ((t1 - t0) - (clock() - t1)) / n)


def profile(scenario: str, truth: bool, seconds: float, airframe: str = "hexa_x"):
    """Fly the scenario with stage timers; returns (rows of (name, us per tick, calls per tick), loop us per tick).

    Parameters
    ----------
    scenario : str
        ``"hover"`` or ``"square"``.
    truth : bool
        Fly on the true state (the estimator still runs).
    seconds : float
        Simulated seconds timed after the takeoff, s.
    airframe : str
        Airframe name.
    """
    p = build_registry()
    p.set("MIS_TAKEOFF_ALT", 10.0)
    p.set("MPC_XY_CRUISE", 5.0)
    veh = make_vehicle(SimConfig(airframe=airframe, seed=1, sensor_preset="px4_gazebo"), p, truth_control=truth)
    sim_speed._takeoff(veh)
    drive = sim_speed._square_driver(veh) if scenario == "square" else None
    sim, stack = veh.sim, veh.stack
    stages: list = []
    _wrap(sim, "sample_sensors", "sensors (Simulation.sample_sensors)", stages)
    for label, owner, attr in FlightStack.stage_points(stack):     # the stack names its own stages
        _wrap(owner, attr, label, stages)
    _wrap(sim, "actuate", "actuators (Simulation.actuate)", stages)
    _wrap(sim, "advance", "physics (Simulation.advance: 4 RK4 steps)", stages)
    ticks = int(round(seconds * 1e6 / sim.control_period_us))
    t0 = clock()
    for k in range(ticks):
        veh.tick()
        if drive is not None and k % 25 == 0:
            drive()
    wall = clock() - t0
    w = _wrapper_cost_s()
    n_wrappers_per_tick = sum(s.calls for s in stages) / ticks
    loop_us = (wall / ticks - n_wrappers_per_tick * w) * 1e6
    # a stage's total also holds its nested stages' timers: subtract every descendant's calls too
    depth = [len(s.name) - len(s.name.lstrip(" ")) for s in stages]
    nested = [sum(stages[j].calls for j in range(i + 1, next((k for k in range(i + 1, len(stages))
                                                              if depth[k] <= depth[i]), len(stages))))
              for i in range(len(stages))]
    rows = [(s.name, (s.total_s - (s.calls + nested[i]) * w) / ticks * 1e6, s.calls / ticks)
            for i, s in enumerate(stages)]
    return rows, loop_us, w * 1e6


def sample(scenario: str, truth: bool, seconds: float, interval_s: float = 0.001, top: int = 25):
    """A py-spy-style sampling view: the innermost project function of the flying thread, every ``interval_s``.

    A helper thread reads ``sys._current_frames()`` (it gets the interpreter lock at the switch interval, so
    the samples fall at arbitrary bytecodes of the loop); no stage timers.  Returns [(share, "file:function")]
    of the ``top`` functions where the loop was, counting library frames (numpy, filterpy) as their caller.

    Parameters
    ----------
    scenario : str
        ``"hover"`` or ``"square"``.
    truth : bool
        Fly on the true state.
    seconds : float
        Simulated seconds timed after the takeoff, s.
    interval_s : float
        Sampling period, s.
    top : int
        Rows returned.
    """
    p = build_registry()
    p.set("MIS_TAKEOFF_ALT", 10.0)
    p.set("MPC_XY_CRUISE", 5.0)
    veh = make_vehicle(SimConfig(seed=1, sensor_preset="px4_gazebo"), p, truth_control=truth)
    sim_speed._takeoff(veh)
    drive = sim_speed._square_driver(veh) if scenario == "square" else None
    main_id = threading.get_ident()
    counts: collections.Counter = collections.Counter()
    done = threading.Event()
    roots = (os.sep + "autopilot" + os.sep, os.sep + "sitl" + os.sep)

    def sampler():
        while not done.is_set():
            f = sys._current_frames().get(main_id)
            while f is not None and not any(r in f.f_code.co_filename for r in roots):
                f = f.f_back
            if f is not None:
                name = f.f_code.co_filename.split(os.sep)
                counts[f"{'/'.join(name[-2:])}:{f.f_code.co_name}"] += 1
            time.sleep(interval_s)
    th = threading.Thread(target=sampler, daemon=True)
    th.start()
    ticks = int(round(seconds * 1e6 / veh.sim.control_period_us))
    for k in range(ticks):
        veh.tick()
        if drive is not None and k % 25 == 0:
            drive()
    done.set()
    th.join()
    n = sum(counts.values()) or 1
    return [(c / n, name) for name, c in counts.most_common(top)], n


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--scenario", choices=("hover", "square"), default="square")
    ap.add_argument("--truth", action="store_true", help="fly on the true state")
    ap.add_argument("--clock", choices=("wall", "process"), default="wall",
                    help="perf_counter (default) or the process's CPU time (a loaded machine)")
    ap.add_argument("--sample", action="store_true", help="a sampling view instead of the stage timers")
    args = ap.parse_args(argv)
    if args.sample:
        print(f"machine: {sim_speed._machine()}, python {sys.version.split()[0]}")
        rows, n = sample(args.scenario, args.truth, args.seconds)
        print(f"{args.scenario} on {'truth' if args.truth else 'the EKF'}: {n} samples, innermost project function")
        for share, name in rows:
            print(f"{share * 100:5.1f}%  {name}")
        return
    global clock
    if args.clock == "process":
        clock = time.process_time
    print(f"machine: {sim_speed._machine()}, python {sys.version.split()[0]}")
    rows, loop_us, w_us = profile(args.scenario, args.truth, args.seconds)
    print(f"{args.scenario} on {'truth' if args.truth else 'the EKF'}, {args.seconds:g} s timed, clock {args.clock}; "
          f"wrapper cost {w_us:.2f} us subtracted; loop {loop_us:.1f} us per control tick "
          f"(RTF {4000.0 / loop_us:.1f})")
    print(f"{'stage':56} {'us/tick':>8} {'share':>6} {'calls/tick':>10}")
    for name, us, calls in rows:
        print(f"{name:56} {us:8.1f} {us / loop_us * 100:5.1f}% {calls:10.2f}")
    print("(nested stages are included in the stage above them)")


if __name__ == "__main__":
    main()
