"""The written-out position controller computes bit for bit what the stepwise formulation computes.

:meth:`PositionControl.update` writes its axes out, replaces ``min``/``max``/``_clamp`` by conditionals with the
same argument order and keeps ``cos``/``sin`` of the tilt limit and the derivative-filter coefficient while their
inputs repeat (a speed measure, issue 15).  :class:`_Stepwise` below is the formulation it replaced (main
50820ec, verbatim).  Random states, setpoints (NaN axes, saturating demands, tilt and thrust limits, changing dt
and gains) must give identical floats (``float.hex``) in the outputs and in the state the next step reads; :func:`thrust_to_attitude` (its vectors as plain
floats) against its former tuple form the same way.
"""
import math
import random

import pytest

from autopilot.constants import GRAVITY_M_S2 as G
from autopilot.control import traj_kernel
from autopilot.control.position import PositionControl, _clamp, thrust_to_attitude
from autopilot.param_table import build_registry

NAN = float("nan")


class _Stepwise(PositionControl):
    """``PositionControl.update`` as of main 50820ec (the reference)."""

    def update(self, pos, vel, pos_sp, vel_sp_in, acc_ff, dt_s, vel_limit_up=None, vel_limit_dn=None,
               vel_limit_xy=None):
        up = self.vel_max_up if vel_limit_up is None else vel_limit_up
        dn = self.vel_max_dn if vel_limit_dn is None else vel_limit_dn
        vmax_xy = self.vel_max_xy if vel_limit_xy is None else vel_limit_xy
        # 1. position P + feed-forward (the three axes written out; a NaN position axis flies the feed-forward,
        # which is 0 when it is NaN too)
        kp = self.kpos
        ff0, ff1, ff2 = vel_sp_in[0], vel_sp_in[1], vel_sp_in[2]
        ff0 = 0.0 if ff0 != ff0 else ff0
        ff1 = 0.0 if ff1 != ff1 else ff1
        ff2 = 0.0 if ff2 != ff2 else ff2
        ps0, ps1, ps2 = pos_sp[0], pos_sp[1], pos_sp[2]
        v0 = ff0 if ps0 != ps0 else kp[0] * (ps0 - pos[0]) + ff0
        v1 = ff1 if ps1 != ps1 else kp[1] * (ps1 - pos[1]) + ff1
        v2 = ff2 if ps2 != ps2 else kp[2] * (ps2 - pos[2]) + ff2
        # horizontal limit: keep the direction (position-error priority is implicit for small ff)
        h = math.hypot(v0, v1)
        if h > vmax_xy > 0:
            v0 *= vmax_xy / h
            v1 *= vmax_xy / h
        v2 = _clamp(v2, -up, dn)
        vsp = (v0, v1, v2)
        # 2. velocity PID, D on the measured derivative
        if self._vel_prev is None:
            self._vel_prev = vel
        vd = self._vel_dot
        if dt_s > 0:
            alpha = dt_s / (dt_s + 1.0 / (2 * math.pi * self.veld_lp)) if self.veld_lp > 0 else 1.0
            vp = self._vel_prev
            d = (vel[0] - vp[0]) / dt_s
            vd[0] += alpha * (d - vd[0])
            d = (vel[1] - vp[1]) / dt_s
            vd[1] += alpha * (d - vd[1])
            d = (vel[2] - vp[2]) / dt_s
            vd[2] += alpha * (d - vd[2])
        self._vel_prev = vel
        ev = (v0 - vel[0], v1 - vel[1], v2 - vel[2])
        kvp, kvd, vi = self.kvp, self.kvd, self.vel_int
        acc = [kvp[0] * ev[0] + vi[0] - kvd[0] * vd[0], kvp[1] * ev[1] + vi[1] - kvd[1] * vd[1],
               kvp[2] * ev[2] + vi[2] - kvd[2] * vd[2]]
        a = acc_ff[0]
        if a == a:
            acc[0] += a
        a = acc_ff[1]
        if a == a:
            acc[1] += a
        a = acc_ff[2]
        if a == a:
            acc[2] += a
        self.acc_sp_z = acc[2]
        # 3. acceleration -> thrust
        bz = (-acc[0], -acc[1], G)
        n = math.sqrt(bz[0] ** 2 + bz[1] ** 2 + bz[2] ** 2)
        bz = (bz[0] / n, bz[1] / n, bz[2] / n)
        # tilt limit
        cos_t = bz[2]
        if cos_t < math.cos(self.tilt_max):
            hxy = math.hypot(bz[0], bz[1])
            s = math.sin(self.tilt_max)
            bz = (bz[0] / hxy * s, bz[1] / hxy * s, math.cos(self.tilt_max))
        hover = self.hover
        coll = acc[2] * (hover / G) - hover
        coll /= bz[2]
        coll = min(coll, -self.thr_min)
        thr = [bz[0] * coll, bz[1] * coll, bz[2] * coll]
        # 4. saturation and anti-windup
        # vertical conditional integration
        ez = ev[2]
        if (thr[2] >= -self.thr_min and ez >= 0.0) or (thr[2] <= -self.thr_max and ez <= 0.0):
            ez = 0.0
        # vertical priority with a horizontal margin
        thr_z = max(thr[2], -self.thr_max)
        thr_max_xy_sq = self.thr_max ** 2 - thr_z ** 2
        thr_xy_marg = self.xy_marg * self.thr_max
        if thr_max_xy_sq < thr_xy_marg ** 2:
            thr_max_xy_sq = thr_xy_marg ** 2
            thr_z = -math.sqrt(max(self.thr_max ** 2 - thr_max_xy_sq, 0.0))
        thr[2] = thr_z
        thr_xy = math.hypot(thr[0], thr[1])
        max_xy = math.sqrt(max(thr_max_xy_sq, 0.0))
        if thr_xy > max_xy > 0:
            thr[0] *= max_xy / thr_xy
            thr[1] *= max_xy / thr_xy
        # horizontal tracking anti-windup
        acc_prod = (thr[0] * (G / hover), thr[1] * (G / hover))
        exy = [ev[0], ev[1]]
        for i in range(2):
            arw = 2.0 / self.kvp[i] if self.kvp[i] > 0 else 0.0
            exy[i] -= arw * (acc[i] - acc_prod[i]) if (thr_xy > max_xy) else 0.0
        self.vel_int[0] += exy[0] * self.kvi[0] * dt_s
        self.vel_int[1] += exy[1] * self.kvi[1] * dt_s
        self.vel_int[2] = _clamp(self.vel_int[2] + ez * self.kvi[2] * dt_s, -G, G)
        return (thr[0], thr[1], thr[2]), (vsp[0], vsp[1], vsp[2])


def _ref_thrust_to_attitude(thr_ned, yaw_sp_rad: float):
    """Thrust vector (NED, normalised) and yaw -> (q_wxyz body->NED, collective thrust magnitude).

    PX4 ``ControlMath::bodyzToAttitude``: body z is opposite the thrust vector, body x is the yaw
    direction projected on the plane normal to body z.

    Parameters
    ----------
    thr_ned : sequence of 3 float
        Thrust vector, NED, normalised (as returned by :meth:`PositionControl.update`).
    yaw_sp_rad : float
        Yaw setpoint, rad, clockwise from north.

    Returns
    -------
    q_wxyz : tuple of 4 float
        Attitude setpoint ``(w, x, y, z)``, body FRD -> NED, ``w >= 0``.
    thrust : float
        Collective thrust, normalised (``|thr_ned|``).
    """
    mag = math.sqrt(thr_ned[0] ** 2 + thr_ned[1] ** 2 + thr_ned[2] ** 2)
    if mag > 1e-6:
        bz = (-thr_ned[0] / mag, -thr_ned[1] / mag, -thr_ned[2] / mag)
    else:
        bz = (0.0, 0.0, 1.0)
    yc = (-math.sin(yaw_sp_rad), math.cos(yaw_sp_rad), 0.0)
    bx = (yc[1] * bz[2] - yc[2] * bz[1], yc[2] * bz[0] - yc[0] * bz[2], yc[0] * bz[1] - yc[1] * bz[0])
    if bz[2] < 0:
        bx = (-bx[0], -bx[1], -bx[2])
    n = math.sqrt(bx[0] ** 2 + bx[1] ** 2 + bx[2] ** 2)
    if n < 1e-6:
        bx = (0.0, 0.0, 1.0)
    else:
        bx = (bx[0] / n, bx[1] / n, bx[2] / n)
    by = (bz[1] * bx[2] - bz[2] * bx[1], bz[2] * bx[0] - bz[0] * bx[2], bz[0] * bx[1] - bz[1] * bx[0])
    # rotation matrix with columns bx, by, bz -> quaternion
    m00, m01, m02 = bx[0], by[0], bz[0]
    m10, m11, m12 = bx[1], by[1], bz[1]
    m20, m21, m22 = bx[2], by[2], bz[2]
    tr = m00 + m11 + m22
    if tr > 0:
        s = math.sqrt(tr + 1.0) * 2
        q = (0.25 * s, (m21 - m12) / s, (m02 - m20) / s, (m10 - m01) / s)
    elif m00 > m11 and m00 > m22:
        s = math.sqrt(1.0 + m00 - m11 - m22) * 2
        q = ((m21 - m12) / s, 0.25 * s, (m01 + m10) / s, (m02 + m20) / s)
    elif m11 > m22:
        s = math.sqrt(1.0 + m11 - m00 - m22) * 2
        q = ((m02 - m20) / s, (m01 + m10) / s, 0.25 * s, (m12 + m21) / s)
    else:
        s = math.sqrt(1.0 + m22 - m00 - m11) * 2
        q = ((m10 - m01) / s, (m02 + m20) / s, (m12 + m21) / s, 0.25 * s)
    if q[0] < 0:
        q = (-q[0], -q[1], -q[2], -q[3])
    return q, mag


def _h(v):
    return tuple(float(x).hex() for x in v)


def _state(c):
    return (_h(c.vel_int), _h(c._vel_dot), _h(c._vel_prev or ()), float(c.acc_sp_z).hex(), float(c.hover).hex())


def _vec(rng, scale, nan_p=0.15):
    return tuple(NAN if rng.random() < nan_p else rng.uniform(-scale, scale) for _ in range(3))


MODES = [False] + ([True] if traj_kernel.JITABLE else [])


@pytest.mark.parametrize("compiled", MODES)
@pytest.mark.parametrize("fused", [False, True])
@pytest.mark.parametrize("seed", range(4))
def test_written_out_update_is_bit_identical(seed, fused, compiled):
    """``update`` (and, ``fused``, ``update_attitude``: update + thrust_to_attitude in one kernel call) against the
    stepwise formulation, the position kernel compiled and in Python."""
    rng = random.Random(seed)
    over = {"MPC_TILTMAX_AIR": (45.0, 20.0, 70.0, 45.0)[seed], "MPC_THR_XY_MARG": (0.3, 0.0, 0.5, 0.3)[seed],
            "MPC_VELD_LP": (5.0, 5.0, 0.0, 5.0)[seed], "MPC_XY_VEL_P_ACC": (2.4, 1.8, 2.4, 0.0)[seed]}
    p = build_registry(over)
    new, ref = PositionControl(p), _Stepwise(p)
    new.compiled = compiled
    for k in range(15000):
        if k % 1000 == 999:
            new.reset()
            ref.reset()
        if k % 700 == 350:
            h = rng.uniform(0.2, 0.8)
            new.update_hover_thrust(h)
            ref.update_hover_thrust(h)
        if k % 900 == 450:
            t = math.radians(rng.uniform(20.0, 89.0))
            new.tilt_max = ref.tilt_max = t
        if k % 50 == 0:                       # a new random state now and then, a slow random walk between
            pos, vel = _vec(rng, 50.0, 0.0), _vec(rng, rng.choice((0.2, 1.0, 15.0)), 0.0)
        else:
            vel = tuple(v + d for v, d in zip(vel, _vec(rng, 0.02, 0.0)))
            pos = tuple(x + v * 0.008 for x, v in zip(pos, vel))
        err = _vec(rng, rng.choice((0.1, 0.5, 3.0, 60.0)))          # small errors: no limit hides a rounding
        pos_sp = tuple(a + b for a, b in zip(pos, err))
        vel_sp = _vec(rng, rng.choice((0.1, 1.0, 20.0)))
        acc_ff = _vec(rng, rng.choice((0.1, 1.0, 30.0)), 0.5)
        dt = rng.choice((0.008, 0.008, 0.004, 0.0, rng.uniform(0.001, 0.05)))
        if fused:
            yaw = rng.uniform(-4.0, 4.0)
            q, mag = new.update_attitude(pos, vel, pos_sp, vel_sp, acc_ff, dt, yaw)
            q_ref, mag_ref = _ref_thrust_to_attitude(ref.update(pos, vel, pos_sp, vel_sp, acc_ff, dt)[0], yaw)
            assert (_h(q), float(mag).hex()) == (_h(q_ref), float(mag_ref).hex()), k
        else:
            lim = rng.choice(((None, None, None), (1.0, 0.5, 3.0), (None, 2.0, None)))
            got = new.update(pos, vel, pos_sp, vel_sp, acc_ff, dt, *lim)
            want = ref.update(pos, vel, pos_sp, vel_sp, acc_ff, dt, *lim)
            assert (_h(got[0]), _h(got[1])) == (_h(want[0]), _h(want[1])), k
        assert _state(new) == _state(ref), k


def test_thrust_to_attitude_is_bit_identical():
    rng = random.Random(7)
    special = [(0.0, 0.0, -0.5), (0.0, 0.0, 0.5), (0.0, 0.0, 0.0), (1e-7, 0.0, 0.0), (0.3, 0.0, 0.0), (0.0, -0.4, 0.0),
               (0.2, 0.2, 1e-9), (-0.0, 0.0, -0.0)]
    for k in range(20000):
        thr = rng.choice(special) if k % 9 == 0 else _vec(rng, rng.choice((0.05, 0.5, 1.0)), 0.0)
        yaw = rng.choice((0.0, math.pi, -math.pi / 2, rng.uniform(-4.0, 4.0)))
        (q, mag), (q_ref, mag_ref) = thrust_to_attitude(thr, yaw), _ref_thrust_to_attitude(thr, yaw)
        assert (_h(q), float(mag).hex()) == (_h(q_ref), float(mag_ref).hex()), (thr, yaw)
