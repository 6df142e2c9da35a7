"""The attitude and rate kernels (:mod:`autopilot.control.inner_kernel`) compute bit for bit what the former
Python bodies computed, compiled (numba) and in the Python fallback alike.

The references are the former code verbatim: :meth:`AttitudeControl.update_python` (the former
``update``; itself checked against the helper-composed form in test_attitude_inline.py) and ``_RefRate`` below
(the former ``RateControl`` state and ``update``).  Random sequences: rates up to and beyond the integrator's
400 deg/s roll-off, saturation flags, landed steps, dt changes (also 0 and negative), NaN inputs, resets, and
gains with and without the derivative filter; every output and the state compared by ``float.hex``.
"""
import math
import random

import pytest

from autopilot.control import inner_kernel, inner_step
from autopilot.control.attitude import AttitudeControl
from autopilot.control.rate import RateControl
from autopilot.param_table import build_registry

_I_FACTOR_RATE = math.radians(400.0)
MODES = [False] + ([True] if inner_kernel.JITABLE else [])


class _RefRate:
    """The former RateControl.update, verbatim (state in lists)."""

    def __init__(self, rc):
        self.rc = rc
        self.integral = [0.0, 0.0, 0.0]
        self._prev_rate = None
        self._d_filt = [0.0, 0.0, 0.0]
        self._alpha_dt_s = self._alpha_fc_hz = None
        self._alpha = 1.0

    def reset(self):
        self.integral = [0.0, 0.0, 0.0]
        self._prev_rate = None
        self._d_filt = [0.0, 0.0, 0.0]

    def update(self, rate_frd_rad_s, rate_sp_frd_rad_s, dt_s, landed, sat_pos=(False, False, False),
               sat_neg=(False, False, False)):
        rc = self.rc
        prev = self._prev_rate if self._prev_rate is not None else rate_frd_rad_s
        self._prev_rate = rate_frd_rad_s
        fc = rc.d_cutoff_hz
        if dt_s != self._alpha_dt_s or fc != self._alpha_fc_hz:
            self._alpha_dt_s, self._alpha_fc_hz = dt_s, fc
            self._alpha = dt_s / (dt_s + 1.0 / (2 * math.pi * fc)) if fc > 0 else 1.0
        alpha = self._alpha
        kp, ki, kd, kff, ilim = rc.kp, rc.ki, rc.kd, rc.kff, rc.ilim
        integral, d_filt = self.integral, self._d_filt
        s0, s1, s2 = rate_sp_frd_rad_s
        r0, r1, r2 = rate_frd_rad_s
        e0, e1, e2 = s0 - r0, s1 - r1, s2 - r2
        if dt_s > 0:
            d_filt[0] += alpha * ((r0 - prev[0]) / dt_s - d_filt[0])
            d_filt[1] += alpha * ((r1 - prev[1]) / dt_s - d_filt[1])
            d_filt[2] += alpha * ((r2 - prev[2]) / dt_s - d_filt[2])
        else:
            d_filt[0] += alpha * (0.0 - d_filt[0])
            d_filt[1] += alpha * (0.0 - d_filt[1])
            d_filt[2] += alpha * (0.0 - d_filt[2])
        out = [kp[0] * e0 + integral[0] - kd[0] * d_filt[0] + kff[0] * s0,
               kp[1] * e1 + integral[1] - kd[1] * d_filt[1] + kff[1] * s1,
               kp[2] * e2 + integral[2] - kd[2] * d_filt[2] + kff[2] * s2]
        if not landed:
            for i, e in enumerate((e0, e1, e2)):
                ei = e
                if (sat_pos[i] and ei > 0) or (sat_neg[i] and ei < 0):
                    ei = 0.0
                f = 1.0 - (e / _I_FACTOR_RATE) ** 2
                v = integral[i] + (f if f > 0.0 else 0.0) * ki[i] * ei * dt_s
                lim = ilim[i]
                integral[i] = -lim if v < -lim else (lim if v > lim else v)
        return out


@pytest.mark.skipif(not inner_kernel.JITABLE, reason="numba is not installed")
def test_compiled_power_with_a_run_time_exponent_is_cpythons():
    """The kernels' ``x ** two`` (two = 2.0 read at run time) compiles to libm pow as CPython's ``x ** 2``."""
    from numba import njit
    f = njit(lambda x, two: x ** two)
    rng = random.Random(5)
    xs = [rng.uniform(-3.0, 3.0) for _ in range(20000)]
    differ = [x for x in xs if (x ** 2).hex() != (x * x).hex()]
    print(f"\n[pow] libm pow(x, 2) != x * x for {len(differ)} of {len(xs)} arguments")
    assert all(f(x, 2.0).hex() == (x ** 2).hex() for x in xs)


def test_pow_of_two_is_libm_pow_in_both_forms():
    """CPython's x ** 2 is libm pow(x, 2.0), which here is not always x * x; the kernels keep pow."""
    xs = [-0.8843031552730771, 2.817595433862767, -0.39232638741312, 1.490421338571168]
    for compiled in MODES:
        rc = RateControl(build_registry({"MC_ROLLRATE_I": 1.0, "MC_RR_INT_LIM": 1.0}), compiled=compiled)
        ref = _RefRate(rc)
        for x in xs:
            e = x * _I_FACTOR_RATE / 3.0
            for r in (rc, ref):
                r.reset()
            got = rc.update((0.0, 0.0, 0.0), [e, 0.0, 0.0], 0.004, False)
            want = ref.update((0.0, 0.0, 0.0), [e, 0.0, 0.0], 0.004, False)
            assert _hex(got) == _hex(want) and _hex(rc.integral) == _hex(ref.integral)


def _hex(vals):
    return [float(v).hex() for v in vals]


@pytest.mark.parametrize("compiled", MODES)
@pytest.mark.parametrize("seed", range(3))
def test_rate_kernel_is_bit_identical(compiled, seed):
    rng = random.Random(seed)
    over = {"IMU_DGYRO_CUTOFF": rng.choice((30.0, 0.0, 80.0)), "MC_ROLLRATE_FF": rng.choice((0.0, 0.1)),
            "MC_YAWRATE_D": rng.choice((0.0, 0.003))}
    p = build_registry(over)
    rc = RateControl(p, compiled=compiled)
    ref = _RefRate(rc)
    bools = (False, True)
    for k in range(8000):
        if k % 997 == 0:
            rc.reset()
            ref.reset()
        u = rng.random()                 # 3 rad/s: the integrator's gain reduction 1 - (e / 400 deg/s) ** 2 in (0, 1),
        sigma = 9.0 if u < 0.1 else (3.0 if u < 0.5 else 1.0)      # where libm pow(x, 2.0) and x * x differ
        rate = tuple(rng.gauss(0.0, sigma) for _ in range(3))
        sp = [rng.gauss(0.0, sigma) for _ in range(3)]
        if k % 503 == 0:
            sp[rng.randrange(3)] = math.nan
        dt = 0.004 if k % 11 else rng.choice((0.008, 0.0, -0.001, 0.0041))
        landed = rng.random() < 0.05
        sat_p = tuple(rng.choice(bools) for _ in range(3))
        sat_n = tuple(rng.choice(bools) for _ in range(3))
        got = rc.update(rate, sp, dt, landed, sat_p, sat_n)
        want = ref.update(rate, sp, dt, landed, sat_p, sat_n)
        assert type(got) is list and _hex(got) == _hex(want), (k, rate, sp, dt)
        assert _hex(rc.integral) == _hex(ref.integral) and _hex(rc._d_filt) == _hex(ref._d_filt), k


def _rand_quat(rng):
    q = [rng.gauss(0.0, 1.0) for _ in range(4)]
    n = math.sqrt(sum(x * x for x in q))
    return tuple(x / n for x in q)


@pytest.mark.parametrize("compiled", MODES)
@pytest.mark.parametrize("seed", range(3))
def test_attitude_kernel_is_bit_identical(compiled, seed):
    rng = random.Random(seed)
    ctl = AttitudeControl(build_registry({"MC_YAW_WEIGHT": rng.choice((0.4, 1.0, 0.05))}), compiled=compiled)
    special = [(1.0, 0.0, 0.0, 0.0), (0.0, 1.0, 0.0, 0.0), (0.0, 0.0, 1.0, 0.0), (0.0, 0.0, 0.0, 1.0),
               (math.cos(0.3), math.sin(0.3), 0.0, 0.0), (1.0, -0.0, 0.0, -0.0)]
    for k in range(6000):
        q = _rand_quat(rng) if k % 7 else rng.choice(special)
        qd = _rand_quat(rng) if k % 5 else rng.choice(special + [q, (q[1], -q[0], q[3], -q[2])])
        if k % 13 == 0:                                  # small tilts: the flying case
            a = rng.gauss(0.0, 0.05)
            qd = (math.cos(a), math.sin(a) * 0.6, math.sin(a) * 0.8, 0.0)
        ff = rng.choice((0.0, -0.0, rng.uniform(-2.0, 2.0)))
        got, want = ctl.update(q, qd, ff), ctl.update_python(q, qd, ff)
        assert type(got) is list and _hex(got) == _hex(want), (q, qd, ff)
    with pytest.raises(ValueError):
        ctl.update((1.0, 0.0, 0.0, 0.0), (math.nan, 0.0, 0.0, 0.0))


def test_rate_state_pickles():
    import pickle
    rc = RateControl(build_registry())
    rc.update((0.1, 0.2, 0.3), [0.0, 0.0, 0.0], 0.004, False)
    rc2 = pickle.loads(pickle.dumps(rc))
    a, b = rc.update((0.2, 0.1, 0.0), [0.1, 0.0, 0.0], 0.004, False), rc2.update((0.2, 0.1, 0.0), [0.1, 0.0, 0.0],
                                                                                0.004, False)
    assert _hex(a) == _hex(b)
    ac = pickle.loads(pickle.dumps(AttitudeControl(build_registry())))
    assert len(ac.update((1.0, 0.0, 0.0, 0.0), (0.99, 0.1, 0.0, 0.0))) == 3


def _ref_inner(att, ref_rate, mixer, q, qd, ff, rate, dt, landed, sat_p, sat_n, thrust, bat_en, bat_scale, fac):
    """The former FlightStack._inner_loops composition (without a rate override)."""
    from autopilot.control.thrust_curve import apply_thrust_curve
    rate_sp = att.update_python(q, qd, ff)
    torque = ref_rate.update(rate, rate_sp, dt, landed, sat_p, sat_n)
    t0, t1, t2 = torque
    if bat_en:
        t0, t1, t2, thrust = t0 * bat_scale, t1 * bat_scale, t2 * bat_scale, thrust * bat_scale
    motors, sat_pos, sat_neg, unallocated = mixer.allocate(t0, t1, t2, thrust)
    return rate_sp, torque, sat_pos[:3], sat_neg[:3], thrust - unallocated[3], apply_thrust_curve(motors, fac)


@pytest.mark.parametrize("compiled", MODES)
@pytest.mark.parametrize("airframe", ["hexa_x", "quad_x"])
def test_fused_inner_step_is_bit_identical(compiled, airframe):
    import numpy as np

    from autopilot.mixer import Mixer
    from sitl.airframe import load_airframe
    rng = random.Random(hash(airframe) % 1000)
    p = build_registry()
    geom = load_airframe(airframe).geometry()
    mixer = Mixer(geom)
    att = AttitudeControl(p, compiled=compiled)
    rc = RateControl(p, compiled=compiled)
    ref = _RefRate(rc)
    rows = np.array(mixer._rows, dtype=np.float64).reshape(len(mixer._rows), 4) if compiled else mixer._rows
    out = np.zeros(len(mixer._rows)) if compiled else [0.0] * len(mixer._rows)
    k = inner_step.fused(compiled)
    sat_p = sat_n = (False, False, False)
    n_exact = n_sat = 0
    for n in range(6000):
        if n == 3000:
            mixer.set_failed_motors(1 << 2)
            rows = (np.array(mixer._rows, dtype=np.float64).reshape(len(mixer._rows), 4) if compiled
                    else mixer._rows)
        q = _rand_quat(rng) if n % 29 == 0 else (1.0, 0.0, 0.0, 0.0)
        a = rng.gauss(0.0, 0.005 if n % 3 else 0.4)
        qd = (math.cos(a), math.sin(a) * 0.6, math.sin(a) * 0.8, 0.0)
        ff = rng.choice((0.0, rng.uniform(-1.0, 1.0)))
        rate = tuple(rng.gauss(0.0, 0.5 if n % 4 == 0 else 0.02) for _ in range(3))
        thrust = rng.choice((0.5, rng.uniform(0.0, 1.0)))
        landed = rng.random() < 0.05
        bat_en, bat_scale = rng.random() < 0.5, rng.uniform(1.0, 1.3)
        fac = rng.choice((0.0, 0.3, 1.0))
        want = _ref_inner(att, ref, mixer, q, qd, ff, rate, 0.004, landed, sat_p, sat_n, thrust, bat_en, bat_scale,
                          fac)
        got = k(*q, *qd, ff, *att._gains, *rate, 0.004, landed, *sat_p, *sat_n, rc._s, rc._g, thrust, bat_en,
                bat_scale, rows, fac, out)
        assert got[0] in (0, 2)
        assert _hex(got[1:4]) == _hex(want[0]) and _hex(got[4:7]) == _hex(want[1]), n
        if got[0] == 0:
            n_exact += 1
            assert want[2] == (False,) * 3 and want[3] == (False,) * 3
            assert (got[10] - 0.0).hex() == want[4].hex()
            assert _hex(list(out)) == _hex(want[5]), n
        else:
            n_sat += 1
            motors, sp, sn, un = mixer.allocate(*got[7:11])
            assert (sp[:3], sn[:3], (got[10] - un[3]).hex()) == (want[2], want[3], want[4].hex())
        sat_p, sat_n = want[2], want[3]
    print(f"\n[inner kernel] {airframe}: {n_exact} exact allocations, {n_sat} saturated")
    assert n_exact > 500 and n_sat > 100


def _thrust_to_attitude_python(thr_ned, yaw_sp_rad: float):
    """:func:`thrust_to_attitude` in plain Python (the former body: the reference of its tests).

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
    # the vectors as plain floats (the same expressions as with tuples: bz = m?2, bx = m?0, by = m?1, yc = y?)
    t0, t1, t2 = thr_ned[0], thr_ned[1], thr_ned[2]
    mag = math.sqrt(t0 ** 2 + t1 ** 2 + t2 ** 2)
    if mag > 1e-6:
        m02, m12, m22 = -t0 / mag, -t1 / mag, -t2 / mag
    else:
        m02, m12, m22 = 0.0, 0.0, 1.0
    y0, y1, y2 = -math.sin(yaw_sp_rad), math.cos(yaw_sp_rad), 0.0
    m00, m10, m20 = y1 * m22 - y2 * m12, y2 * m02 - y0 * m22, y0 * m12 - y1 * m02
    if m22 < 0:
        m00, m10, m20 = -m00, -m10, -m20
    n = math.sqrt(m00 ** 2 + m10 ** 2 + m20 ** 2)
    if n < 1e-6:
        m00, m10, m20 = 0.0, 0.0, 1.0
    else:
        m00, m10, m20 = m00 / n, m10 / n, m20 / n
    # rotation matrix with columns bx, by = bz x bx, bz -> quaternion
    m01, m11, m21 = m12 * m20 - m22 * m10, m22 * m00 - m02 * m20, m02 * m10 - m12 * m00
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


@pytest.mark.parametrize("compiled", MODES)
def test_thrust_attitude_kernel_is_bit_identical(compiled):
    from autopilot.control.position import thrust_to_attitude
    k = inner_kernel.compiled(inner_kernel.thrust_attitude) if compiled else inner_kernel.thrust_attitude
    rng = random.Random(7)
    special = [(0.0, 0.0, 0.0), (0.0, 0.0, -0.5), (0.0, 0.0, 0.5), (1e-7, 0.0, 0.0), (0.3, -0.0, -0.0),
               (math.nan, 0.0, -0.5), (0.0, 0.0, -1e-300)]
    for n in range(20000):
        if n % 11 == 0:
            thr = rng.choice(special)
        else:
            thr = (rng.gauss(0.0, 0.1), rng.gauss(0.0, 0.1), rng.choice((-rng.uniform(0.0, 1.0), rng.gauss(0.0, 1.0))))
        yaw = rng.choice((0.0, -0.0, math.pi, -math.pi / 2, rng.uniform(-4.0, 4.0)))
        q_ref, mag_ref = _thrust_to_attitude_python(thr, yaw)
        w, x, y, z, mag = k(*thr, yaw, 2.0)
        assert _hex((w, x, y, z, mag)) == _hex(q_ref + (mag_ref,)), (thr, yaw)
        q, m = thrust_to_attitude(thr, yaw)
        assert type(q) is tuple and _hex(q + (m,)) == _hex(q_ref + (mag_ref,))
