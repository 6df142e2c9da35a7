"""The written-out trajectory step equals the composed form it replaced, bit for bit (issue 15, speed).

:class:`~autopilot.control.trajectory.Trajectory` and
:class:`~autopilot.control.velocity_smoothing.VelocitySmoothing` write their helpers out inline on the
navigator's hot path (plain floats, no helper calls, conditionals for ``min``/``max``).  The reference here
is the composed form of 6a2905f (the helpers ``_compute_t1``, ``_poly``, ``clamp_norm``,
``xy_speed_from_waypoints``, ``time_synchronization``, ... called as before), as subclasses; both are fed
the same random sequences (line following, turns, gotos, stops at the target, forced stops, emergency
braking, resets, changing limits, lists instead of tuples) and must agree by ``float.hex`` on every output
and on the state the next step reads.
"""
import math
import random

import pytest

from autopilot.control.traj_math import (TrajLimits, clamp_norm, max_speed_from_distance, max_speed_in_waypoint,
                                         xy_speed_from_waypoints)
from autopilot.control.trajectory import Trajectory, internal_waypoints
from autopilot.control.velocity_smoothing import VelocitySmoothing, _sign, time_synchronization

_EPS = 1.1920929e-07
_G = 9.80665
L1_TURN_MIN_M = 1.0
L1_LINE_MIN_M = 3.0


def _unit(v):
    n = math.sqrt(sum(x * x for x in v))
    return [x / n for x in v] if n > _EPS else [0.0] * len(v)


def _ref_internal_waypoints(pos_ned_m, waypoints, acc_rad_m: float):
    prev, target, nxt = (tuple(w) for w in waypoints)
    pos = tuple(pos_ned_m)
    u = _unit([target[0] - prev[0], target[1] - prev[1]])
    if u == [0.0, 0.0]:
        return prev, target, nxt
    to_t = (target[0] - pos[0], target[1] - pos[1])
    from_p = (pos[0] - prev[0], pos[1] - prev[1])
    along = from_p[0] * u[0] + from_p[1] * u[1]
    # the line's own height there (PX4 takes the target's: off the track after a corner the vehicle then
    # headed for the next altitude at once, 1.7 m below a climb-then-descend corner, measured in process)
    frac = max(0.0, min(1.0, along / math.hypot(target[0] - prev[0], target[1] - prev[1])))
    closest = (prev[0] + u[0] * along, prev[1] + u[1] * along, prev[2] + (target[2] - prev[2]) * frac)
    if u[0] * to_t[0] + u[1] * to_t[1] < 0.0:
        return pos, target, nxt
    if along < 0.0 and math.hypot(*from_p) > acc_rad_m:
        return pos, prev, target
    if math.hypot(pos[0] - closest[0], pos[1] - closest[1]) > acc_rad_m:
        return pos, closest, target
    return prev, target, nxt


class RefAxis(VelocitySmoothing):
    """6a2905f's composed planning and integration."""

    def update_durations(self, vel_setpoint: float) -> None:
        self._vel_sp = max(-self.max_vel, min(self.max_vel, vel_setpoint))
        self._local_time = 0.0
        self._init = (self.a, self.v, self.x)
        direction = _sign(self._vel_sp - self._vel_at_zero_acc())
        if direction == 0:
            direction = _sign(self.a)
        self._direction = direction
        if direction == 0:
            self._t1 = self._t2 = self._t3 = 0.0
            return
        j1 = direction * self.max_jerk
        dv = self._vel_sp - self.v
        self._t1 = self._compute_t1(self.a, dv, j1, self.max_accel)
        self._t3 = max(self.a / j1 + self._t1, 0.0)
        self._t2 = self._compute_t2(self._t1, self._t3, self.a, dv, j1)

    def update_durations_given_total_time(self, t123: float) -> None:
        if self._direction == 0:
            return
        j1 = self._direction * self.max_jerk
        dv = self._vel_sp - self.v
        self._t1 = self._compute_t1_given_total(t123, self.a, dv, j1, self.max_accel)
        self._t3 = max(self.a / j1 + self._t1, 0.0)
        self._t2 = max(t123 - self._t1 - self._t3, 0.0)

    def update_traj(self, dt_s: float, time_stretch: float = 1.0) -> None:
        self._local_time += dt_s * time_stretch
        t_rem = self._local_time
        a0, v0, x0 = self._init
        t1 = min(t_rem, self._t1)
        j, a, v, x = self._poly(self.max_jerk, a0, v0, x0, t1, self._direction)
        t_rem -= t1
        if t_rem > 0.0:
            t2 = min(t_rem, self._t2)
            j, a, v, x = self._poly(0.0, a, v, x, t2, 0)
            t_rem -= t2
        if t_rem > 0.0:
            t3 = min(t_rem, self._t3)
            j, a, v, x = self._poly(self.max_jerk, a, v, x, t3, -self._direction)
            t_rem -= t3
        if t_rem > 0.0:
            j, a, v, x = self._poly(0.0, 0.0, v, x, t_rem, 0)
        self.j, self.a, self.v, self.x = j, a, v, x


class RefTrajectory(Trajectory):
    """6a2905f's composed trajectory step (the reference)."""

    def __init__(self, pos=(0.0, 0.0, 0.0), vel=(0.0, 0.0, 0.0)):
        super().__init__(pos, vel)
        self.axes = [RefAxis() for _ in range(3)]
        self.reset(pos, vel)

    def update(self, pos_ned_m, waypoints, dt_s: float, lim: TrajLimits, single: bool = False,
               force_stop: bool = False):
        self._check_emergency(lim)
        self._set_constraints(lim)
        rest_key = (tuple(map(tuple, waypoints)), lim) if single and not force_stop else None
        at_rest = rest_key is not None and not self.emergency_braking and self._at_rest_on(waypoints[1])
        if at_rest and self.rest_skip and rest_key == self._rest_key and self._rest_step_is_identity(pos_ned_m, dt_s):
            return self._rest_step(waypoints[1])
        if force_stop or self.emergency_braking:
            v_sp = [0.0, 0.0, 0.0]
        else:
            wps = waypoints if single else _ref_internal_waypoints(pos_ned_m, waypoints, lim.acc_rad_xy_m)
            v_sp = self._velocity_setpoint(wps, single, lim)
        self.unsmoothed_vel = v_sp
        self._integrate(pos_ned_m, v_sp, dt_s, lim)
        target, nxt = waypoints[1], waypoints[2]
        a0, a1, a2 = self.axes
        p = (a0.x, a1.x, a2.x)
        if (tuple(nxt) == tuple(target) and math.dist(p, target) < 0.02
                and math.sqrt(a0.v ** 2 + a1.v ** 2 + a2.v ** 2) < 0.05):
            self.reset(target)          # arrived and still: sit exactly on the target
            p = (a0.x, a1.x, a2.x)
            # a step that started at rest on this target and ended here again: the next one with the same
            # waypoints and limits is the identity (see _rest_step)
            self._rest_key = rest_key if at_rest else None
        else:
            self._rest_key = None
        return p, (a0.v, a1.v, a2.v), (a0.a, a1.a, a2.a)

    def _check_emergency(self, lim: TrajLimits) -> None:
        """PX4 ``_checkEmergencyBraking``: on beyond 1.3x the limits, off when stopped."""
        a0, a1, a2 = self.axes
        vx, vy, vz = a0.v, a1.v, a2.v
        if not self.emergency_braking:
            self.emergency_braking = (vz > 1.3 * lim.vel_dn_m_s or vz < -1.3 * lim.vel_up_m_s
                                      or math.hypot(vx, vy) > 1.3 * lim.vel_max_xy_m_s)
        elif abs(vz) < 0.01 and math.hypot(vx, vy) <= 0.01:
            self.emergency_braking = False

    def _set_constraints(self, lim: TrajLimits) -> None:
        """PX4 ``_updateTrajConstraints``: vertical limits by the direction of the last unsmoothed setpoint."""
        x, y, z = self.axes
        x.max_jerk, x.max_accel, x.max_vel = lim.jerk_m_s3, lim.acc_xy_m_s2, lim.vel_max_xy_m_s
        y.max_jerk, y.max_accel, y.max_vel = lim.jerk_m_s3, lim.acc_xy_m_s2, lim.vel_max_xy_m_s
        z.max_jerk = lim.jerk_m_s3
        if self.unsmoothed_vel[2] < 0.0:
            z.max_accel, z.max_vel = lim.acc_up_m_s2, lim.vel_up_m_s
        else:
            z.max_accel, z.max_vel = lim.acc_dn_m_s2, lim.vel_dn_m_s
        if self.emergency_braking:
            for ax in self.axes:
                ax.max_accel, ax.max_jerk = _G, _G

    def _is_turning(self, target, lim: TrajLimits) -> bool:
        """The reference's velocity is more than ~10 deg off the direction to the target (and not near it)."""
        p, v = self.pos, self.vel
        to_t = (target[0] - p[0], target[1] - p[1])
        if math.hypot(v[0], v[1]) <= 0.2 or math.hypot(*to_t) <= lim.acc_rad_xy_m:
            return False
        u_v, u_t = _unit(v[:2]), _unit(to_t)
        return u_v[0] * u_t[0] + u_v[1] * u_t[1] < 0.98

    def _l1_point(self, waypoints, lim: TrajLimits, clamp: bool = False, l1_min_m: float = L1_TURN_MIN_M):
        """Point on the line previous -> target, ``max(acceptance radius, l1_min_m)`` from the reference (PX4 L1,
        whose minimum is 5 m: with a smaller acceptance radius the turn then rejoined the next leg well beyond
        it, 0.97 m inside a 90 deg corner 3 m after a 3 m radius, measured in process); with ``clamp`` never
        beyond the target."""
        prev, target = waypoints[0], waypoints[1]
        p = self.pos
        leg = [target[i] - prev[i] for i in range(3)]
        leg_len = math.sqrt(sum(x * x for x in leg))
        u = [x / leg_len for x in leg] if leg_len > _EPS else [0.0, 0.0, 0.0]
        along = sum((p[i] - prev[i]) * u[i] for i in range(3))
        if along >= leg_len:
            return tuple(target)
        closest = [prev[i] + u[i] * along for i in range(3)]
        cross = math.dist(closest, p)
        l1 = max(lim.acc_rad_xy_m, l1_min_m)
        ahead = math.sqrt(l1 * l1 - cross * cross) if l1 > cross else 0.0
        if clamp and along + ahead >= leg_len:
            return tuple(target)
        return tuple(closest[i] + ahead * u[i] for i in range(3))

    def _max_z_speed(self, waypoints, lim: TrajLimits) -> float:
        """PX4 ``_getMaxZSpeed``: stop at (or turn through) the target altitude within the vertical limits."""
        z = self.axes[2]
        p = self.pos
        target, nxt = waypoints[1], waypoints[2]
        arrival = 0.0
        # issue 14 (wt-ovs) changed this on purpose, and only this: no vertical speed at the target when the
        # leg's vertical direction reverses there, else no more than the next leg allows (its altitude, its slope)
        dz_leg = target[2] - waypoints[0][2]
        if abs(target[2] - nxt[2]) > 0.001 and not (abs(dz_leg) > 0.001 and dz_leg * (nxt[2] - target[2]) < 0.0):
            # the path in the (horizontal distance, down) plane
            d1 = math.hypot(target[0] - p[0], target[1] - p[1])
            d2 = d1 + math.hypot(nxt[0] - target[0], nxt[1] - target[1])
            u_in = _unit([d1, target[2] - p[2]])
            u_out = _unit([d1 - d2, target[2] - nxt[2]])
            alpha = math.acos(max(-1.0, min(1.0, u_in[0] * u_out[0] + u_in[1] * u_out[1])))
            alpha = max(0.0, min(alpha, math.pi - _EPS))
            arrival = min(max_speed_in_waypoint(alpha, z.max_accel, lim.acc_rad_z_m), z.max_vel)
            dz_out = abs(nxt[2] - target[2])
            out_xy = math.hypot(nxt[0] - target[0], nxt[1] - target[1])
            leg = max_speed_from_distance(z.max_jerk, z.max_accel, dz_out, 0.0)
            if out_xy > _EPS:
                leg = min(leg, lim.cruise_xy_m_s * dz_out / out_xy)
            arrival = min(arrival, leg)
        return min(z.max_vel, max_speed_from_distance(z.max_jerk, z.max_accel, abs(target[2] - p[2]), arrival))

    def _velocity_setpoint(self, waypoints, single: bool, lim: TrajLimits):
        """PX4 ``_generateVelocitySetpoint`` (3-D position target)."""
        target = waypoints[1]
        p = self.pos
        turning = not single and self._is_turning(target, lim)
        if turning:
            crossing = self._l1_point(waypoints, lim)
        else:
            # line following on the straight too (PX4 aims at the target there): after a corner cut, or a
            # takeoff accepted NAV_MC_ALT_RAD short of its altitude, the whole leg was flown on the line from
            # the cut to the target (0.9 m above a 1:3 climb, 0.8 m beside a level leg after a 90 deg turn with
            # a 5 m acceptance radius, measured in process); the L1 point brings the reference back onto it
            crossing = target if single else self._l1_point(waypoints, lim, clamp=True, l1_min_m=L1_LINE_MIN_M)
        if not single:
            # wt-stall (14d484d, merged after 6a2905f) on purpose: the vertical aim clamped between the
            # reference's and the target's altitude
            lo, hi = min(p[2], target[2]), max(p[2], target[2])
            crossing = (crossing[0], crossing[1], min(hi, max(lo, crossing[2])))
        u = _unit([crossing[i] - p[i] for i in range(3)])
        xy_speed = xy_speed_from_waypoints((tuple(p), waypoints[1], waypoints[2]), lim)
        z_speed = self._max_z_speed(waypoints, lim)
        if turning:
            xy_speed = min(self._max_speed_prev, xy_speed)
        else:
            self._max_speed_prev = xy_speed
        s = math.sqrt(xy_speed * xy_speed + z_speed * z_speed)
        v = clamp_norm([x * s for x in u], (0, 1), xy_speed)
        return clamp_norm(v, (2,), z_speed)

    def _integrate(self, pos_ned_m, v_sp, dt_s: float, lim: TrajLimits) -> None:
        """PX4 ``_generateTrajectory``: plan each axis, synchronise, integrate (xy clock stretched by the lag)."""
        p, v = self.pos, self.vel
        dx, dy = p[0] - pos_ned_m[0], p[1] - pos_ned_m[1]
        stretch = 1.0
        if lim.err_max_xy_m > _EPS and dx * v[0] + dy * v[1] >= 0.0:
            stretch = 1.0 - max(0.0, min(1.0, math.hypot(dx, dy) / lim.err_max_xy_m))
        a0, a1, a2 = axes = self.axes
        a0.update_durations(v_sp[0])
        a1.update_durations(v_sp[1])
        a2.update_durations(v_sp[2])
        time_synchronization(axes)
        a0.update_traj(dt_s, stretch)
        a1.update_traj(dt_s, stretch)
        a2.update_traj(dt_s, 1.0)


def _bits(x):
    if isinstance(x, (tuple, list)):
        return tuple(_bits(v) for v in x)
    return x.hex() if isinstance(x, float) else repr(x)


def _state(tr):
    return _bits(tuple((a.j, a.a, a.v, a.x, a.max_vel, a.max_accel, a.max_jerk, a._direction, a._t1, a._t2, a._t3,
                        a._local_time, a._vel_sp, a._init) for a in tr.axes)
                 + (tuple(tr.unsmoothed_vel), tr.emergency_braking, tr._max_speed_prev))


LIMITS = [TrajLimits(), TrajLimits(cruise_xy_m_s=3.0, vel_up_m_s=2.0, jerk_m_s3=8.0, acc_rad_xy_m=0.5),
          TrajLimits(cruise_xy_m_s=12.0, acc_rad_xy_m=5.0, err_max_xy_m=0.0)]


@pytest.mark.parametrize("seed", range(4))
def test_written_out_trajectory_agrees_with_the_composed_form(seed):
    rng = random.Random(seed)
    fast, ref = Trajectory(), RefTrajectory()
    li = 0
    prev, target, nxt = (0.0, 0.0, -5.0), (10.0, 0.0, -5.0), (10.0, 10.0, -8.0)
    mode = 0.0
    kinds = set()
    for k in range(5000):
        r = rng.random()
        if r < 0.004:
            prev = target
            target = (rng.uniform(-30, 30), rng.uniform(-30, 30), rng.uniform(-20, -1))
            nxt = rng.choice([target, (rng.uniform(-30, 30), rng.uniform(-30, 30), rng.uniform(-20, -1))])
        elif r < 0.005:
            li = rng.randrange(len(LIMITS))
        elif r < 0.0055:
            p0 = tuple(rng.uniform(-5, 5) for _ in range(3))
            v0 = tuple(rng.uniform(-12, 12) for _ in range(3))      # beyond 1.3x the limits: emergency braking
            fast.reset(p0, v0)
            ref.reset(p0, v0)
        if k % 300 == 0:
            mode = rng.random()
        if mode < 0.3:
            wps, single, stop = (target, target, target), True, False
        elif mode < 0.6:
            wps, single, stop = (prev, target, target), False, False
        elif mode < 0.9:
            wps, single, stop = (prev, target, nxt), False, False
        elif mode < 0.95:
            wps, single, stop = [list(prev), list(target), list(nxt)], False, False
        else:
            wps, single, stop = (target, target, target), True, True
        ra = fast.pos
        pos = [ra[i] + rng.gauss(0, 0.3) for i in range(3)]
        if rng.random() < 0.01:
            pos[0] += 5.0                                            # off the track: internal waypoints
        dt = rng.choice((0.008, 0.008, 0.004, 0.012))
        out_fast = fast.update(tuple(pos), wps, dt, LIMITS[li], single=single, force_stop=stop)
        out_ref = ref.update(tuple(pos), wps, dt, LIMITS[li], single=single, force_stop=stop)
        assert _bits(out_fast) == _bits(out_ref), k
        assert _state(fast) == _state(ref), k
        kinds.add((single, stop, fast.emergency_braking))
    assert len(kinds) >= 3                      # several kinds of step were compared


def test_internal_waypoints_agree_with_the_composed_form():
    rng = random.Random(7)
    for _ in range(20000):
        pts = [tuple(rng.choice([rng.uniform(-10, 10), 0.0, -0.0, 1.0]) for _ in range(3)) for _ in range(4)]
        acc = rng.choice([0.3, 2.0, 5.0])
        assert _bits(internal_waypoints(pts[0], pts[1:], acc)) == _bits(_ref_internal_waypoints(pts[0], pts[1:], acc))
