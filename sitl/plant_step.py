"""The plant's time step on the flat kernel (:mod:`sitl.plant_kernel`): RK4, contact anchors, accelerometer truth.

Plain functions on flat float arrays (or Python lists: the fallback); :mod:`sitl.plant_jit` compiles the entry
points :func:`rk4_step`, :func:`specific_force` and :func:`rk4_steps` (one control period of sub-steps in one
call: the per-step marshalling of the state in and out of the compiled code was most of the physics' cost).
"""
from __future__ import annotations

import math

from .battery import battery_step
from .plant_kernel import (P_CC, P_GROUND, P_KC, P_KM, P_KN, P_MUF, P_NFEET, P_NROT, P_REACH, P_TAU_DN, P_TAU_UP,
                           P_WMAX, W_EXP, W_K, W_S, W_SIZE, W_SUM, _jitable, deriv, rotor_sums)

#: layout of :func:`rk4_steps`' output vector: contact points touching summed over the sub-steps, specific
#: force at the final state (FRD, m/s^2), rotor shaft-power sum ``sum k_m k_n Omega_i^3`` at it (W), NED velocity
#: at it (m/s: ``DynamicsViews.vel_ned``'s arithmetic, the position rows of the derivative); then (written by
#: :func:`rk4_period` with a battery only) the battery's voltage (V), current (A), state of charge and energy drawn (Wh)
OUT_TOUCH, OUT_SF, OUT_POWER, OUT_VEL, OUT_BAT, OUT_SIZE = 0, 1, 4, 5, 8, 12


@_jitable
def rk4_step(x, cmd, wind_n, wind_e, wind_d, dt, P, ROT, FEET, AN, ACT, W, xn):
    """One RK4 step of the rigid body with the rotor lag integrated exactly; then the contact anchors.

    With the speed setpoint ``c`` held over the step, ``Omega(t) = c + (Omega_0 - c) exp(-t / tau)`` with
    ``tau`` the spin-up constant when ``c > Omega_0`` and the spin-down constant otherwise (Gazebo's
    ``FirstOrderFilter``) is the exact solution, so the rotor sums at t, t + h/2 and t + h come from it.

    Parameters
    ----------
    x : float array, 13 + n
        State (module docstring).
    cmd : float array, n
        Rotor speed setpoints, rad/s, held over the step.
    wind_n, wind_e, wind_d : float
        Wind velocity, NED, m/s.
    dt : float
        Step length, s.
    P, ROT, FEET, AN, ACT, W : float arrays
        Parameters, rotors, contact points, anchors (updated), anchor flags (updated), work buffer.
    xn : float array, 13 + n
        Output: the state after the step (quaternion renormalised, rotor speeds in ``[0, Omega_max]``).

    Returns
    -------
    float
        Number of contact points touching the ground after the step.
    """
    n = int(P[P_NROT])
    o0 = W_SIZE
    if W[W_EXP] != dt or W[W_EXP + 1] != P[P_TAU_UP] or W[W_EXP + 2] != P[P_TAU_DN]:
        W[W_EXP], W[W_EXP + 1], W[W_EXP + 2] = dt, P[P_TAU_UP], P[P_TAU_DN]    # made once per dt and constants
        W[W_EXP + 3] = math.exp(-0.5 * dt / P[P_TAU_UP])
        W[W_EXP + 4] = math.exp(-0.5 * dt / P[P_TAU_DN])
        W[W_EXP + 5], W[W_EXP + 6] = 1.0 / P[P_TAU_UP], 1.0 / P[P_TAU_DN]
    a_up, a_dn = W[W_EXP + 3], W[W_EXP + 4]
    i_up, i_dn = W[W_EXP + 5], W[W_EXP + 6]
    for i in range(n):
        c = cmd[i]
        o = x[13 + i]
        if c > o:
            a_h, it = a_up, i_up
        else:
            a_h, it = a_dn, i_dn
        oh = c + (o - c) * a_h
        o1 = c + (o - c) * (a_h * a_h)
        W[o0 + i] = o
        W[o0 + n + i] = oh
        W[o0 + 2 * n + i] = o1
        W[o0 + 3 * n + i] = (c - o) * it
        W[o0 + 4 * n + i] = (c - oh) * it
        W[o0 + 5 * n + i] = (c - o1) * it
    rotor_sums(W, o0, o0 + 3 * n, n, P, ROT, W_SUM)
    rotor_sums(W, o0 + n, o0 + 4 * n, n, P, ROT, W_SUM + 10)
    rotor_sums(W, o0 + 2 * n, o0 + 5 * n, n, P, ROT, W_SUM + 20)
    k1, k2, k3, k4 = W_K, W_K + 16, W_K + 32, W_K + 48
    h2 = 0.5 * dt
    deriv(x, 0, W, W_SUM, wind_n, wind_e, wind_d, P, FEET, AN, ACT, k1)
    for j in range(13):
        W[W_S + j] = x[j] + h2 * W[k1 + j]
    deriv(W, W_S, W, W_SUM + 10, wind_n, wind_e, wind_d, P, FEET, AN, ACT, k2)
    for j in range(13):
        W[W_S + j] = x[j] + h2 * W[k2 + j]
    deriv(W, W_S, W, W_SUM + 10, wind_n, wind_e, wind_d, P, FEET, AN, ACT, k3)
    for j in range(13):
        W[W_S + j] = x[j] + dt * W[k3 + j]
    deriv(W, W_S, W, W_SUM + 20, wind_n, wind_e, wind_d, P, FEET, AN, ACT, k4)
    h6 = dt / 6.0
    for j in range(13):
        xn[j] = x[j] + h6 * (W[k1 + j] + 2.0 * W[k2 + j] + 2.0 * W[k3 + j] + W[k4 + j])
    nq = math.sqrt(xn[6] * xn[6] + xn[7] * xn[7] + xn[8] * xn[8] + xn[9] * xn[9])
    xn[6] /= nq
    xn[7] /= nq
    xn[8] /= nq
    xn[9] /= nq
    w_max = P[P_WMAX]
    for i in range(n):
        o = W[o0 + 2 * n + i]
        xn[13 + i] = w_max if o > w_max else (0.0 if o < 0.0 else o)
    return update_contacts(xn, P, FEET, AN, ACT)


@_jitable
def update_contacts(x, P, FEET, AN, ACT):
    """Anchor the contact points that touch the ground; let an anchor slide past the friction limit.

    A point that reaches the ground is anchored where it is; a point whose tangential spring force
    ``k |p - anchor|`` exceeds ``mu N`` drags its anchor along (sliding); a point off the ground loses it.

    Parameters
    ----------
    x : float array
        State (only the 13 rigid-body states are read).
    P, FEET : float arrays
        Parameters and contact points.
    AN, ACT : float arrays
        Anchors (NED north/east, m) and flags, updated in place.

    Returns
    -------
    float
        Number of contact points touching the ground.
    """
    pn, pe, pd = x[0], x[1], x[2]
    m = int(P[P_NFEET])
    if pd + P[P_REACH] <= P[P_GROUND]:          # no point can reach the ground
        for j in range(m):
            ACT[j] = 0.0
        return 0.0
    u, v, w = x[3], x[4], x[5]
    qw, qx, qy, qz = x[6], x[7], x[8], x[9]
    p, q, r = x[10], x[11], x[12]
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
    touching = 0.0
    for j in range(m):
        rx, ry, rz = FEET[3 * j], FEET[3 * j + 1], FEET[3 * j + 2]
        d = pd + r20 * rx + r21 * ry + r22 * rz - ground
        if d <= 0.0:
            ACT[j] = 0.0
            continue
        touching += 1.0
        fn = pn + r00 * rx + r01 * ry + r02 * rz
        fe = pe + r10 * rx + r11 * ry + r12 * rz
        if ACT[j] < 0.5:
            AN[2 * j] = fn
            AN[2 * j + 1] = fe
            ACT[j] = 1.0
            continue
        vd = r20 * (u + q * rz - r * ry) + r21 * (v + r * rx - p * rz) + r22 * (w + p * ry - q * rx)
        nf = kc * d + cc * vd
        en = fn - AN[2 * j]
        ee = fe - AN[2 * j + 1]
        em = math.sqrt(en * en + ee * ee)
        lim = muf * nf / kc if nf > 0.0 else 0.0
        if em > lim:
            AN[2 * j] = fn - en * (lim / em)
            AN[2 * j + 1] = fe - ee * (lim / em)
    return touching


@_jitable
def specific_force(x, wind_n, wind_e, wind_d, P, ROT, FEET, AN, ACT, W):
    """Accelerometer truth at state ``x``: non-gravitational force / mass, FRD, into ``W[W_K + 13:W_K + 16]``.

    Parameters
    ----------
    x : float array, 13 + n
        State (rotor speeds held: their rates are taken as 0).
    wind_n, wind_e, wind_d : float
        Wind velocity, NED, m/s.
    P, ROT, FEET, AN, ACT, W : float arrays
        As :func:`rk4_step` (anchors not updated).
    """
    n = int(P[P_NROT])
    o0 = W_SIZE
    for i in range(n):
        W[o0 + i] = x[13 + i]
        W[o0 + 3 * n + i] = 0.0
    rotor_sums(W, o0, o0 + 3 * n, n, P, ROT, W_SUM)
    deriv(x, 0, W, W_SUM, wind_n, wind_e, wind_d, P, FEET, AN, ACT, W_K)


@_jitable
def rk4_steps(XS, x0, cmd, wind_n, wind_e, wind_d, dt, n_steps, P, ROT, FEET, AN, ACT, W, TOUCH, OUT):
    """``n_steps`` RK4 steps (:func:`rk4_step`) with the commands and the wind held, then the accelerometer
    truth (:func:`specific_force`) and the rotor power at the final state: one control period in one call.

    Parameters
    ----------
    XS : rows of float arrays, n_steps + 1 rows of at least 13 + n
        Row 0: the state now (written here from ``x0``); row k: the state after sub-step k (written).
    x0 : sequence of 13 + n float
        The state now (module docstring of :mod:`sitl.dynamics`).
    cmd : sequence of n float
        Rotor speed setpoints, rad/s.
    wind_n, wind_e, wind_d : float
        Wind velocity, NED, m/s.
    dt : float
        Sub-step length, s.
    n_steps : int
        Number of sub-steps.
    P, ROT, FEET, AN, ACT, W : float arrays
        As :func:`rk4_step` (anchors and flags updated).
    TOUCH : float array, at least n_steps
        Output: contact points touching the ground after each sub-step.
    OUT : float array, :data:`OUT_SIZE`
        Output: see :data:`OUT_TOUCH` (the layout).
    """
    r0 = XS[0]
    for j in range(len(x0)):
        r0[j] = x0[j]
    touched = 0.0
    for k in range(n_steps):
        t = rk4_step(XS[k], cmd, wind_n, wind_e, wind_d, dt, P, ROT, FEET, AN, ACT, W, XS[k + 1])
        TOUCH[k] = t
        touched += t
    xe = XS[n_steps]
    specific_force(xe, wind_n, wind_e, wind_d, P, ROT, FEET, AN, ACT, W)
    c = P[P_KM] * P[P_KN]
    power = 0.0
    for i in range(int(P[P_NROT])):
        w = xe[13 + i]
        power += c * w * w * w
    OUT[OUT_TOUCH] = touched
    OUT[OUT_SF] = W[W_K + 13]
    OUT[OUT_SF + 1] = W[W_K + 14]
    OUT[OUT_SF + 2] = W[W_K + 15]
    OUT[OUT_POWER] = power
    OUT[OUT_VEL] = W[W_K]
    OUT[OUT_VEL + 1] = W[W_K + 1]
    OUT[OUT_VEL + 2] = W[W_K + 2]


#: no battery step in :func:`rk4_period`
NO_BATTERY = (0.0,) * 8

#: header of the packed array of :func:`rk4_period`: the start of each section, then the end
S_P, S_ROT, S_FEET, S_AN, S_ACT, S_W, S_OUT, S_CMD, S_END = 0, 1, 2, 3, 4, 5, 6, 7, 8
S_HEADER = 9


def pack_sections(sizes) -> tuple[list, list]:
    """The header and the section bounds of a packed array for :func:`rk4_period`.

    Parameters
    ----------
    sizes : sequence of 8 int
        Lengths of the ``P``, ``ROT``, ``FEET``, ``AN``, ``ACT``, ``W``, ``OUT`` and ``CMD`` sections.

    Returns
    -------
    header : list of 9 float
        The start of each section (index into the packed array), then its total length.
    bounds : list of 8 (int, int)
        ``(start, stop)`` of each section.
    """
    starts, o = [], S_HEADER
    for k in sizes:
        starts.append(o)
        o += k
    return [float(v) for v in starts + [o]], [(a, a + k) for a, k in zip(starts, sizes)]


def rk4_period(XS, x0, u, esc, w_min, scale, wind_n, wind_e, wind_d, dt, n_steps, S, TOUCH, bat):
    """:func:`rk4_steps` with its parameter, state and output arrays packed into one array ``S`` (compiled
    path only: each array argument of a compiled call costs its unboxing, and the call is once per control
    period), and optionally the ESC's map of the normalised commands to speed setpoints.

    Parameters
    ----------
    XS, x0, wind_n, wind_e, wind_d, dt, n_steps, TOUCH
        As :func:`rk4_steps`.
    u : sequence of n float
        ``esc`` 0: the rotor speed setpoints, rad/s; 1: the normalised commands, mapped to the setpoints as
        :meth:`sitl.dynamics_views.DynamicsViews.rotor_command` maps them when armed
        (``w_min + min(max(u, 0), 1) * scale``, NaN read as 0).
    esc : int
        0 or 1 (see ``u``).
    w_min, scale : float
        The ESC map's armed idle speed and its span at the pack voltage, rad/s (read with ``esc`` 1).
    S : float array
        The header (:func:`pack_sections`), then ``P``, ``ROT``, ``FEET``, ``AN``, ``ACT``, ``W``, ``OUT`` and
        ``CMD`` (n: the setpoints, written here).
    bat : tuple of 8 float
        ``bat[7]`` 0: nothing more; 0.5: then the battery's step on the rotors' electrical power (shaft power over
        70 % efficiency) into ``OUT[OUT_BAT:OUT_BAT + 4]`` (:func:`sitl.battery.battery_step`, whose ``bat`` this
        is; its ``dt_s`` the control period, s): the simulator's armed control period in one call.
    """
    P = S[int(S[S_P]):int(S[S_ROT])]
    ROT = S[int(S[S_ROT]):int(S[S_FEET])]
    FEET = S[int(S[S_FEET]):int(S[S_AN])]
    AN = S[int(S[S_AN]):int(S[S_ACT])]
    ACT = S[int(S[S_ACT]):int(S[S_W])]
    W = S[int(S[S_W]):int(S[S_OUT])]
    OUT = S[int(S[S_OUT]):int(S[S_CMD])]
    cmd = S[int(S[S_CMD]):int(S[S_END])]
    for i in range(len(cmd)):
        c = u[i]
        if esc:                            # rotor_command's expression, in its order
            c = w_min + (0.0 if not c > 0.0 else (1.0 if c > 1.0 else c)) * scale
        cmd[i] = c
    rk4_steps(XS, x0, cmd, wind_n, wind_e, wind_d, dt, n_steps, P, ROT, FEET, AN, ACT, W, TOUCH, OUT)
    if bat[7] > 0.0:
        battery_step(bat, OUT[OUT_POWER] / 0.7, OUT, OUT_BAT)

