"""Propagation of the external estimate (a mixin of :class:`autopilot.estimation.external.ExternalEstimator`).

Rebasing on a new estimate, bias recovery from the localizer's own outputs and the strapdown from the
estimate's time of validity to the current tick with the buffered IMU samples (the same discrete
equations as the EKF's prediction, :func:`autopilot.estimation.strapdown.strapdown_step`).
"""
from __future__ import annotations

import math

from autopilot.estimation.external_records import _fin
from autopilot.estimation.strapdown import strapdown_step
from autopilot.constants import GRAVITY_M_S2 as G
from autopilot.messages import SEV_INFO

GYRO_BIAS_MAX = 0.35          # rad/s: larger "observed" biases are rejected (bad IMU sample, mismatch)
ACCEL_BIAS_MAX = 2.0          # m/s^2
BIAS_ALPHA = 0.25             # low-pass of the bias observations (one per estimate)
MAX_DT_US = 50_000            # longest propagation step (as the EKF)
LEAK_TAU_S = 8.0              # velocity relaxation time of the dead reckoning after the timeout


class ExternalPropagationMixin:
    """Rebase, bias observation and IMU propagation of the external estimate."""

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
