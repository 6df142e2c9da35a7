"""RRT* (Karaman & Frazzoli 2011), as in the course notes::

    V <- {x_init}; E <- {}
    for i = 1..N:
        x_rand    <- SampleFree
        x_nearest <- Nearest(G, x_rand)
        x_new     <- Steer(x_nearest, x_rand)
        if ObstacleFree(x_nearest, x_new):
            X_near <- Near(G, x_new, min(gamma (log card V / card V)^(1/d), eta))
            V <- V U {x_new}
            x_min <- x_nearest;  c_min <- Cost(x_nearest) + c(Line(x_nearest, x_new))
            foreach x_near in X_near:                                   # choose parent
                if CollisionFree(x_near, x_new) and Cost(x_near) + c(Line(x_near, x_new)) < c_min:
                    x_min <- x_near;  c_min <- Cost(x_near) + c(Line(x_near, x_new))
            E <- E U {(x_min, x_new)}
            foreach x_near in X_near:                                   # rewire
                if CollisionFree(x_new, x_near) and Cost(x_new) + c(Line(x_new, x_near)) < Cost(x_near):
                    x_parent <- Parent(x_near)
                    E <- E \\ {(x_parent, x_near)} U {(x_new, x_near)}
                    (propagate the cost decrease to every descendant of x_near)

gamma follows Karaman & Frazzoli: gamma > gamma* = 2 (1 + 1/d)^(1/d) (mu(X_free) / zeta_d)^(1/d), with
mu(X_free) estimated by Monte Carlo (rng) and gamma = rewire_factor * gamma*.  Once a solution of cost c
exists, samples are drawn from the informed set (prolate hyperspheroid with foci x_init, x_goal and
transverse diameter c + goal_radius) and mu is replaced by the smaller of mu(X_free) and the informed
set's volume (Gammell et al. 2014).

Practical details: with ``rewire_before_solution=False`` the tree grows as a plain RRT (no Near /
choose-parent / rewire) until the first solution, which finds it several times sooner; the RRT* steps then
rewire the tree around every new node.  By default (``plan(..., bidirectional=True)``) the first solution
comes from a compiled sequential RRT-Connect (``connect_jit.JitConnect``; without numba the batched
``connect.BatchConnect``) whose merged tree RRT* adopts (see first_solution.py).

Vectorisation: SampleFree / Nearest / Steer / ObstacleFree are done for ``prefetch`` iterations at once
(one nearest-neighbour query and one ``segments_free`` call per batch; Nearest sees the tree as it was when
the batch was drawn, see :meth:`RRTStar._prefetch`; ``prefetch=1`` gives the strictly sequential loop).
The collision checks of the Near set are batched into one numpy call for every candidate that could be a
better parent than x_nearest or could be rewired through x_new; a candidate that cannot improve on the
current cost is never checked (lazy, as OMPL's delayed collision checking).
"""
from __future__ import annotations

import math

import numpy as np

from .first_solution import FirstSolution
from .rrt import RRT, steer
from .sampling import unit_ball_volume

__all__ = ["RRTStar", "gamma_star", "near_radius"]


def gamma_star(free_volume: float, d: int = 3) -> float:
    """gamma*_RRT* = 2 (1 + 1/d)^(1/d) (mu(X_free) / zeta_d)^(1/d).

    Karaman & Frazzoli 2011, Theorem 38.

    Parameters
    ----------
    free_volume : float
        Lebesgue measure of the free space ``mu(X_free)``, m^d.
    d : int
        Dimension.

    Returns
    -------
    float
        gamma*, m.
    """
    return 2.0 * (1.0 + 1.0 / d) ** (1.0 / d) * (free_volume / unit_ball_volume(d)) ** (1.0 / d)


def near_radius(n: int, gamma: float, eta: float, d: int = 3) -> float:
    """min(gamma (log n / n)^(1/d), eta); eta for n < 2.

    Parameters
    ----------
    n : int
        Number of tree nodes.
    gamma : float
        RRT* constant, m.
    eta : float
        Steer length, m.
    d : int
        Dimension.

    Returns
    -------
    float
        Near-neighbour radius, m.
    """
    if n < 2:
        return float(eta)
    return min(gamma * (math.log(n) / n) ** (1.0 / d), float(eta))


class RRTStar(FirstSolution, RRT):
    """RRT* with informed sampling, lazy batched collision checks and an optional RRT-Connect start.

    See the module docstring for the algorithm.  Keyword arguments not listed are those of :class:`RRT`.

    Parameters
    ----------
    world, start, goal, rng
        As :class:`RRT`.
    rewire_factor : float
        ``gamma = rewire_factor * gamma*``.
    informed : bool
        Sample the informed set once a solution exists.
    free_volume : float, optional
        ``mu(X_free)``, m^3; default a Monte-Carlo estimate with ``mc_samples`` samples from ``rng``.
    mc_samples : int
        Samples of that estimate.
    rewire_before_solution : bool
        False: plain RRT extensions until the first solution.
    prefetch : int
        Iterations whose SampleFree/Nearest/Steer/ObstacleFree are batched (1 = sequential).
    lattice_cells : int
        Size of the coarse lattice of :func:`grid_seed.lattice_path` tried by :meth:`explore_bidirectional`
        when RRT-Connect has not met after ``connect_first_iterations`` samples (0 disables it).
    connect_first_iterations : int
        RRT-Connect samples before the lattice search (numpy :class:`connect.BatchConnect`).
    jit_first_iterations : int
        The same for the compiled :class:`connect_jit.JitConnect` (used when the world is a
        :class:`collide.FastWorld` with numba), or the iteration limit if smaller.
    enrich_fraction : float
        Largest fraction of the time left after the compiled RRT-Connect's first solution that the numpy
        search of ``FirstSolution._enrich`` may use.
    lattice_variants : sequence of (int, float)
        ``(cells, heuristic weight)`` of each certified lattice route (:func:`lattice_jit.lattice_route`,
        with numba) that seeds the post-processing.
    **kw
        Passed to :class:`RRT` (``radius``, ``eta``, ``goal_radius``, ``goal_bias``, ...).

    Attributes
    ----------
    rewires : int
        Rewires done.
    seed_paths : list of numpy.ndarray
        Alternative first routes (the RRT-Connect branch and the lattice route) for the post-processing to
        polish, m.
    last_radius : float
        Near radius of the last iteration, m.
    """
    name = "rrt_star"

    def __init__(self, world, start, goal, rng, *, rewire_factor: float = 1.1, informed: bool = True,
                 free_volume: float | None = None, mc_samples: int = 2000, rewire_before_solution: bool = True,
                 prefetch: int = 16, lattice_cells: int = 12000, connect_first_iterations: int = 252,
                 jit_first_iterations: int = 20000, enrich_fraction: float = 0.25,
                 lattice_variants=((20000, 1.3), (40000, 1.15)), **kw):
        super().__init__(world, start, goal, rng, **kw)
        self.lattice_cells = int(lattice_cells)
        self.connect_first_iterations = int(connect_first_iterations)
        self.jit_first_iterations = int(jit_first_iterations)
        self.enrich_fraction = float(enrich_fraction)
        self.lattice_variants = tuple((int(c), float(w)) for c, w in lattice_variants)
        self.rewire_before_solution = bool(rewire_before_solution)
        self.d = 3
        self.rewire_factor = float(rewire_factor)
        self.informed = bool(informed)
        self._free_volume = float(free_volume) if free_volume is not None else None
        self._mc_samples = int(mc_samples)
        self.rewires = 0
        self.last_radius = self.eta
        self.prefetch = int(prefetch)
        self._queue: list = []
        self.seed_paths: list = []

    @property
    def free_volume(self) -> float:
        """``mu(X_free)``, m^3: the given value, else a Monte-Carlo estimate drawn from ``rng`` when first
        needed (after the first solution, so it does not delay it)."""
        if self._free_volume is None:
            self._free_volume = float(self.world.free_volume_mc(self.rng, self._mc_samples, self.radius))
        return self._free_volume

    @property
    def gamma_free(self) -> float:
        """``rewire_factor * gamma*`` for the free volume, m."""
        return self.rewire_factor * gamma_star(self.free_volume, self.d)

    # ------------------------------------------------------------------ informed set
    def c_informed(self) -> float:
        """Transverse diameter of the informed set (inf before the first solution)."""
        if not self.informed:
            return math.inf
        c = min(self.best_cost(), self.c_known)
        return c + self.goal_radius if math.isfinite(c) else math.inf

    def gamma(self) -> float:
        """RRT* constant for the current informed set: ``rewire_factor * gamma*(min(mu_free, mu_informed))``.

        Returns
        -------
        float
            m.
        """
        c = self.c_informed()
        if not math.isfinite(c):
            return self.gamma_free
        mu = min(self.free_volume, self.sampler.informed_volume(c))
        return self.rewire_factor * gamma_star(mu, self.d)

    def near_radius(self, n: int | None = None) -> float:
        """Near-neighbour radius :func:`near_radius` for ``n`` nodes with the current :meth:`gamma`.

        Parameters
        ----------
        n : int, optional
            Node count; default the tree's.

        Returns
        -------
        float
            m.
        """
        return near_radius(self.tree.n if n is None else n, self.gamma(), self.eta, self.d)

    # ------------------------------------------------------------------ one iteration
    def _prefetch(self) -> None:
        """Batched SampleFree / Nearest / Steer / ObstacleFree for the next ``prefetch`` iterations: one
        vectorised nearest-neighbour query and one vectorised ``segments_free`` call for the whole batch.
        Nearest is taken in the tree as it is when the batch is drawn (nodes added later in the batch are
        not candidates for Nearest, but they are for Near / choose-parent / rewire); x_new is therefore
        always steered from a tree node along a checked edge."""
        k = self.prefetch
        c = self.c_informed()
        Xr = np.array([self.sampler.sample(c) for _ in range(k)])
        tree = self.tree
        idx, d = tree.nn.nearest_many(Xr)
        s = np.minimum(1.0, self.eta / np.where(d > 0, d, 1.0))
        A = tree.X[idx]
        Xn = A + (Xr - A) * s[:, None]
        L = d * s
        ok = d > 1e-12
        fr = np.zeros(k, bool)
        if ok.any():
            fr[ok] = self.world.segments_free(A[ok], Xn[ok], self.radius)
        self.collision_checks += int(ok.sum())
        self._queue = list(zip(idx.tolist(), Xn, L.tolist(), (ok & fr).tolist()))
        self._queue.reverse()

    def iterate(self) -> int:
        """One RRT* iteration: extend, choose parent among the Near set, rewire.

        Before the first solution with ``rewire_before_solution=False``, a plain RRT iteration.

        Returns
        -------
        int
            Index of the new node, or -1.
        """
        if not self.rewire_before_solution and not self.goal_nodes:
            return RRT.iterate(self)  # exploration phase: plain RRT extension until the first solution
        self.iterations += 1
        tree, world = self.tree, self.world
        if self.prefetch > 1:
            if not self._queue:
                self._prefetch()
            i_nearest, x_new, L, free = self._queue.pop()
            if not free:
                return -1
        else:
            x_rand = self.sampler.sample(self.c_informed())
            i_nearest, d = tree.nn.nearest(x_rand)
            if d <= 1e-12:
                return -1
            x_nearest = tree.X[i_nearest]
            x_new, L = steer(x_nearest, x_rand, self.eta)
            self.collision_checks += 1
            if not world.segments_free(x_nearest, x_new, self.radius)[0]:
                return -1
        r = self.near_radius(tree.n)
        self.last_radius = r
        near = tree.nn.near(x_new, r)
        near = near[near != i_nearest]
        x_min = i_nearest
        c_min = tree.cost[i_nearest] + L
        if near.size:
            D = tree.X[near] - x_new
            dn = np.sqrt(np.einsum("ij,ij->i", D, D))
            c_near = tree.cost[near] + dn
            # one vectorised check for every candidate that could matter: a better parent than x_nearest
            # (c_near < c_min) or a node that x_new could rewire (c_min + dn < cost(x_near), c_min being an
            # upper bound of the chosen parent's cost); the others are never checked (lazy, like OMPL's
            # delayed collision checking)
            c_near_old = tree.cost[near]
            cand = np.flatnonzero((c_near < c_min - 1e-12) | (c_min + dn < c_near_old - 1e-12))
            free = np.zeros(near.size, bool)
            checked = np.zeros(near.size, bool)
            checked[cand] = True
            if cand.size:
                self.collision_checks += cand.size
                free[cand] = world.segments_free(tree.X[near[cand]], x_new, self.radius)
                ok = np.flatnonzero(free & (c_near < c_min - 1e-12))
                if ok.size:  # choose parent
                    k = ok[np.argmin(c_near[ok])]
                    x_min, c_min = int(near[k]), float(c_near[k])
        i_new = tree.add(x_new, x_min, c_min)
        self._register(i_new)
        if near.size:
            # rewire: x_new becomes the parent of x_near if that is cheaper (edges are symmetric)
            c_via = c_min + dn
            rew = np.flatnonzero((c_via < c_near_old - 1e-12) & (near != x_min))
            if rew.size:
                todo = rew[~checked[rew]]  # possible only when choose-parent lowered c_min
                if todo.size:
                    self.collision_checks += todo.size
                    free[todo] = world.segments_free(tree.X[near[todo]], x_new, self.radius)
                for k in rew[free[rew]]:
                    j = int(near[k])
                    if c_via[k] < tree.cost[j] - 1e-12:  # cost may have dropped through an earlier rewire
                        tree.set_parent(j, i_new)
                        self.rewires += 1
                if self.goal_nodes:
                    self._best_goal = -2
        return i_new
