"""Jerk- and acceleration-limited point-to-point trajectories for auto modes (PX4 PositionSmoothing idea).

The generator keeps a reference state (position, velocity, acceleration).  Each step it computes the
fastest speed from which it can still stop (or arrive at ``final_speed``) at the target under the
acceleration and jerk limits (PX4 ``math::trajectory::computeMaxSpeedFromDistance``), points a desired
velocity at the target with that speed (capped at the cruise speed), and moves the reference
acceleration towards the one that reaches the desired velocity, limited in magnitude (``MPC_ACC_HOR``
horizontally, ``MPC_ACC_UP_MAX``/``MPC_ACC_DOWN_MAX`` vertically) and in rate of change (``MPC_JERK_AUTO``).
The output is a TrajectorySetpoint-like triple with feed-forward velocity and acceleration.
"""
from __future__ import annotations

import math


def max_speed_from_distance(jerk: float, accel: float, distance: float, final_speed: float) -> float:
    """Largest speed from which a jerk/acceleration-limited profile still brakes to final_speed over distance.

    PX4 ``math::trajectory::computeMaxSpeedFromDistance``: the positive root of
    ``v^2 + (4 a^2 / j) v - (2 a d + v_f^2) = 0``, at least ``final_speed``.

    Parameters
    ----------
    jerk : float
        Jerk limit, m/s^3 (> 0).
    accel : float
        Braking acceleration limit, m/s^2.
    distance : float
        Distance to the target, m (negative treated as 0).
    final_speed : float
        Speed wanted at the target, m/s.

    Returns
    -------
    float
        Maximum current speed, m/s.
    """
    b = 4.0 * accel * accel / jerk
    c = -2.0 * accel * max(distance, 0.0) - final_speed * final_speed
    return max(0.5 * (-b + math.sqrt(b * b - 4.0 * c)), final_speed)


class Trajectory:
    """Reference generator for auto modes: position, velocity and acceleration moved towards a target
    under speed, acceleration and jerk limits (see the module docstring).

    Parameters
    ----------
    pos : sequence of 3 float
        Initial reference position, local NED, m.
    vel : sequence of 3 float
        Initial reference velocity, NED, m/s.

    Attributes
    ----------
    pos : list of 3 float
        Reference position, local NED, m.
    vel : list of 3 float
        Reference velocity, NED, m/s.
    acc : list of 3 float
        Reference acceleration, NED, m/s^2.
    """
    def __init__(self, pos=(0.0, 0.0, 0.0), vel=(0.0, 0.0, 0.0)):
        self.pos = list(pos)
        self.vel = list(vel)
        self.acc = [0.0, 0.0, 0.0]

    def reset(self, pos, vel=(0.0, 0.0, 0.0)) -> None:
        """Restart the reference at a given state, acceleration zero.

        Parameters
        ----------
        pos : sequence of 3 float
            Reference position, local NED, m.
        vel : sequence of 3 float
            Reference velocity, NED, m/s.
        """
        self.pos = list(pos)
        self.vel = list(vel)
        self.acc = [0.0, 0.0, 0.0]

    def step(self, target, dt_s: float, cruise_xy: float, v_up: float, v_dn: float,
             acc_xy: float, acc_z: float, jerk: float, final_speed: float = 0.0, next_dir=None):
        """Advance the reference towards ``target`` (NED); returns (pos, vel, acc) tuples.

        Snaps to the target (velocity and acceleration zero) when within 2 cm, slower than 5 cm/s and
        ``final_speed`` is 0.

        Parameters
        ----------
        target : sequence of 3 float
            Target position, local NED, m.
        dt_s : float
            Step length, s.
        cruise_xy : float
            Horizontal speed limit, m/s.
        v_up, v_dn : float
            Ascent / descent speed limits, m/s (positive).
        acc_xy : float
            Horizontal acceleration limit, m/s^2.
        acc_z : float
            Vertical acceleration limit, m/s^2.
        jerk : float
            Jerk limit, m/s^3.
        final_speed : float
            Speed to arrive with (for passing through a waypoint), m/s.
        next_dir : sequence of 3 float, optional
            Direction to the following waypoint; accepted, currently unused.

        Returns
        -------
        pos : tuple of 3 float
            Reference position, local NED, m.
        vel : tuple of 3 float
            Reference (feed-forward) velocity, NED, m/s.
        acc : tuple of 3 float
            Reference (feed-forward) acceleration, NED, m/s^2.
        """
        p, v, a = self.pos, self.vel, self.acc
        d = [target[i] - p[i] for i in range(3)]
        dist = math.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
        if dist > 1e-6:
            u = [d[i] / dist for i in range(3)]
            # speed limit along the direction from the horizontal and vertical limits
            h = math.hypot(u[0], u[1])
            lim = math.inf
            if h > 1e-6:
                lim = min(lim, cruise_xy / h)
            if u[2] < -1e-6:
                lim = min(lim, v_up / -u[2])
            elif u[2] > 1e-6:
                lim = min(lim, v_dn / u[2])
            a_lim = math.inf
            if h > 1e-6:
                a_lim = min(a_lim, acc_xy / h)
            if abs(u[2]) > 1e-6:
                a_lim = min(a_lim, acc_z / abs(u[2]))
            a_brake = 0.8 * a_lim
            vmax = max_speed_from_distance(jerk, a_brake, dist, min(final_speed, lim))
            speed = min(lim, vmax)
            v_des = [u[i] * speed for i in range(3)]
        else:
            v_des = [0.0, 0.0, 0.0]
        # acceleration that reaches v_des in about one jerk time constant, magnitude-limited
        k = 2.0 * jerk / max(acc_xy, 1e-3)       # ~ inverse of the acceleration ramp time
        a_des = [(v_des[i] - v[i]) * k for i in range(3)]
        ah = math.hypot(a_des[0], a_des[1])
        if ah > acc_xy:
            a_des[0] *= acc_xy / ah
            a_des[1] *= acc_xy / ah
        a_des[2] = max(-acc_z, min(acc_z, a_des[2]))
        # jerk limit
        da = [a_des[i] - a[i] for i in range(3)]
        nda = math.sqrt(da[0] ** 2 + da[1] ** 2 + da[2] ** 2)
        jmax = jerk * dt_s
        if nda > jmax:
            da = [x * jmax / nda for x in da]
        for i in range(3):
            a[i] += da[i]
            p[i] += v[i] * dt_s + 0.5 * a[i] * dt_s * dt_s
            v[i] += a[i] * dt_s
        # snap when arrived and still
        if dist < 0.02 and math.sqrt(v[0] ** 2 + v[1] ** 2 + v[2] ** 2) < 0.05 and final_speed == 0.0:
            self.pos = list(target)
            self.vel = [0.0, 0.0, 0.0]
            self.acc = [0.0, 0.0, 0.0]
        return tuple(self.pos), tuple(self.vel), tuple(self.acc)
