"""Scalar collision kernels (plain Python on numpy arrays) that :mod:`.collide` compiles with numba.

Every function here is valid Python *and* valid numba nopython code: :mod:`.collide` runs them through
``numba.njit(cache=True)`` (no fastmath: IEEE arithmetic in source order); ``SITL_NO_NUMBA=1`` or a missing
numba leaves them uncompiled (same answers, slow) and :class:`.collide.FastWorld` then uses the World's own
numpy checks instead.

Geometry (local ENU, m): boxes ``bmin[i] .. bmax[i]``, vertical cylinders ``cyl[i] = (cx, cy, R, z0, z1)``.
The broad phase is a 2-D (x, y) grid of ``nx * ny`` cells of size ``cell`` from ``(ox, oy)``; cell
``c = i * ny + j`` lists the boxes ``b_items[b_start[c]:b_start[c + 1]]`` and the cylinders
``c_items[c_start[c]:c_start[c + 1]]`` whose xy footprint inflated by the grid's margin touches it.  A
query with a clearance up to that margin only needs the obstacles of the query point's cell.  Clearance is
the exact Euclidean distance to the obstacle solid, computed in the same operation order as
:meth:`sitl.world.World.points_clear`.
"""
from __future__ import annotations

import math

import numpy as np


def grid_lists(rects, ox, oy, cell, nx, ny):
    """CSR cell lists of axis-aligned xy rectangles.

    Parameters
    ----------
    rects : numpy.ndarray, shape (K, 4)
        ``(xlo, ylo, xhi, yhi)`` of each (already inflated) footprint, m.
    ox, oy : float
        Grid origin, m.
    cell : float
        Cell size, m.
    nx, ny : int
        Cells per axis.

    Returns
    -------
    start : numpy.ndarray of int64, shape (nx * ny + 1,)
        Offsets into ``items`` per cell.
    items : numpy.ndarray of int64
        Rectangle indices, ascending within a cell.
    """
    ncell = nx * ny
    cnt = np.zeros(ncell + 1, np.int64)
    for k in range(rects.shape[0]):
        i0 = max(0, int(math.floor((rects[k, 0] - ox) / cell)))
        i1 = min(nx - 1, int(math.floor((rects[k, 2] - ox) / cell)))
        j0 = max(0, int(math.floor((rects[k, 1] - oy) / cell)))
        j1 = min(ny - 1, int(math.floor((rects[k, 3] - oy) / cell)))
        for i in range(i0, i1 + 1):
            for j in range(j0, j1 + 1):
                cnt[i * ny + j + 1] += 1
    start = np.cumsum(cnt)
    items = np.zeros(start[ncell], np.int64)
    fill = start[:ncell].copy()
    for k in range(rects.shape[0]):
        i0 = max(0, int(math.floor((rects[k, 0] - ox) / cell)))
        i1 = min(nx - 1, int(math.floor((rects[k, 2] - ox) / cell)))
        j0 = max(0, int(math.floor((rects[k, 1] - oy) / cell)))
        j1 = min(ny - 1, int(math.floor((rects[k, 3] - oy) / cell)))
        for i in range(i0, i1 + 1):
            for j in range(j0, j1 + 1):
                c = i * ny + j
                items[fill[c]] = k
                fill[c] += 1
    return start, items


def point_clear(px, py, pz, r2, G, F):
    """True if the point has clearance >= sqrt(r2) from every obstacle of its grid cell (no bounds test).

    Parameters
    ----------
    px, py, pz : float
        Point, m.
    r2 : float
        Squared clearance, m^2 (at most the grid margin squared).
    G : tuple
        ``(bmin, bmax, cyl, b_start, b_items, c_start, c_items)`` (see the module docstring).
    F : numpy.ndarray, shape (5,)
        ``(ox, oy, 1 / cell, nx, ny)``.

    Returns
    -------
    bool
    """
    bmin, bmax, cyl, b_start, b_items, c_start, c_items = G
    nx, ny = int(F[3]), int(F[4])
    i = int((px - F[0]) * F[2])
    j = int((py - F[1]) * F[2])
    i = min(max(i, 0), nx - 1)
    j = min(max(j, 0), ny - 1)
    c = i * ny + j
    for q in range(b_start[c], b_start[c + 1]):
        k = b_items[q]
        dx = max(max(bmin[k, 0] - px, px - bmax[k, 0]), 0.0)
        dy = max(max(bmin[k, 1] - py, py - bmax[k, 1]), 0.0)
        dz = max(max(bmin[k, 2] - pz, pz - bmax[k, 2]), 0.0)
        if dx * dx + dy * dy + dz * dz < r2:
            return False
    for q in range(c_start[c], c_start[c + 1]):
        k = c_items[q]
        ex = px - cyl[k, 0]
        ey = py - cyl[k, 1]
        e = max(math.sqrt(ex * ex + ey * ey) - cyl[k, 2], 0.0)
        vz = max(max(cyl[k, 3] - pz, pz - cyl[k, 4]), 0.0)
        if e * e + vz * vz < r2:
            return False
    return True


def in_bounds(p, lo, hi):
    """True if lo <= p <= hi on every axis.

    Parameters
    ----------
    p, lo, hi : numpy.ndarray, shape (3,)
        Point and bounds, m.

    Returns
    -------
    bool
    """
    return (lo[0] <= p[0] <= hi[0]) and (lo[1] <= p[1] <= hi[1]) and (lo[2] <= p[2] <= hi[2])


def points_clear(P, lo, hi, radius, G, F, out):
    """Vectorised point test: ``out[i]`` = P[i] inside the bounds with clearance >= radius.

    Parameters
    ----------
    P : numpy.ndarray, shape (N, 3)
        Points, m.
    lo, hi : numpy.ndarray, shape (3,)
        Bounds, m.
    radius : float
        Clearance, m (at most the grid margin).
    G, F
        Grid (see :func:`point_clear`).
    out : numpy.ndarray of bool, shape (N,)
        Written.
    """
    r2 = radius * radius
    for n in range(P.shape[0]):
        out[n] = in_bounds(P[n], lo, hi) and point_clear(P[n, 0], P[n, 1], P[n, 2], r2, G, F)


def segment_clear(a, b, step, rc2, G, F):
    """Samples ``a + (k / n) (b - a)``, k = 0..n, n = max(1, ceil(|b - a| / step)), all with clearance
    >= sqrt(rc2) (the end points first, then the interior; no bounds test).

    Parameters
    ----------
    a, b : numpy.ndarray, shape (3,)
        End points, m.
    step : float
        Largest sample spacing, m.
    rc2 : float
        Squared (conservative) clearance, m^2.
    G, F
        Grid (see :func:`point_clear`).

    Returns
    -------
    bool
    """
    d0, d1, d2 = b[0] - a[0], b[1] - a[1], b[2] - a[2]
    L = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
    n = max(1, int(math.ceil(L / step)))
    if not point_clear(b[0], b[1], b[2], rc2, G, F):
        return False
    if not point_clear(a[0], a[1], a[2], rc2, G, F):
        return False
    for k in range(1, n):
        t = k / n
        if not point_clear(a[0] + t * d0, a[1] + t * d1, a[2] + t * d2, rc2, G, F):
            return False
    return True


def segments_free(A, B, lo, hi, step, rc, G, F, out):
    """Vectorised motion check: ``out[m]`` = both end points inside the bounds and every sample of
    A[m] -> B[m] at spacing <= step clear by ``rc`` (the conservative radius, see
    :func:`sitl.world.conservative_radius`).

    Parameters
    ----------
    A, B : numpy.ndarray, shape (M, 3)
        Segment end points, m.
    lo, hi : numpy.ndarray, shape (3,)
        Bounds, m.
    step : float
        Sample spacing, m.
    rc : float
        Conservative clearance of the samples, m (at most the grid margin).
    G, F
        Grid (see :func:`point_clear`).
    out : numpy.ndarray of bool, shape (M,)
        Written.
    """
    rc2 = rc * rc
    for m in range(A.shape[0]):
        out[m] = (in_bounds(A[m], lo, hi) and in_bounds(B[m], lo, hi)
                  and segment_clear(A[m], B[m], step, rc2, G, F))
