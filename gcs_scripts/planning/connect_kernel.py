"""The sequential RRT-Connect loop (Kuffner & LaValle 2000) as one numba-compilable function.

Plain Python on numpy arrays (compiled by :mod:`.connect_jit`; uncompiled it gives the same answers,
slowly).  Every random number comes in through arrays drawn by the caller from its
``numpy.random.Generator``, so the result depends only on those draws.
"""
from __future__ import annotations

import math

from . import collide_kernels as K


def _nearest(X, n, p):
    """(index, squared distance) of the row of X[:n] nearest to p (brute force; ties: lowest index)."""
    best, bd = 0, math.inf
    for k in range(n):
        d0 = X[k, 0] - p[0]
        d1 = X[k, 1] - p[1]
        d2 = X[k, 2] - p[2]
        d = d0 * d0 + d1 * d1 + d2 * d2
        if d < bd:
            best, bd = k, d
    return best, bd


BLOCK = 32  # nodes per bounding box of the nearest-neighbour search


def _nearest_blocks(X, BB, n, p):
    """:func:`_nearest` (the same answer, ties included) skipping every block of ``BLOCK`` consecutive rows
    whose bounding box ``BB[b] = (xmin, ymin, zmin, xmax, ymax, zmax)`` is already no nearer than the best:
    the box's squared distance, summed in the same order, is never above a row's (rounding is monotone), so a
    skipped block holds no row strictly nearer, and a later row only replaces an earlier one when strictly
    nearer."""
    best, bd = 0, math.inf
    p0, p1, p2 = p[0], p[1], p[2]
    for b in range((n + BLOCK - 1) // BLOCK):
        e0 = max(max(BB[b, 0] - p0, p0 - BB[b, 3]), 0.0)
        e1 = max(max(BB[b, 1] - p1, p1 - BB[b, 4]), 0.0)
        e2 = max(max(BB[b, 2] - p2, p2 - BB[b, 5]), 0.0)
        if e0 * e0 + e1 * e1 + e2 * e2 >= bd:
            continue
        for k in range(b * BLOCK, min(n, (b + 1) * BLOCK)):
            d0 = X[k, 0] - p0
            d1 = X[k, 1] - p1
            d2 = X[k, 2] - p2
            d = d0 * d0 + d1 * d1 + d2 * d2
            if d < bd:
                best, bd = k, d
    return best, bd


def _box_add(BB, k, x):
    """Grow the bounding box of row k's block to hold x."""
    b = k // BLOCK
    for a in range(3):
        BB[b, a] = min(BB[b, a], x[a])
        BB[b, 3 + a] = max(BB[b, 3 + a], x[a])


def connect_loop(X, par, cost, n, dom, U, N, B, i0, i1, lo, hi, prm, G, F, out, BB):
    """RRT-Connect iterations i0 .. i1-1 (buffer rows of U, N, B) on the two trees.

    Iteration i extends tree ``t = parity`` one Steer step towards its sample (uniform ``lo + U[i] (hi - lo)``,
    or, where ``B[i]``, the bridge-test midpoint of ``x`` and ``x + sigma N[i]`` kept only if both end points
    collide and the midpoint is clear), with dynamic-domain rejection (Yershova et al. 2005: a node whose
    extension collided only accepts samples within ``domain_radius``); then the other tree greedily
    connects towards the new node in Steer steps (at most ``connect_steps``, 0 = unlimited), each step's
    segment checked.  Reaching it links the trees.

    Parameters
    ----------
    X : numpy.ndarray, shape (2, cap, 3)
        Nodes of the start tree (0) and the goal tree (1), m.
    par : numpy.ndarray of int64, shape (2, cap)
        Parents (-1 for a root).
    cost : numpy.ndarray, shape (2, cap)
        Cost-to-come along each tree, m.
    n : numpy.ndarray of int64, shape (2,)
        Node counts (updated).
    dom : numpy.ndarray, shape (2, cap)
        Dynamic-domain radius per node, m (inf: unbounded).
    U, N : numpy.ndarray, shape (K, 3)
        Uniform [0, 1) and standard normal draws.
    B : numpy.ndarray of bool, shape (K,)
        Bridge-test sample flags.
    i0, i1 : int
        Buffer rows to use.
    lo, hi : numpy.ndarray, shape (3,)
        Bounds, m.
    prm : numpy.ndarray, shape (9,)
        ``(eta, r^2, step, rc^2, domain_radius, sigma, connect_steps, parity, reserve)``: Steer length (m),
        squared point clearance (m^2), sample spacing (m), squared conservative clearance (m^2), domain radius
        (m), bridge spread (m), connect limit (0 unlimited, -1 no connect: both trees only grow), parity
        offset of the tree choice, free rows a tree must have before an iteration starts (0: none; more than
        one iteration can add, so the caller can grow the arrays without changing the trees).
    G, F
        Broad-phase grid (:func:`collide_kernels.point_clear`), margin >= sqrt(rc^2).
    BB : numpy.ndarray, shape (2, cap // BLOCK + 1, 6)
        Bounding box of every block of ``BLOCK`` nodes per tree (updated; :func:`_nearest_blocks`).
    out : numpy.ndarray of int64, shape (4,)
        Written: ``(status, rows used, link start-tree node, link goal-tree node)``; status 1 = linked,
        0 = not yet, 2 = a tree is full, 3 = a tree has fewer than ``reserve`` free rows (nothing done for
        the row ``i0 + rows used``).

    Returns
    -------
    int
        Segments checked.
    """
    eta, r2, step, rc2, domain_radius, sigma = prm[0], prm[1], prm[2], prm[3], prm[4], prm[5]
    csteps, parity, reserve = int(prm[6]), int(prm[7]), int(prm[8])
    cap = X.shape[1]
    checks = 0
    s = lo.copy()
    tgt = lo.copy()
    out[0] = 0
    for i in range(i0, i1):
        if reserve > 0 and (n[0] + reserve > cap or n[1] + reserve > cap):
            out[0], out[1] = 3, i - i0
            return checks
        t = (i + parity) % 2
        if B[i]:
            for a in range(3):
                s[a] = lo[a] + U[i, a] * (hi[a] - lo[a])
                tgt[a] = s[a] + sigma * N[i, a]
            if K.in_bounds(s, lo, hi) and K.point_clear(s[0], s[1], s[2], r2, G, F):
                continue
            if K.in_bounds(tgt, lo, hi) and K.point_clear(tgt[0], tgt[1], tgt[2], r2, G, F):
                continue
            for a in range(3):
                s[a] = 0.5 * (s[a] + tgt[a])
            if not (K.in_bounds(s, lo, hi) and K.point_clear(s[0], s[1], s[2], r2, G, F)):
                continue
        else:
            for a in range(3):
                s[a] = lo[a] + U[i, a] * (hi[a] - lo[a])
        j, d2 = _nearest_blocks(X[t], BB[t], n[t], s)
        d = math.sqrt(d2)
        if d <= 1e-9 or d > dom[t, j]:
            continue
        f = min(1.0, eta / d)
        xa = X[t, j]
        for a in range(3):
            tgt[a] = xa[a] + f * (s[a] - xa[a])
        checks += 1
        if not K.segment_clear(xa, tgt, step, rc2, G, F):
            dom[t, j] = domain_radius
            continue
        if n[t] >= cap or n[1 - t] >= cap:
            out[0], out[1] = 2, i - i0
            return checks
        inew = n[t]
        X[t, inew] = tgt
        _box_add(BB[t], inew, tgt)
        par[t, inew] = j
        cost[t, inew] = cost[t, j] + f * d
        n[t] += 1
        if csteps < 0:
            continue  # growth only (no connect)
        # connect the other tree towards x_new
        o = 1 - t
        xn = X[t, inew]
        k, e2 = _nearest_blocks(X[o], BB[o], n[o], xn)
        e = math.sqrt(e2)
        steps = 0
        while n[o] < cap:
            xb = X[o, k]
            if e <= eta:
                checks += 1
                if e <= 1e-9 or K.segment_clear(xb, xn, step, rc2, G, F):
                    out[0], out[1] = 1, i + 1 - i0
                    out[2], out[3] = (inew, k) if t == 0 else (k, inew)
                    return checks
                break
            g = eta / e
            for a in range(3):
                tgt[a] = xb[a] + g * (xn[a] - xb[a])
            checks += 1
            if not K.segment_clear(xb, tgt, step, rc2, G, F):
                break
            m = n[o]
            X[o, m] = tgt
            _box_add(BB[o], m, tgt)
            par[o, m] = k
            cost[o, m] = cost[o, k] + eta
            n[o] += 1
            k = m
            e0, e1, e2_ = xn[0] - tgt[0], xn[1] - tgt[1], xn[2] - tgt[2]
            e = math.sqrt(e0 * e0 + e1 * e1 + e2_ * e2_)
            steps += 1
            if 0 < csteps <= steps:
                break
    out[1] = i1 - i0
    return checks
