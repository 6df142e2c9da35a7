"""What ULog logging costs: the same in-process flight with and without the logger, real-time factor of each.

    python bench/ulog_overhead.py [REPEATS [PROFILE]]

Flies (lockstep, no sockets, as fast as possible) 10 s idle, takeoff, 30 s hold, land and 10 s on the
ground, once without and once with :class:`autopilot.shell.flight_logger.FlightLogger` (``SDLOG_MODE`` 1:
logging from boot, so the whole flight is logged), REPEATS times alternately (default 3); the best CPU
time of each (``time.process_time``: this process only, so other load on the machine counts less) is
compared.  PROFILE is ``SDLOG_PROFILE`` (default 1; 17 adds PX4's high-rate topics).
The budget is 10 % of the real-time factor.
"""
from __future__ import annotations

import os
import platform
import sys
import tempfile
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from autopilot.param_table import build_registry  # noqa: E402
from autopilot.shell.flight_logger import FlightLogger  # noqa: E402
from autopilot.stack_io import Arm, Land, Takeoff  # noqa: E402
from sitl.lockstep import SimConfig  # noqa: E402
from sitl.vehicle import make_vehicle  # noqa: E402


def fly(log_dir: str | None, profile: int) -> tuple[float, float, int, float]:
    """One flight; returns (CPU s, sim s, log bytes, share of the wall time spent inside the logger)."""
    params = build_registry({"SDLOG_MODE": 1, "SDLOG_PROFILE": profile}, with_logger=True)
    v = make_vehicle(SimConfig(seed=1), params)
    logger = None
    cb = None
    spent = [0.0]
    if log_dir is not None:
        logger = FlightLogger(log_dir, params, (13, 1, 1), truth_origin_lla=v.sim.cfg.home_lla)
        logger.boot(v.t_us)
        truth = v.sim.truth_state

        def cb(st):
            t = time.perf_counter()
            logger.step(st, truth)
            spent[0] += time.perf_counter() - t
    t0, w0 = time.process_time(), time.perf_counter()
    v.run_for(10.0, cb)
    v.command(Takeoff())
    v.command(Arm())
    v.run_for(30.0, cb)
    v.command(Land())
    v.run_for(25.0, cb)
    wall, wall_s = time.process_time() - t0, time.perf_counter() - w0
    size = 0
    if logger is not None:
        logger.close()
        size = sum(os.path.getsize(p) for p in logger.paths)
    return wall, v.t_us / 1e6, size, spent[0] / wall_s


def main() -> int:
    repeats = int(sys.argv[1]) if len(sys.argv) > 1 else 3
    profile = int(sys.argv[2]) if len(sys.argv) > 2 else 1
    off, on, inside, size, sim_s = [], [], [], 0, 0.0
    with tempfile.TemporaryDirectory() as d:
        for i in range(repeats):
            w, sim_s, _, _ = fly(None, profile)
            off.append(w)
            w, sim_s, size, spent = fly(os.path.join(d, str(i)), profile)
            on.append(w)
            inside.append(spent)
    rtf_off, rtf_on = sim_s / min(off), sim_s / min(on)
    cost = 100.0 * (1.0 - rtf_on / rtf_off)
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cpus, Python {platform.python_version()}")
    print(f"flight {sim_s:.0f} s sim, SDLOG_PROFILE {profile}, best of {repeats}")
    print(f"without logger: {min(off):.2f} s CPU, real-time factor {rtf_off:.2f}")
    print(f"with logger:    {min(on):.2f} s CPU, real-time factor {rtf_on:.2f}, log {size / 1e6:.2f} MB")
    print(f"logging costs {cost:.1f} % of the real-time factor (A/B; budget 10 %)")
    print(f"time inside the logger: {100.0 * min(inside):.1f} % of the logged run "
          f"(median {100.0 * sorted(inside)[len(inside) // 2]:.1f} %)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
