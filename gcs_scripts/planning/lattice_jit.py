"""The compiled lattice route (:func:`lattice_route`): A* on a fine 26-connected lattice whose edges are
certified by the nodes' exact clearances (:mod:`.lattice_kernel`), for the first solution's seed routes.

:func:`grid_seed.lattice_path` keeps a lattice node only if its clearance is at least ``r + h`` (h half the
longest lattice edge), which closes every passage narrower than about two cells plus 2 r (the 10 m streets
of an urban grid at 9 m cells, most gaps of a cluttered field).  Here a node needs clearance r and an edge
u-v of length L needs ``D[u] + D[v] - L >= 2 r`` (exact distances, so the whole edge keeps clearance r), and
A* (Euclidean heuristic, consistent) expands only what the cheapest route needs, so a lattice several
times finer costs a few milliseconds.  The route is then greedily shortcut (every shortcut checked with
``world.segments_free``).

Needs numba and a :class:`collide.FastWorld` (:func:`available`); without them the planner uses
:func:`grid_seed.lattice_path` alone.  Deterministic: no randomness.
"""
from __future__ import annotations

import math
import time

import numpy as np

from . import collide
from . import lattice_kernel as LK
from .grid_seed import lattice_shape
from .shortcut import greedy_shortcut, simplify_collinear

__all__ = ["lattice_route", "available"]

_CLEAR = _ASTAR = None
if collide.JIT is not None:
    from numba import njit
    # callees first: numba resolves the module globals at compile time
    for _name in ("point_distance", "_sift_up", "_sift_down", "node_clearance"):
        setattr(LK, _name, njit(cache=True)(getattr(LK, _name)))
    _CLEAR = njit(cache=True)(LK.nodes_clearance)
    _ASTAR = njit(cache=True)(LK.lattice_astar)


def neighbour_offsets(reach: int) -> np.ndarray:
    """The primitive lattice offsets (no common divisor) with coordinates in ``-reach .. reach``: 26 for
    reach 1, 98 for reach 2 (more directions: lattice lengths closer to Euclidean ones).

    Parameters
    ----------
    reach : int
        Largest offset per axis, cells.

    Returns
    -------
    numpy.ndarray of int64, shape (m, 3)
    """
    rr = range(-reach, reach + 1)
    out = [(i, j, k) for i in rr for j in rr for k in rr
           if (i, j, k) != (0, 0, 0) and math.gcd(math.gcd(abs(i), abs(j)), abs(k)) == 1]
    return np.array(out, np.int64)


LAST_STATS: dict = {}  # diagnostics of the last call (expansions)
_OFFS = {1: neighbour_offsets(1), 2: neighbour_offsets(2)}


def available(world) -> bool:
    """True if the compiled lattice can run on ``world``.

    Parameters
    ----------
    world : FastWorld or World
        The planning world.

    Returns
    -------
    bool
    """
    return _ASTAR is not None and isinstance(world, collide.FastWorld) and world.jit


def _ends(world, p, D, shape, size, lo, radius, reach, cap, G, F):
    """Nodes within ``reach`` cells of p with clearance >= radius joined to p by a free segment:
    (ids, lengths)."""
    ijk = np.clip(((p - lo) / size).astype(np.int64), 0, shape - 1)
    rr = np.arange(-reach, reach + 1)
    nb = np.stack(np.meshgrid(rr, rr, rr, indexing="ij"), -1).reshape(-1, 3) + ijk
    nb = nb[((nb >= 0) & (nb < shape)).all(1)]
    ids = (nb[:, 0] * shape[1] + nb[:, 1]) * shape[2] + nb[:, 2]
    d = np.empty(ids.size)
    _CLEAR(ids, D, lo, size, shape, cap, G, F, d)
    ids = ids[d >= radius]
    if ids.size == 0:
        return ids, np.zeros(0)
    C = lo + (np.stack(np.unravel_index(ids, tuple(shape)), -1) + 0.5) * size
    ok = world.segments_free(np.broadcast_to(p, (ids.size, 3)), C, radius)
    return ids[ok], np.maximum(np.linalg.norm(C[ok] - p, axis=1), 1e-9)


def lattice_route(world, start, goal, radius: float, *, n_cells: int = 40000, reach: int = 2,
                  neighbours: int = 1, h_weight: float = 1.0, max_expansions: int | None = None, window: int = 6, deadline: float | None = None,
                  clock=time.perf_counter) -> np.ndarray | None:
    """Cheapest route over the certified lattice (see the module docstring), greedily shortcut.

    Parameters
    ----------
    world : FastWorld
        Obstacles and bounds with compiled checks (local ENU, m).
    start, goal : array_like of 3 float
        End points, local ENU, m (both clear).
    radius : float
        Guaranteed clearance of the whole route, m.
    n_cells : int
        Target lattice size (cells).
    reach : int
        The start and the goal are joined to nodes at most this many cells away.
    neighbours : int
        Neighbour offsets up to this many cells per axis (:func:`neighbour_offsets`).
    h_weight : float
        A* heuristic weight (1: the cheapest lattice route; more: weighted A*, faster, at most that factor
        dearer on the lattice).
    max_expansions : int, optional
        Give up (None) after this many A* expansions (a passage finer than the lattice makes A* expand
        every node it can reach before failing).
    window : int
        Later vertices tried from each kept one by the greedy shortcut.
    deadline : float, optional
        Give up (None) when ``clock()`` passes it between the stages, s.
    clock : callable
        Returns seconds (default ``time.perf_counter``).

    Returns
    -------
    numpy.ndarray, shape (k, 3) or None
        Waypoints from ``start`` to ``goal`` exactly, m; None without a route (or past the deadline).
    """
    start = np.asarray(start, float).reshape(3)
    goal = np.asarray(goal, float).reshape(3)
    if world.segments_free(start, goal, radius)[0]:
        return np.vstack([start, goal])
    lo, hi = np.asarray(world.lo, float), np.asarray(world.hi, float)
    shape, size = lattice_shape(lo, hi, n_cells)
    cap = float(radius) + math.sqrt(float(size @ size))  # enough to certify any edge from a node this clear
    G, F = world.grid(cap)
    D = np.full(int(np.prod(shape)), -1.0)  # node clearances, computed when first needed
    s_ids, s_w = _ends(world, start, D, shape, size, lo, radius, reach, cap, G, F)
    g_ids, g_w = _ends(world, goal, D, shape, size, lo, radius, reach, cap, G, F)
    if s_ids.size == 0 or g_ids.size == 0:
        return None
    pred = np.empty(len(D), np.int64)
    stats = np.array([0 if max_expansions is None else max(1, int(max_expansions)), 0], np.int64)
    u = int(_ASTAR(D, lo, size, shape, float(radius), _OFFS[int(neighbours)], s_ids, s_w, g_ids, g_w, goal,
                   float(h_weight), cap, G, F, pred, stats))
    LAST_STATS["expansions"] = int(stats[1])
    if u < 0:
        return None
    route = []
    while u >= 0:
        route.append(u)
        u = int(pred[u])
    ids = np.array(route[::-1], np.int64)
    C = lo + (np.stack(np.unravel_index(ids, tuple(shape)), -1) + 0.5) * size
    P = simplify_collinear(np.vstack([start, C, goal]))
    if deadline is not None and clock() >= deadline:
        return None
    return greedy_shortcut(world, P, radius, window=window)


if _ASTAR is not None:
    # compile (or load from numba's cache) at import, outside any timed planning call
    from sitl.world import World as _World
    _w = _World(bounds=(0, 0, 0, 4, 4, 4), start=(0.5, 0.5, 0.5), goal=(3.5, 3.5, 3.5), goal_radius=0.5,
                safety_radius=0.2, max_edge=1.0, box_mins=[(1.5, 1.5, 0)], box_maxs=[(2.5, 2.5, 4)])
    lattice_route(collide.FastWorld(_w, 0.3), _w.start, _w.goal, 0.2, n_cells=64)
    lattice_route(collide.FastWorld(_w, 0.3), _w.start, _w.goal, 0.2, n_cells=64, neighbours=2)
