"""Compiled sequential RRT-Connect (:class:`JitConnect`): the first-solution search when numba is available.

The loop (:func:`connect_kernel.connect_loop`) runs compiled on the broad-phase grid of a
:class:`collide.FastWorld`; the Python driver only draws the random numbers (blocks of ``block`` rows from the
``numpy.random.Generator``: uniform, normal, bridge flags) and checks the clock between chunks, so the
trees depend only on the seed (chunking does not change them).  The trees come back as :class:`tree.Tree`
objects with the same ``trees`` / ``link`` / ``iterations`` / ``collision_checks`` / ``run`` interface as
:class:`connect.BatchConnect`, which stays the fallback without numba.
"""
from __future__ import annotations

import math
import time

import numpy as np

from sitl.world import conservative_radius

from . import collide
from . import connect_kernel as CK
from .tree import Tree, tree_from_arrays

__all__ = ["JitConnect", "available"]

_LOOP = None
if collide.JIT is not None:
    from numba import njit
    CK._nearest = njit(cache=True)(CK._nearest)
    CK._nearest_blocks = njit(cache=True)(CK._nearest_blocks)
    CK._box_add = njit(cache=True)(CK._box_add)
    _LOOP = njit(cache=True)(CK.connect_loop)


def _warm_up() -> None:
    """Compile (or load from numba's cache) the loop at import, outside any timed planning call."""
    from sitl.world import World
    w = World(bounds=(0, 0, 0, 4, 4, 4), start=(1, 1, 1), goal=(3, 3, 3), goal_radius=0.5, safety_radius=0.2,
              max_edge=1.0, box_mins=[(1.5, 1.5, 0)], box_maxs=[(2.5, 2.5, 4)])
    JitConnect(collide.FastWorld(w, 0.3), w.start, w.goal, np.random.default_rng(0), radius=0.2, eta=1.0,
               block=64).run(max_iterations=64)




def available(world) -> bool:
    """True if the compiled loop can run on ``world``.

    Parameters
    ----------
    world : FastWorld or World
        The planning world.

    Returns
    -------
    bool
    """
    return _LOOP is not None and isinstance(world, collide.FastWorld) and world.jit


def _tree(X, par, cost, n: int) -> Tree:
    return tree_from_arrays(X[:n], par[:n], cost[:n])


class JitConnect:
    """Sequential RRT-Connect with bridge-test samples and dynamic domain, compiled (see the module docstring).

    Parameters
    ----------
    world : FastWorld
        Obstacles and bounds with compiled checks (local ENU, m).
    start, goal : array_like of 3 float
        Roots of the two trees, m.
    rng : numpy.random.Generator
        The only source of randomness.
    radius : float
        Guaranteed clearance of every edge, m.
    eta : float
        Steer length, m.
    bridge : float
        Fraction of bridge-test samples, 0..1.
    domain_radius : float, optional
        Dynamic-domain radius, m (default ``2 eta``; 0 disables).
    connect_steps : int
        Longest greedy connect run in Steer steps (0 = unlimited, Kuffner's CONNECT).
    capacity : int
        Most nodes per tree (the arrays start at ``initial_capacity`` rows and double when an iteration might
        not fit; the trees do not depend on ``initial_capacity``).
    block : int
        Random draws per block (rows).
    initial_capacity : int
        Rows allocated per tree at the start.

    Attributes
    ----------
    trees : list of 2 Tree
        Start and goal trees (built on demand from the compiled arrays).
    link : tuple of (int, int) or None
        ``(start-tree node, goal-tree node)`` joined by a checked edge once the trees met.
    iterations : int
        Samples used.
    collision_checks : int
        Segments tested.
    """

    def __init__(self, world, start, goal, rng, *, radius: float, eta: float, bridge: float = 0.3,
                 domain_radius: float | None = None, connect_steps: int = 0, capacity: int = 1 << 16,
                 block: int = 1024, initial_capacity: int = 2048):
        self.world = world
        self.rng = rng
        self.block = int(block)
        r = float(radius)
        step = r / 2.0 if r > 0 else 0.05
        rc = conservative_radius(r, step)
        dr = 2.0 * eta if domain_radius is None else float(domain_radius)
        self._bridge = float(bridge)
        self._G, self._F = world.grid(rc)
        self._lo, self._hi = world._lo, world._hi
        self.capacity = int(capacity)
        # most nodes one iteration adds to a tree: the extension and a connect run across the bounds
        diag = float(np.linalg.norm(self._hi - self._lo))
        self._reserve = 2 + int(math.ceil(diag / float(eta))) if connect_steps <= 0 else 2 + int(connect_steps)
        cap = max(1, min(self.capacity, int(initial_capacity)))
        self._prm = np.array([eta, r * r, step, rc * rc, dr if dr > 0 else math.inf,
                              max(2.0 * r, 0.3 * eta), connect_steps, 0.0, 0.0])
        self.X = np.zeros((2, cap, 3))
        self.par = np.full((2, cap), -1, np.int64)
        self.cost = np.zeros((2, cap))
        self.dom = np.full((2, cap), math.inf)
        self.X[0, 0] = start
        self.X[1, 0] = goal
        self.BB = self._boxes(cap)
        for t in (0, 1):
            self.BB[t, 0, :3] = self.BB[t, 0, 3:] = self.X[t, 0]
        self.n = np.ones(2, np.int64)
        self._row = self.block
        self._out = np.zeros(4, np.int64)
        self.iterations = 0
        self.collision_checks = 0
        self.link = None
        self.full = False
        self._trees = None

    def _draw(self) -> None:
        k = self.block
        self._U = self.rng.random((k, 3))
        self._N = self.rng.standard_normal((k, 3))
        self._B = self.rng.random(k) < self._bridge
        self._row = 0

    def run(self, *, deadline=None, max_iterations=None, clock=time.perf_counter) -> bool:
        """Iterate until the trees meet, a tree is full, the deadline or the iteration limit.

        Parameters
        ----------
        deadline : float, optional
            Stop when ``clock()`` reaches it (checked every chunk of at most 256 samples), s.
        max_iterations : int, optional
            Sample limit for this call.
        clock : callable
            Returns seconds.

        Returns
        -------
        bool
            True if the trees met.
        """
        it0 = self.iterations
        chunk = 64
        while self.link is None and not self.full:
            if max_iterations is not None and self.iterations - it0 >= max_iterations:
                break
            if deadline is not None and clock() >= deadline:
                break
            if self._row >= self.block:
                self._draw()
            k = min(chunk, self.block - self._row)
            if max_iterations is not None:
                k = min(k, max_iterations - (self.iterations - it0))
            chunk = min(256, 2 * chunk)
            self._prm[7] = float(self.iterations - self._row)  # tree parity follows the global iteration
            # below the largest capacity the kernel stops (status 3) before an iteration that might not fit
            self._prm[8] = float(self._reserve) if self.X.shape[1] < self.capacity else 0.0
            out = self._out
            self.collision_checks += int(_LOOP(self.X, self.par, self.cost, self.n, self.dom, self._U, self._N,
                                               self._B, self._row, self._row + k, self._lo, self._hi, self._prm,
                                               self._G, self._F, out, self.BB))
            self._trees = None
            used = int(out[1])
            self._row += used
            self.iterations += used
            if out[0] == 1:
                self.link = (int(out[2]), int(out[3]))
            elif out[0] == 2:
                self.full = True
            elif out[0] == 3:
                self._grow()
        return self.link is not None

    @staticmethod
    def _boxes(cap: int) -> np.ndarray:
        """Empty block bounding boxes for ``cap`` rows per tree."""
        BB = np.empty((2, cap // CK.BLOCK + 1, 6))
        BB[:, :, :3] = math.inf
        BB[:, :, 3:] = -math.inf
        return BB

    def _grow(self) -> None:
        """Double the node arrays (at most ``capacity`` rows per tree), keeping every row."""
        old = self.X.shape[1]
        cap = min(self.capacity, 2 * old)
        BB = self._boxes(cap)
        BB[:, :self.BB.shape[1]] = self.BB
        self.BB = BB
        for name, fill in (("X", 0.0), ("par", -1), ("cost", 0.0), ("dom", math.inf)):
            a = getattr(self, name)
            b = np.full((2, cap) + a.shape[2:], fill, a.dtype)
            b[:, :old] = a
            setattr(self, name, b)

    def path(self) -> np.ndarray:
        """The linked route: start-tree branch from the start to the link node, then the goal-tree branch
        from its link node to the goal (every edge checked).

        Returns
        -------
        numpy.ndarray, shape (k, 3)
            Waypoints, local ENU, m (start first, goal last).

        Raises
        ------
        ValueError
            If the trees have not met.
        """
        if self.link is None:
            raise ValueError("the trees have not met")
        rows = []
        for t, j in ((0, self.link[0]), (1, self.link[1])):
            idx = []
            while j >= 0:
                idx.append(j)
                j = int(self.par[t, j])
            rows.append(self.X[t, idx[::-1] if t == 0 else idx])
        return np.vstack(rows)

    @property
    def trees(self) -> list:
        """The start and goal trees as :class:`Tree` objects (built on first access after a change)."""
        if self._trees is None:
            self._trees = [_tree(self.X[t], self.par[t], self.cost[t], int(self.n[t])) for t in (0, 1)]
        return self._trees


if _LOOP is not None:
    _warm_up()
