"""Sequential bidirectional RRT-Connect (Kuffner & LaValle 2000), one sample per iteration: the plain
reference for the batched :class:`connect.BatchConnect` and the compiled :class:`connect_jit.JitConnect`.
(Moved verbatim from connect.py.)
"""
from __future__ import annotations

import math
import time

import numpy as np

from .rrt import steer
from .sampling import Sampler
from .tree import Tree

__all__ = ["RRTConnect"]


class RRTConnect:
    """Sequential bidirectional RRT-Connect (Kuffner & LaValle 2000): the reference for :class:`BatchConnect`.

    Parameters
    ----------
    world : World
        Obstacles and bounds (local ENU, m).
    start, goal : array_like of 3 float
        Roots of the two trees, m.
    rng : numpy.random.Generator
        The only source of randomness.
    radius : float
        Guaranteed clearance of every edge, m.
    eta : float
        Steer length, m.
    goal_bias : float
        Probability of sampling the goal.

    Attributes
    ----------
    trees : list of 2 Tree
        The start tree and the goal tree.
    iterations : int
        Iterations run.
    collision_checks : int
        Segments tested.
    link : tuple of (int, int) or None
        ``(node in start tree, node in goal tree)`` once the trees met.
    """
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
        """One iteration: extend the tree whose turn it is towards a sample, then connect the other tree to it.

        Returns
        -------
        bool
            True if the trees met (``link`` is set).
        """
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
        """Iterate until the trees meet, the deadline or the iteration limit.

        Parameters
        ----------
        deadline : float, optional
            Stop when ``clock()`` reaches it, s.
        max_iterations : int, optional
            Iteration limit for this call.
        clock : callable
            Returns seconds (default ``time.perf_counter``).

        Returns
        -------
        bool
            True if the trees met.
        """
        it0 = self.iterations
        while self.link is None:
            if max_iterations is not None and self.iterations - it0 >= max_iterations:
                break
            if deadline is not None and clock() >= deadline:
                break
            self.iterate()
        return self.link is not None
