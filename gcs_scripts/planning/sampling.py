"""Sampling: uniform in the bounds, goal bias, informed (prolate hyperspheroid) sampling.

All randomness comes from the ``numpy.random.Generator`` passed in; draws are made in batches
(deterministic for a given generator state)."""
from __future__ import annotations

import math

import numpy as np

__all__ = ["Sampler", "unit_ball_volume", "rotation_to_world_frame"]


def unit_ball_volume(d: int) -> float:
    """zeta_d, the volume of the d-dimensional unit ball.

    Parameters
    ----------
    d : int
        Dimension.

    Returns
    -------
    float
        ``pi^(d/2) / Gamma(d/2 + 1)``.
    """
    return math.pi ** (d / 2.0) / math.gamma(d / 2.0 + 1.0)


def rotation_to_world_frame(a, b) -> np.ndarray:
    """Rotation C whose first column is the unit vector from a to b (Gammell et al., via SVD).

    Gammell, Srinivasa and Barfoot, "Informed RRT*", IROS 2014, eq. (4)-(5).

    Parameters
    ----------
    a, b : array_like of 3 float
        Foci of the informed set (start and goal), m.

    Returns
    -------
    numpy.ndarray, shape (3, 3)
        Proper rotation (det +1); identity if ``a == b``.
    """
    a1 = np.asarray(b, float) - np.asarray(a, float)
    n = np.linalg.norm(a1)
    if n == 0:
        return np.eye(3)
    M = np.outer(a1 / n, np.array([1.0, 0.0, 0.0]))
    U, _, Vt = np.linalg.svd(M)
    D = np.diag([1.0, 1.0, np.linalg.det(U) * np.linalg.det(Vt.T)])
    return U @ D @ Vt


class Sampler:
    """x_rand generator.  ``sample(c_max)`` returns the goal with probability ``goal_bias``; otherwise a
    uniform sample of the bounds or, if ``c_max`` is finite, of the informed set
    {x : |x - start| + |x - goal| <= c_max} intersected with the bounds.

    Parameters
    ----------
    lo, hi : array_like of 3 float
        Bounds corners, local ENU, m.
    start, goal : array_like of 3 float
        Foci of the informed set, m.
    rng : numpy.random.Generator
        The only source of randomness.
    goal_bias : float
        Probability of returning the goal.
    batch : int
        Raw draws per batch.
    free_fn : callable, optional
        ``free_fn(X) -> bool array`` for X of shape (k, 3): keep only those samples (SampleFree).

    Attributes
    ----------
    c_min : float
        Start-goal distance, m (the informed set's focal distance).
    center : numpy.ndarray, shape (3,)
        Midpoint of start and goal, m.
    C : numpy.ndarray, shape (3, 3)
        Rotation from the ellipsoid frame to ENU.
    box_volume : float
        Volume of the bounds, m^3.
    """

    def __init__(self, lo, hi, start, goal, rng: np.random.Generator, goal_bias: float = 0.05, batch: int = 512,
                 free_fn=None):
        self.free_fn = free_fn
        self._pool = None
        self._ip = 0
        self._pool_c = math.inf
        self.lo = np.asarray(lo, float)
        self.hi = np.asarray(hi, float)
        self.start = np.asarray(start, float)
        self.goal = np.asarray(goal, float)
        self.rng = rng
        self.goal_bias = float(goal_bias)
        self.batch = int(batch)
        self.c_min = float(np.linalg.norm(self.goal - self.start))
        self.center = 0.5 * (self.start + self.goal)
        self.C = rotation_to_world_frame(self.start, self.goal)
        self.box_volume = float(np.prod(self.hi - self.lo))
        self._u = self._ball = self._coin = None
        self._iu = self._ib = self._ic = self.batch

    # batched raw draws ---------------------------------------------------------------------
    def _coin_draw(self) -> float:
        if self._ic == self.batch:
            self._coin = self.rng.random(self.batch)
            self._ic = 0
        self._ic += 1
        return self._coin[self._ic - 1]

    def _uniform_draw(self) -> np.ndarray:
        if self._iu == self.batch:
            self._u = self.lo + self.rng.random((self.batch, 3)) * (self.hi - self.lo)
            self._iu = 0
        self._iu += 1
        return self._u[self._iu - 1]

    def _ball_draw(self) -> np.ndarray:
        if self._ib == self.batch:
            g = self.rng.standard_normal((self.batch, 3))
            g /= np.linalg.norm(g, axis=1, keepdims=True)
            self._ball = g * self.rng.random(self.batch)[:, None] ** (1.0 / 3.0)
            self._ib = 0
        self._ib += 1
        return self._ball[self._ib - 1]

    # informed set -----------------------------------------------------------------------------
    def ellipsoid_volume(self, c_max: float) -> float:
        """Volume of the informed prolate hyperspheroid.

        Parameters
        ----------
        c_max : float
            Transverse diameter of the informed set (a path-length bound), m.

        Returns
        -------
        float
            m^3; inf for infinite ``c_max``.
        """
        if not math.isfinite(c_max):
            return math.inf
        c_max = max(c_max, self.c_min)
        r1 = 0.5 * c_max
        r2 = 0.5 * math.sqrt(max(c_max * c_max - self.c_min * self.c_min, 0.0))
        return unit_ball_volume(3) * r1 * r2 * r2

    def informed_volume(self, c_max: float) -> float:
        """Volume of the informed set, bounded by the box volume (used for the RRT* radius).

        Parameters
        ----------
        c_max : float
            Transverse diameter of the informed set (a path-length bound), m.

        Returns
        -------
        float
            ``min(ellipsoid_volume(c_max), box_volume)``, m^3.
        """
        return min(self.ellipsoid_volume(c_max), self.box_volume)

    def sample_informed(self, c_max: float) -> np.ndarray:
        """One uniform sample of the informed set inside the bounds (unbatched).

        Rejection-samples the box when the ellipsoid is larger, else the ellipsoid (at most 1000 tries;
        then the last draw, clipped to the bounds).

        Parameters
        ----------
        c_max : float
            Transverse diameter of the informed set (a path-length bound), m.

        Returns
        -------
        numpy.ndarray, shape (3,)
            Local ENU, m.
        """
        c_max = max(c_max, self.c_min * (1 + 1e-9))
        r1 = 0.5 * c_max
        r2 = 0.5 * math.sqrt(c_max * c_max - self.c_min * self.c_min)
        L = np.array([r1, r2, r2])
        if self.ellipsoid_volume(c_max) > self.box_volume:
            # the ellipsoid is larger than the bounds: rejection-sample the bounds
            for _ in range(1000):
                x = self._uniform_draw()
                if np.linalg.norm(x - self.start) + np.linalg.norm(x - self.goal) <= c_max:
                    return x
            return x
        for _ in range(1000):
            x = self.C @ (L * self._ball_draw()) + self.center
            if np.all(x >= self.lo) and np.all(x <= self.hi):
                return x
        return np.clip(x, self.lo, self.hi)

    def _fill(self, c_max: float) -> None:
        """Draw a batch of candidates (uniform or informed), keep those inside the bounds and, with
        ``free_fn``, those in free space (SampleFree, tested in one vectorised call)."""
        for _ in range(100):
            if math.isfinite(c_max):
                c = max(c_max, self.c_min * (1 + 1e-9))
                r1 = 0.5 * c
                r2 = 0.5 * math.sqrt(c * c - self.c_min * self.c_min)
                if self.ellipsoid_volume(c) > self.box_volume:
                    X = self.lo + self.rng.random((self.batch, 3)) * (self.hi - self.lo)
                    keep = (np.linalg.norm(X - self.start, axis=1) + np.linalg.norm(X - self.goal, axis=1)) <= c
                else:
                    g = self.rng.standard_normal((self.batch, 3))
                    g /= np.linalg.norm(g, axis=1, keepdims=True)
                    U = g * self.rng.random(self.batch)[:, None] ** (1.0 / 3.0)
                    X = (U * np.array([r1, r2, r2])) @ self.C.T + self.center
                    keep = np.all((X >= self.lo) & (X <= self.hi), axis=1)
            else:
                X = self.lo + self.rng.random((self.batch, 3)) * (self.hi - self.lo)
                keep = np.ones(self.batch, bool)
            if self.free_fn is not None:
                keep &= self.free_fn(X)
            if keep.any():
                self._pool = X[keep]
                self._ip = 0
                self._pool_c = c_max
                return
        self._pool = X  # pathological: nothing free; fall back to raw draws
        self._ip = 0
        self._pool_c = c_max

    def sample(self, c_max: float = math.inf) -> np.ndarray:
        """The next x_rand (goal-biased; uniform, or informed for finite ``c_max``).

        Parameters
        ----------
        c_max : float
            Transverse diameter of the informed set (a path-length bound), m.
            Default inf: uniform in the bounds.

        Returns
        -------
        numpy.ndarray, shape (3,)
            Local ENU, m (a copy).
        """
        if self._coin_draw() < self.goal_bias:
            return self.goal.copy()
        if self._pool is None or self._ip >= len(self._pool) or self._pool_c != c_max:
            self._fill(c_max)
        self._ip += 1
        return self._pool[self._ip - 1].copy()
