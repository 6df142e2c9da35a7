"""The plant's flat physics kernel: floats and flat arrays in, arrays out (compiled by numba when it is there).

One source serves both paths: :mod:`sitl.plant_jit` compiles these functions with ``numba.njit(cache=True)``
(no fastmath) and calls them on float64 arrays; the pure-Python fallback (``SITL_NO_NUMBA=1`` or no numba)
calls the very same functions on Python lists.  Only indexing, ``+ - * /``, ``abs`` and ``math`` are used, in
the same order on both paths, so they agree to round-off (tests/unit/test_plant_kernel.py measures it).

Layouts (all flat, float):

* state ``x`` (13 + n): NED position m, FRD body velocity m/s, quaternion body -> NED, FRD rates rad/s,
  rotor speeds rad/s (as :mod:`sitl.dynamics`);
* parameters ``P``: the ``P_*`` indices below (:meth:`sitl.dynamics.Dynamics.kernel_params` builds it);
* rotors ``ROT`` (3 n): ``x_i, y_i, spin_i`` per rotor (FRD position m, +1 counter-clockwise from above);
* contact points ``FEET`` (3 m): ``x, y, z`` per point, FRD body frame, m;
* tangential anchors ``AN`` (2 m, NED north/east m) and their flags ``ACT`` (m, 1.0 = anchored);
* work buffer ``W`` (:data:`W_SIZE` + 6 n).

Physics per rotor ``i`` (PX4 Gazebo classic ``gazebo_motor_model``, in FRD): thrust ``T_i = k_n Omega_i^2``
along -z; yaw moment ``spin_i k_m T_i`` (the notes' ``(-1)^(i-1) k_m T_i``); rotor drag
``-|Omega_i| c_d v_perp,i`` and rolling moment ``-|Omega_i| c_r v_perp,i`` with ``v_perp,i`` the air-relative
hub velocity (``v_air + omega x r_i``) perpendicular to the rotor axis; reaction torque
``+J_r spin_i dOmega_i/dt`` about z and gyroscopic torque ``-omega x h_r`` with ``h_r = (0, 0, -J_r sum
spin_i Omega_i)``.  Body: linear and quadratic drag on the air-relative velocity, angular drag, gravity,
Euler's equations; ground: a spring-damper per contact point with Coulomb friction through a tangential
spring to an anchor (stiction: a landed vehicle does not creep).
"""
from __future__ import annotations

import math
import os

#: True when the helpers below are registered with numba (callable from compiled code and from Python alike);
#: not under ``SITL_NO_NUMBA=1`` (numba is then not even imported) or without numba.
JITABLE = False
if os.environ.get("SITL_NO_NUMBA", "") in ("", "0"):
    try:
        from numba.extending import register_jitable as _jitable
        JITABLE = True
    except ImportError:                     # pragma: no cover - numba is optional
        pass
if not JITABLE:
    def _jitable(f):
        return f

# parameter vector indices
P_G, P_INV_M, P_DX, P_DY, P_DZ, P_CX, P_CY, P_CZ, P_KW, P_JX, P_JY, P_JZ = 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11
P_KN, P_KM, P_LAM, P_MU, P_JR, P_TAU_UP, P_TAU_DN, P_WMAX, P_NROT, P_NFEET = 12, 13, 14, 15, 16, 17, 18, 19, 20, 21
P_GROUND, P_KC, P_CC, P_MUF, P_REACH = 22, 23, 24, 25, 26
P_SIZE = 27

# work buffer layout: 3 x 10 rotor sums, 4 x 16 stage derivatives (13 + specific force), 13 stage state
# and (W_EXP) the rotor lag's half-step factors of rk4_step for the step and time constants they were made for:
# dt, tau_up, tau_down, exp(-dt / (2 tau_up)), exp(-dt / (2 tau_down)), 1 / tau_up, 1 / tau_down
W_SUM, W_K, W_S, W_EXP = 0, 30, 94, 107
W_SIZE = 114            # + 6 n: rotor speeds and their rates at t, t + h/2, t + h


@_jitable
def rotor_sums(W, om, dom, n, P, ROT, o):
    """Sums over the rotors at one instant, into ``W[o:o + 10]``.

    Parameters
    ----------
    W : float array
        Work buffer (written at ``o``).
    om, dom : int
        Offsets in ``W`` of the n rotor speeds (rad/s) and their rates (rad/s^2).
    n : int
        Number of rotors.
    P, ROT : float arrays
        Parameters and rotor geometry (module docstring).
    o : int
        Output offset: thrust N, roll / pitch / yaw thrust moments N m, sum |Omega|, sum |Omega| x,
        sum |Omega| y, sum |Omega| (x^2 + y^2), sum spin Omega, sum spin dOmega/dt.
    """
    k_n = P[P_KN]
    t = mx = my = mz = a = bx = by = c = so = sd = 0.0
    for i in range(n):
        w = W[om + i]
        x = ROT[3 * i]
        y = ROT[3 * i + 1]
        sp = ROT[3 * i + 2]
        ti = k_n * w * w
        t += ti
        mx -= y * ti
        my += x * ti
        mz += sp * ti
        aw = abs(w)
        a += aw
        bx += aw * x
        by += aw * y
        c += aw * (x * x + y * y)
        so += sp * w
        sd += sp * W[dom + i]
    W[o] = t
    W[o + 1] = mx
    W[o + 2] = my
    W[o + 3] = mz * P[P_KM]
    W[o + 4] = a
    W[o + 5] = bx
    W[o + 6] = by
    W[o + 7] = c
    W[o + 8] = so
    W[o + 9] = sd


@_jitable
def contact_wrench(s, so, P, FEET, AN, ACT):
    """Ground reaction of the contact points on the body (spring-damper normal, anchored Coulomb friction).

    The ground is the plane ``p_d = P[P_GROUND]`` (NED).  A point below it pushes with
    ``N = k d + c d'`` (never pulls); the tangential force ``-k (p - anchor) - c v`` (``-c v`` without an
    anchor) is limited to ``mu N``.

    Parameters
    ----------
    s : float array
        Holds the 13 rigid-body states at ``so``.
    so : int
        Offset of the state in ``s``.
    P, FEET, AN, ACT : float arrays
        Parameters, contact points, anchors and anchor flags (module docstring).

    Returns
    -------
    tuple of 6 float
        Force (N) and moment (N m) on the body, FRD.
    """
    pn, pe, pd = s[so], s[so + 1], s[so + 2]
    u, v, w = s[so + 3], s[so + 4], s[so + 5]
    qw, qx, qy, qz = s[so + 6], s[so + 7], s[so + 8], s[so + 9]
    p, q, r = s[so + 10], s[so + 11], s[so + 12]
    r00 = 1 - 2 * (qy * qy + qz * qz)
    r01 = 2 * (qx * qy - qw * qz)
    r02 = 2 * (qx * qz + qw * qy)
    r10 = 2 * (qx * qy + qw * qz)
    r11 = 1 - 2 * (qx * qx + qz * qz)
    r12 = 2 * (qy * qz - qw * qx)
    r20 = 2 * (qx * qz - qw * qy)
    r21 = 2 * (qy * qz + qw * qx)
    r22 = 1 - 2 * (qx * qx + qy * qy)
    ground, kc, cc, muf = P[P_GROUND], P[P_KC], P[P_CC], P[P_MUF]
    fx = fy = fz = mx = my = mz = 0.0
    for j in range(int(P[P_NFEET])):
        rx, ry, rz = FEET[3 * j], FEET[3 * j + 1], FEET[3 * j + 2]
        d = pd + r20 * rx + r21 * ry + r22 * rz - ground
        if d <= 0.0:
            continue
        bu = u + q * rz - r * ry
        bv = v + r * rx - p * rz
        bw = w + p * ry - q * rx
        vd = r20 * bu + r21 * bv + r22 * bw
        nf = kc * d + cc * vd
        if nf <= 0.0:
            continue
        vn = r00 * bu + r01 * bv + r02 * bw
        ve = r10 * bu + r11 * bv + r12 * bw
        if ACT[j] > 0.5:
            tn = -kc * (pn + r00 * rx + r01 * ry + r02 * rz - AN[2 * j]) - cc * vn
            te = -kc * (pe + r10 * rx + r11 * ry + r12 * rz - AN[2 * j + 1]) - cc * ve
        else:
            tn = -cc * vn
            te = -cc * ve
        tm = math.sqrt(tn * tn + te * te)
        lim = muf * nf
        if tm > lim:
            tn *= lim / tm
            te *= lim / tm
        # NED (tn, te, -nf) into the body frame, moment r x F
        bx = r00 * tn + r10 * te - r20 * nf
        by = r01 * tn + r11 * te - r21 * nf
        bz = r02 * tn + r12 * te - r22 * nf
        fx += bx
        fy += by
        fz += bz
        mx += ry * bz - rz * by
        my += rz * bx - rx * bz
        mz += rx * by - ry * bx
    return fx, fy, fz, mx, my, mz


@_jitable
def deriv(s, so, W, osum, wind_n, wind_e, wind_d, P, FEET, AN, ACT, oo):
    """d/dt of the 13 rigid-body states, into ``W[oo:oo + 13]``; specific force into ``W[oo + 13:oo + 16]``.

    Parameters
    ----------
    s : float array
        Holds the 13 rigid-body states at ``so`` (layout in the module docstring).
    so : int
        Offset of the state in ``s``.
    W : float array
        Work buffer: the rotor sums at ``osum`` (:func:`rotor_sums`), the output at ``oo``.
    osum, oo : int
        Offsets in ``W``.
    wind_n, wind_e, wind_d : float
        Wind velocity (air motion over ground), NED, m/s.
    P, FEET, AN, ACT : float arrays
        Parameters, contact points, anchors and anchor flags.
    """
    u, v, w = s[so + 3], s[so + 4], s[so + 5]
    qw, qx, qy, qz = s[so + 6], s[so + 7], s[so + 8], s[so + 9]
    p, q, r = s[so + 10], s[so + 11], s[so + 12]
    r00 = 1 - 2 * (qy * qy + qz * qz)
    r01 = 2 * (qx * qy - qw * qz)
    r02 = 2 * (qx * qz + qw * qy)
    r10 = 2 * (qx * qy + qw * qz)
    r11 = 1 - 2 * (qx * qx + qz * qz)
    r12 = 2 * (qy * qz - qw * qx)
    r20 = 2 * (qx * qz - qw * qy)
    r21 = 2 * (qy * qz + qw * qx)
    r22 = 1 - 2 * (qx * qx + qy * qy)
    # air-relative body velocity
    au = u - (r00 * wind_n + r10 * wind_e + r20 * wind_d)
    av = v - (r01 * wind_n + r11 * wind_e + r21 * wind_d)
    aw = w - (r02 * wind_n + r12 * wind_e + r22 * wind_d)
    sp = math.sqrt(au * au + av * av + aw * aw)
    a, bx, by, c = W[osum + 4], W[osum + 5], W[osum + 6], W[osum + 7]
    # rotor drag -|Omega| lam v_perp at each hub (hub velocity v_air + omega x r_i), its yaw moment, rolling moment
    hx = a * au - r * by
    hy = a * av + r * bx
    lam, mu, kw, jr = P[P_LAM], P[P_MU], P[P_KW], P[P_JR]
    fx = -P[P_DX] * au - P[P_CX] * sp * au - lam * hx
    fy = -P[P_DY] * av - P[P_CY] * sp * av - lam * hy
    fz = -W[osum] - P[P_DZ] * aw - P[P_CZ] * sp * aw
    hs = W[osum + 8]
    mx = W[osum + 1] - mu * hx - kw * p + jr * q * hs
    my = W[osum + 2] - mu * hy - kw * q - jr * p * hs
    mz = W[osum + 3] - lam * (bx * av - by * au + r * c) - kw * r + jr * W[osum + 9]
    if P[P_NFEET] > 0.0 and s[so + 2] + P[P_REACH] > P[P_GROUND]:
        cfx, cfy, cfz, cmx, cmy, cmz = contact_wrench(s, so, P, FEET, AN, ACT)
        fx += cfx
        fy += cfy
        fz += cfz
        mx += cmx
        my += cmy
        mz += cmz
    im, g = P[P_INV_M], P[P_G]
    ax, ay, az = fx * im, fy * im, fz * im
    jx, jy, jz = P[P_JX], P[P_JY], P[P_JZ]
    W[oo] = r00 * u + r01 * v + r02 * w
    W[oo + 1] = r10 * u + r11 * v + r12 * w
    W[oo + 2] = r20 * u + r21 * v + r22 * w
    W[oo + 3] = r * v - q * w + ax + r20 * g
    W[oo + 4] = p * w - r * u + ay + r21 * g
    W[oo + 5] = q * u - p * v + az + r22 * g
    W[oo + 6] = 0.5 * (-qx * p - qy * q - qz * r)
    W[oo + 7] = 0.5 * (qw * p + qy * r - qz * q)
    W[oo + 8] = 0.5 * (qw * q + qz * p - qx * r)
    W[oo + 9] = 0.5 * (qw * r + qx * q - qy * p)
    W[oo + 10] = ((jy - jz) * q * r + mx) / jx
    W[oo + 11] = ((jz - jx) * p * r + my) / jy
    W[oo + 12] = ((jx - jy) * p * q + mz) / jz
    W[oo + 13] = ax
    W[oo + 14] = ay
    W[oo + 15] = az

