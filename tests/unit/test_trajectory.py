"""Auto-mode trajectory (PX4 PositionSmoothing / VelocitySmoothing / TrajMath): speeds at waypoints, braking,
line following, limits."""
from __future__ import annotations

import math

import pytest

from autopilot.control.trajectory import (TrajLimits, Trajectory, braking_distance, max_speed_from_distance,
                                          speed_at_waypoint, xy_speed_from_waypoints)
from autopilot.control.velocity_smoothing import VelocitySmoothing
from autopilot.modes.mode_table import Mode
from autopilot.modes.navigator import HoldPhase, Navigator
from autopilot.param_table import build_registry

LIM = TrajLimits(cruise_xy_m_s=5.0, acc_xy_m_s2=3.0, jerk_m_s3=4.0, acc_rad_xy_m=3.0, traj_p=0.5)
DT = 0.008


def _leg(turn_deg: float, leg_m: float = 20.0):
    """start -> target (north), then a turn of ``turn_deg`` to the next waypoint."""
    a = math.radians(turn_deg)
    return (0.0, 0.0, -10.0), (leg_m, 0.0, -10.0), (leg_m + leg_m * math.cos(a), leg_m * math.sin(a), -10.0)


@pytest.mark.parametrize("turn_deg, expected", [
    (0.0, 5.0),                                                     # straight on: cruise
    (45.0, math.sqrt(0.5 * 3.0 * 3.0 * math.tan(math.radians(135.0) / 2))),   # 3.30 m/s
    (90.0, math.sqrt(0.5 * 3.0 * 3.0)),                             # 2.12 m/s
    (180.0, 0.0),                                                   # reversal: stop
])
def test_speed_at_waypoint_from_the_turn_angle(turn_deg, expected):
    # Given a waypoint 20 m ahead and the next one 20 m on, turned by turn_deg, acceptance radius 3 m,
    # MPC_ACC_HOR 3, MPC_XY_TRAJ_P 0.5, cruise 5 m/s
    start, target, nxt = _leg(turn_deg)
    # When the speed at the waypoint is computed (PX4 computeStartXYSpeedFromWaypoints)
    v = speed_at_waypoint(start, target, nxt, exit_speed=math.inf, lim=LIM)
    # Then it is sqrt(traj_p * acc * radius * tan(alpha / 2)), capped at cruise
    assert v == pytest.approx(expected, abs=1e-6)


def test_speed_at_waypoint_zero_when_it_is_the_last_point_or_the_next_is_within_the_radius():
    start, target, _ = _leg(0.0)
    assert speed_at_waypoint(start, target, target, math.inf, LIM) == 0.0
    assert speed_at_waypoint(start, target, (target[0] + 2.0, 0.0, -10.0), math.inf, LIM) == 0.0


def test_speed_at_waypoint_limited_by_stopping_at_the_next_one():
    # Given collinear waypoints only 5 m apart, When the speed is planned over [here, target, next (a stop)]
    # Then the speed at the target is what still stops within 5 m (PX4 computeXYSpeedFromWaypoints)
    here, target, nxt = (0.0, 0.0, 0.0), (1.0, 0.0, 0.0), (6.0, 0.0, 0.0)
    v = xy_speed_from_waypoints((here, target, nxt), LIM)
    at_target = max_speed_from_distance(4.0, 3.0, 5.0, 0.0)
    assert v == pytest.approx(max_speed_from_distance(4.0, 3.0, 1.0, at_target))
    assert v < 5.0


def test_max_speed_from_distance_is_px4s_root():
    # v^2 + (4 a^2 / j) v - 2 a d = 0 with j 4, a 3, d 20: v = (-9 + sqrt(81 + 480)) / 2
    assert max_speed_from_distance(4.0, 3.0, 20.0, 0.0) == pytest.approx((-9 + math.sqrt(561)) / 2)
    assert max_speed_from_distance(4.0, 3.0, 0.0, 2.0) == 2.0


def test_braking_distance_from_5_m_s_within_px4_limits():
    # Given 5 m/s, MPC_ACC_HOR 3, MPC_JERK_AUTO 4
    # When the reference brakes (force_stop) with the jerk/acceleration limits
    tr = Trajectory((0.0, 0.0, -10.0), (5.0, 0.0, 0.0))
    acc_max, t = 0.0, 0.0
    prev_a = 0.0
    jerk_max = 0.0
    while tr.vel[0] > 1e-4 and t < 10.0:
        p, v, a = tr.update(tr.pos, (p0 := (0.0, 0.0, -10.0), p0, p0), DT, LIM, single=True, force_stop=True)
        acc_max = max(acc_max, abs(a[0]))
        jerk_max = max(jerk_max, abs(a[0] - prev_a) / DT)
        prev_a = a[0]
        t += DT
    stop = tr.pos[0]
    # Then it stops after v^2/2a + v a / 2j (the jerk ramps) = 6.04 m, never above the limits,
    # and within PX4's braking-stop distance v (v / 2a + 0.6) = 7.17 m that HOLD targets
    assert stop == pytest.approx(25 / 6 + 5 * 3 / 8, abs=0.05)
    assert stop <= braking_distance(5.0, 4.0, 3.0, 0.6 * 4.0)
    assert braking_distance(5.0, 4.0, 3.0, 2.4) == pytest.approx(25 / 6 + 3.0)
    assert acc_max <= 3.0 + 1e-9 and jerk_max <= 4.0 + 1e-6
    assert tr.vel == pytest.approx([0.0, 0.0, 0.0], abs=1e-4)


def test_hold_from_5_m_s_stops_at_the_braking_stop_and_holds():
    # Given the navigator in HOLD entered at 5 m/s north (PX4 calculate_breaking_stop)
    p = build_registry()
    nav = Navigator(p)
    nav.enter(Mode.HOLD, (0.0, 0.0, -10.0), (5.0, 0.0, 0.0), 0.0, False, 0, None)
    bd = braking_distance(5.0, p["MPC_JERK_AUTO"], p["MPC_ACC_HOR"], 0.6 * p["MPC_JERK_AUTO"])
    assert nav.target == pytest.approx((bd, 0.0, -10.0)) and nav.phase is HoldPhase.HOLD
    # When the reference is flown (vehicle on the reference) for 15 s
    pos, amax, vmax_back = (0.0, 0.0, -10.0), 0.0, 0.0
    for k in range(int(15 / DT)):
        out = nav.update(k * 8000, DT, pos, (0, 0, 0), 0.0, False, None, None)
        pos = out.pos_sp
        amax = max(amax, math.hypot(*out.acc_sp[:2]))
        vmax_back = min(vmax_back, out.vel_sp[0])
    # Then it never exceeds MPC_ACC_HOR, never backs up, and sits on the braking stop
    assert amax <= p["MPC_ACC_HOR"] + 1e-9 and vmax_back >= -1e-6
    assert pos == pytest.approx((bd, 0.0, -10.0), abs=0.02)


def _fly(tr, wps, seconds, lim=LIM, single=False):
    out = []
    for _ in range(int(seconds / DT)):
        out.append(tr.update(tr.pos, wps, DT, lim, single=single))
    return out


def test_collinear_fly_through_keeps_cruise_speed():
    # Given a reference at cruise towards a waypoint with the next one 20 m further on, same line
    tr = Trajectory((0.0, 0.0, -10.0), (5.0, 0.0, 0.0))
    wps = ((0.0, 0.0, -10.0), (20.0, 0.0, -10.0), (40.0, 0.0, -10.0))
    # When it flies until it is at the waypoint
    speeds = []
    while tr.pos[0] < 20.0:
        p, v, a = tr.update(tr.pos, wps, DT, LIM)
        speeds.append(math.hypot(v[0], v[1]))
    # Then it never slowed down
    assert min(speeds) >= 5.0 - 1e-3


def test_turn_slows_only_to_the_turn_speed():
    # Given a 90 deg turn at a waypoint 20 m ahead (radius 3 m)
    tr = Trajectory((0.0, 0.0, -10.0), (5.0, 0.0, 0.0))
    start, target, nxt = _leg(90.0)
    speeds = []
    while tr.pos[0] < target[0] - LIM.acc_rad_xy_m:      # until the acceptance radius
        p, v, a = tr.update(tr.pos, (start, target, nxt), DT, LIM)
        speeds.append(math.hypot(v[0], v[1]))
    # Then at the acceptance radius the speed is no lower than the turn speed needs (a small jerk lag)
    turn = speed_at_waypoint(start, target, nxt, math.inf, LIM)
    assert turn == pytest.approx(2.121, abs=1e-3)
    assert speeds[-1] >= turn - 0.05 and speeds[-1] <= turn + 1.0
    assert max(speeds) == pytest.approx(5.0, abs=1e-6)


def test_line_following_pulls_the_reference_back_onto_the_leg():
    # Given a reference 4 m east of the leg (0,0) -> (60,0) (acceptance radius 3 m), moving north at 5 m/s
    tr = Trajectory((10.0, 4.0, -10.0), (5.0, 0.0, 0.0))
    wps = ((0.0, 0.0, -10.0), (60.0, 0.0, -10.0), (60.0, 0.0, -10.0))
    # When it flies 5 s with the triplet (off track: to the line first, then L1 along it), and another
    # one without (straight at the target)
    _fly(tr, wps, 5.0)
    straight = Trajectory((10.0, 4.0, -10.0), (5.0, 0.0, 0.0))
    _fly(straight, wps, 5.0, single=True)
    # Then the line-following reference is back near the line, the straight one still beside it
    assert abs(tr.pos[1]) < 1.0
    assert abs(straight.pos[1]) > 2.0


def test_a_turn_at_a_waypoint_converges_to_the_next_leg():
    # Given the reference passing (20, 0) at 2 m/s northwards, new leg (20, 0) -> (20, 30) (east)
    tr = Trajectory((19.0, 0.0, -10.0), (2.0, 0.0, 0.0))
    wps = ((20.0, 0.0, -10.0), (20.0, 30.0, -10.0), (20.0, 30.0, -10.0))
    outs = _fly(tr, wps, 8.0)
    # Then it turns onto the leg (L1 point on the line) without drifting more than 2 m beyond it
    assert max(p[0] for p, _, _ in outs) < 22.0
    assert abs(tr.pos[0] - 20.0) < 0.3 and tr.pos[1] > 15.0


def test_climb_and_descent_limits_and_straight_3d_line():
    # Given a goto 30 m north and 10 m up, When flown, Then the climb never exceeds MPC_Z_V_AUTO_UP,
    # horizontal never cruise, and the path stays on the straight line (time-synchronised axes)
    lim = TrajLimits(vel_up_m_s=1.0, cruise_xy_m_s=5.0)
    tr = Trajectory((0.0, 0.0, -10.0))
    wps = ((0.0, 0.0, -10.0), (30.0, 0.0, -20.0), (30.0, 0.0, -20.0))
    outs = _fly(tr, wps, 40.0, lim=lim)
    assert min(v[2] for _, v, _ in outs) >= -1.0 * 1.01
    assert max(math.hypot(v[0], v[1]) for _, v, _ in outs) <= 5.0 * 1.01
    dev = max(abs(p[2] - (-10.0 - p[0] / 3.0)) for p, _, _ in outs)
    assert dev < 0.5
    assert tr.pos == pytest.approx([30.0, 0.0, -20.0], abs=1e-9)       # arrived: snapped on the target


def test_velocity_smoothing_reaches_the_setpoint_within_limits():
    # Given one axis at rest, jerk 4, accel 3, When asked for 5 m/s
    ax = VelocitySmoothing()
    ax.max_jerk, ax.max_accel, ax.max_vel = 4.0, 3.0, 12.0
    ax.update_durations(5.0)
    # Then the profile lasts a/j + (v - a^2/j)/a + a/j and ends at 5 m/s with zero acceleration
    assert ax.total_time == pytest.approx(0.75 + (5 - 2.25) / 3 + 0.75)
    ax.update_traj(ax.total_time + 0.1)
    assert ax.v == pytest.approx(5.0) and ax.a == pytest.approx(0.0, abs=1e-9)


def test_emergency_braking_when_starting_far_beyond_the_limits():
    # Given a reference reset at 20 m/s (MPC_XY_VEL_MAX 12), When stepped, Then it brakes at up to 1 g
    tr = Trajectory((0.0, 0.0, -10.0), (20.0, 0.0, 0.0))
    outs = _fly(tr, ((0.0, 0.0, -10.0),) * 3, 1.0, single=True)
    assert tr.emergency_braking and min(a[0] for _, _, a in outs) < -LIM.acc_xy_m_s2
    _fly(tr, ((0.0, 0.0, -10.0),) * 3, 5.0, single=True)
    assert not tr.emergency_braking


def _nav_fly(nav, pos, seconds):
    """Fly the navigator's reference (vehicle on it) for ``seconds``; return (positions, speeds)."""
    ps, vs = [], []
    for k in range(int(seconds / DT)):
        out = nav.update(k * 8000, DT, pos, (0, 0, 0), 0.0, False, None, None)
        pos = out.pos_sp
        ps.append(pos)
        vs.append(math.hypot(*out.vel_sp[:2]))
    return ps, vs


def test_goto_speed_from_reposition_and_do_change_speed_mid_goto():
    # Given a goto 200 m north at the DO_REPOSITION ground speed 3 m/s (param1)
    from autopilot.modes.navigator import GotoTarget
    nav = Navigator(build_registry())
    nav.set_cruise_speed(3.0)
    nav.enter(Mode.HOLD, (0.0, 0.0, -10.0), (0.0, 0.0, 0.0), 0.0, False, 0, None,
              goto=GotoTarget((200.0, 0.0, -10.0), float("nan")))
    ps, vs = _nav_fly(nav, (0.0, 0.0, -10.0), 10.0)
    # Then it cruises at 3 m/s, facing the target (MPC_YAW_MODE 0: yaw 0 = north)
    assert max(vs) == pytest.approx(3.0, abs=0.01) and nav.yaw_sp == pytest.approx(0.0)
    # When DO_CHANGE_SPEED 8 m/s arrives mid-goto, Then the goto speeds up to it
    nav.set_cruise_speed(8.0)
    ps, vs = _nav_fly(nav, ps[-1], 10.0)
    assert max(vs) == pytest.approx(8.0, abs=0.01)


def test_goto_with_a_yaw_holds_that_heading():
    from autopilot.modes.navigator import GotoTarget
    nav = Navigator(build_registry())
    nav.enter(Mode.HOLD, (0.0, 0.0, -10.0), (0.0, 0.0, 0.0), 0.0, False, 0, None,
              goto=GotoTarget((0.0, 50.0, -10.0), 1.0))
    _nav_fly(nav, (0.0, 0.0, -10.0), 2.0)
    assert nav.yaw_sp == 1.0
    # without a yaw it turns to the target (east, pi/2)
    nav.enter(Mode.HOLD, (0.0, 0.0, -10.0), (0.0, 0.0, 0.0), 0.0, False, 0, None,
              goto=GotoTarget((0.0, 50.0, -10.0), float("nan")))
    _nav_fly(nav, (0.0, 0.0, -10.0), 0.1)
    assert nav.yaw_sp == pytest.approx(math.pi / 2)


def test_hold_during_a_goto_brakes_instead_of_flying_on():
    # Given a goto 100 m north, 3 s in (at cruise)
    from autopilot.modes.navigator import GotoTarget
    p = build_registry()
    nav = Navigator(p)
    nav.enter(Mode.HOLD, (0.0, 0.0, -10.0), (0.0, 0.0, 0.0), 0.0, False, 0, None,
              goto=GotoTarget((100.0, 0.0, -10.0), float("nan")))
    ps, vs = _nav_fly(nav, (0.0, 0.0, -10.0), 6.0)
    here, v = ps[-1], vs[-1]
    # When HOLD is entered again (the commander does so for a Hold during a goto)
    nav.enter(Mode.HOLD, here, (v, 0.0, 0.0), 0.0, False, 0, None)
    assert not nav.goto_active
    ps, _ = _nav_fly(nav, here, 15.0)
    # Then it stops at PX4's braking stop, far short of the goto target
    bd = braking_distance(v, p["MPC_JERK_AUTO"], p["MPC_ACC_HOR"], 0.6 * p["MPC_JERK_AUTO"])
    assert ps[-1][0] - here[0] == pytest.approx(bd, abs=0.05)
