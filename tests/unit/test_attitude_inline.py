"""The inlined attitude controller computes bit for bit what the helper-composed formulation computes.

:meth:`AttitudeControl.update` inlines the quaternion helpers of :mod:`autopilot.frames` (a speed measure,
issue 15); the reference below is the composed formulation it replaced.  Random attitudes, setpoints
(upright, tilted, upside-down, opposite thrust axes) and yaw feed-forwards must give identical floats.
"""
import math
import random

import pytest

from autopilot.control.attitude import AttitudeControl, _dcm_z
from autopilot.frames import quat_conj, quat_from_two_vectors, quat_mul, quat_normalize
from autopilot.param_table import build_registry


def _reference(ctl, q, qd, yaw_rate_ff_rad_s=0.0):
    e_z = _dcm_z(q)
    e_z_d = _dcm_z(qd)
    qd_red = quat_from_two_vectors(e_z, e_z_d)
    if abs(qd_red[1]) > 1 - 1e-5 or abs(qd_red[2]) > 1 - 1e-5:
        qd_red = qd
    else:
        qd_red = quat_mul(qd_red, q)
    q_mix = quat_mul(quat_conj(qd_red), qd)
    if q_mix[0] < 0:
        q_mix = (-q_mix[0], -q_mix[1], -q_mix[2], -q_mix[3])
    c0 = max(-1.0, min(1.0, q_mix[0]))
    c3 = max(-1.0, min(1.0, q_mix[3]))
    w = ctl.yaw_w
    qd = quat_normalize(quat_mul(qd_red, (math.cos(w * math.acos(c0)), 0.0, 0.0, math.sin(w * math.asin(c3)))))
    qe = quat_mul(quat_conj(q), qd)
    s = 2.0 if qe[0] >= 0 else -2.0
    e = (s * qe[1], s * qe[2], s * qe[3])
    zb = _dcm_z(quat_conj(q))
    out = []
    for i in range(3):
        v = ctl.k[i] * e[i] + zb[i] * yaw_rate_ff_rad_s
        lim = ctl.rate_max[i]
        out.append(-lim if v < -lim else (lim if v > lim else v))
    return out


def _rand_quat(rng):
    q = [rng.gauss(0.0, 1.0) for _ in range(4)]
    n = math.sqrt(sum(x * x for x in q))
    return tuple(x / n for x in q)


@pytest.mark.parametrize("seed", range(4))
def test_inlined_update_is_bit_identical(seed):
    rng = random.Random(seed)
    ctl = AttitudeControl(build_registry({"MC_YAW_WEIGHT": rng.choice((0.4, 1.0, 0.05))}))
    special = [(1.0, 0.0, 0.0, 0.0), (0.0, 1.0, 0.0, 0.0), (0.0, 0.0, 1.0, 0.0), (0.0, 0.0, 0.0, 1.0),
               (math.cos(0.3), math.sin(0.3), 0.0, 0.0)]
    for k in range(3000):
        q = _rand_quat(rng) if k % 7 else rng.choice(special)
        qd = _rand_quat(rng) if k % 5 else rng.choice(special + [q, (q[1], -q[0], q[3], -q[2])])
        ff = rng.choice((0.0, rng.uniform(-2.0, 2.0)))
        got, want = ctl.update(q, qd, ff), _reference(ctl, q, qd, ff)
        assert [x.hex() for x in got] == [x.hex() for x in want], (q, qd, ff)
