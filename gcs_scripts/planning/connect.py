"""Bidirectional exploration (RRT-Connect, Kuffner & LaValle 2000) used to find the first solution fast.

Two trees grow from x_init and x_goal; each iteration extends one tree one Steer step towards x_rand and
then greedily "connects" the other tree towards the new node (a straight run of eta-steps, all checked in
one vectorised call, keeping the free prefix).  When the trees meet, the union of both trees plus the
connecting edge is a spanning tree of checked edges; :func:`reroot` turns it into a single tree rooted at
x_init, which RRT* then keeps growing and rewiring.
"""
from __future__ import annotations

import math
import time

import numpy as np

from .rrt import steer
from .sampling import Sampler
from .tree import Tree

__all__ = ["RRTConnect", "reroot"]


class RRTConnect:
    def __init__(self, world, start, goal, rng, *, radius: float, eta: float, goal_bias: float = 0.0):
        self.world = world
        self.radius = float(radius)
        self.eta = float(eta)
        self.start = np.asarray(start, float)
        self.goal = np.asarray(goal, float)
        self.sampler = Sampler(world.lo, world.hi, start, goal, rng, goal_bias=goal_bias)
        self.trees = [Tree(self.start), Tree(self.goal)]
        self.iterations = 0
        self.collision_checks = 0
        self.link = None  # (node in start tree, node in goal tree)

    def _extend(self, T: Tree, x) -> int:
        i, d = T.nn.nearest(x)
        if d <= 1e-12:
            return i
        x_new, L = steer(T.X[i], x, self.eta)
        self.collision_checks += 1
        if not self.world.segments_free(T.X[i], x_new, self.radius)[0]:
            return -1
        return T.add(x_new, i, T.cost[i] + L)

    def _connect(self, T: Tree, x) -> tuple[int, bool]:
        """Greedy run from T's nearest node towards x.  Returns (last node added or -1, reached)."""
        i, d = T.nn.nearest(x)
        if d <= 1e-12:
            return i, True
        a = T.X[i]
        k = max(1, math.ceil(d / self.eta))
        t = np.arange(k + 1) / k
        pts = a + t[:, None] * (x - a)
        self.collision_checks += k
        fr = self.world.segments_free(pts[:-1], pts[1:], self.radius)
        m = k if fr.all() else int(np.argmin(fr))  # free prefix length
        last = -1
        for j in range(1, m + 1):
            i = T.add(pts[j], i, T.cost[i] + float(np.linalg.norm(pts[j] - pts[j - 1])))
            last = i
        return last, m == k

    def iterate(self) -> bool:
        self.iterations += 1
        a_idx = self.iterations % 2
        A, B = self.trees[a_idx], self.trees[1 - a_idx]
        x_rand = self.sampler.sample()
        i_new = self._extend(A, x_rand)
        if i_new < 0:
            return False
        j, reached = self._connect(B, A.X[i_new].copy())
        if reached:
            if j < 0:  # B's nearest coincides with x_new
                j, _ = B.nn.nearest(A.X[i_new])
            self.link = (i_new, j) if a_idx == 0 else (j, i_new)
            return True
        return False

    def run(self, *, deadline=None, max_iterations=None, clock=time.perf_counter) -> bool:
        it0 = self.iterations
        while self.link is None:
            if max_iterations is not None and self.iterations - it0 >= max_iterations:
                break
            if deadline is not None and clock() >= deadline:
                break
            self.iterate()
        return self.link is not None


def reroot(Ts: Tree, Tg: Tree, link: tuple[int, int], capacity: int | None = None) -> Tree:
    """Single tree rooted at Ts's root holding every node of Ts and Tg: Tg's edges are reversed along the
    path from the link node to Tg's root, and link becomes an edge.  Costs are recomputed."""
    ns, ng = Ts.n, Tg.n
    X = np.vstack([Ts.X[:ns], Tg.X[:ng]])
    parent = np.concatenate([Ts.parent[:ns], np.where(Tg.parent[:ng] >= 0, Tg.parent[:ng] + ns, -1)])
    # reverse the goal-tree path from the link node up to the goal root
    j = link[1] + ns
    prev = link[0]
    while j >= 0:
        nxt = int(parent[j])
        parent[j] = prev
        prev, j = j, nxt
    T = Tree(X[0], capacity or max(4096, 2 * len(X)))
    T.X[:len(X)] = X
    T.parent[:len(X)] = parent
    T.n = len(X)
    T.children = [[] for _ in range(len(X))]
    for k in range(1, len(X)):
        T.children[int(parent[k])].append(k)
    T.cost[0] = 0.0
    T.propagate_costs(0)
    T.nn = type(T.nn)(lambda: T.X)
    T.nn.added(len(X))
    return T
