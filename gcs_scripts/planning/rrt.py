"""RRT (LaValle & Kuffner 1998), as in the course notes::

    V <- {x_init}; E <- {}
    for i = 1..N:
        x_rand    <- SampleFree
        x_nearest <- Nearest(G, x_rand)
        x_new     <- Steer(x_nearest, x_rand)
        if ObstacleFree(x_nearest, x_new):
            V <- V U {x_new};  E <- E U {(x_nearest, x_new)}
    return G

Practice added on top: goal biasing (x_rand = x_goal with probability ``goal_bias``) and informed
sampling once a solution exists (only used by RRT*, see ``rrt_star.py``).  SampleFree draws batches of
samples in the bounds; with ``filter_samples`` only those with clearance >= radius are kept (one
vectorised test per batch).  By default samples inside obstacles are kept: Steer truncates towards them
and ObstacleFree rejects colliding edges, and such samples help to pull the tree into narrow passages.
"""
from __future__ import annotations

import math
import time

import numpy as np

from .sampling import Sampler
from .tree import Tree

__all__ = ["RRT", "steer"]


def steer(x_from: np.ndarray, x_to: np.ndarray, eta: float) -> tuple[np.ndarray, float]:
    """Point at most ``eta`` from x_from on the segment towards x_to, and its distance from x_from.

    Parameters
    ----------
    x_from, x_to : numpy.ndarray, shape (3,)
        Segment start and target, local ENU, m.
    eta : float
        Maximum step, m.

    Returns
    -------
    x_new : numpy.ndarray, shape (3,)
        ``x_to`` (a copy) if within ``eta``, else the point at distance ``eta``.
    length : float
        ``|x_new - x_from|``, m.
    """
    d = x_to - x_from
    L = math.sqrt(float(d @ d))
    if L <= eta:
        return x_to.copy(), L
    return x_from + d * (eta / L), eta


class RRT:
    """Rapidly-exploring random tree in a :class:`sitl.world.World`.

    ``radius`` is the clearance every tree edge is guaranteed to keep (default: the world's safety radius);
    ``eta`` the steer length (default: world.max_edge).

    Parameters
    ----------
    world : World
        Obstacles and bounds (local ENU, m).
    start, goal : array_like of 3 float
        Root of the tree and goal centre, m.
    rng : numpy.random.Generator
        The only source of randomness.
    radius : float, optional
        Guaranteed clearance of every edge, m.
    eta : float, optional
        Steer length, m.
    goal_radius : float, optional
        A node within this distance of ``goal`` is a solution, m (default world.goal_radius).
    goal_bias : float
        Probability of sampling the goal.
    capacity : int
        Initial tree capacity.
    filter_samples : bool
        Keep only samples with clearance >= radius (see the module docstring).

    Attributes
    ----------
    tree : Tree
        The search tree.
    iterations : int
        Iterations run.
    collision_checks : int
        Edges tested.
    goal_nodes : list of int
        Nodes inside the goal ball.
    t_first : float or None
        Seconds from ``t0`` to the first solution (set by :meth:`run`).
    c_known : float
        Cost of the best known solution, m (may come from post-processing).
    """

    name = "rrt"

    def __init__(self, world, start, goal, rng: np.random.Generator, *, radius: float | None = None,
                 eta: float | None = None, goal_radius: float | None = None, goal_bias: float = 0.05,
                 capacity: int = 8192, filter_samples: bool = False):
        self.world = world
        self.start = np.asarray(start, float).reshape(3)
        self.goal = np.asarray(goal, float).reshape(3)
        self.radius = world.safety_radius if radius is None else float(radius)
        self.eta = world.max_edge if eta is None else float(eta)
        self.goal_radius = world.goal_radius if goal_radius is None else float(goal_radius)
        self.rng = rng
        r = self.radius
        self.sampler = Sampler(world.lo, world.hi, self.start, self.goal, rng, goal_bias=goal_bias,
                               free_fn=(lambda P: world.points_clear(P, r)) if filter_samples else None)
        self.tree = Tree(self.start, capacity)
        self.iterations = 0
        self.collision_checks = 0  # number of edges tested
        self.goal_nodes: list[int] = []
        self.t_first: float | None = None  # seconds since run() started (set by run)
        self.c_known = math.inf  # cost of the best known solution (may come from outside, e.g. post-processing)
        self._best_goal = -1
        if np.linalg.norm(self.start - self.goal) <= self.goal_radius:
            self.goal_nodes.append(0)
            self._best_goal = 0

    # ------------------------------------------------------------------ primitives (notes' names)
    def sample_free(self) -> np.ndarray:
        """SampleFree: one sample in the bounds (goal-biased; not informed).

        Returns
        -------
        numpy.ndarray, shape (3,)
            Local ENU, m.
        """
        return self.sampler.sample(math.inf)

    def nearest(self, x) -> tuple[int, float]:
        """Nearest: the tree node nearest to x.

        Parameters
        ----------
        x : array_like of 3 float
            Query point, m.

        Returns
        -------
        index : int
        distance : float
            m.
        """
        return self.tree.nn.nearest(x)

    def obstacle_free(self, a, b) -> bool:
        """ObstacleFree: is the segment a -> b clear by :attr:`radius` (counts one collision check)?

        Parameters
        ----------
        a, b : array_like of 3 float
            Segment end points, local ENU, m.

        Returns
        -------
        bool
        """
        self.collision_checks += 1
        return bool(self.world.segments_free(a, b, self.radius)[0])

    def _register(self, i: int) -> None:
        if np.linalg.norm(self.tree.X[i] - self.goal) <= self.goal_radius:
            self.goal_nodes.append(i)
            self._best_goal = -2  # recompute lazily

    # ------------------------------------------------------------------ one iteration
    def iterate(self) -> int:
        """One RRT iteration.  Returns the index of the new node or -1."""
        self.iterations += 1
        x_rand = self.sample_free()
        i_nearest, d = self.nearest(x_rand)
        if d <= 1e-12:
            return -1
        x_nearest = self.tree.X[i_nearest]
        x_new, L = steer(x_nearest, x_rand, self.eta)
        if not self.obstacle_free(x_nearest, x_new):
            return -1
        i = self.tree.add(x_new, i_nearest, self.tree.cost[i_nearest] + L)
        self._register(i)
        return i

    # ------------------------------------------------------------------ solutions
    def best_goal_node(self) -> int:
        """The cheapest node inside the goal ball.

        Returns
        -------
        int
            Node index, -1 if not solved.
        """
        if self._best_goal == -2:
            g = np.asarray(self.goal_nodes, np.int64)
            self._best_goal = int(g[np.argmin(self.tree.cost[g])])
        return self._best_goal

    @property
    def solved(self) -> bool:
        """True once a node lies inside the goal ball."""
        return bool(self.goal_nodes)

    def best_cost(self) -> float:
        """Cost-to-come of the best goal node.

        Returns
        -------
        float
            m; inf if not solved.
        """
        i = self.best_goal_node()
        return float(self.tree.cost[i]) if i >= 0 else math.inf

    def best_path(self):
        """The tree path to the best goal node.

        Returns
        -------
        numpy.ndarray, shape (k, 3) or None
            Waypoints start first, local ENU, m; None if not solved.
        """
        i = self.best_goal_node()
        return self.tree.path_to(i) if i >= 0 else None

    def run(self, *, max_iterations: int | None = None, deadline: float | None = None,
            stop_when_solved: bool = False, clock=time.perf_counter, t0: float | None = None) -> bool:
        """Iterate until max_iterations, the deadline (a ``clock()`` value) or (optionally) the first
        solution.  ``t_first`` is measured from ``t0`` (default: now).  Returns ``solved``.

        Parameters
        ----------
        max_iterations : int, optional
            Iterations to run in this call.
        deadline : float, optional
            Stop when ``clock()`` reaches it, s.
        stop_when_solved : bool
            Stop at the first solution.
        clock : callable
            Returns seconds (default ``time.perf_counter``).
        t0 : float, optional
            Reference for ``t_first``, ``clock()`` seconds.

        Returns
        -------
        bool
            :attr:`solved`.
        """
        t0 = clock() if t0 is None else t0
        it0 = self.iterations
        while True:
            if max_iterations is not None and self.iterations - it0 >= max_iterations:
                break
            if deadline is not None and clock() >= deadline:
                break
            self.iterate()
            if self.t_first is None and self.goal_nodes:
                self.t_first = clock() - t0
                if stop_when_solved:
                    break
        return self.solved
