"""The EKF's covariance arithmetic (``P = F P F^T + Q`` on F's block structure, the variance bounds) and the
prediction step that runs the nominal-state strapdown and the covariance in one call.

The functions are plain Python on flat sequences (indexing, ``+ - *``, comparisons); :mod:`.ekf_kernel` compiles
them with ``numba.njit(cache=True)`` (no fastmath: IEEE arithmetic in source order) and runs the same functions in
Python when numba is not there or ``SITL_NO_NUMBA=1`` (the same doubles, ``tests/unit/test_ekf_kernel.py``).
See :mod:`.ekf_kernel` for the structure of ``F`` and the order of the sums.

:func:`propagate_predict` is :func:`.ekf_strapdown_kernel.strapdown_kernel` followed, when it is finite, by the
covariance step over the accumulated interval (the propagation's two compiled calls on a prediction tick made one:
numba's dispatch costs ~0.4 us per call, plus the Python between them).
"""
from __future__ import annotations

import math

import numpy as np

from autopilot.estimation.ekf_history import push_history
from autopilot.estimation.ekf_strapdown_kernel import kernel_outputs, sample_motion, strapdown_kernel

N = 15
N2 = N * N
NK0 = N2 + 3 * N        # (the requirements' place in the packed constants, after the ceilings)


def propagate_predict(S, P2, out2, K, t, ax, ay, az, gx, gy, gz, dt, dtc, check):
    """One IMU interval of the nominal state, then the covariance prediction over ``dtc`` (one compiled call).

    The same expressions, in the same order, as the strapdown (:func:`.ekf_strapdown_kernel.strapdown_kernel`) and
    the propagation's covariance step (``_predict_covariance`` with the compiled ``ekf_kernel._step``): the mean
    specific force is the accumulated increments plus this sample's, times ``1 / dtc``.

    Parameters
    ----------
    S : numpy.ndarray, shape (NS,)
        The strapdown's packed buffer (in: the nominal state, the corrections and the motion detector; out: as
        :func:`.ekf_strapdown_kernel.strapdown_outputs` writes it, the history entry included).
    P2 : numpy.ndarray, shape (15, 15)
        Covariance before the prediction (C-contiguous).
    out2 : numpy.ndarray, shape (15, 15)
        The predicted covariance (written when the strapdown is finite; floors applied when checked).
    K : numpy.ndarray, shape (272,)
        The packed constants of :func:`.ekf_kernel.pack_constants`: work buffer, ``q dt^2``, floors, ceilings,
        then ``EKF2_REQ_EPH`` and ``EKF2_REQ_EPV`` (m; the status's covariance test, :func:`variance_outputs`).
        The specific-force increments accumulated since the last prediction are ``S[31:34]`` (NED, gravity not
        added, m/s; this sample's is added, then they are reset to zero).
    t : int
        Time of the sample, us.
    ax, ay, az : float
        Specific force, body FRD, m/s^2 (raw).
    gx, gy, gz : float
        Angular rate, body FRD, rad/s (raw).
    dt : float
        This sample's interval, s.
    dtc : float
        The accumulated prediction interval, s.
    check : bool
        Check the variances' floors and ceilings (:func:`check_covariance`).

    Returns
    -------
    tuple
        ``(code, x, rate, acc, var_att, var_vel, var_pos, eph, epv, p_conv, att_big)``:
        ``code`` -2 when the sample fails the check (nothing done), -1 when the propagated nominal state is not
        finite (``out2`` and ``S`` but its motion detector not written; ``x`` ... ``att_big`` not meaningful), else
        the covariance check's code (0, 1 or 2; 0 when not checked); ``x`` ... ``acc`` as
        :func:`.ekf_strapdown_kernel.strapdown_outputs`; the rest :func:`variance_outputs` of the predicted
        covariance.
    """
    code = sample_motion(S, t, ax, ay, az, gx, gy, gz)
    if code == 0:
        if strapdown_kernel(S, ax, ay, az, gx, gy, gz, dt):
            push_history(S, t)
        else:
            code = -1
    if code < 0:
        P = np.ascontiguousarray(P2).reshape(N2)
        return (code,) + kernel_outputs(S) + variance_outputs(P, K[NK0], K[NK0 + 1])
    code = _predict(S, P2, out2, K, S[31], S[32], S[33], dtc, check)
    S[31] = 0.0
    S[32] = 0.0
    S[33] = 0.0
    return (code,) + kernel_outputs(S) + variance_outputs(out2.reshape(N2), K[NK0], K[NK0 + 1])


def variance_outputs(P, req_eph, req_epv):
    """What the filter keeps of a covariance's diagonal: the variance triples, the accuracies and the status's
    covariance tests (the expressions of ``StatusMixin._p_refresh``, in its order).

    Parameters
    ----------
    P : flat sequence of 225 float
        Covariance, row-major (error-state order theta, v, p, bg, ba; SI units squared).
    req_eph, req_epv : float
        ``EKF2_REQ_EPH`` / ``EKF2_REQ_EPV``, m.

    Returns
    -------
    tuple
        ``(var_att, var_vel, var_pos, eph, epv, p_conv, att_big)``: three variance triples (rad^2, (m/s)^2, m^2),
        ``sqrt(P66 + P77)`` and ``sqrt(P88)`` (m), the covariance's part of "converged" and ``P00 > 0.01``.
    """
    d0 = P[0]
    d1 = P[16]
    d2 = P[32]
    d6 = P[96]
    d7 = P[112]
    d8 = P[128]
    eph = math.sqrt(d6 + d7)
    epv = math.sqrt(d8)
    conv = eph < req_eph and epv < req_epv and d0 < 0.01 and d1 < 0.01 and d2 < 0.04
    return ((d0, d1, d2), (P[48], P[64], P[80]), (d6, d7, d8), eph, epv, conv, d0 > 0.01)


def _predict(S, P2, out2, K, dvn, dve, dvd, dtc, check):
    """:func:`propagate_predict`'s covariance part after a finite strapdown step (its code)."""
    inv_dt = 1.0 / dtc
    a_n = (dvn + S[22]) * inv_dt
    a_e = (dve + S[23]) * inv_dt
    a_d = (dvd + S[24]) * inv_dt
    of = out2.reshape(N2)
    predict_covariance(np.ascontiguousarray(P2).reshape(N2), K[:N2], of, K[N2:N2 + N], S[0], S[1], S[2], S[3],
                       a_n, a_e, a_d, dtc)
    if check:
        return check_covariance(of, K[N2 + N:N2 + 2 * N], K[N2 + 2 * N:NK0])
    return 0


def check_covariance(P, vmin, vmax):
    """Variance floors and divergence ceilings of a predicted covariance (the floors applied in place).

    Parameters
    ----------
    P : flat mutable sequence of 225 float
        Covariance, row-major.
    vmin, vmax : sequences of 15 float
        Per-state variance floor and ceiling (``VAR_MIN``, ``VAR_DIVERGED``), SI units squared.

    Returns
    -------
    int
        0: every variance strictly inside its bounds; 1: some at or below the floor (those strictly below
        were set to it); 2: diverged (a non-finite entry, or a variance at or above its ceiling).
    """
    ok = True
    for i in range(N):
        d = P[i * (N + 1)]
        if not (d > vmin[i] and d < vmax[i]):
            ok = False
    if ok:
        return 0
    for k in range(N2):
        if not math.isfinite(P[k]):
            return 2
    for i in range(N):
        if P[i * (N + 1)] >= vmax[i]:
            return 2
    for i in range(N):
        ii = i * (N + 1)
        if P[ii] < vmin[i]:
            P[ii] = vmin[i]
    return 1


def predict_covariance(P, W, out, q, qw, qx, qy, qz, a_n, a_e, a_d, dt):
    """``out = sym(F P F^T) + diag(q)`` for the EKF's 15-state error transition over ``dt``.

    One straight-line function (about 90 lines): the two sparse products written out per block of F, so the
    Python fallback runs without calls inside its loops.

    Parameters
    ----------
    P : flat sequence of 225 float
        Covariance before the prediction, row-major (error-state order theta, v, p, bg, ba; SI units squared).
    W : flat mutable sequence of 225 float
        Work buffer (``F P`` is left in it).
    out : flat mutable sequence of 225 float
        The predicted covariance, row-major (written; exactly symmetric).
    q : sequence of 15 float
        Process noise added to the diagonal (``EKF2_*_NOISE^2 dt^2``), SI units squared.
    qw, qx, qy, qz : float
        Nominal attitude, body FRD -> NED, unit quaternion (w, x, y, z).
    a_n, a_e, a_d : float
        Mean specific force over the interval, NED, m/s^2 (gravity not added).
    dt : float
        Prediction interval, s.
    """
    # R(q) as autopilot.frames.quat_to_dcm, then the entries of F that change (as the former F.put)
    ndt = -dt
    m0 = (1 - 2 * (qy * qy + qz * qz)) * ndt
    m1 = (2 * (qx * qy - qw * qz)) * ndt
    m2 = (2 * (qx * qz + qw * qy)) * ndt
    m3 = (2 * (qx * qy + qw * qz)) * ndt
    m4 = (1 - 2 * (qx * qx + qz * qz)) * ndt
    m5 = (2 * (qy * qz - qw * qx)) * ndt
    m6 = (2 * (qx * qz - qw * qy)) * ndt
    m7 = (2 * (qy * qz + qw * qx)) * ndt
    m8 = (1 - 2 * (qx * qx + qy * qy)) * ndt
    s01 = a_d * dt
    s02 = -a_e * dt
    s10 = -a_d * dt
    s12 = a_n * dt
    s20 = a_e * dt
    s21 = -a_n * dt
    # W = F P, column by column (each sum over F's non-zeros of the row, ascending k)
    for j in range(N):
        p9 = P[135 + j]
        p10 = P[150 + j]
        p11 = P[165 + j]
        p12 = P[180 + j]
        p13 = P[195 + j]
        p14 = P[210 + j]
        p0 = P[j]
        p1 = P[15 + j]
        p2 = P[30 + j]
        p3 = P[45 + j]
        p4 = P[60 + j]
        p5 = P[75 + j]
        W[j] = p0 + m0 * p9 + m1 * p10 + m2 * p11
        W[15 + j] = p1 + m3 * p9 + m4 * p10 + m5 * p11
        W[30 + j] = p2 + m6 * p9 + m7 * p10 + m8 * p11
        W[45 + j] = s01 * p1 + s02 * p2 + p3 + m0 * p12 + m1 * p13 + m2 * p14
        W[60 + j] = s10 * p0 + s12 * p2 + p4 + m3 * p12 + m4 * p13 + m5 * p14
        W[75 + j] = s20 * p0 + s21 * p1 + p5 + m6 * p12 + m7 * p13 + m8 * p14
        W[90 + j] = dt * p3 + P[90 + j]
        W[105 + j] = dt * p4 + P[105 + j]
        W[120 + j] = dt * p5 + P[120 + j]
        for r in range(135, N2, N):
            W[r + j] = P[r + j]
    # out = W F^T, row by row (each sum over F's non-zeros of the column's row, ascending k)
    for i in range(0, N2, N):
        w0 = W[i]
        w1 = W[i + 1]
        w2 = W[i + 2]
        w9 = W[i + 9]
        w10 = W[i + 10]
        w11 = W[i + 11]
        w12 = W[i + 12]
        w13 = W[i + 13]
        w14 = W[i + 14]
        w3 = W[i + 3]
        w4 = W[i + 4]
        w5 = W[i + 5]
        out[i] = w0 + w9 * m0 + w10 * m1 + w11 * m2
        out[i + 1] = w1 + w9 * m3 + w10 * m4 + w11 * m5
        out[i + 2] = w2 + w9 * m6 + w10 * m7 + w11 * m8
        out[i + 3] = w1 * s01 + w2 * s02 + w3 + w12 * m0 + w13 * m1 + w14 * m2
        out[i + 4] = w0 * s10 + w2 * s12 + w4 + w12 * m3 + w13 * m4 + w14 * m5
        out[i + 5] = w0 * s20 + w1 * s21 + w5 + w12 * m6 + w13 * m7 + w14 * m8
        out[i + 6] = w3 * dt + W[i + 6]
        out[i + 7] = w4 * dt + W[i + 7]
        out[i + 8] = w5 * dt + W[i + 8]
        for c in range(9, N):
            out[i + c] = W[i + c]
    # symmetrise ((G + G^T) / 2, exact on the diagonal) and add the process noise
    for i in range(N):
        ii = i * (N + 1)
        out[ii] = (out[ii] + out[ii]) * 0.5 + q[i]
        for j in range(i + 1, N):
            a = i * N + j
            b = j * N + i
            v = (out[a] + out[b]) * 0.5
            out[a] = v
            out[b] = v
