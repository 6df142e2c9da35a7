"""Distinct candidate routes from a search tree (post-processing of RRT*'s tree, before the polish).

The polish (``polishing.polish``) only reaches the local optimum of the route (homotopy class) it starts
from, and RRT*'s best branch is often not in the best class after a short run.  This module extracts a few
*distinct* routes from the nodes RRT* has already found:

* roadmap: the tree edges (known collision-free) plus, lazily, the edges to each node's ``k`` nearest
  nodes (Lazy PRM, Bohlin & Kavraki 2000: an edge is collision-checked only when a candidate route uses it);
* cost-to-come g and cost-to-go h by Dijkstra from the start and from the nodes inside the goal ball;
  the best route through node v costs f(v) = g(v) + h(v);
* candidates in order of f, each through a node farther than ``separation`` from every route already
  chosen (a cheap proxy for "another homotopy class"); the routes' unchecked edges are checked in one
  vectorised call, colliding edges are dropped and the search repeats until every chosen route is valid.

Every returned route consists of checked edges only (``world.segments_free`` with the planner's radius).
"""
from __future__ import annotations

import time

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra
from scipy.spatial import cKDTree

from .shortcut import path_length

__all__ = ["distinct_routes"]


def _dist_to_polyline(P: np.ndarray, Q: np.ndarray, spacing: float) -> np.ndarray:
    """Distance of every row of Q to the polyline P, up to ``spacing``/2 (P resampled at <= spacing, then a
    KD-tree query)."""
    D = np.diff(P, axis=0)
    k = np.maximum(1, np.ceil(np.sqrt(np.einsum("ij,ij->i", D, D)) / spacing).astype(np.int64))
    seg = np.repeat(np.arange(len(D)), k)
    t = (np.arange(len(seg)) - (np.cumsum(k) - k)[seg]) / k[seg]
    S = np.vstack([P[:-1][seg] + t[:, None] * D[seg], P[-1:]])
    return cKDTree(S).query(Q)[0]


def distinct_routes(world, X: np.ndarray, parent: np.ndarray, goal, goal_radius: float, radius: float, *,
                    k: int = 8, n_routes: int = 6, separation: float | None = None, max_rounds: int = 20,
                    deadline: float | None = None, clock=time.perf_counter) -> list[np.ndarray]:
    """Up to ``n_routes`` collision-free routes (node sequences as (m, 3) arrays, start first, last node in
    the goal ball), the cheapest first.  ``separation`` defaults to world.max_edge.

    Parameters
    ----------
    world : World
        Obstacles and bounds (local ENU, m).
    X : numpy.ndarray, shape (n, 3)
        Tree nodes, m; node 0 is the start.
    parent : numpy.ndarray of int, shape (n,)
        Tree parents (-1 for the root); tree edges are known collision-free.
    goal : array_like of 3 float
        Goal centre, m.
    goal_radius : float
        Goal ball radius, m.
    radius : float
        Clearance of every checked edge, m.
    k : int
        Lazy roadmap edges per node (k nearest).
    n_routes : int
        Most routes returned.
    separation : float, optional
        Each further route passes through a node at least this far from the routes chosen, m.
    max_rounds : int
        Check-and-repeat rounds.
    deadline : float, optional
        Stop when ``clock()`` reaches it, s.
    clock : callable
        Returns seconds (default ``time.perf_counter``).

    Returns
    -------
    list of numpy.ndarray, shape (m_i, 3)
        Routes, m; empty if fewer than 3 nodes or no node in the goal ball.
    """
    X = np.asarray(X, float)
    n = len(X)
    goal = np.asarray(goal, float)
    gnodes = np.flatnonzero(np.linalg.norm(X - goal, axis=1) <= goal_radius)
    if n < 3 or gnodes.size == 0:
        return []
    sep = float(world.max_edge if separation is None else separation)
    # roadmap edges: tree edges (state 1 = known free) + k-nearest edges (state 0 = unchecked)
    kk = min(k, n - 1)
    _, J = cKDTree(X).query(X, k=kk + 1)
    I = np.repeat(np.arange(n), kk)
    J = J[:, 1:].ravel()
    ch = np.arange(1, n)
    I = np.concatenate([ch, I])
    J = np.concatenate([parent[1:], J])
    a, b = np.minimum(I, J), np.maximum(I, J)
    key = np.unique(a * n + b)  # undirected, deduplicated (tree edges included)
    ea, eb = key // n, key % n
    state = np.zeros(len(key), np.int8)
    tk = np.unique(np.minimum(ch, parent[1:]) * n + np.maximum(ch, parent[1:]))
    state[np.searchsorted(key, tk)] = 1
    w = np.linalg.norm(X[ea] - X[eb], axis=1)
    # cheap pre-filter of the unchecked edges: drop those longer than 2 eta or whose midpoint collides
    u = np.flatnonzero(state == 0)
    bad = w[u] > 2.0 * world.max_edge
    ok = np.flatnonzero(~bad)
    bad[ok] = ~world.points_clear(0.5 * (X[ea[u[ok]]] + X[eb[u[ok]]]), radius)
    state[u[bad]] = -1
    w = np.maximum(w, 1e-9)  # csgraph treats explicit zeros as missing edges
    accepted: list[list[int]] = []  # valid routes (all edges checked free); they stay valid
    d_acc = np.full(n, np.inf)  # distance of every node to the accepted routes

    def eids(r):
        r = np.asarray(r, np.int64)
        return np.searchsorted(key, np.minimum(r[:-1], r[1:]) * n + np.maximum(r[:-1], r[1:]))

    for _ in range(max_rounds):
        if len(accepted) >= n_routes or (deadline is not None and clock() >= deadline):
            break
        live = state >= 0
        G = coo_matrix((w[live], (ea[live], eb[live])), shape=(n, n)).tocsr()
        g, pg = dijkstra(G, directed=False, indices=0, return_predecessors=True)
        h, ph, _ = dijkstra(G, directed=False, indices=gnodes, return_predecessors=True, min_only=True)
        f = g + h
        order = np.argsort(f)
        order = order[np.isfinite(f[order])]
        routes = []  # node index lists
        dmin = d_acc.copy()  # distance of every node to the routes chosen so far
        for _r in range(n_routes - len(accepted)):
            cand = order[dmin[order] > sep]
            if cand.size == 0:
                break
            v = int(cand[0])
            up = []
            u = v
            while u >= 0:
                up.append(u)
                u = int(pg[u])
            down = []
            u = int(ph[v])
            while u >= 0:
                down.append(u)
                u = int(ph[u])
            idx = up[::-1] + down
            routes.append(idx)
            dmin = np.minimum(dmin, _dist_to_polyline(X[idx], X, 0.25 * sep))
        if not routes:
            break
        # check the routes' unchecked edges at once
        e = np.concatenate([eids(r) for r in routes])
        e = np.unique(e[state[e] == 0])
        if e.size:
            state[e] = np.where(world.segments_free(X[ea[e]], X[eb[e]], radius), 1, -1)
        for r in routes:
            if (state[eids(r)] == 1).all():
                accepted.append(r)
                d_acc = np.minimum(d_acc, _dist_to_polyline(X[r], X, 0.25 * sep))
    accepted.sort(key=lambda r: path_length(X[r]))
    return [X[r].copy() for r in accepted]
