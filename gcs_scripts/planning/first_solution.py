"""The first solution of :class:`rrt_star.RRTStar` (:class:`FirstSolution`, a mixin): compiled RRT-Connect,
the numpy batched RRT-Connect and the coarse lattice route, and the merged tree RRT* adopts.

With numba (the world a :class:`collide.FastWorld`) the compiled sequential RRT-Connect
(:class:`connect_jit.JitConnect`) finds the first solution; its trees are thin and its route often crooked,
so the numpy search (:class:`connect.BatchConnect` for ``connect_first_iterations`` samples, the lattice route
where it did not link) then runs once, its trees are merged into the RRT-Connect ones and both first routes
are kept in ``seed_paths`` for the post-processing to polish.  Without numba the numpy search alone finds it.
"""
from __future__ import annotations

import time as _time

import numpy as np

from . import connect_jit, lattice_jit
from .connect import BatchConnect, merge_trees, reroot
from .grid_seed import lattice_path
from .shortcut import _resample

__all__ = ["FirstSolution"]


class FirstSolution:
    """Mixin of :class:`rrt_star.RRTStar`: :meth:`explore_bidirectional` and its helpers.

    Uses the planner's ``world``, ``start``, ``goal``, ``rng``, ``radius``, ``eta``, ``goal_radius``,
    ``lattice_cells``, ``connect_first_iterations``, ``jit_first_iterations``, ``enrich_fraction``, ``iterations``,
    ``collision_checks``, and sets ``tree``, ``goal_nodes``, ``t_first`` and ``seed_paths``.
    """

    def explore_bidirectional(self, *, deadline=None, max_iterations=None, clock=None, t0=None) -> bool:
        """Find the first solution and adopt it as the tree.

        With numba (the world a :class:`collide.FastWorld`): the compiled sequential RRT-Connect
        (:class:`connect_jit.JitConnect`) for ``jit_first_iterations`` samples (the lattice route if it has not
        met by then, then RRT-Connect until the deadline); after the first solution :meth:`_enrich` adds the
        numpy search's wider trees and routes.  Without numba: :meth:`_batch_search` (BatchConnect for
        ``connect_first_iterations`` samples, the lattice route, BatchConnect until the deadline).  The merged
        tree is re-rooted at the start and adopted.

        Parameters
        ----------
        deadline : float, optional
            Stop when ``clock()`` reaches it, s.
        max_iterations : int, optional
            Iteration limit of the RRT-Connect search.
        clock : callable, optional
            Returns seconds (default ``time.perf_counter``).
        t0 : float, optional
            Reference for ``t_first``, ``clock()`` seconds.

        Returns
        -------
        bool
            :attr:`solved` (False also if the goal itself is not clear).
        """
        clock = clock or _time.perf_counter
        t0 = clock() if t0 is None else t0
        if self.solved or not self.world.points_clear(self.goal, self.radius)[0]:
            return self.solved
        if connect_jit.available(self.world):
            jc = connect_jit.JitConnect(self.world, self.start, self.goal, self.rng, radius=self.radius,
                                        eta=self.eta)
            lim = self.jit_first_iterations if max_iterations is None else min(self.jit_first_iterations,
                                                                                  max_iterations)
            ok = jc.run(deadline=deadline, max_iterations=lim, clock=clock)
            by_lattice = False
            t_found = None
            if not ok and self.lattice_cells > 0 and (deadline is None or clock() < deadline):
                # rare: a long search (or an exhausted iteration limit); try the lattice route
                routes = self._lattice_routes(deadline, clock)
                P = routes[0] if routes else None
                if P is not None:
                    t_found = clock()  # the route is in hand
                    jc.link = (self._hang(jc.trees[0], P), 0)
                    ok = by_lattice = True
            if not ok:
                ok = jc.run(deadline=deadline, clock=clock,
                            max_iterations=None if max_iterations is None else max_iterations - jc.iterations)
            self.iterations += jc.iterations
            self.collision_checks += jc.collision_checks
            if not ok:
                return False
            if t_found is None:
                jc.path()  # the first solution: both branches and the link edge, all checked
                t_found = clock()
            # the first solution exists from here on; what follows builds the tree RRT* continues on
            self.t_first = t_found - t0
            self.tree = reroot(jc.trees[0], jc.trees[1], jc.link)
            self._find_goal_nodes()
            left = None if max_iterations is None else max(0, max_iterations - self.iterations)
            if by_lattice:
                self.seed_paths = [self.best_path()]
            else:
                self._enrich(jc, deadline, left, clock)
            return True
        bi, ok, _ = self._batch_search(deadline, max_iterations, clock)
        if not ok:
            return False
        self.tree = reroot(bi.trees[0], bi.trees[1], bi.link)
        self._find_goal_nodes()
        self.t_first = clock() - t0
        return True

    def _batch_search(self, deadline, max_iterations, clock):
        """The numpy first-solution search: :class:`BatchConnect` for ``connect_first_iterations`` samples,
        then the coarse lattice route hung between its two trees (link ``(last route node, goal root)``), then
        BatchConnect until the deadline.  Returns ``(bi, linked, lattice used)``."""
        bi = BatchConnect(self.world, self.start, self.goal, self.rng, radius=self.radius, eta=self.eta)

        def search(limit):
            lim = limit if max_iterations is None else max(0, min(limit, max_iterations - bi.iterations))
            return bi.run(deadline=deadline, max_iterations=lim, clock=clock)

        ok = search(self.connect_first_iterations)
        lattice = None
        if not ok and self.lattice_cells > 0 and (deadline is None or clock() < deadline):
            lattice = lattice_path(self.world, self.start, self.goal, self.radius, n_cells=self.lattice_cells,
                                   deadline=deadline, clock=clock)
        if lattice is None and not ok:
            ok = search(1 << 62)
        self.iterations += bi.iterations
        self.collision_checks += bi.collision_checks
        if lattice is not None:
            # hang the lattice route (checked edges, resampled to <= eta) from the start tree's root and join
            # its last vertex (the goal) to the goal tree's root: the merged tree keeps both trees' nodes
            bi.link = (self._hang(bi.trees[0], lattice), 0)
            ok = True
        return bi, ok, lattice is not None

    def _hang(self, Ts, route) -> int:
        """Hang ``route`` (start ... goal, checked edges; resampled to <= eta) from Ts's root, without its last
        vertex (the goal, the goal tree's root).  Returns the last node added (0 if none)."""
        P = _resample(np.asarray(route, float), self.eta)
        ia = 0
        for x in P[1:-1]:
            ia = Ts.add(x, ia, Ts.cost[ia] + float(np.linalg.norm(x - Ts.X[ia])))
        return ia

    def _enrich(self, jc, deadline, max_iterations, clock) -> None:
        """After the compiled RRT-Connect's first solution (fast, but its trees are thin and its route often
        crooked), within a fraction ``enrich_fraction`` of the time left: the coarse lattice route (often in
        the cheapest homotopy class), then :class:`BatchConnect` for ``connect_first_iterations`` samples
        (wider trees).  The lattice route is hung from the start as an extra branch ending inside the goal
        ball, BatchConnect's trees are merged into the RRT-Connect ones (shared roots, :func:`merge_trees`)
        before the re-rooting, and every first route goes to :attr:`seed_paths` for the post-processing to
        polish (they may lie in different homotopy classes)."""
        seeds = [self.best_path()]
        # a loaded machine leaves little of the budget after the first solution; the post-processing needs it
        cap = None if deadline is None else clock() + self.enrich_fraction * max(0.0, deadline - clock())
        lats = self._lattice_routes(cap, clock)
        bi = BatchConnect(self.world, self.start, self.goal, self.rng, radius=self.radius, eta=self.eta)
        lim = self.connect_first_iterations if max_iterations is None else min(self.connect_first_iterations,
                                                                             max_iterations)
        if cap is None or clock() < cap:
            bi.run(deadline=cap, max_iterations=lim, clock=clock)
        self.iterations += bi.iterations
        self.collision_checks += bi.collision_checks
        if bi.link is not None:
            ia, jb = bi.link
            seeds.append(np.vstack([bi.trees[0].path_to(ia), bi.trees[1].path_to(jb)[::-1]]))
        ends = []
        for lat in lats:
            seeds.append(np.asarray(lat, float))
            ends.append(self._hang(bi.trees[0], lat))
        n0 = jc.trees[0].n
        Ts = merge_trees(jc.trees[0], bi.trees[0])
        Tg = merge_trees(jc.trees[1], bi.trees[1])
        self.tree = reroot(Ts, Tg, jc.link)
        for ia in ends:
            # complete the lattice branch inside the goal ball (its last edge, to the goal, is checked)
            T = self.tree
            i = ia + n0 - 1 if ia > 0 else 0
            v = T.X[i] - self.goal
            dv = float(np.linalg.norm(v))
            if dv > self.goal_radius:
                q = self.goal + v * (0.5 * self.goal_radius / dv)
                T.add(q, i, T.cost[i] + float(np.linalg.norm(q - T.X[i])))
        self.seed_paths = sorted(seeds, key=lambda P: float(np.linalg.norm(np.diff(P, axis=0), axis=1).sum()))
        self._find_goal_nodes()

    def _lattice_routes(self, deadline, clock) -> list:
        """Lattice routes (start ... goal, every edge clear by ``radius``) that seed the post-processing:
        with numba the certified fine lattices of :func:`lattice_jit.lattice_route`, one per
        ``(cells, heuristic weight)`` of ``lattice_variants`` (different weights often end in different
        homotopy classes; the variants after one without a route are skipped, as a passage finer than that lattice
        usually defeats the next too), else the coarse :func:`grid_seed.lattice_path`; none with
        ``lattice_cells`` 0."""
        if self.lattice_cells <= 0:
            return []
        if not lattice_jit.available(self.world):
            P = lattice_path(self.world, self.start, self.goal, self.radius, n_cells=self.lattice_cells,
                             deadline=deadline, clock=clock)
            return [] if P is None else [P]
        out = []
        for cells, hw in self.lattice_variants:
            if deadline is not None and clock() >= deadline:
                break
            P = lattice_jit.lattice_route(self.world, self.start, self.goal, self.radius, n_cells=int(cells),
                                          h_weight=float(hw), max_expansions=int(cells) // 2, deadline=deadline,
                                          clock=clock)
            if P is None:
                break  # no route on this lattice: a passage finer than the lattices (a slot); do not refine
            if not any(len(P) == len(Q) and np.array_equal(P, Q) for Q in out):
                out.append(P)
        return out

    def _find_goal_nodes(self) -> None:
        d = np.linalg.norm(self.tree.X[:self.tree.n] - self.goal, axis=1)
        self.goal_nodes = [int(i) for i in np.flatnonzero(d <= self.goal_radius)]
        self._best_goal = -2
