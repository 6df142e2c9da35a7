"""Kernels of the compiled lattice route (:mod:`.lattice_jit`): node clearances and A* on the implicit
26-connected lattice.  Plain Python on numpy arrays, valid numba nopython code (compiled by
:mod:`.lattice_jit`; uncompiled they give the same answers, slowly).

Lattice (local ENU, m): ``shape = (nx, ny, nz)`` cells of size ``size`` from ``lo``; node ``(i, j, k)`` is the
cell centre ``lo + ((i, j, k) + 0.5) size``, id ``(i ny + j) nz + k``.  A node's clearance ``D`` is its exact
Euclidean distance to the nearest obstacle solid, capped at the broad-phase grid's margin (a lower bound
beyond it).  An edge u-v of length L is *certified* free with clearance >= r when both nodes have D >= r
and ``D[u] + D[v] - L >= 2 r``: a point x of the edge is within ``|x - u|`` of u and ``|x - v|`` of v, so
its clearance is at least ``max(D[u] - |x - u|, D[v] - |x - v|) >= (D[u] + D[v] - L) / 2``.
"""
from __future__ import annotations

import math

import numpy as np


def point_distance(px, py, pz, cap, G, F):
    """Distance from the point to the nearest obstacle of its grid cell, at most ``cap``.

    Parameters
    ----------
    px, py, pz : float
        Point, m.
    cap : float
        Largest distance reported, m (at most the grid margin: obstacles farther than the margin are not
        listed in the cell).
    G, F
        Broad-phase grid (:func:`collide_kernels.point_clear`).

    Returns
    -------
    float
        m (0 inside an obstacle).
    """
    bmin, bmax, cyl, b_start, b_items, c_start, c_items = G
    nx, ny = int(F[3]), int(F[4])
    i = min(max(int((px - F[0]) * F[2]), 0), nx - 1)
    j = min(max(int((py - F[1]) * F[2]), 0), ny - 1)
    c = i * ny + j
    best = cap * cap
    for q in range(b_start[c], b_start[c + 1]):
        k = b_items[q]
        dx = max(max(bmin[k, 0] - px, px - bmax[k, 0]), 0.0)
        dy = max(max(bmin[k, 1] - py, py - bmax[k, 1]), 0.0)
        dz = max(max(bmin[k, 2] - pz, pz - bmax[k, 2]), 0.0)
        best = min(best, dx * dx + dy * dy + dz * dz)
    for q in range(c_start[c], c_start[c + 1]):
        k = c_items[q]
        ex = px - cyl[k, 0]
        ey = py - cyl[k, 1]
        e = max(math.sqrt(ex * ex + ey * ey) - cyl[k, 2], 0.0)
        vz = max(max(cyl[k, 3] - pz, pz - cyl[k, 4]), 0.0)
        best = min(best, e * e + vz * vz)
    return math.sqrt(best)


def _sift_up(heap, pos, key, h):
    v = heap[h]
    while h > 0:
        p = (h - 1) // 2
        if key[heap[p]] <= key[v]:
            break
        heap[h] = heap[p]
        pos[heap[h]] = h
        h = p
    heap[h] = v
    pos[v] = h


def _sift_down(heap, pos, key, h, size):
    v = heap[h]
    while True:
        c = 2 * h + 1
        if c >= size:
            break
        if c + 1 < size and key[heap[c + 1]] < key[heap[c]]:
            c += 1
        if key[heap[c]] >= key[v]:
            break
        heap[h] = heap[c]
        pos[heap[h]] = h
        h = c
    heap[h] = v
    pos[v] = h


def node_clearance(D, v, lo, size, ny, nz, cap, G, F):
    """``D[v]``, computed on first use (a negative entry is unknown), m."""
    d = D[v]
    if d < 0.0:
        i, rem = v // (ny * nz), v % (ny * nz)
        j, k = rem // nz, rem % nz
        d = point_distance(lo[0] + (i + 0.5) * size[0], lo[1] + (j + 0.5) * size[1],
                           lo[2] + (k + 0.5) * size[2], cap, G, F)
        D[v] = d
    return d


def nodes_clearance(ids, D, lo, size, shape, cap, G, F, out):
    """``out[q] = D[ids[q]]`` (computed where unknown), m.

    Parameters
    ----------
    ids : numpy.ndarray of int64
        Node ids.
    D : numpy.ndarray, shape (N,)
        Clearance cache (negative: unknown), m.
    lo, size : numpy.ndarray, shape (3,)
        Lattice origin and cell size, m.
    shape : numpy.ndarray of int64, shape (3,)
        Cells per axis.
    cap : float
        Largest clearance reported, m (at most the grid margin).
    G, F
        Broad-phase grid.
    out : numpy.ndarray, shape (len(ids),)
        Written.
    """
    for q in range(ids.shape[0]):
        out[q] = node_clearance(D, ids[q], lo, size, shape[1], shape[2], cap, G, F)


def lattice_astar(D, lo, size, shape, r, offs, s_ids, s_w, g_ids, g_w, goal, hw, cap, G, F, pred, stats):
    """A* from a virtual start (joined to nodes ``s_ids`` by edges of length ``s_w``) to a virtual goal
    (joined from ``g_ids`` by ``g_w``) over the certified lattice edges (the neighbour offsets ``offs``, see
    the module docstring), heuristic the Euclidean distance to ``goal`` (consistent: the result is a cheapest
    route; with a heuristic weight ``hw`` > 1, weighted A*: at most hw times the cheapest, and far fewer
    expansions).  Node clearances are computed when first needed.  One function of about 100 lines on
    purpose: the compiled search keeps its heap, bookkeeping and neighbour loop in one frame.

    Parameters
    ----------
    D : numpy.ndarray, shape (N,)
        Node clearance cache, m (negative: unknown; filled in).
    lo, size : numpy.ndarray, shape (3,)
        Lattice origin and cell size, m.
    shape : numpy.ndarray of int64, shape (3,)
        Cells per axis.
    r : float
        Clearance every edge must keep, m.
    offs : numpy.ndarray of int64, shape (m, 3)
        Neighbour offsets in cells.
    s_ids, g_ids : numpy.ndarray of int64
        Nodes joined to the start / to the goal by checked segments.
    s_w, g_w : numpy.ndarray
        Lengths of those segments, m.
    goal : numpy.ndarray, shape (3,)
        Goal point, m.
    hw : float
        Heuristic weight (>= 1).
    cap : float
        Clearance cap, m (at most the grid margin).
    G, F
        Broad-phase grid.
    pred : numpy.ndarray of int64, shape (N,)
        Written: predecessor of every reached node (-1: joined to the start, -2: not reached).
    stats : numpy.ndarray of int64, shape (2,)
        ``stats[0]``: most node expansions (0: no limit; the search gives up beyond it); written:
        ``stats[1]`` expansions made.

    Returns
    -------
    int
        The last node before the goal on the cheapest route, or -1 if the goal is not reachable (or the
        expansion limit was reached first).
    """
    nx, ny, nz = shape[0], shape[1], shape[2]
    limit = stats[0]
    expanded = 0
    N = nx * ny * nz
    g = np.full(N, math.inf)
    key = np.full(N, math.inf)
    pos = np.full(N, -1, np.int64)
    heap = np.zeros(N, np.int64)
    closed = np.zeros(N, np.bool_)
    to_goal = np.full(N, math.inf)
    m = offs.shape[0]
    Lo = np.empty(m)
    for o in range(m):
        ex, ey, ez = offs[o, 0] * size[0], offs[o, 1] * size[1], offs[o, 2] * size[2]
        Lo[o] = math.sqrt(ex * ex + ey * ey + ez * ez)
    for q in range(g_ids.shape[0]):
        to_goal[g_ids[q]] = min(to_goal[g_ids[q]], g_w[q])
    for u in range(N):
        pred[u] = -2
    size_h = 0
    for q in range(s_ids.shape[0]):
        u = s_ids[q]
        if s_w[q] < g[u]:
            g[u] = s_w[q]
            pred[u] = -1
            i, rem = u // (ny * nz), u % (ny * nz)
            j, k = rem // nz, rem % nz
            hx = lo[0] + (i + 0.5) * size[0] - goal[0]
            hy = lo[1] + (j + 0.5) * size[1] - goal[1]
            hz = lo[2] + (k + 0.5) * size[2] - goal[2]
            key[u] = g[u] + hw * math.sqrt(hx * hx + hy * hy + hz * hz)
            if pos[u] < 0:
                heap[size_h] = u
                pos[u] = size_h
                size_h += 1
            _sift_up(heap, pos, key, pos[u])
    best, best_u = math.inf, -1
    while size_h > 0:
        u = heap[0]
        if key[u] >= best:
            break
        size_h -= 1
        pos[u] = -1
        if size_h > 0:
            heap[0] = heap[size_h]
            pos[heap[0]] = 0
            _sift_down(heap, pos, key, 0, size_h)
        closed[u] = True
        expanded += 1
        if limit > 0 and expanded > limit:
            stats[1] = expanded
            return -1
        if g[u] + to_goal[u] < best:
            best, best_u = g[u] + to_goal[u], u
        du = node_clearance(D, u, lo, size, ny, nz, cap, G, F)
        i, rem = u // (ny * nz), u % (ny * nz)
        j, k = rem // nz, rem % nz
        for o in range(m):
            ii, jj, kk = i + offs[o, 0], j + offs[o, 1], k + offs[o, 2]
            if ii < 0 or ii >= nx or jj < 0 or jj >= ny or kk < 0 or kk >= nz:
                continue
            v = (ii * ny + jj) * nz + kk
            if closed[v]:
                continue
            L = Lo[o]
            gv = g[u] + L
            if gv >= g[v]:
                continue
            dv = node_clearance(D, v, lo, size, ny, nz, cap, G, F)
            if dv < r or du + dv - L < 2.0 * r:
                continue
            g[v] = gv
            pred[v] = u
            hx = lo[0] + (ii + 0.5) * size[0] - goal[0]
            hy = lo[1] + (jj + 0.5) * size[1] - goal[1]
            hz = lo[2] + (kk + 0.5) * size[2] - goal[2]
            key[v] = gv + hw * math.sqrt(hx * hx + hy * hy + hz * hz)
            if pos[v] < 0:
                heap[size_h] = v
                pos[v] = size_h
                size_h += 1
            _sift_up(heap, pos, key, pos[v])
    stats[1] = expanded
    return best_u
