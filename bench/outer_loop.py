"""The outer loop's cost per call in flight (issue 15): median wall time of ``FlightStack._outer_loop`` and parts.

    PYTHONPATH=$PWD .venv/bin/python bench/outer_loop.py square ekf 15 outer,nav,traj,posatt

Flies ``bench/sim_speed.py``'s scenario (takeoff to 10 m, then ``hover`` or the 20 m ``square``; ``ekf`` or
``truth``) and times each call of the named stages with ``perf_counter``: ``outer`` (``FlightStack._outer_loop``),
``nav`` (``Navigator.update``), ``traj`` (``Trajectory.update``), ``posatt`` (``PositionControl.update_attitude``),
``pos`` (``PositionControl.update``), ``inner`` (``FlightStack._inner_loops``).  Prints the median and the mean of the
fastest 90 % per call (robust to preemption on a loaded machine; an empty timer's median is subtracted) and the
loop's CPU time per control tick.  The tree timed is the one on ``PYTHONPATH`` (``cd /other/tree &&
PYTHONPATH=$PWD python /this/tree/bench/outer_loop.py ...``): run two trees back to back, compare the ratios.
"""
import os
import statistics
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))     # sim_speed; the tree timed is PYTHONPATH's

import sim_speed                                              # noqa: E402
from autopilot.param_table import build_registry              # noqa: E402
from sitl.lockstep import SimConfig                           # noqa: E402
from sitl.vehicle import make_vehicle                         # noqa: E402

clock = time.perf_counter


class Timer:
    """Per-call durations of one callable.

    Parameters
    ----------
    fn : callable
        The wrapped bound method.
    """

    def __init__(self, fn):
        self.fn, self.d = fn, []

    def __call__(self, *a, **k):
        t0 = clock()
        r = self.fn(*a, **k)
        self.d.append(clock() - t0)
        return r


def main(argv):
    """Fly and print the per-call figures (see the module docstring).

    Parameters
    ----------
    argv : list of str
        ``scenario control seconds stages``.
    """
    scenario, control, seconds, which = argv[0], argv[1], float(argv[2]), argv[3].split(",")
    p = build_registry()
    p.set("MIS_TAKEOFF_ALT", 10.0)
    p.set("MPC_XY_CRUISE", 5.0)
    veh = make_vehicle(SimConfig(airframe="hexa_x", seed=1, sensor_preset="px4_gazebo"), p,
                       truth_control=control == "truth")
    sim_speed._takeoff(veh)
    drive = sim_speed._square_driver(veh) if scenario == "square" else None
    st = veh.stack
    targets = {"outer": (st, "_outer_loop"), "nav": (st.nav, "update"), "traj": (st.nav.ctx.traj, "update"),
               "pos": (st.pos, "update"), "posatt": (st.pos, "update_attitude"), "inner": (st, "_inner_loops")}
    timers = {}
    for w in which:
        owner, attr = targets[w]
        timers[w] = Timer(getattr(owner, attr))
        setattr(owner, attr, timers[w])
    ticks = int(round(seconds * 1e6 / veh.sim.control_period_us))
    c0 = time.process_time()
    for k in range(ticks):
        veh.tick()
        if drive is not None and k % 25 == 0:
            drive()
    cpu = (time.process_time() - c0) / ticks * 1e6
    empty = Timer(lambda: None)
    for _ in range(10000):
        empty()
    w0 = statistics.median(empty.d)
    parts = []
    for name, t in timers.items():
        if t.d:
            fast = sorted(t.d)[:max(1, int(len(t.d) * 0.9))]
            parts.append(f"{name} {(statistics.median(t.d) - w0) * 1e6:.2f}/{(statistics.fmean(fast) - w0) * 1e6:.2f}")
    print(f"machine: {sim_speed._machine()}")
    print(scenario, control, " ".join(parts), "(us per call: median / mean of the fastest 90 %)",
          f"loop cpu {cpu:.1f} us/tick")


if __name__ == "__main__":
    main(sys.argv[1:])
