"""The flight stack's estimator when the localizer runs as a separate process (``--estimator external``).

:class:`ExternalEstimator` has the interface :class:`autopilot.flight_stack.FlightStack` uses from
:class:`autopilot.estimation.ekf.Estimator` (``update(frame)``, ``state``, ``status``, ``origin``, the
covariance getters, ``events``), but estimates nothing itself: it is *fed* the decoded records of the
localizer's output topics (``python -m autopilot.estimation``, ``hexa/<sysid>/localizer/fmu/out/...``)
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

from autopilot.estimation.strapdown import strapdown_step
from autopilot.messages import (EstimatorStatus, Events, SensorFrame, VehicleState, SEV_INFO, SEV_WARNING)

G = 9.80665

# ESTIMATOR_STATUS_FLAGS
_F_ATT, _F_VH, _F_VV, _F_PHR, _F_PHA, _F_PVA = 1, 2, 4, 8, 16, 32
_F_CONST_POS = 128
_F_POS_VEL = _F_VH | _F_VV | _F_PHR | _F_PHA | _F_PVA | 64 | 256 | 512

GYRO_BIAS_MAX = 0.35          # rad/s: larger "observed" biases are rejected (bad IMU sample, mismatch)
ACCEL_BIAS_MAX = 2.0          # m/s^2
BIAS_ALPHA = 0.25             # low-pass of the bias observations (one per estimate)
IMU_HISTORY_US = 2_000_000    # IMU samples kept for re-propagation; older estimates are discarded as stale
MAX_DT_US = 50_000            # longest propagation step (as the EKF)
LEAK_TAU_S = 8.0              # velocity relaxation time of the dead reckoning after the timeout


def _fin(*vals) -> bool:
    for v in vals:
        if not (isinstance(v, (int, float)) and math.isfinite(v)):
            return False
    return True


def _short(name: str) -> str:
    return name.rsplit("/", 1)[-1]


class ExternalEstimator:
    """The estimate of an external localizer, propagated to the current tick with the IMU."""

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
        self.timeouts = 0
        self._state = VehicleState(0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
        self._status = self._build_status(0)

    # ------------------------------------------------------------------ input from the bus
    def feed(self, name: str, record, wall: float | None = None) -> bool:
        """One decoded record of a localizer topic (``...vehicle_odometry``, ``...vehicle_local_position``,
        ``...estimator_status``; others are ignored).  ``record`` is a decode_values() row (tuple) or a
        decode() dict.  Returns whether it was accepted (applied at the next :meth:`update`)."""
        kind = _short(name)
        try:
            rec = self._as_tuple(kind, record)
        except (KeyError, TypeError, ValueError, IndexError):
            self.rejected += 1
            return False
        if rec is None:
            return False
        self.received += 1
        if wall is not None:
            self.last_rx_wall = wall
        ts = rec[1]
        if not isinstance(ts, int):
            self.rejected += 1
            return False
        if kind == "vehicle_odometry":
            p, q, v = rec[3:6], rec[6:10], rec[11:14]
            if not (_fin(*p, *q, *v) and all(abs(c) < 1e7 for c in p + v)):
                self.rejected += 1
                return False
            nq = math.sqrt(sum(c * c for c in q))
            if not (0.5 < nq < 1.5):
                self.rejected += 1
                return False
            newest = self._p_odom[1] if self._p_odom is not None else self._base_t
            if newest is not None and ts <= newest:
                self.stale += 1
                return False
            self._p_odom = rec
            self.received_sample_us = ts
            return True
        if kind == "vehicle_local_position":
            newest = self._p_lpos[1] if self._p_lpos is not None else (self._lpos[1] if self._lpos else None)
            if newest is not None and ts <= newest:
                self.stale += 1
                return False
            self._p_lpos = rec
            return True
        if kind == "estimator_status":
            if self._stat_t is not None and ts <= self._stat_t:
                self.stale += 1
                return False
            self._stat = rec
            self._stat_t = ts
            return True
        return False

    @staticmethod
    def _as_tuple(kind: str, record):
        if kind not in ("vehicle_odometry", "vehicle_local_position", "estimator_status"):
            return None
        if isinstance(record, dict):
            from autopilot import bus_encoding as enc
            return tuple(record[n] for n in enc.schema("fmu/out/" + kind).names)
        rec = tuple(record)
        need = {"vehicle_odometry": 29, "vehicle_local_position": 23, "estimator_status": 17}[kind]
        if len(rec) < need:
            raise ValueError("short record")
        return rec

    # ------------------------------------------------------------------ the FlightStack interface
    @property
    def origin(self):
        return self._origin

    @property
    def state(self) -> VehicleState:
        return self._state

    @property
    def status(self) -> EstimatorStatus:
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
        b = self._base
        if b is None:
            return (1e6, 1e6, 1e6)
        age = self.age_us * 1e-6
        pv, vv = b[17:20], b[23:26]
        return tuple(self._var(p, 1e6) + self._var(v, 1e2) * age * age for p, v in zip(pv, vv))

    def velocity_covariance_ned(self) -> tuple[float, float, float]:
        b = self._base
        if b is None:
            return (1e2, 1e2, 1e2)
        age = self.age_us * 1e-6
        return tuple(self._var(v, 1e2) + (0.35 * age) ** 2 for v in b[23:26])

    def attitude_covariance(self) -> tuple[float, float, float]:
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

    def _imu_at(self, ts: int):
        for s in reversed(self._imu):
            if s[0] == ts:
                return s
            if s[0] < ts:
                return None
        return None

    def _rebase(self, rec) -> None:
        ts = rec[1]
        if self._imu and ts < self._imu[0][0]:
            self.stale += 1                     # older than anything we could propagate it with
            return
        q = rec[6:10]
        nq = math.sqrt(sum(c * c for c in q))
        q = tuple(c / nq for c in q)
        self._base = rec
        self._base_t = ts
        self.applied += 1
        if not self._ever:
            self._ever = True
            self.events.add(self._t, SEV_INFO, "External localizer: first estimate")
        self._observe_biases(rec, q, ts)
        self._x = [q[0], q[1], q[2], q[3], float(rec[11]), float(rec[12]), float(rec[13]),
                   float(rec[3]), float(rec[4]), float(rec[5])]
        self._xt = ts
        self._rate = (float(rec[14]), float(rec[15]), float(rec[16])) if _fin(*rec[14:17]) else (0.0, 0.0, 0.0)
        lp = self._lpos
        if lp is not None and lp[1] == ts and _fin(*lp[8:11]):
            self._acc = (float(lp[8]), float(lp[9]), float(lp[10]))
        if self._t > ts:
            self._propagate_to(self._t)

    def _observe_biases(self, rec, q, ts: int) -> None:
        s = self._imu_at(ts)
        if s is None:
            return
        w = rec[14:17]
        if _fin(*w):
            obs = [s[4] - w[0], s[5] - w[1], s[6] - w[2]]
            if all(abs(b) < GYRO_BIAS_MAX for b in obs):
                self._bg = obs if not self._bias_init[0] else [b + BIAS_ALPHA * (o - b) for b, o in zip(self._bg, obs)]
                self._bias_init[0] = True
        lp = self._lpos
        if lp is not None and lp[1] == ts and _fin(*lp[8:11]):
            # a_ned = R (f - ba) + g  ->  f - ba = R^T (a_ned - g)
            an, ae, ad = lp[8], lp[9], lp[10] - G
            qw, qx, qy, qz = q
            # R^T v = conj(q) v q
            tx = 2.0 * (-qy * ad + qz * ae)
            ty = 2.0 * (-qz * an + qx * ad)
            tz = 2.0 * (-qx * ae + qy * an)
            fx = an + qw * tx + (-qy * tz + qz * ty)
            fy = ae + qw * ty + (-qz * tx + qx * tz)
            fz = ad + qw * tz + (-qx * ty + qy * tx)
            obs = [s[1] - fx, s[2] - fy, s[3] - fz]
            if all(abs(b) < ACCEL_BIAS_MAX for b in obs):
                self._ba = obs if not self._bias_init[1] else [b + BIAS_ALPHA * (o - b) for b, o in zip(self._ba, obs)]
                self._bias_init[1] = True

    def _propagate_to(self, t: int) -> None:
        """Strapdown from the nominal state's time to t with the buffered IMU samples in (xt, t]."""
        x = self._x
        xt = self._xt
        start = list(x)
        bgx, bgy, bgz = self._bg
        bax, bay, baz = self._ba
        prev = xt
        qw, qx, qy, qz, vn, ve, vd, pn, pe, pd = x
        an = ae = 0.0
        ad = -G
        stepped = False
        base_t = self._base_t if self._base_t is not None else xt
        timeout = self.timeout_us
        for s in self._imu:
            st = s[0]
            if st <= xt:
                continue
            if st > t:
                break
            dt_us = min(st - prev, MAX_DT_US)
            prev = st
            if dt_us <= 0:
                continue
            dt = dt_us * 1e-6
            hdt = 0.5 * dt
            wx, wy, wz = s[4] - bgx, s[5] - bgy, s[6] - bgz
            fx, fy, fz = s[1] - bax, s[2] - bay, s[3] - baz
            qw, qx, qy, qz, an, ae, ad = strapdown_step(qw, qx, qy, qz, wx, wy, wz, fx, fy, fz, dt)
            vn1 = vn + an * dt
            ve1 = ve + ae * dt
            vd1 = vd + (ad + G) * dt
            if st - base_t > timeout:
                # no estimate for longer than the timeout: leaky dead reckoning (the velocity relaxes to
                # zero), so an IMU-only drift cannot run away and a landing on the dead-reckoned estimate
                # ends with a velocity the land detector accepts
                k = 1.0 - dt / LEAK_TAU_S
                vn1 *= k
                ve1 *= k
                vd1 *= k
            pn += (vn + vn1) * hdt
            pe += (ve + ve1) * hdt
            pd += (vd + vd1) * hdt
            vn, ve, vd = vn1, ve1, vd1
            stepped = True
        if not stepped:
            return
        nx_ = [qw, qx, qy, qz, vn, ve, vd, pn, pe, pd]
        if not _fin(*nx_) or any(abs(c) > 1e7 for c in nx_[4:]):
            self._x = start                     # keep the last finite state
            return
        self._x = nx_
        self._xt = prev
        self._acc = (an, ae, ad + G)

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
        mean = self.age_sum_us / self.age_n / 1e3 if self.age_n else float("nan")
        return (f"external estimate: {self.applied} applied of {self.received} records "
                f"({self.stale} stale, {self.rejected} rejected), age mean {mean:.1f} ms, "
                f"max {self.age_max_us / 1e3:.1f} ms (sim), {self.timeouts} timeouts")
