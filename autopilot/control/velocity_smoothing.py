"""Time-optimal jerk-limited velocity profile on one axis (PX4 ``lib/motion_planning/VelocitySmoothing``).

From the current state (acceleration, velocity, position) the profile reaches a velocity setpoint in three
phases: jerk ``+-j_max`` for ``T1`` (acceleration ramps, limited to ``a_max``), constant acceleration for
``T2``, jerk of the opposite sign for ``T3`` (acceleration back to zero).  :meth:`update_durations` plans
from the current state, :meth:`update_traj` integrates the plan over ``dt``; :func:`time_synchronization`
stretches the shorter axes so that all axes arrive together (a straight line in 3-D).

Pure Python, float64; the algebra follows PX4's ``VelocitySmoothing.cpp`` term by term.
"""
from __future__ import annotations

import math

_EPS = 1.1920929e-07        # FLT_EPSILON, as PX4 compares


def _sign(x: float) -> int:
    return (x > 0.0) - (x < 0.0)


class VelocitySmoothing:
    """One axis of a jerk-limited trajectory.

    Parameters
    ----------
    accel, vel, pos : float
        Initial acceleration (m/s^2), velocity (m/s) and position (m) on the axis.

    Attributes
    ----------
    max_jerk : float
        Jerk limit, m/s^3.
    max_accel : float
        Acceleration limit, m/s^2.
    max_vel : float
        Velocity limit, m/s (the setpoint is clamped to it).
    j, a, v, x : float
        Current jerk (m/s^3), acceleration (m/s^2), velocity (m/s) and position (m).
    """

    def __init__(self, accel: float = 0.0, vel: float = 0.0, pos: float = 0.0):
        self.max_jerk = 1.0
        self.max_accel = 1.0
        self.max_vel = 1.0
        self._vel_sp = 0.0
        self._t1 = self._t2 = self._t3 = 0.0
        self._local_time = 0.0
        self._direction = 0
        self.reset(accel, vel, pos)

    def reset(self, accel: float, vel: float, pos: float) -> None:
        """Set the state (jerk zero).

        Parameters
        ----------
        accel, vel, pos : float
            Acceleration (m/s^2), velocity (m/s) and position (m).
        """
        self.j, self.a, self.v, self.x = 0.0, float(accel), float(vel), float(pos)
        self._init = (self.a, self.v, self.x)

    @property
    def total_time(self) -> float:
        """Duration of the planned profile ``T1 + T2 + T3``, s."""
        return self._t1 + self._t2 + self._t3

    # ----------------------------------------------------------------- planning (PX4 algebra)
    @staticmethod
    def _saturate_t1_for_accel(a0: float, j_max: float, t1: float, a_max: float) -> float:
        accel_t1 = a0 + j_max * t1
        if accel_t1 > a_max:
            return (a_max - a0) / j_max
        if accel_t1 < -a_max:
            return (-a_max - a0) / j_max
        return t1

    def _compute_t1(self, a0: float, v3: float, j_max: float, a_max: float) -> float:
        delta = 2.0 * a0 * a0 + 4.0 * j_max * v3
        if delta < 0.0:
            return 0.0
        sqrt_delta = math.sqrt(delta)
        t1_plus = (-a0 + 0.5 * sqrt_delta) / j_max
        t1_minus = (-a0 - 0.5 * sqrt_delta) / j_max
        t3_plus = a0 / j_max + t1_plus
        t3_minus = a0 / j_max + t1_minus
        t1 = 0.0
        if t1_plus >= 0.0 and t3_plus >= 0.0:
            t1 = t1_plus
        elif t1_minus >= 0.0 and t3_minus >= 0.0:
            t1 = t1_minus
        return max(self._saturate_t1_for_accel(a0, j_max, t1, a_max), 0.0)

    def _compute_t1_given_total(self, t123: float, a0: float, v3: float, j_max: float, a_max: float) -> float:
        a = -j_max
        b = j_max * t123 - a0
        delta = t123 * t123 * j_max * j_max + 2.0 * t123 * a0 * j_max - a0 * a0 - 4.0 * j_max * v3
        if delta < 0.0:
            return 0.0
        sqrt_delta = math.sqrt(delta)
        den_inv = 1.0 / (2.0 * a)
        t1_plus = max((-b + sqrt_delta) * den_inv, 0.0)
        t1_minus = max((-b - sqrt_delta) * den_inv, 0.0)
        t3_plus = a0 / j_max + t1_plus
        t3_minus = a0 / j_max + t1_minus
        t1 = 0.0
        if t1_plus >= 0.0 and t3_plus >= 0.0 and t1_plus + t3_plus <= t123:
            t1 = t1_plus
        elif t1_minus >= 0.0 and t3_minus >= 0.0 and t1_minus + t3_minus <= t123:
            t1 = t1_minus
        return self._saturate_t1_for_accel(a0, j_max, t1, a_max)

    @staticmethod
    def _compute_t2(t1: float, t3: float, a0: float, v3: float, j_max: float) -> float:
        den = a0 + j_max * t1
        t2 = 0.0
        if abs(den) > _EPS:
            t2 = (-0.5 * t1 * t1 * j_max - t1 * t3 * j_max - t1 * a0 + 0.5 * t3 * t3 * j_max - t3 * a0 + v3) / den
        return max(t2, 0.0)

    def _vel_at_zero_acc(self) -> float:
        vel = self.v
        if abs(self.a) > _EPS:
            j_zero = -_sign(self.a) * self.max_jerk
            t_zero = -self.a / j_zero
            vel = self.v + self.a * t_zero + 0.5 * j_zero * t_zero * t_zero
        return vel

    def update_durations(self, vel_setpoint: float) -> None:
        """Plan, from the current state, the fastest profile to ``vel_setpoint`` (clamped to ``max_vel``).

        The helpers (``_vel_at_zero_acc``, ``_compute_t1``, ``_saturate_t1_for_accel``, ``_compute_t2``)
        are written out inline here, expression by expression (the hot path of the auto modes: three calls
        per navigator step); the helper methods stay for reading and for the tests.

        Parameters
        ----------
        vel_setpoint : float
            Velocity to reach, m/s.
        """
        mv = self.max_vel
        m = vel_setpoint if vel_setpoint < mv else mv                # min(max_vel, vel_setpoint)
        vel_sp = m if m > -mv else -mv                               # max(-max_vel, ...)
        self._vel_sp = vel_sp
        self._local_time = 0.0
        a0, v0 = self.a, self.v
        self._init = (a0, v0, self.x)
        vel = v0                                                     # _vel_at_zero_acc
        if abs(a0) > _EPS:
            j_zero = -((a0 > 0.0) - (a0 < 0.0)) * self.max_jerk
            t_zero = -a0 / j_zero
            vel = v0 + a0 * t_zero + 0.5 * j_zero * t_zero * t_zero
        x = vel_sp - vel
        direction = (x > 0.0) - (x < 0.0)
        if direction == 0:
            direction = (a0 > 0.0) - (a0 < 0.0)
        self._direction = direction
        if direction == 0:
            self._t1 = self._t2 = self._t3 = 0.0
            return
        j1 = direction * self.max_jerk
        dv = vel_sp - v0
        a_max = self.max_accel
        # _compute_t1(a0, dv, j1, a_max)
        delta = 2.0 * a0 * a0 + 4.0 * j1 * dv
        if delta < 0.0:
            t1 = 0.0
        else:
            sqrt_delta = math.sqrt(delta)
            t1_plus = (-a0 + 0.5 * sqrt_delta) / j1
            t1_minus = (-a0 - 0.5 * sqrt_delta) / j1
            t3_plus = a0 / j1 + t1_plus
            t3_minus = a0 / j1 + t1_minus
            t1 = 0.0
            if t1_plus >= 0.0 and t3_plus >= 0.0:
                t1 = t1_plus
            elif t1_minus >= 0.0 and t3_minus >= 0.0:
                t1 = t1_minus
            accel_t1 = a0 + j1 * t1                                  # _saturate_t1_for_accel
            if accel_t1 > a_max:
                t1 = (a_max - a0) / j1
            elif accel_t1 < -a_max:
                t1 = (-a_max - a0) / j1
            if 0.0 > t1:
                t1 = 0.0
        self._t1 = t1
        t3 = a0 / j1 + t1
        if 0.0 > t3:
            t3 = 0.0
        self._t3 = t3
        den = a0 + j1 * t1                                           # _compute_t2(t1, t3, a0, dv, j1)
        t2 = 0.0
        if abs(den) > _EPS:
            t2 = (-0.5 * t1 * t1 * j1 - t1 * t3 * j1 - t1 * a0 + 0.5 * t3 * t3 * j1 - t3 * a0 + dv) / den
        self._t2 = t2 if not 0.0 > t2 else 0.0

    def update_durations_given_total_time(self, t123: float) -> None:
        """Re-plan the current profile to last ``t123`` (time synchronisation of the axes).

        Parameters
        ----------
        t123 : float
            Wanted total time, s.
        """
        direction = self._direction
        if direction == 0:
            return
        j1 = direction * self.max_jerk
        a0 = self.a
        dv = self._vel_sp - self.v
        # _compute_t1_given_total(t123, a0, dv, j1, max_accel), written out (the hot path)
        b = j1 * t123 - a0
        delta = t123 * t123 * j1 * j1 + 2.0 * t123 * a0 * j1 - a0 * a0 - 4.0 * j1 * dv
        if delta < 0.0:
            t1 = 0.0
        else:
            sqrt_delta = math.sqrt(delta)
            den_inv = 1.0 / (2.0 * -j1)
            t1_plus = (-b + sqrt_delta) * den_inv
            t1_plus = t1_plus if not 0.0 > t1_plus else 0.0
            t1_minus = (-b - sqrt_delta) * den_inv
            t1_minus = t1_minus if not 0.0 > t1_minus else 0.0
            t3_plus = a0 / j1 + t1_plus
            t3_minus = a0 / j1 + t1_minus
            t1 = 0.0
            if t1_plus >= 0.0 and t3_plus >= 0.0 and t1_plus + t3_plus <= t123:
                t1 = t1_plus
            elif t1_minus >= 0.0 and t3_minus >= 0.0 and t1_minus + t3_minus <= t123:
                t1 = t1_minus
            a_max = self.max_accel
            accel_t1 = a0 + j1 * t1                                  # _saturate_t1_for_accel
            if accel_t1 > a_max:
                t1 = (a_max - a0) / j1
            elif accel_t1 < -a_max:
                t1 = (-a_max - a0) / j1
        self._t1 = t1
        t3 = a0 / j1 + t1
        self._t3 = t3 = t3 if not 0.0 > t3 else 0.0
        t2 = t123 - t1 - t3
        self._t2 = t2 if not 0.0 > t2 else 0.0

    # ----------------------------------------------------------------- integration
    @staticmethod
    def _poly(j: float, a0: float, v0: float, x0: float, t: float, d: int):
        jt = d * j
        t2 = t * t
        return (jt, a0 + jt * t, v0 + a0 * t + 0.5 * jt * t2, x0 + v0 * t + 0.5 * a0 * t2 + jt * t2 * t / 6.0)

    def update_traj(self, dt_s: float, time_stretch: float = 1.0) -> None:
        """Move along the planned profile by ``dt_s * time_stretch`` since the last plan.

        The four phases are :meth:`_poly`'s expressions written out inline (the hot path).

        Parameters
        ----------
        dt_s : float
            Step, s.
        time_stretch : float
            Factor in [0, 1] slowing the trajectory's clock (PX4: the vehicle lags the setpoint).
        """
        self._local_time += dt_s * time_stretch
        t_rem = self._local_time
        a0, v0, x0 = self._init
        mj, d = self.max_jerk, self._direction
        t1 = self._t1
        t = t1 if t1 < t_rem else t_rem
        jt = d * mj
        t2 = t * t
        j, a, v, x = jt, a0 + jt * t, v0 + a0 * t + 0.5 * jt * t2, x0 + v0 * t + 0.5 * a0 * t2 + jt * t2 * t / 6.0
        t_rem -= t
        if t_rem > 0.0:
            t2_ = self._t2
            t = t2_ if t2_ < t_rem else t_rem
            jt = 0 * 0.0
            t2 = t * t
            j, a, v, x = jt, a + jt * t, v + a * t + 0.5 * jt * t2, x + v * t + 0.5 * a * t2 + jt * t2 * t / 6.0
            t_rem -= t
        if t_rem > 0.0:
            t3 = self._t3
            t = t3 if t3 < t_rem else t_rem
            jt = -d * mj
            t2 = t * t
            j, a, v, x = jt, a + jt * t, v + a * t + 0.5 * jt * t2, x + v * t + 0.5 * a * t2 + jt * t2 * t / 6.0
            t_rem -= t
        if t_rem > 0.0:
            t = t_rem
            jt = 0 * 0.0
            t2 = t * t
            a = 0.0
            j, a, v, x = jt, a + jt * t, v + a * t + 0.5 * jt * t2, x + v * t + 0.5 * a * t2 + jt * t2 * t / 6.0
        self.j, self.a, self.v, self.x = j, a, v, x


def time_synchronization(trajs) -> None:
    """Stretch every axis's plan to the longest one's duration (PX4 ``timeSynchronization``).

    Parameters
    ----------
    trajs : sequence of VelocitySmoothing
        The axes, each already planned with :meth:`VelocitySmoothing.update_durations`.
    """
    desired, longest = 0.0, 0
    for i, tr in enumerate(trajs):
        if tr.total_time > desired:
            desired, longest = tr.total_time, i
    if desired > _EPS:
        for i, tr in enumerate(trajs):
            if i != longest and tr.total_time < desired:
                tr.update_durations_given_total_time(desired)
