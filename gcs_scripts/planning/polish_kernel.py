"""The pull-tight pass of :class:`polishing.Polisher` as one numba-compilable loop (:func:`pull_pass`).

Plain Python on numpy arrays, valid numba nopython code (compiled by :mod:`.polishing` when numba is there;
uncompiled it gives the same answers, slowly).  The moves and their acceptance are those of the numpy
``polishing._pull`` (plus, with ``slide``, a blocked vertex's move without one coordinate): vertices of one parity share no segment, so testing them one after the other gives
what testing them all at once gives; every new segment is tested like :meth:`World.segments_free` (both
end points in the bounds, samples at spacing <= step clear by the conservative radius).
"""
from __future__ import annotations

import math

from . import collide_kernels as K


def _len2(a, c, b):
    """|c - a| + |b - c|, m."""
    d0, d1, d2 = c[0] - a[0], c[1] - a[1], c[2] - a[2]
    e0, e1, e2 = b[0] - c[0], b[1] - c[1], b[2] - c[2]
    return math.sqrt(d0 * d0 + d1 * d1 + d2 * d2) + math.sqrt(e0 * e0 + e1 * e1 + e2 * e2)


def _free(a, b, lo, hi, step, rc2, G, F):
    return K.in_bounds(a, lo, hi) and K.in_bounds(b, lo, hi) and K.segment_clear(a, b, step, rc2, G, F)


def pull_pass(P, alpha, parity, lo, hi, step, rc2, G, F, goal, goal_radius, C, slide):
    """Move every interior vertex of the given parity a fraction ``alpha[i]`` towards the closest point of
    the chord between its neighbours, keeping the move where both new segments are free (then ``alpha[i]``
    doubles, at most 1; else it halves).  With ``goal_radius`` > 0 the last vertex (when it has this
    parity) may slide inside the goal ball towards the previous vertex in the same way.

    Parameters
    ----------
    P : numpy.ndarray, shape (n, 3)
        Path, local ENU, m (modified).
    alpha : numpy.ndarray, shape (n,)
        Step fraction per vertex (modified).
    parity : int
        0 or 1: vertices 1 + parity, 3 + parity, ...
    lo, hi : numpy.ndarray, shape (3,)
        Bounds, m.
    step : float
        Sample spacing of the segment test, m.
    rc2 : float
        Squared conservative clearance of the samples, m^2.
    G, F
        Broad-phase grid (:func:`collide_kernels.point_clear`), margin >= sqrt(rc2).
    goal : numpy.ndarray, shape (3,)
        Goal centre, m.
    goal_radius : float
        Goal ball radius, m (<= 0: the last vertex stays).
    C : numpy.ndarray, shape (3,)
        Scratch.
    slide : bool
        Where the full move of an interior vertex is blocked, try it without its x, then y, then z
        component (a slide along an axis-aligned face: the obstacles are boxes and vertical cylinders),
        kept if it shortens the path (``alpha[i]`` unchanged); the numpy ``_pull`` has no slide.

    Returns
    -------
    int
        Vertices moved.
    """
    n = P.shape[0]
    moved = 0
    for i in range(1 + parity, n - 1, 2):
        a0, a1, a2 = P[i - 1, 0], P[i - 1, 1], P[i - 1, 2]
        v0, v1, v2 = P[i, 0], P[i, 1], P[i, 2]
        b0, b1, b2 = P[i + 1, 0] - a0, P[i + 1, 1] - a1, P[i + 1, 2] - a2
        den = b0 * b0 + b1 * b1 + b2 * b2
        t = ((v0 - a0) * b0 + (v1 - a1) * b1 + (v2 - a2) * b2) / (den if den > 0 else 1.0)
        t = min(max(t, 0.0), 1.0)
        s0, s1, s2 = a0 + t * b0 - v0, a1 + t * b1 - v1, a2 + t * b2 - v2
        if s0 * s0 + s1 * s1 + s2 * s2 <= 1e-14:
            continue
        f = alpha[i]
        C[0], C[1], C[2] = v0 + f * s0, v1 + f * s1, v2 + f * s2
        if _free(P[i - 1], C, lo, hi, step, rc2, G, F) and _free(C, P[i + 1], lo, hi, step, rc2, G, F):
            P[i, 0], P[i, 1], P[i, 2] = C[0], C[1], C[2]
            alpha[i] = min(1.0, alpha[i] * 2.0)
            moved += 1
            continue
        if slide:
            # blocked: slide along an axis-aligned face (the move without its x, y or z component), kept only
            # if it shortens the path (the obstacles are boxes and vertical cylinders)
            old = _len2(P[i - 1], P[i], P[i + 1])
            done = False
            for ax in range(3):
                C[0], C[1], C[2] = v0 + f * s0, v1 + f * s1, v2 + f * s2
                C[ax] = P[i, ax]
                if (_len2(P[i - 1], C, P[i + 1]) < old - 1e-12 and _free(P[i - 1], C, lo, hi, step, rc2, G, F)
                        and _free(C, P[i + 1], lo, hi, step, rc2, G, F)):
                    P[i, 0], P[i, 1], P[i, 2] = C[0], C[1], C[2]
                    moved += 1
                    done = True
                    break
            if done:
                continue
        alpha[i] *= 0.5
    if goal_radius > 0 and n >= 2 and (n - 1) % 2 == parity:
        d0, d1, d2 = P[n - 2, 0] - goal[0], P[n - 2, 1] - goal[1], P[n - 2, 2] - goal[2]
        dn = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
        rad = goal_radius * (1.0 - 1e-6) - 1e-6
        if dn <= rad:
            t0, t1, t2 = P[n - 2, 0], P[n - 2, 1], P[n - 2, 2]
        else:
            t0, t1, t2 = goal[0] + d0 * (rad / dn), goal[1] + d1 * (rad / dn), goal[2] + d2 * (rad / dn)
        s0, s1, s2 = t0 - P[n - 1, 0], t1 - P[n - 1, 1], t2 - P[n - 1, 2]
        if s0 * s0 + s1 * s1 + s2 * s2 > 1e-14:
            f = alpha[n - 1]
            C[0], C[1], C[2] = P[n - 1, 0] + f * s0, P[n - 1, 1] + f * s1, P[n - 1, 2] + f * s2
            if _free(P[n - 2], C, lo, hi, step, rc2, G, F):
                P[n - 1, 0], P[n - 1, 1], P[n - 1, 2] = C[0], C[1], C[2]
                alpha[n - 1] = min(1.0, alpha[n - 1] * 2.0)
                moved += 1
            else:
                alpha[n - 1] *= 0.5
    return moved
