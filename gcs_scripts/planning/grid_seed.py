"""A coarse lattice search through free space: a fast first solution that seeds RRT*.

The bounds are divided into ``~n_cells`` boxes; a lattice node (box centre) is *free* if its clearance is at
least ``radius + h``, h being half the longest lattice edge (26-connectivity).  Every point of an edge
between two free nodes lies within h of one of its end points, so every lattice edge between free nodes is
collision-free with clearance >= ``radius`` (the exact distance of :meth:`World.points_clear`, no
sampling).  The start and the goal are joined to the free nodes of their neighbourhood by checked
segments (``World.segments_free``).  Dijkstra (scipy) gives the cheapest lattice route, which is then
greedily shortcut (every shortcut checked).  A narrow passage finer than the lattice (a 0.6 m slot) is not
found: :func:`lattice_path` returns None and the caller falls back to the sampling search.

Deterministic: no randomness, the result depends only on the world and the arguments.
"""
from __future__ import annotations

import math
import time

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from .shortcut import greedy_shortcut, simplify_collinear

__all__ = ["lattice_path", "lattice_shape"]

# the 13 "forward" offsets of the 26-neighbourhood (each undirected edge once)
_OFFS = np.array([(i, j, k) for i in (-1, 0, 1) for j in (-1, 0, 1) for k in (-1, 0, 1)
                  if (i, j, k) > (0, 0, 0)], np.int64)


def lattice_shape(lo, hi, n_cells: int) -> tuple[np.ndarray, np.ndarray]:
    """Cells per axis and cell size for about ``n_cells`` near-cubic cells in the box [lo, hi].

    Parameters
    ----------
    lo, hi : array_like of 3 float
        Bounds, local ENU, m.
    n_cells : int
        Target number of cells.

    Returns
    -------
    shape : numpy.ndarray of int64, shape (3,)
        Cells per axis (>= 1).
    size : numpy.ndarray, shape (3,)
        Cell edge lengths, m.
    """
    ext = np.maximum(np.asarray(hi, float) - np.asarray(lo, float), 1e-9)
    c = (float(np.prod(ext)) / max(1, int(n_cells))) ** (1.0 / 3.0)
    shape = np.maximum(1, np.floor(ext / c)).astype(np.int64)
    return shape, ext / shape


def _connect_end(world, p, C, free_idx, shape, size, lo, radius, reach: int):
    """Free lattice nodes within ``reach`` cells of p joined to p by a free segment: (node ids, lengths)."""
    ijk = np.clip(((p - lo) / size).astype(np.int64), 0, shape - 1)
    rng_ = np.arange(-reach, reach + 1)
    nb = np.stack(np.meshgrid(rng_, rng_, rng_, indexing="ij"), -1).reshape(-1, 3) + ijk
    nb = nb[((nb >= 0) & (nb < shape)).all(1)]
    ids = (nb[:, 0] * shape[1] + nb[:, 1]) * shape[2] + nb[:, 2]
    ids = ids[free_idx[ids] >= 0]
    if ids.size == 0:
        return ids, np.zeros(0)
    ok = world.segments_free(np.broadcast_to(p, (ids.size, 3)), C[ids], radius)
    ids = ids[ok]
    return ids, np.linalg.norm(C[ids] - p, axis=1)


def lattice_path(world, start, goal, radius: float, *, n_cells: int = 12000, reach: int = 2,
                 shortcut: bool = True, window: int = 6, deadline: float | None = None,
                 clock=time.perf_counter) -> np.ndarray | None:
    """Cheapest lattice route start -> goal (see the module docstring), greedily shortcut.

    Parameters
    ----------
    world : World
        Obstacles and bounds (local ENU, m).
    start, goal : array_like of 3 float
        End points, local ENU, m (both must be clear).
    radius : float
        Guaranteed clearance of the whole path, m.
    n_cells : int
        Target lattice size (cells).
    reach : int
        The start and goal are joined to free nodes at most this many cells away.
    shortcut : bool
        Greedy shortcut of the route (``shortcut.greedy_shortcut``) after merging collinear vertices.
    window : int
        Later vertices tried from each kept one by that shortcut (small: long shortcuts are the
        post-processing's job, and each checked segment costs time here).
    deadline : float, optional
        Give up (None) when ``clock()`` passes it between the stages, s.
    clock : callable
        Returns seconds (default ``time.perf_counter``).

    Returns
    -------
    numpy.ndarray, shape (k, 3) or None
        Waypoints from ``start`` to ``goal`` exactly, m; None if the lattice has no route.
    """
    start = np.asarray(start, float).reshape(3)
    goal = np.asarray(goal, float).reshape(3)
    lo, hi = np.asarray(world.lo, float), np.asarray(world.hi, float)
    shape, size = lattice_shape(lo, hi, n_cells)
    h = 0.5 * math.sqrt(float(size @ size))
    grid = np.stack(np.meshgrid(*[np.arange(n) for n in shape], indexing="ij"), -1).reshape(-1, 3)
    C = lo + (grid + 0.5) * size
    free = world.points_clear(C, radius + h) if world.n_obstacles else world.contains(C)
    n = len(C)
    if deadline is not None and clock() >= deadline:
        return None
    free_idx = np.where(free, np.arange(n), -1)
    if not free.any():
        return None
    I, J, W = [], [], []
    fg = free.reshape(tuple(shape))
    for o, w in zip(_OFFS, np.linalg.norm(_OFFS * size, axis=1)):
        sl_a = tuple(slice(max(0, -d), s - max(0, d)) for d, s in zip(o, shape))
        sl_b = tuple(slice(max(0, d), s - max(0, -d)) for d, s in zip(o, shape))
        both = fg[sl_a] & fg[sl_b]
        a = np.flatnonzero(both)
        if a.size == 0:
            continue
        sub = np.array(both.shape)
        ia = np.stack(np.unravel_index(a, sub), -1) + [sl.start for sl in sl_a]
        ida = (ia[:, 0] * shape[1] + ia[:, 1]) * shape[2] + ia[:, 2]
        I.append(ida)
        J.append(ida + (o[0] * shape[1] + o[1]) * shape[2] + o[2])
        W.append(np.full(a.size, w))
    s_id, g_id = n, n + 1
    for p, node in ((start, s_id), (goal, g_id)):
        ids, L = _connect_end(world, p, C, free_idx, shape, size, lo, radius, reach)
        if ids.size == 0:
            return None
        I.append(np.full(ids.size, node))
        J.append(ids)
        W.append(np.maximum(L, 1e-9))
    if world.segments_free(start, goal, radius)[0]:
        return np.vstack([start, goal])
    I, J, W = np.concatenate(I), np.concatenate(J), np.concatenate(W)
    if deadline is not None and clock() >= deadline:
        return None
    G = coo_matrix((W, (I, J)), shape=(n + 2, n + 2)).tocsr()
    dist, pred = dijkstra(G, directed=False, indices=s_id, return_predecessors=True)
    if not math.isfinite(dist[g_id]):
        return None
    route = []
    u = int(pred[g_id])
    while u >= 0 and u != s_id:
        route.append(u)
        u = int(pred[u])
    P = np.vstack([start, C[route[::-1]], goal])
    if deadline is not None and clock() >= deadline:
        return None
    P = simplify_collinear(P)  # lattice routes run straight through many nodes
    if shortcut:
        P = greedy_shortcut(world, P, radius, window=window)
    return P
