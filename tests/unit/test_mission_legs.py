"""Mission legs flown by the trajectory generator (pure, no vehicle): the reference returns onto the leg's line,
horizontally and vertically, after a corner cut or a short takeoff, and the off-track point is at the line's
height (the sag of issue 14: it took the target's height, so a vehicle off the line headed for the next altitude)."""
from __future__ import annotations

import math

import pytest

from autopilot.control.trajectory import TrajLimits, Trajectory, internal_waypoints

DT = 0.02
LIM = TrajLimits(cruise_xy_m_s=4.0, acc_rad_xy_m=3.0)


def _line_z(p, a, b):
    """Height (NED down) of the leg a -> b at p's horizontal position along it."""
    L = math.hypot(b[0] - a[0], b[1] - a[1])
    s = ((p[0] - a[0]) * (b[0] - a[0]) + (p[1] - a[1]) * (b[1] - a[1])) / L
    return a[2] + (b[2] - a[2]) * min(max(s / L, 0.0), 1.0)


def _fly(tr, wps, seconds, lim=LIM):
    outs = []
    for _ in range(int(seconds / DT)):
        outs.append(tr.update(tr.pos, wps, DT, lim))
    return outs


def test_the_off_track_point_is_at_the_lines_height():
    # Given a climb leg from 5 m to 15 m up over 30 m (NED) and a vehicle 2 m beside it, 10 m along
    prev, target = (0.0, 0.0, -5.0), (30.0, 0.0, -15.0)
    p, closest, nxt = internal_waypoints((10.0, 2.0, -8.0), (prev, target, target), 0.3)
    # Then it flies to the closest point of the line first, at the line's height there (not the target's)
    assert closest == pytest.approx((10.0, 0.0, -5.0 - 10.0 / 3.0))
    assert nxt == target


def test_after_a_cut_the_reference_rejoins_a_climb_line():
    # Given the reference 0.8 m above a 1:3 climb leg at its start, moving along it (a vertical corner cut)
    a, b = (0.0, 0.0, -5.0), (60.0, 0.0, -25.0)
    tr = Trajectory((0.0, 0.0, -5.8), (3.0, 0.0, -1.0))
    outs = _fly(tr, (a, b, b), 8.0)
    # Then within ~15 m along the leg it is back on the line (PX4 aimed at the target: 0.5 m off after 15 m)
    late = [abs(p[2] - _line_z(p, a, b)) for p, _, _ in outs if 15.0 < p[0] < 40.0]
    print(f"\n[climb line] max height error 15..40 m along: {max(late):.3f} m")
    assert late and max(late) < 0.1


def test_after_a_turn_the_reference_rejoins_the_next_leg_near_the_acceptance_radius():
    # Given the reference 3 m before a 90 deg corner at 2.1 m/s (the turn speed for 3 m), target switched
    tr = Trajectory((17.0, 0.0, -5.0), (2.1, 0.0, 0.0))
    wps = ((20.0, 0.0, -5.0), (20.0, 40.0, -5.0), (20.0, 40.0, -5.0))
    outs = _fly(tr, wps, 10.0)
    # Then 6 m after the corner it is within 0.3 m of the new leg (PX4's 5 m L1 minimum: ~1 m inside)
    after = [abs(p[0] - 20.0) for p, _, _ in outs if 6.0 < p[1] < 30.0]
    print(f"\n[turn] max cross-track 6..30 m after the corner: {max(after):.3f} m")
    assert after and max(after) < 0.3
    assert max(p[0] for p, _, _ in outs) < 21.0            # and no wide overshoot beyond it
