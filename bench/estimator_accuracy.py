"""EKF accuracy and cost on a 3-minute mission flown in-process on the estimate (default sensor preset).

Prints, side by side from one run: EKF horizontal / vertical position RMS error, velocity RMS, attitude
RMS against ground truth, the raw GPS error over the same flight, the estimator's cost per step (µs) and
the full stack's real-time factor.  Targets (issue): horizontal <= 0.3 m, vertical <= 0.5 m, velocity
<= 0.1 m/s, attitude <= 1 deg with GPS sigma 0.5 m; real-time factor >= 20x.  Nothing is asserted.

    python bench/estimator_accuracy.py [--seconds 180] [--seed 1]
"""
from __future__ import annotations

import argparse
import math
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from autopilot.estimation.ekf import EkfEstimator as Estimator  # noqa: E402
from autopilot.frames import lla_to_ned, ned_to_lla, quat_conj, quat_mul  # noqa: E402
from autopilot.mavlink.mission_protocol import MissionItem  # noqa: E402
from autopilot.modes.mode_table import Mode  # noqa: E402
from autopilot.param_table import build_registry  # noqa: E402
from autopilot.stack_io import Arm, SetMission, SetMode  # noqa: E402
from sitl.lockstep import SimConfig, Simulation  # noqa: E402
from sitl.vehicle import Vehicle, make_stack  # noqa: E402


class TimedEstimator(Estimator):
    """The EKF with the wall time of its updates summed (``spent_s``, ``updates``)."""

    def __init__(self, params):
        super().__init__(params)
        self.spent_s = 0.0
        self.updates = 0

    def update(self, frame):
        """:meth:`Estimator.update`, timed with ``perf_counter``."""
        t0 = time.perf_counter()
        r = super().update(frame)
        self.spent_s += time.perf_counter() - t0
        self.updates += 1
        return r


def square_mission(home, side_m: float, alt_m: float, laps: int):
    pts = [(side_m, 0.0), (side_m, side_m), (0.0, side_m), (0.0, 0.0)] * laps
    items = []
    for i, (n, e) in enumerate(pts):
        lat, lon, _ = ned_to_lla(n, e, 0.0, *home)
        items.append(MissionItem(seq=i, frame=3, command=16, current=1 if i == 0 else 0, autocontinue=1,
                                 param1=0.0, param2=2.0, param3=0.0, param4=float("nan"),
                                 x=int(round(lat * 1e7)), y=int(round(lon * 1e7)), z=alt_m, mission_type=0))
    return items


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=180.0)
    ap.add_argument("--seed", type=int, default=1)
    a = ap.parse_args()
    params = build_registry()
    params.set("MPC_XY_CRUISE", 5.0)
    cfg = SimConfig(seed=a.seed)
    # make_vehicle(cfg, params, truth_control=False), with the estimator timed inside the loop
    sim = Simulation(cfg)
    est = TimedEstimator(params)
    veh = Vehicle(sim, make_stack(sim, params, estimator=est))
    t_wall0 = time.perf_counter()
    veh.run_for(8.0)                                   # align and converge on the ground
    home = cfg.home_lla
    veh.command(SetMission(tuple(square_mission(home, 40.0, 15.0, laps=20)), 1))
    veh.command(Arm())
    veh.command(SetMode(Mode.MISSION))
    errs_h, errs_v, errs_vel, errs_att, gps_h, gps_v = [], [], [], [], [], []
    t_end = sim.t_us + int(a.seconds * 1e6)
    last_gps = None
    truth_hist = {}
    while sim.t_us < t_end:
        truth_hist[sim.t_us] = sim.truth_state().pos_ned_m
        if len(truth_hist) > 500:
            truth_hist.pop(next(iter(truth_hist)))
        st = veh.tick()
        if not st.armed:
            break
        if sim.t_us % 20_000 and st.sensors.gps is last_gps:   # sample at 50 Hz and at every new GPS fix
            continue
        o = st.origin_lla
        if o is None or st.landed:
            continue
        tr = sim.truth_state()
        es = st.state
        # truth in the estimator's frame (its origin is the first GPS fix)
        lat, lon, alt = ned_to_lla(*tr.pos_ned_m, *home)
        tn = lla_to_ned(lat, lon, alt, *o)
        errs_h.append((es.pos_ned_m[0] - tn[0]) ** 2 + (es.pos_ned_m[1] - tn[1]) ** 2)
        errs_v.append((es.pos_ned_m[2] - tn[2]) ** 2)
        errs_vel.append(sum((es.vel_ned_m_s[i] - tr.vel_ned_m_s[i]) ** 2 for i in range(3)))
        dq = quat_mul(quat_conj(tr.q_wxyz), es.q_wxyz)
        errs_att.append((2 * math.acos(min(1.0, abs(dq[0])))) ** 2)
        g = st.sensors.gps
        if g is not None and g is not last_gps:
            last_gps = g
            gn = lla_to_ned(g.lat_deg, g.lon_deg, g.alt_amsl_m, *home)
            tp = truth_hist.get(g.t_us)          # the fix is valid at g.t_us: compare with the truth then
            if tp is not None:
                gps_h.append((gn[0] - tp[0]) ** 2 + (gn[1] - tp[1]) ** 2)
                gps_v.append((gn[2] - tp[2]) ** 2)
    wall = time.perf_counter() - t_wall0
    sim_s = sim.t_us / 1e6

    def rms(v):
        return math.sqrt(sum(v) / len(v)) if v else float("nan")
    print(f"flight: {sim_s:.0f} sim-s ({len(errs_h)} samples in the air), mission laps of a 40 m square at 15 m, 5 m/s")
    print(f"{'quantity':28s} {'EKF':>10s} {'raw GPS':>10s} {'target':>10s}")
    print(f"{'horizontal position RMS (m)':28s} {rms(errs_h):10.3f} {rms(gps_h):10.3f} {'<= 0.3':>10s}")
    print(f"{'vertical position RMS (m)':28s} {rms(errs_v):10.3f} {rms(gps_v):10.3f} {'<= 0.5':>10s}")
    print(f"{'velocity RMS (m/s)':28s} {rms(errs_vel):10.3f} {'':>10s} {'<= 0.1':>10s}")
    print(f"{'attitude RMS (deg)':28s} {math.degrees(rms(errs_att)):10.3f} {'':>10s} {'<= 1':>10s}")
    print(f"estimator cost: {est.spent_s / max(est.updates, 1) * 1e6:.1f} us per update ({est.updates} updates, 250 Hz)")
    print(f"full stack (physics 1 kHz + sensors + EKF + control 250 Hz): real-time factor {sim_s / wall:.1f}x "
          f"(target >= 20x); EKF share of wall time {est.spent_s / wall * 100:.0f} %")
    return 0


if __name__ == "__main__":
    sys.exit(main())
