"""Path polishing: the resumable round of :class:`Polisher` (resample, pull tight, random shortcuts, drop
collinear vertices, refine), :func:`polish` and the successive-halving :func:`polish_many`.

Every operation only accepts a modification whose new segments pass ``world.segments_free`` (guaranteed
clearance >= radius), so a collision-free input path stays collision-free.  All randomness comes from the
generator passed in; the only clock use is the optional deadline.  (Moved verbatim from shortcut.py.)
"""
from __future__ import annotations

import time

import numpy as np

from sitl.world import conservative_radius

from . import collide
from . import polish_kernel as PK
from .shortcut import _resample, greedy_shortcut, path_length, random_shortcuts, simplify_collinear

COARSE_TOL = 1e-2  # relative gain per round below which a coarse resolution is refined (finest: tol)
SHARE = 0.7  # polish_many: share of the time left for the first rounds of the further candidates
SLIDE = True  # compiled pull: a blocked vertex may slide along an axis-aligned face (polish_kernel.pull_pass)

__all__ = ["Polisher", "polish", "polish_many"]

_PULL = None
if collide.JIT is not None:
    from numba import njit
    PK._free = njit(cache=True)(PK._free)  # callees first: numba resolves module globals at compile time
    PK._len2 = njit(cache=True)(PK._len2)
    _PULL = njit(cache=True)(PK.pull_pass)


def _pull_compiled(world, P, radius, alpha, parity, goal=None, goal_radius=None):
    """:func:`_pull` as one compiled pass (:func:`polish_kernel.pull_pass`) on a :class:`collide.FastWorld`."""
    step = radius / 2.0 if radius > 0 else 0.05
    rc = conservative_radius(radius, step)
    G, F = world.grid(rc)
    g = world._lo if goal is None else np.asarray(goal, float).reshape(3)
    return int(_PULL(P, alpha, parity, world._lo, world._hi, step, rc * rc, G, F, g,
                     -1.0 if goal is None else float(goal_radius), np.empty(3), SLIDE))



def _pull(world, P, radius, alpha, parity, goal=None, goal_radius=None):
    """Move every interior vertex of the given parity a fraction alpha towards the closest point of the
    chord between its neighbours; accept where both new segments are free.  With ``goal``, the last vertex
    (when it has this parity) may slide inside the goal ball towards the previous vertex.  Vertices of one
    parity have no common segment, so all their moves are checked in one vectorised call."""
    n = len(P)
    idx = np.arange(1 + parity, n - 1, 2)
    moved = 0
    sel = idx[:0]
    C = np.zeros((0, 3))
    if idx.size:
        A, V, B = P[idx - 1], P[idx], P[idx + 1]
        AB = B - A
        den = np.einsum("ij,ij->i", AB, AB)
        t = np.clip(np.einsum("ij,ij->i", V - A, AB) / np.where(den > 0, den, 1.0), 0.0, 1.0)
        T = A + t[:, None] * AB
        step = T - V
        mv = np.einsum("ij,ij->i", step, step) > 1e-14
        if mv.any():
            sel = idx[mv]
            C = V[mv] + alpha[sel][:, None] * step[mv]
    c_last = None
    if goal is not None and n >= 2 and (n - 1) % 2 == parity:
        prev = P[-2]
        g = np.asarray(goal, float)
        d = prev - g
        dn = float(np.linalg.norm(d))
        rad = goal_radius * (1.0 - 1e-6) - 1e-6
        target = prev if dn <= rad else g + d * (rad / dn)
        step = target - P[-1]
        if float(step @ step) > 1e-14:
            c_last = P[-1] + alpha[-1] * step
    k = len(sel)
    if k == 0 and c_last is None:
        return 0
    S0 = [P[sel - 1], C]
    S1 = [C, P[sel + 1]]
    if c_last is not None:
        S0.append(P[-2][None])
        S1.append(c_last[None])
    fr = world.segments_free(np.vstack(S0), np.vstack(S1), radius)
    if k:
        ok = fr[:k] & fr[k:2 * k]
        P[sel[ok]] = C[ok]
        alpha[sel[ok]] = np.minimum(1.0, alpha[sel[ok]] * 2.0)
        alpha[sel[~ok]] *= 0.5
        moved = int(ok.sum())
    if c_last is not None:
        if fr[-1]:
            P[-1] = c_last
            alpha[-1] = min(1.0, alpha[-1] * 2.0)
            moved += 1
        else:
            alpha[-1] *= 0.5
    return moved


class Polisher:
    """Resumable :func:`polish`: ``step(rounds)`` runs up to that many rounds; ``done`` at convergence.

    Each round resamples the path at spacing ``seg``, pulls the vertices tight, tries random
    shortcuts and drops collinear vertices; ``seg`` halves when a round gains little, down to
    ``min_seg``.

    Parameters
    ----------
    world : World
        Obstacles and bounds (local ENU, m).
    path : array_like, shape (k, 3)
        Collision-free path, m (greedily shortcut on construction).
    radius : float
        Clearance every new segment must keep, m.
    rng : numpy.random.Generator
        The only source of randomness.
    goal : array_like of 3 float, optional
        Goal centre, m: the last vertex may then move within the goal ball.
    goal_radius : float, optional
        Goal ball radius, m.
    min_seg : float, optional
        Finest resampling spacing, m (default ``max(2 radius, 0.25)``).
    tol : float
        Relative length gain per round below which the finest resolution has converged.

    Attributes
    ----------
    P : numpy.ndarray, shape (j, 3)
        Current path, m.
    done : bool
        Converged (or a path of fewer than 2 points).
    rounds : int
        Rounds run.
    """

    def __init__(self, world, path, radius: float, rng: np.random.Generator, *, goal=None,
                 goal_radius: float | None = None, min_seg: float | None = None, tol: float = 1e-5):
        self.world, self.radius, self.rng = world, radius, rng
        self.goal, self.goal_radius, self.tol = goal, goal_radius, tol
        P = np.array(path, float)
        self.done = len(P) < 2
        if not self.done:
            P = greedy_shortcut(world, P, radius)
        self.P = P
        self.min_seg = min_seg if min_seg is not None else max(2.0 * radius, 0.25)
        self.best = path_length(P)
        self.seg = max(self.min_seg, self.best / 8.0)
        self.stall = 0
        self.rounds = 0

    @property
    def cost(self) -> float:
        """Length of the current path, m."""
        return path_length(self.P)

    def step(self, rounds: int = 1, deadline: float | None = None, clock=time.perf_counter) -> np.ndarray:
        """Run up to ``rounds`` more rounds (stops early at convergence or the deadline).

        Parameters
        ----------
        rounds : int
            Rounds to run.
        deadline : float, optional
            Stop when ``clock()`` reaches it, s.
        clock : callable
            Returns seconds (default ``time.perf_counter``).

        Returns
        -------
        numpy.ndarray, shape (j, 3)
            The current path, m.
        """
        w, r, goal, gr = self.world, self.radius, self.goal, self.goal_radius
        pull = _pull_compiled if (_PULL is not None and isinstance(w, collide.FastWorld) and w.jit) else _pull
        for _ in range(rounds):
            if self.done or (deadline is not None and clock() >= deadline):
                break
            self.rounds += 1
            P = _resample(self.P, self.seg)
            alpha = np.ones(len(P))
            for _ in range(3):
                pull(w, P, r, alpha, 0, goal, gr)
                pull(w, P, r, alpha, 1, goal, gr)
                if deadline is not None and clock() >= deadline:
                    break
            P, _ = random_shortcuts(w, P, r, self.rng, max_span=8.0 * self.seg)
            P = simplify_collinear(P, 1e-7)
            self.P = P
            L = path_length(P)
            rel = (self.best - L) / max(self.best, 1e-9)
            self.best = min(self.best, L)
            finest = self.seg <= self.min_seg * 1.0001
            if rel < (self.tol if finest else COARSE_TOL):
                if finest:
                    self.stall += 1
                    if self.stall >= 3:
                        self.done = True
                self.seg = max(self.min_seg, self.seg * 0.5)
            else:
                self.stall = 0
        return self.P


def polish(world, path, radius: float, rng: np.random.Generator, *, goal=None, goal_radius: float | None = None,
           deadline: float | None = None, clock=time.perf_counter, max_rounds: int = 400,
           min_seg: float | None = None, tol: float = 1e-5) -> np.ndarray:
    """Shortcut and pull the path tight.  Stops at convergence (relative length change < tol over a
    round at the finest resolution), after ``max_rounds`` or at the deadline.  If ``goal`` is given the last
    vertex may move within the goal ball (``goal_radius``) to shorten the path.

    Parameters
    ----------
    world : World
        Obstacles and bounds (local ENU, m).
    path : array_like, shape (k, 3)
        Collision-free path, m.
    radius : float
        Clearance every new segment must keep, m.
    rng : numpy.random.Generator
        The only source of randomness.
    goal : array_like of 3 float, optional
        Goal centre, m: the last vertex may then move within the goal ball.
    goal_radius : float, optional
        Goal ball radius, m.
    deadline : float, optional
        Stop when ``clock()`` reaches it, s.
    clock : callable
        Returns seconds (default ``time.perf_counter``).
    max_rounds : int
        Round limit.
    min_seg : float, optional
        Finest resampling spacing, m.
    tol : float
        Convergence tolerance (relative).

    Returns
    -------
    numpy.ndarray, shape (j, 3)
        The polished path, m (still collision-free with clearance ``radius``).
    """
    p = Polisher(world, path, radius, rng, goal=goal, goal_radius=goal_radius, min_seg=min_seg, tol=tol)
    if p.done:
        return p.P
    return p.step(max_rounds, deadline, clock)


def polish_many(world, paths, radius: float, rng: np.random.Generator, *, goal=None,
                goal_radius: float | None = None, deadline: float | None = None, clock=time.perf_counter,
                max_rounds: int = 400, first_rounds: int = 4, share: float | None = None) -> np.ndarray:
    """Polish several candidate paths by successive halving: every live candidate gets ``first_rounds``
    rounds, the worse half (by current length) is dropped, the survivors get twice as many rounds, ...;
    the last one is polished to convergence (or the deadline).  Returns the shortest result.

    ``paths[0]`` is the primary candidate.  With a deadline, its first rounds are timed and only as many
    further candidates are taken as fit their first rounds into ``share`` of the time left (long paths, whose
    rounds are slow, then get fewer competitors instead of none of them converging).

    Parameters
    ----------
    world : World
        Obstacles and bounds (local ENU, m).
    paths : sequence of array_like, shape (k_i, 3)
        Collision-free candidate paths, m (those with fewer than 2 points are ignored).
    radius : float
        Clearance every new segment must keep, m.
    rng : numpy.random.Generator
        The only source of randomness.
    goal : array_like of 3 float, optional
        Goal centre, m: the last vertex may then move within the goal ball.
    goal_radius : float, optional
        Goal ball radius, m.
    deadline : float, optional
        Stop when ``clock()`` reaches it, s.
    clock : callable
        Returns seconds (default ``time.perf_counter``).
    max_rounds : int
        Round limit of the last survivor.
    first_rounds : int
        Rounds of the first halving stage.
    share : float, optional
        Fraction of the time left for the further candidates' first rounds (default ``SHARE``).

    Returns
    -------
    numpy.ndarray, shape (j, 3)
        The shortest polished path, m; shape (0, 3) if no candidate.
    """
    paths = [P for P in paths if len(P) >= 2]
    if not paths:
        return np.zeros((0, 3))
    rounds = max(1, int(first_rounds))
    ts = clock()
    p0 = Polisher(world, paths[0], radius, rng, goal=goal, goal_radius=goal_radius)
    p0.step(rounds, deadline, clock)
    pols = [p0]
    extra = paths[1:]
    if deadline is not None and extra:
        per = max(clock() - ts, 1e-4)
        extra = extra[:max(0, int((SHARE if share is None else share) * (deadline - clock()) / per))]
    for P in extra:
        if deadline is not None and clock() >= deadline:
            break
        p = Polisher(world, P, radius, rng, goal=goal, goal_radius=goal_radius)
        p.step(rounds, deadline, clock)
        pols.append(p)
    live = list(range(len(pols)))
    while True:
        if deadline is not None and clock() >= deadline:
            break
        live.sort(key=lambda i: pols[i].cost)
        if len(live) == 1:
            p = pols[live[0]]
            p.step(max(0, max_rounds - p.rounds), deadline, clock)
            break
        live = live[:max(1, len(live) // 2)]
        rounds *= 2
        for i in live:
            pols[i].step(rounds, deadline, clock)
    return min((p.P for p in pols), key=path_length)
