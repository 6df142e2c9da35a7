"""Bidirectional exploration (RRT-Connect, Kuffner & LaValle 2000) used to find the first solution fast.

Two trees grow from x_init and x_goal; each iteration extends one tree one Steer step towards x_rand and
then greedily "connects" the other tree towards the new node (a straight run of eta-steps, all checked in
one vectorised call, keeping the free prefix).  When the trees meet, the union of both trees plus the
connecting edge is a spanning tree of checked edges; :func:`reroot` turns it into a single tree rooted at
x_init, which RRT* then keeps growing and rewiring.
"""
from __future__ import annotations

import time

import numpy as np

from .connect_seq import RRTConnect  # noqa: F401  (re-exported: the sequential reference)
from .tree import Tree, tree_from_arrays

__all__ = ["RRTConnect", "BatchConnect", "merge_trees", "reroot"]


class BatchConnect:
    """Batched bidirectional RRT-Connect: the fast first-solution search that feeds RRT*.

    Each round draws ``batch`` samples x_rand (uniform in the bounds; a fraction ``bridge`` of them from the
    bridge test, see :meth:`_bridge`) and, for both trees at once,

    * Extend: Nearest (one vectorised KD/brute-force query for the whole batch), Steer with eta,
      ObstacleFree (one vectorised ``segments_free`` call for the whole batch), add the free x_new;
    * Connect: for every node just added to one tree, a greedy straight run from the other tree's nearest
      node towards it in eta steps (at most ``connect_steps`` steps; all steps of all runs are checked in one
      vectorised call; the free prefix of each run is added to that tree).  A run that reaches its target
      links the trees.

    Dynamic domain (Yershova et al. 2005): a node whose extension collided gets the domain radius
    ``domain_radius`` (default 2 eta); a sample farther than that from its nearest node is rejected for that
    tree (it costs one nearest-neighbour query, no collision check).  Boundary nodes then stop absorbing
    the samples of their large Voronoi regions, which concentrates the extensions at the frontier
    (corridors, windows).  To keep the number of checked extensions per round, ``oversample`` x the
    uniform samples are drawn and at most ``batch`` per tree are kept.

    Within a round Nearest uses the trees as they were at the start of the round (the usual "batch" or
    "parallel" RRT relaxation); every added edge is still checked by ObstacleFree, so the merged tree
    (:func:`reroot`) only holds collision-free edges.  One round counts as ``batch`` iterations.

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
    batch : int
        Samples per full round.
    connect_steps : int
        Longest greedy connect run, in eta steps.
    bridge : float
        Fraction of the samples drawn by the bridge test, 0..1.
    domain_radius : float, optional
        Dynamic-domain radius of a node whose extension collided, m (default ``2 eta``; 0 disables).
    oversample : int
        Uniform samples drawn per kept sample when the dynamic domain is on.
    extend_steps : int
        Steer steps per extension run.

    Attributes
    ----------
    trees : list of 2 Tree
        The start tree and the goal tree.
    iterations : int
        Iterations (samples) used.
    collision_checks : int
        Segments tested.
    link : tuple of (int, int) or None
        ``(node in start tree, node in goal tree)`` once the trees met.
    """

    def __init__(self, world, start, goal, rng, *, radius: float, eta: float, batch: int = 48,
                 connect_steps: int = 4, bridge: float = 0.5, domain_radius: float | None = None,
                 oversample: int = 3, extend_steps: int = 1):
        self.world = world
        self.radius = float(radius)
        self.eta = float(eta)
        self.start = np.asarray(start, float)
        self.goal = np.asarray(goal, float)
        self.rng = rng
        self.batch = int(batch)
        self.connect_steps = int(connect_steps)
        self.extend_steps = max(1, int(extend_steps))
        self.bridge = float(bridge)
        self.lo, self.hi = world.lo, world.hi
        self.trees = [Tree(self.start), Tree(self.goal)]
        self.batch0 = 4
        self.resume_batch = True  # a later run() call continues with the batch size reached so far
        self._cur = 0
        self.domain_radius = 2.0 * self.eta if domain_radius is None else float(domain_radius)
        self.oversample = max(1, int(oversample)) if self.domain_radius > 0 else 1
        self._dom = [np.full(256, np.inf), np.full(256, np.inf)]
        self.iterations = 0
        self.collision_checks = 0
        self.link = None  # (node in start tree, node in goal tree)

    def _uniform(self, k: int) -> np.ndarray:
        return self.lo + self.rng.random((k, 3)) * (self.hi - self.lo)

    def _bridge(self, k: int) -> np.ndarray:
        """Bridge test (Hsu et al. 2003): midpoints of pairs (x, x + N(0, sigma^2)) whose two end points
        both collide while the midpoint is free - samples concentrated in narrow passages (windows, slots,
        gaps in walls).  Rejected pairs yield nothing, so this returns 0..k points."""
        sigma = max(2.0 * self.radius, 0.3 * self.eta)
        A = self._uniform(k)
        B = A + self.rng.standard_normal((k, 3)) * sigma
        M = 0.5 * (A + B)
        w, r = self.world, self.radius
        both = ~w.points_clear(np.vstack([A, B]), r)
        cand = np.flatnonzero(both[:k] & both[k:])
        if cand.size == 0:
            return M[:0]
        return M[cand[w.points_clear(M[cand], r)]]

    def _domain(self, t: int) -> np.ndarray:
        T = self.trees[t]
        dom = self._dom[t]
        if len(dom) < T.n:
            dom = np.concatenate([dom, np.full(max(T.n - len(dom), len(dom)), np.inf)])
            self._dom[t] = dom
        return dom

    def _extend(self, t: int, Xr: np.ndarray, cap: int) -> list[int]:
        """Extend tree t towards the samples Xr (at most ``cap`` of them survive the dynamic domain test):
        a run of up to ``extend_steps`` Steer steps from x_nearest towards each sample, all steps checked in
        one vectorised call, the free prefix added.  Returns the tip (last node added) of every run."""
        T = self.trees[t]
        idx, d = T.nn.nearest_many(Xr)
        dom = self._domain(t)
        m = (d > 1e-9) & (d <= dom[idx])  # dynamic domain: reject samples outside x_nearest's domain
        m[np.flatnonzero(m)[cap:]] = False
        if not m.any():
            return []
        idx, d, Xr = idx[m], d[m], Xr[m]
        eta = self.eta
        k = np.minimum(np.maximum(1, np.ceil(d / eta - 1e-9).astype(np.int64)), self.extend_steps)
        run = np.repeat(np.arange(len(idx)), k)
        stp = np.arange(len(run)) - (np.cumsum(k) - k)[run] + 1
        A = T.X[idx]
        V = (Xr - A) / d[:, None]
        f1 = np.minimum(stp * eta, d[run])
        f0 = np.minimum((stp - 1) * eta, d[run])
        P1 = A[run] + f1[:, None] * V[run]
        P0 = A[run] + f0[:, None] * V[run]
        self.collision_checks += len(run)
        fr = self.world.segments_free(P0, P1, self.radius)
        bad = np.flatnonzero(~fr)
        first_bad = np.full(len(idx), np.iinfo(np.int64).max)
        if bad.size:
            np.minimum.at(first_bad, run[bad], stp[bad])
        if self.domain_radius > 0:
            dom[idx[first_bad == 1]] = self.domain_radius  # a node whose extension collided is a boundary node
        mm = np.minimum(k, first_bad - 1)
        out = []
        pos = 0
        L = f1 - f0
        for q in range(len(idx)):
            i = int(idx[q])
            for s_ in range(int(mm[q])):
                i = T.add(P1[pos + s_], i, T.cost[i] + float(L[pos + s_]))
            if mm[q] > 0:
                out.append(i)
            pos += int(k[q])
        return out

    def _connect(self, B: Tree, Q: np.ndarray) -> tuple[int, int]:
        """Greedy runs of tree B towards each row of Q.  Returns (row of Q reached, B node) or (-1, -1)."""
        j, d = B.nn.nearest_many(Q)
        eta, cs = self.eta, self.connect_steps
        k = np.minimum(np.maximum(1, np.ceil(d / eta - 1e-9).astype(np.int64)), cs)
        reach = np.ceil(d / eta - 1e-9) <= cs
        # step end points: b + min(s*eta, d)/d * (q - b), s = 1..k
        run = np.repeat(np.arange(len(Q)), k)
        stp = np.arange(len(run)) - (np.cumsum(k) - k)[run] + 1
        Bj = B.X[j]
        dd = np.where(d > 0, d, 1.0)
        f1 = np.minimum(stp * eta, d[run]) / dd[run]
        f0 = np.minimum((stp - 1) * eta, d[run]) / dd[run]
        V = (Q - Bj)[run]
        P1 = Bj[run] + f1[:, None] * V
        P0 = Bj[run] + f0[:, None] * V
        self.collision_checks += len(run)
        fr = self.world.segments_free(P0, P1, self.radius)
        # free prefix per run
        bad = np.flatnonzero(~fr)
        first_bad = np.full(len(Q), np.iinfo(np.int64).max)
        if bad.size:
            np.minimum.at(first_bad, run[bad], stp[bad])
        m = np.minimum(k, first_bad - 1)
        hit = (-1, -1)
        pos = 0
        for q in range(len(Q)):
            i = prev = int(j[q])
            for s_ in range(int(m[q])):
                p = P1[pos + s_]
                prev = i
                i = B.add(p, i, B.cost[i] + float(np.linalg.norm(p - B.X[i])))
            pos += int(k[q])
            if hit[0] < 0 and reach[q] and m[q] == k[q]:
                hit = (q, prev)  # the last node added coincides with Q[q]: link Q[q] to its parent
        return hit

    def iterate(self, k: int | None = None) -> bool:
        """One round: extend both trees towards a batch of samples, then connect each tree to the other's new nodes.

        Parameters
        ----------
        k : int, optional
            Samples in this round; default ``batch``.

        Returns
        -------
        bool
            True if the trees met (``link`` is set).
        """
        k = self.batch if k is None else int(k)
        self.iterations += k
        nb = int(round(self.bridge * k))
        X = self._uniform((k - nb) * self.oversample)
        if nb:
            X = np.vstack([X, self._bridge(nb)])
        new = [self._extend(t, X, k) for t in (0, 1)]
        for a in (0, 1):
            if not new[a]:
                continue
            A, B = self.trees[a], self.trees[1 - a]
            q, jb = self._connect(B, A.X[new[a]])
            if q >= 0:
                ia = new[a][q]
                self.link = (ia, jb) if a == 0 else (jb, ia)
                return True
        return False

    def run(self, *, deadline=None, max_iterations=None, clock=time.perf_counter) -> bool:
        """Rounds until the trees meet.  The batch size starts at ``batch0`` and doubles every round up to
        ``batch``: easy problems are solved by the first small rounds, hard ones soon use full batches.  A
        further call continues with the batch size reached (``resume_batch``).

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
        cur = self._cur if self.resume_batch and self._cur else max(1, min(self.batch0, self.batch))
        while self.link is None:
            k = cur
            cur = min(self.batch, 2 * cur)
            self._cur = cur
            if max_iterations is not None:
                k = min(k, max_iterations - (self.iterations - it0))
                if k <= 0:
                    break
            if deadline is not None and clock() >= deadline:
                break
            self.iterate(k)
        return self.link is not None


def reroot(Ts: Tree, Tg: Tree, link: tuple[int, int], capacity: int | None = None) -> Tree:
    """Single tree rooted at Ts's root holding every node of Ts and Tg: Tg's edges are reversed along the
    path from the link node to Tg's root, and link becomes an edge.  Costs are recomputed.

    Parameters
    ----------
    Ts : Tree
        The start tree (its root becomes the root).
    Tg : Tree
        The goal tree.
    link : tuple of (int, int)
        ``(node of Ts, node of Tg)`` joined by a checked edge.
    capacity : int, optional
        Capacity of the new tree (default ``max(4096, 2 * nodes)``).

    Returns
    -------
    Tree
        Nodes of Ts (same indices) followed by those of Tg (offset by ``Ts.n``).
    """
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
    T = tree_from_arrays(X, parent, capacity=capacity)
    T.cost[0] = 0.0
    T.recompute_costs()
    return T


def merge_trees(T1: Tree, T2: Tree) -> Tree:
    """Union of two trees grown from the same root: T1's nodes (same indices), then T2's nodes but its root
    (index k > 0 of T2 becomes ``k + T1.n - 1``; T2's root is T1's root).

    Parameters
    ----------
    T1, T2 : Tree
        Trees whose roots coincide (m).

    Returns
    -------
    Tree
        The merged tree (costs as in T1 and T2).
    """
    n1, n2 = T1.n, T2.n
    p2 = T2.parent[1:n2]
    X = np.vstack([T1.X[:n1], T2.X[1:n2]])
    parent = np.concatenate([T1.parent[:n1], np.where(p2 > 0, p2 + n1 - 1, 0)])
    cost = np.concatenate([T1.cost[:n1], T2.cost[1:n2]])
    return tree_from_arrays(X, parent, cost)
