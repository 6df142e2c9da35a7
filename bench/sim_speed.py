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

Prints numbers only; it asserts nothing about time.
"""
from __future__ import annotations

import argparse
import math
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from autopilot.frames import ned_to_lla                       # noqa: E402
from autopilot.modes.mode_table import Mode                        # noqa: E402
from autopilot.param_table import build_registry                  # noqa: E402
from autopilot.stack_io import Arm, Reposition, StackInput, Takeoff  # noqa: E402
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
        inp = StackInput(frame, sim.voltage_v, sim.current_a, sim.crashed, sim.truth_state() if truth else None)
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


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=20.0, help="simulated seconds timed per scenario (default 20)")
    ap.add_argument("--repeat", type=int, default=3, help="runs per scenario; the fastest is reported (default 3)")
    ap.add_argument("--airframe", default="hexa_x")
    ap.add_argument("--no-bus", action="store_true", help="skip the zenoh publishing comparison")
    args = ap.parse_args(argv)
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
