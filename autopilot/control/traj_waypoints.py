"""The waypoint triplet the auto-mode trajectory actually flies, from where the vehicle is.

PX4 ``FlightTaskAuto::_getCurrentState`` / ``_updateInternalWaypoints``; used by
:class:`~autopilot.control.trajectory.Trajectory` every navigator step (plain floats, no allocation
beyond the returned tuples).
"""
from __future__ import annotations

import math

__all__ = ["internal_waypoints", "l1_point", "L1_TURN_MIN_M", "L1_LINE_MIN_M"]

_EPS = 1.1920929e-07
#: smallest L1 distance while turning, m: the turn stays near the acceptance radius it was asked for
L1_TURN_MIN_M = 1.0
#: smallest L1 distance of the line following on a straight, m
L1_LINE_MIN_M = 3.0


def internal_waypoints(pos_ned_m, waypoints, acc_rad_m: float):
    """The triplet actually flown, from where the vehicle is (PX4 ``FlightTaskAuto::_getCurrentState`` /
    ``_updateInternalWaypoints``).

    * target behind (passed along the leg): straight to the target from here;
    * previous waypoint ahead by more than the acceptance radius: to the previous waypoint first;
    * off the track by more than the acceptance radius: to the closest point of the line (at the line's
      height there), then the target;
    * otherwise the triplet unchanged.

    Parameters
    ----------
    pos_ned_m : sequence of 3 float
        Vehicle position, local NED, m.
    waypoints : sequence of 3 (sequence of 3 float)
        Previous waypoint, target, next waypoint, local NED, m.
    acc_rad_m : float
        Horizontal acceptance radius, m.

    Returns
    -------
    tuple of 3 (tuple of 3 float)
        Previous, target, next to fly.
    """
    w0, w1, w2 = waypoints
    prev = w0 if type(w0) is tuple else tuple(w0)
    target = w1 if type(w1) is tuple else tuple(w1)
    nxt = w2 if type(w2) is tuple else tuple(w2)
    pos = pos_ned_m if type(pos_ned_m) is tuple else tuple(pos_ned_m)
    lx, ly = target[0] - prev[0], target[1] - prev[1]
    n = math.sqrt(lx * lx + ly * ly)                      # _unit (the sum of squares in order)
    if n > _EPS:
        ux, uy = lx / n, ly / n
    else:
        ux = uy = 0.0
    if ux == 0.0 and uy == 0.0:
        return prev, target, nxt
    px, py = pos[0], pos[1]
    fx, fy = px - prev[0], py - prev[1]
    along = fx * ux + fy * uy
    # the line's own height there (PX4 takes the target's: off the track after a corner the vehicle then
    # headed for the next altitude at once, 1.7 m below a climb-then-descend corner, measured in process)
    r = along / math.hypot(lx, ly)
    r = r if r < 1.0 else 1.0
    frac = r if r > 0.0 else 0.0
    cx, cy = prev[0] + ux * along, prev[1] + uy * along
    if ux * (target[0] - px) + uy * (target[1] - py) < 0.0:
        return pos, target, nxt
    if along < 0.0 and math.hypot(fx, fy) > acc_rad_m:
        return pos, prev, target
    if math.hypot(px - cx, py - cy) > acc_rad_m:
        return pos, (cx, cy, prev[2] + (target[2] - prev[2]) * frac), target
    return prev, target, nxt


def l1_point(waypoints, ref_pos_ned_m, acc_rad_m: float, clamp: bool = False, l1_min_m: float = L1_TURN_MIN_M):
    """Point on the line previous -> target, ``max(acc_rad_m, l1_min_m)`` from the reference position.

    PX4's L1 point, whose minimum is 5 m: with a smaller acceptance radius the turn then rejoined the next
    leg well beyond it, 0.97 m inside a 90 deg corner 3 m after a 3 m radius, measured in process.

    Parameters
    ----------
    waypoints : sequence of 3 (sequence of 3 float)
        Previous waypoint, target, next waypoint, local NED, m.
    ref_pos_ned_m : sequence of 3 float
        The trajectory's reference position, local NED, m.
    acc_rad_m : float
        Horizontal acceptance radius of the target, m.
    clamp : bool
        Never beyond the target.
    l1_min_m : float
        Smallest L1 distance, m.

    Returns
    -------
    tuple of 3 float
        The point, local NED, m.
    """
    prev, target = waypoints[0], waypoints[1]
    px, py, pz = ref_pos_ned_m[0], ref_pos_ned_m[1], ref_pos_ned_m[2]
    l0, l1, l2 = target[0] - prev[0], target[1] - prev[1], target[2] - prev[2]
    leg_len = math.sqrt(l0 * l0 + l1 * l1 + l2 * l2)
    if leg_len > _EPS:
        u0, u1, u2 = l0 / leg_len, l1 / leg_len, l2 / leg_len
    else:
        u0 = u1 = u2 = 0.0
    # sum() of the three products: int 0 + the first, then left to right
    along = 0.0 + (px - prev[0]) * u0 + (py - prev[1]) * u1 + (pz - prev[2]) * u2
    if along >= leg_len:
        return tuple(target)
    c0, c1, c2 = prev[0] + u0 * along, prev[1] + u1 * along, prev[2] + u2 * along
    cross = math.dist((c0, c1, c2), (px, py, pz))
    l1d = l1_min_m if l1_min_m > acc_rad_m else acc_rad_m           # max(acc_rad_m, l1_min_m)
    ahead = math.sqrt(l1d * l1d - cross * cross) if l1d > cross else 0.0
    if clamp and along + ahead >= leg_len:
        return tuple(target)
    return (c0 + ahead * u0, c1 + ahead * u1, c2 + ahead * u2)
