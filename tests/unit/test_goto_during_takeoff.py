"""A reposition (goto) taken over from the takeoff climb flies at cruise speed (no stall at the target altitude).

Pure navigator + trajectory, perfect tracking (the vehicle is where the reference is): the defect was a deadlock of
the line following.  The goto's line runs from where the vehicle was when the goto came (9.5 m) to the target
(10 m); the climb's momentum carried the reference above that line, and at the target altitude PX4's vertical
speed limit (``_getMaxZSpeed``, stop at the target altitude) is 0 while the direction to the line's L1 point still
pointed down: the whole velocity was scaled down with its vertical part (``clampToZNorm``) and the reference sat
there, 17 m short of a 20 m goto, for good.  PX4 aims at the target altitude; the vertical aim now never goes beyond it.
"""
from __future__ import annotations

import math

from autopilot.control.trajectory import TrajLimits, Trajectory
from autopilot.modes.home import Home
from autopilot.modes.mode_table import Mode
from autopilot.modes.navigator import GotoTarget, HoldPhase, Navigator
from autopilot.param_table import build_registry

DT = 0.008
HOME = Home(47.0, 8.0, 500.0, (0.0, 0.0, 0.0))
GOTO_N_M = 20.0
#: about twice the measured times (printed); the lower bound is the pure distance / MPC_XY_CRUISE
REACH_MAX_S = 12.0          # measured 6.08 s to NAV_ACC_RAD (2 m) after the takeoff, 6.08 s from HOLD at rest
SLOW_MAX_S = 0.5            # measured 0.0 s below 1 m/s farther than 3 m out after the first 1.5 s


def _goto_after_takeoff(goto_at_alt_m: float, max_s: float = 30.0):
    """Take off to 10 m; at ``goto_at_alt_m`` (None: after the handover to HOLD) a goto 20 m north at 10 m.

    Returns (seconds to NAV_ACC_RAD, seconds slow, altitude range during the goto, m, the navigator).
    """
    p = build_registry()
    p.set("MIS_TAKEOFF_ALT", 10.0)
    nav = Navigator(p)
    pos, vel = (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
    nav.enter(Mode.TAKEOFF, pos, vel, 0.0, True, 0, HOME)
    t_us, k = 0, 0
    while True:
        out = nav.update(t_us, DT, pos, vel, 0.0, False, HOME, None)
        pos, vel = out.pos_sp, out.vel_sp
        t_us += 8000
        if out.switch_to == Mode.HOLD:
            nav.enter(Mode.HOLD, pos, vel, 0.0, False, t_us, HOME)
            if goto_at_alt_m is None:
                break
        if goto_at_alt_m is not None and -pos[2] >= goto_at_alt_m:
            break
        assert t_us < 30_000_000, "takeoff did not finish"
    assert (nav.mode == Mode.TAKEOFF) == (goto_at_alt_m is not None)
    target = (GOTO_N_M, 0.0, -10.0)
    nav.enter(Mode.HOLD, pos, vel, 0.0, False, t_us, HOME, goto=GotoTarget(target, math.nan))
    assert nav.hold.phase == HoldPhase.GOTO
    t_s, slow_s, alts, reach_s = 0.0, 0.0, [], None
    while t_s < max_s:
        out = nav.update(t_us, DT, pos, vel, 0.0, False, HOME, None)
        pos, vel = out.pos_sp, out.vel_sp
        t_us += 8000
        t_s += DT
        alts.append(-pos[2])
        d = math.hypot(target[0] - pos[0], target[1] - pos[1])
        if t_s > 1.5 and d > 3.0 and math.hypot(vel[0], vel[1]) < 1.0:
            slow_s += DT
        if d < p["NAV_ACC_RAD"] and reach_s is None:
            reach_s = t_s
            break
    return reach_s, slow_s, (min(alts), max(alts)), nav


def test_goto_sent_during_the_takeoff_climb_flies_at_cruise_speed():
    # Given a takeoff to 10 m, when a goto 20 m north at 10 m comes at 9.5 m (still TAKEOFF)
    reach_s, slow_s, (lo, hi), _ = _goto_after_takeoff(9.5)
    # and the same goto after the takeoff has handed over to HOLD
    ref_s, ref_slow_s, _, _ = _goto_after_takeoff(None)
    print(f"\n[goto at 9.5 m in TAKEOFF] NAV_ACC_RAD reached after {reach_s:.2f} s, {slow_s:.2f} s slow, "
          f"altitude {lo:.2f}..{hi:.2f} m; [goto from HOLD] {ref_s:.2f} s, {ref_slow_s:.2f} s slow")
    # Then it is flown at cruise speed, as from HOLD (was: never reached, 30 s slow, stuck 17 m short)
    assert reach_s is not None, "goto not reached"
    assert GOTO_N_M / 5.0 < reach_s <= REACH_MAX_S
    assert slow_s <= SLOW_MAX_S
    assert reach_s <= 1.5 * ref_s
    # and the altitude stays near the takeoff/goto altitude (the climb's momentum only)
    assert 9.4 <= lo and hi <= 10.5


def test_the_vertical_aim_of_the_line_following_never_passes_the_target_altitude():
    # Given a reference on a goto's line from 9.5 m to 10 m, but above the line at the target altitude (the state
    # the takeoff's climb left it in), at rest
    lim = TrajLimits.from_params(build_registry(), 5.0, None, None, None, None)
    tr = Trajectory((2.0, 0.0, -10.0))
    wps = ((0.0, 0.0, -9.5), (GOTO_N_M, 0.0, -10.0), (GOTO_N_M, 0.0, -10.0))
    # When it flies the leg for 2 s
    for _ in range(int(2.0 / DT)):
        tr.update(tr.pos, wps, DT, lim)
    # Then it is under way at cruise speed at the target altitude (was: 0.0 m/s, still at 2.0 m)
    speed = math.hypot(*tr.vel[:2])
    print(f"\n[above the line at the target altitude] after 2 s: {speed:.2f} m/s at {tr.pos[0]:.2f} m, "
          f"altitude {-tr.pos[2]:.3f} m")
    assert speed >= 4.0
    assert abs(tr.pos[2] + 10.0) < 0.05
