"""The vertical speed at a waypoint is what the next leg allows (issue 14, deliverable 2: the takeoff hand-over).

Maze rehearsal seed 10: a headwind drifted the vehicle behind the first leg during the takeoff climb, so the
takeoff point itself became the target (PX4 ``FlightTaskAuto`` "previous waypoint in front"); the reference sat
horizontally on it, and the turn speed of the vertical-to-horizontal corner there (1.8 m/s) let the climb go
through the takeoff altitude and on to 1.6 m above a first leg only 0.19 m higher.  Pure: the trajectory alone,
the vehicle a fixed lag behind the reference that the position controller closes with a 1 s time constant.
"""
from __future__ import annotations

import math

import pytest

from autopilot.control.trajectory import TrajLimits, Trajectory, max_speed_from_distance
from autopilot.param_table import build_registry

DT_S = 0.008
#: the maze plan in local NED: takeoff point (3 m), first waypoint (3.19 m), then a level 90 deg turn
TAKEOFF_NED_M = (0.0, 0.0, -3.0)
WP1_NED_M = (3.93, 7.22, -3.19)
WP2_NED_M = (3.93 + 7.22, 7.22 - 3.93, -3.19)


def _limits() -> TrajLimits:
    """The default parameters, the plan's 0.3 m acceptance radius and 4 m/s cruise."""
    return TrajLimits.from_params(build_registry(), 4.0, acc_rad=0.3)


def _leg_down_m(p) -> float:
    """Down of the leg takeoff -> WP1 at the along-track position of ``p`` (clamped to the leg), m."""
    lx, ly = WP1_NED_M[0] - TAKEOFF_NED_M[0], WP1_NED_M[1] - TAKEOFF_NED_M[1]
    n = math.hypot(lx, ly)
    frac = min(1.0, max(0.0, ((p[0] - TAKEOFF_NED_M[0]) * lx + (p[1] - TAKEOFF_NED_M[1]) * ly) / (n * n)))
    return TAKEOFF_NED_M[2] + (WP1_NED_M[2] - TAKEOFF_NED_M[2]) * frac


def _hand_over(start_alt_m: float, climb_m_s: float, behind_m: float = 0.45, lag_tau_s: float = 1.0,
               seconds: float = 6.0):
    """Fly the first leg from a reference on the takeoff point's vertical, the vehicle ``behind_m`` behind.

    Returns
    -------
    above_m : float
        Highest the reference got above the leg, m.
    below_m : float
        Lowest below it once the reference has reached the takeoff altitude, m.
    jump_m_s : float
        Largest step-to-step change of the unsmoothed vertical velocity setpoint, m/s.
    behind_steps : int
        Steps flown with the vehicle behind the leg by more than the acceptance radius.
    """
    lim = _limits()
    lx, ly = WP1_NED_M[0] - TAKEOFF_NED_M[0], WP1_NED_M[1] - TAKEOFF_NED_M[1]
    n = math.hypot(lx, ly)
    ux, uy = lx / n, ly / n
    tr = Trajectory((TAKEOFF_NED_M[0], TAKEOFF_NED_M[1], -start_alt_m), (0.0, 0.0, -climb_m_s))
    above = below = jump = 0.0
    behind_steps = 0
    vz_prev = None
    reached = False
    for k in range(int(seconds / DT_S)):
        off = behind_m * math.exp(-k * DT_S / lag_tau_s)
        ref = tr.pos
        veh = (ref[0] - off * ux, ref[1] - off * uy, ref[2])
        along = (veh[0] - TAKEOFF_NED_M[0]) * ux + (veh[1] - TAKEOFF_NED_M[1]) * uy
        behind_steps += along < 0.0 and math.hypot(veh[0] - TAKEOFF_NED_M[0], veh[1] - TAKEOFF_NED_M[1]) > 0.3
        p, _, _ = tr.update(veh, (TAKEOFF_NED_M, WP1_NED_M, WP2_NED_M), DT_S, lim)
        reached = reached or p[2] <= TAKEOFF_NED_M[2]
        if reached:                                 # from the takeoff altitude on (not the climb below it)
            above = max(above, _leg_down_m(p) - p[2])
            below = max(below, p[2] - _leg_down_m(p))
        vz = tr.unsmoothed_vel[2]
        if vz_prev is not None:
            jump = max(jump, abs(vz - vz_prev))
        vz_prev = vz
    return above, below, jump, behind_steps


@pytest.mark.parametrize("start_alt_m, climb_m_s", [
    (2.9, 0.6),         # 0.1 m below the takeoff point, climbing
    (2.25, 0.82),       # seed 10 itself: the takeoff accepted NAV_MC_ALT_RAD (0.8 m) short of its altitude
])
def test_behind_the_takeoff_point_the_climb_stops_at_the_first_leg(start_alt_m, climb_m_s):
    # Given the reference on the takeoff point's vertical at start_alt_m climbing at climb_m_s, the vehicle
    # 0.45 m behind the first leg (more than its 0.3 m acceptance radius: the takeoff point is the target)
    # When the first leg is flown
    above, below, jump, behind = _hand_over(start_alt_m, climb_m_s)
    print(f"start {start_alt_m} m at {climb_m_s} m/s: max {above:.3f} m above the leg, {below:.3f} m below, "
          f"largest vertical setpoint step {jump:.3f} m/s, {behind} steps behind the leg")
    assert behind > 10                          # the case: flown towards the takeoff point first
    # Then the reference stays within 0.3 m of the leg vertically (measured 0.13 m; 0.54 m and a 3 m/s
    # setpoint flip before the fix) and its vertical setpoint never jumps
    assert above < 0.25 and below < 0.25
    assert jump < 0.3


def test_a_straight_climb_through_a_waypoint_passes_it_at_the_speed_the_next_leg_allows():
    # Given a vertical climb 10 -> 30 m through a waypoint at 25 m straight on (next 30 m, same vertical)
    lim = TrajLimits(vel_up_m_s=3.0)
    tr = Trajectory((0.0, 0.0, -10.0))
    wps = ((0.0, 0.0, -10.0), (0.0, 0.0, -25.0), (0.0, 0.0, -30.0))
    vz_at = vz_max = 0.0
    for _ in range(int(10.0 / DT_S)):
        p, v, _ = tr.update(tr.pos, wps, DT_S, lim)
        vz_max = max(vz_max, -v[2])
        if p[2] <= -25.0:
            vz_at = -v[2]
            break
    # Then it climbs at the limit and passes the waypoint without stopping, at the speed from which the next leg
    # still stops at 30 m (5 m: 2.2 m/s; it passed at 3 m/s before, 0.8 m/s more than the next leg allows)
    leg = max_speed_from_distance(lim.jerk_m_s3, lim.acc_up_m_s2, 5.0, 0.0)
    print(f"vertical speed at the waypoint {vz_at:.3f} m/s (the next leg allows {leg:.3f}), max {vz_max:.3f}")
    assert vz_max == pytest.approx(3.0, abs=1e-6)
    assert leg - 0.05 < vz_at < leg + 0.05


def test_a_climb_then_descent_stops_climbing_at_the_apex():
    # Given a leg climbing 5 m over 10 m, then one descending 5 m over 10 m (the vertical direction reverses),
    # the apex accepted within 0.5 m horizontally and NAV_MC_ALT_RAD (0.8 m) vertically
    lim = TrajLimits(cruise_xy_m_s=5.0, vel_up_m_s=3.0, acc_rad_xy_m=0.5)
    tr = Trajectory((0.0, 0.0, -10.0))
    start, apex, end = (0.0, 0.0, -10.0), (10.0, 0.0, -15.0), (20.0, 0.0, -10.0)
    wps = (start, apex, end)
    top = 0.0
    for _ in range(int(12.0 / DT_S)):
        p, _, _ = tr.update(tr.pos, wps, DT_S, lim)
        top = max(top, -p[2])
        if wps[1] == apex and math.hypot(p[0] - apex[0], p[1] - apex[1]) < 0.5 and abs(p[2] - apex[2]) < 0.8:
            wps = (apex, end, end)
    # Then the reference does not climb beyond the apex (measured 0.27 m below it; 1.47 m above before: it
    # turned through the apex upwards at the speed of a 53 deg corner)
    print(f"highest {top:.3f} m, apex 15 m")
    assert top < 15.0 + 0.05


def test_below_a_level_leg_that_ends_in_a_descent_the_reference_rejoins_it_promptly():
    # Given a reference 0.5 m below a level leg at 15 m (30 m long) whose end turns into a 10 m descent
    lim = TrajLimits(cruise_xy_m_s=4.0, vel_up_m_s=3.0, acc_rad_xy_m=1.0)
    tr = Trajectory((0.0, 0.0, -14.5), (4.0, 0.0, 0.0))
    wps = ((0.0, 0.0, -15.0), (30.0, 0.0, -15.0), (30.0, 30.0, -5.0))
    t_s = None
    for k in range(int(6.0 / DT_S)):
        p, _, _ = tr.update(tr.pos, wps, DT_S, lim)
        if t_s is None and abs(p[2] + 15.0) < 0.1:
            t_s = (k + 1) * DT_S
    # Then it is within 0.1 m of the leg's altitude within 2 s (measured 1.06 s, as before the fix; 3.07 s when
    # the reference's offset below the leg counted as a vertical reversal at the leg's end: 0.25 m/s up)
    print(f"within 0.1 m of the leg after {t_s} s")
    assert t_s is not None and t_s < 2.0
