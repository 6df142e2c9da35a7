"""The flight stack's estimator when the localizer runs as a separate process (``--estimator external``).

:class:`ExternalEstimator` satisfies :class:`autopilot.estimation.interface.Estimator` (``update(frame)``,
``state``, ``status``, ``origin``, the covariance getters, ``events``, ``source``), like the onboard
:class:`autopilot.estimation.ekf.EkfEstimator`, but estimates nothing itself: it is *fed* the decoded records
of the localizer's output topics (``python -m autopilot.shell.localizer``, ``hexa/<sysid>/localizer/fmu/out/...``)
by the shell, in the vehicle's main thread::

    est.feed("fmu/out/vehicle_odometry", record)       # record: decode_values() row (or decode() dict)
    est.feed("fmu/out/vehicle_local_position", record)
    est.feed("fmu/out/estimator_status", record)

It is pure (no I/O, no clocks but the ones passed in) and never returns NaN.

Age and propagation.  Every estimate carries its time of validity ``timestamp_sample_us`` (the sim time
of the newest IMU sample the localizer processed).  The estimate reaches the vehicle some milliseconds
later, so on every :meth:`update` the latest estimate is propagated from its time of validity to the
frame's time with the IMU samples of the frames in between (a short strapdown, the same discrete
equations as the EKF's prediction: gyro for the attitude, specific force rotated to NED plus gravity for
velocity and position), with the gyro and accelerometer biases recovered from the localizer's own outputs
(``angular_velocity`` = gyro - gyro bias and ``a*_m_s2`` = R (accel - accel bias) + g of the same IMU
sample).  The body rate handed to the rate controller is the *current* gyro sample minus the bias.
:attr:`age_us` is the age of the estimate the state was propagated from.

Timeout.  If no estimate newer than ``timeout_us`` (default 0.5 s of sim time) has arrived, the status
reports local and global position invalid and not converged (the commander's position-loss failsafe
acts: land), the propagation goes on (dead reckoning on the IMU, biases frozen) so the controllers keep a
sane, finite state, and the attitude stays valid up to ``attitude_timeout_us`` (2 s).  A fresh estimate
restores everything (``External localizer: estimate regained``).
"""
from __future__ import annotations

import math
from collections import deque

from autopilot.estimation.ekf_status import (FLAG_ATTITUDE as _F_ATT, FLAG_CONST_POS_MODE as _F_CONST_POS,
                                             FLAG_POS_HORIZ_ABS, FLAG_POS_HORIZ_REL, FLAG_POS_VERT_ABS,
                                             FLAG_POS_VERT_AGL, FLAG_PRED_POS_HORIZ_ABS, FLAG_PRED_POS_HORIZ_REL,
                                             FLAG_VELOCITY_HORIZ, FLAG_VELOCITY_VERT)
from autopilot.estimation.external_propagation import ExternalPropagationMixin
from autopilot.estimation.external_records import FeedMixin, _fin
from autopilot.constants import GRAVITY_M_S2 as G
from autopilot.messages import (EstimatorStatus, Events, SensorFrame, VehicleState, SEV_INFO, SEV_WARNING)

# ESTIMATOR_STATUS_FLAGS withdrawn when the estimate times out
_F_POS_VEL = (FLAG_VELOCITY_HORIZ | FLAG_VELOCITY_VERT | FLAG_POS_HORIZ_REL | FLAG_POS_HORIZ_ABS | FLAG_POS_VERT_ABS
              | FLAG_POS_VERT_AGL | FLAG_PRED_POS_HORIZ_REL | FLAG_PRED_POS_HORIZ_ABS)

IMU_HISTORY_US = 2_000_000    # IMU samples kept for re-propagation; older estimates are discarded as stale


class ExternalEstimator(FeedMixin, ExternalPropagationMixin):
    """The estimate of an external localizer, propagated to the current tick with the IMU.

    Parameters
    ----------
    params : ParamStore, optional
        Kept for the factory's ``cls(params)`` signature (no parameter is read).
    timeout_us : int
        Sim time without a fresh estimate after which the position is reported invalid, us.
    attitude_timeout_us : int
        Sim time without a fresh estimate after which the attitude is reported invalid, us.

    Attributes
    ----------
    events : Events
        Notices: first estimate, origin, timeout, estimate regained.
    source : int
        ``source`` field of vehicle_odometry / estimator_status: 2, external localizer.
    received, applied, rejected, stale, timeouts : int
        Record bookkeeping (tests, logs); see :meth:`summary`.
    """

    source = 2                    # vehicle_odometry / estimator_status ``source``: external localizer

    def __init__(self, params=None, *, timeout_us: int = 500_000, attitude_timeout_us: int = 2_000_000):
        self.params = params
        self.timeout_us = int(timeout_us)
        self.attitude_timeout_us = int(attitude_timeout_us)
        self.events = Events()
        self._imu: deque = deque()           # (t_us, ax, ay, az, gx, gy, gz), newest last
        self._imu_last = None                # last finite IMU values
        self._t = 0                          # time of the last update (frame time)
        # pending (received, not yet applied) records, newest only
        self._p_odom = None
        self._p_lpos = None
        self._lpos = None
        self._stat = None                    # last estimator_status record
        self._stat_t = None                  # its timestamp_sample_us
        # the base: the latest applied odometry, and the propagated nominal state
        self._base = None
        self._base_t = None
        self._x = None                       # [qw qx qy qz vn ve vd pn pe pd]
        self._xt = None                      # time the nominal state is valid at
        self._rate = (0.0, 0.0, 0.0)
        self._acc = (0.0, 0.0, 0.0)
        self._bg = [0.0, 0.0, 0.0]
        self._ba = [0.0, 0.0, 0.0]
        self._bias_init = [False, False]
        self._origin = None
        self._timed_out = False
        self._ever = False
        # bookkeeping (tests, logs)
        self.received = 0                    # records fed
        self.applied = 0                     # odometry records the state was rebased on
        self.rejected = 0                    # non-finite / malformed records
        self.stale = 0                       # records older than the applied one or the IMU history
        self.last_rx_wall = None             # wall time of the newest record (feed(..., wall=...))
        self.received_sample_us = None       # timestamp_sample_us of the newest odometry received
        self.age_n = 0
        self.age_sum_us = 0
        self.age_max_us = 0
        self.in_air = False                  # the stack's landed flag, negated (set_in_air)
        self.air_age_n = 0                   # the same age statistics, in the air only
        self.air_age_sum_us = 0
        self.air_age_max_us = 0
        self.timeouts = 0
        self._state = VehicleState(0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
        self._status = self._build_status(0)

    # ------------------------------------------------------------------ the FlightStack interface
    def set_in_air(self, in_air: bool) -> None:
        """The land detector's answer (the stack calls it when it changes): the age statistics of the flight
        are kept apart from those of the ground, where the localizer may still be starting.

        Parameters
        ----------
        in_air : bool
            True once the vehicle is flying.
        """
        self.in_air = bool(in_air)

    @property
    def origin(self) -> tuple[float, float, float] | None:
        """The localizer's local frame origin (lat deg, lon deg, alt AMSL m), or None before it is known."""
        return self._origin

    @property
    def state(self) -> VehicleState:
        """The estimate propagated to the last :meth:`update` (NED relative to :attr:`origin`)."""
        return self._state

    @property
    def status(self) -> EstimatorStatus:
        """The localizer's status, with position validity withdrawn after ``timeout_us`` without estimate."""
        return self._status

    @property
    def age_us(self) -> int | None:
        """Age of the estimate the current state was propagated from (None before the first one)."""
        if self._base_t is None:
            return None
        return max(0, self._t - self._base_t)

    @property
    def lag_us(self) -> int | None:
        """Sim time since the time of validity of the newest estimate *received* (pending or applied)."""
        if self.received_sample_us is None:
            return None
        return max(0, self._t - self.received_sample_us)

    def position_covariance_ned(self) -> tuple[float, float, float]:
        """Position error variances, NED, m^2: the localizer's, grown with the velocity variance over the age."""
        b = self._base
        if b is None:
            return (1e6, 1e6, 1e6)
        age = self.age_us * 1e-6
        pv, vv = b[17:20], b[23:26]
        return tuple(self._var(p, 1e6) + self._var(v, 1e2) * age * age for p, v in zip(pv, vv))

    def velocity_covariance_ned(self) -> tuple[float, float, float]:
        """Velocity error variances, NED, (m/s)^2: the localizer's, grown by (0.35 m/s^2 * age)^2."""
        b = self._base
        if b is None:
            return (1e2, 1e2, 1e2)
        age = self.age_us * 1e-6
        return tuple(self._var(v, 1e2) + (0.35 * age) ** 2 for v in b[23:26])

    def attitude_covariance(self) -> tuple[float, float, float]:
        """Attitude error variances about the NED axes, rad^2: the localizer's, grown by (0.01 rad/s * age)^2."""
        b = self._base
        if b is None:
            return (10.0, 10.0, 10.0)
        age = self.age_us * 1e-6
        return tuple(self._var(a, 10.0) + (0.01 * age) ** 2 for a in b[20:23])

    @staticmethod
    def _var(v, bad: float) -> float:
        return float(v) if _fin(v) and 0.0 <= v < 1e12 else bad

    # ------------------------------------------------------------------ the step
    def update(self, frame: SensorFrame) -> None:
        """Apply the records fed since the last call and propagate the estimate to this tick with the IMU.

        Parameters
        ----------
        frame : SensorFrame
            The tick's samples; only ``frame.imu`` is used (``t_us``, us; accel FRD m/s^2, gyro FRD rad/s).
            A time more than 1 s before the last one (a restarted simulation) resets the estimator.
        """
        imu = frame.imu
        t = int(imu.t_us)
        if t < self._t - 1_000_000:              # the simulation restarted: forget everything
            self.__init__(self.params, timeout_us=self.timeout_us, attitude_timeout_us=self.attitude_timeout_us)
        a, g = imu.accel_frd_m_s2, imu.gyro_frd_rad_s
        vals = (a[0], a[1], a[2], g[0], g[1], g[2])
        if (_fin(*vals) and a[0] * a[0] + a[1] * a[1] + a[2] * a[2] < 40000.0
                and g[0] * g[0] + g[1] * g[1] + g[2] * g[2] < 2500.0):
            self._imu_last = vals
        elif self._imu_last is not None:
            vals = self._imu_last
        else:
            vals = (0.0, 0.0, -G, 0.0, 0.0, 0.0)
        if not self._imu or t > self._imu[-1][0]:
            self._imu.append((t,) + tuple(vals))
            while self._imu and self._imu[0][0] < t - IMU_HISTORY_US:
                self._imu.popleft()
        self._t = max(self._t, t)
        if self._p_lpos is not None:
            self._lpos = self._p_lpos
            self._p_lpos = None
            self._set_origin(self._lpos)
        if self._p_odom is not None:
            rec = self._p_odom
            self._p_odom = None
            self._rebase(rec)
        elif self._x is not None and self._xt is not None and t > self._xt:
            self._propagate_to(t)
        self._build_outputs(t, vals)

    # ------------------------------------------------------------------ internals
    def _set_origin(self, lp) -> None:
        lat, lon, alt = lp[18], lp[19], lp[20]
        if _fin(lat, lon, alt) and -90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0 and abs(alt) < 1e5:
            o = (float(lat), float(lon), float(alt))
            if self._origin is None:
                self.events.add(self._t, SEV_INFO, f"External localizer: origin ({lat:.7f}, {lon:.7f}, {alt:.1f} m)")
            self._origin = o

    def _build_outputs(self, t: int, imu_vals) -> None:
        x = self._x
        if x is not None:
            g = imu_vals[3:6]
            rate = (g[0] - self._bg[0], g[1] - self._bg[1], g[2] - self._bg[2]) if self._bias_init[0] else self._rate
            acc = self._acc if _fin(*self._acc) else (0.0, 0.0, 0.0)
            self._state = VehicleState(t, (x[7], x[8], x[9]), (x[4], x[5], x[6]), (x[0], x[1], x[2], x[3]),
                                       rate, acc)
            age = max(0, t - self._base_t)
            self.age_n += 1
            self.age_sum_us += age
            self.age_max_us = max(self.age_max_us, age)
            if self.in_air:
                self.air_age_n += 1
                self.air_age_sum_us += age
                self.air_age_max_us = max(self.air_age_max_us, age)
        else:
            old = self._state
            self._state = VehicleState(t, old.pos_ned_m, old.vel_ned_m_s, old.q_wxyz, old.rate_frd_rad_s,
                                       old.accel_ned_m_s2)
        self._status = self._build_status(t)

    def _build_status(self, t: int) -> EstimatorStatus:
        b = self._base
        if b is None:
            return EstimatorStatus(t, 0, 0.0, 0.0, 0.0, 0.0, 1e3, 1e3, False, False, False, False)
        age = max(0, t - self._base_t)
        fresh = age <= self.timeout_us
        if fresh and self._timed_out:
            self._timed_out = False
            self.events.add(t, SEV_INFO, "External localizer: estimate regained")
        elif not fresh and not self._timed_out:
            self._timed_out = True
            self.timeouts += 1
            self.events.add(t, SEV_WARNING, f"External localizer: no estimate for {age / 1e6:.1f} s, position invalid")
        st = self._stat
        lp = self._lpos
        att_ok = age <= self.attitude_timeout_us and (bool(st[9]) if st is not None else True)
        loc = bool(lp is not None and lp[12] and lp[13])
        glob = bool(loc and lp[16] and lp[17] and self._origin is not None)
        flags = int(st[2]) if st is not None else ((_F_ATT | _F_POS_VEL) if loc else _F_ATT)
        if not fresh:
            flags = (flags & ~_F_POS_VEL) | _F_CONST_POS
        if not att_ok:
            flags &= ~_F_ATT
        ratios = tuple(float(v) if _fin(v) else 0.0 for v in (st[3:7] if st is not None else (0.0,) * 4))
        if lp is not None and _fin(lp[21], lp[22]):
            eph, epv = float(lp[21]), float(lp[22])
        elif st is not None and _fin(st[7], st[8]):
            eph, epv = float(st[7]), float(st[8])
        else:
            eph = epv = 1e3
        vv = b[23:26]
        sv_h = math.sqrt(self._var(vv[0], 1e2) + self._var(vv[1], 1e2))
        sv_v = math.sqrt(self._var(vv[2], 1e2))
        eph = min(1e3, eph + sv_h * age * 1e-6)
        epv = min(1e3, epv + sv_v * age * 1e-6)
        converged = bool(fresh and st is not None and st[12])
        return EstimatorStatus(t, flags, *ratios, eph, epv, bool(att_ok), bool(fresh and loc),
                               bool(fresh and glob), converged, bool(st[13]) if st is not None else False,
                               int(st[14]) if st is not None else 0, int(st[15]) if st is not None else 0)

    # ------------------------------------------------------------------ reporting
    def summary(self) -> str:
        """One line for the log: records applied/received/stale/rejected, estimate age (sim ms) over the run and
        in the air, timeouts."""
        mean = self.age_sum_us / self.age_n / 1e3 if self.age_n else float("nan")
        air = self.air_age_sum_us / self.air_age_n / 1e3 if self.air_age_n else float("nan")
        return (f"external estimate: {self.applied} applied of {self.received} records "
                f"({self.stale} stale, {self.rejected} rejected), age mean {mean:.1f} ms, "
                f"max {self.age_max_us / 1e3:.1f} ms (sim), in the air mean {air:.1f} ms, "
                f"max {self.air_age_max_us / 1e3:.1f} ms, {self.timeouts} timeouts")
