"""Compiled collision tests shared by every stage of the planner: :class:`FastWorld`.

One broad-phase structure (a 2-D xy grid of CSR obstacle lists, :mod:`.collide_kernels`) is built per
world for the largest clearance the planner needs (the lattice's ``r + h`` and the motion checks'
conservative radius), and queried with each call's own radius.  The point and segment kernels are compiled
with ``numba.njit(cache=True)`` (no fastmath) when this module is imported, so the planner's timed call
only loads nothing; ``SITL_NO_NUMBA=1`` (or numba missing) selects the pure-numpy fallback, which is the
World's own vectorised checks (:meth:`sitl.world.World.segments_free`, ``points_clear``): the same sample
points and the same exact distances, so both paths give the same answers (tests/unit/test_planning_jit.py).

Segment semantics are those of :meth:`World.segments_free`: samples at spacing <= step (default r / 2)
tested against ``sqrt(r^2 + step^2 / 4)``, so a True segment has clearance >= r everywhere.
"""
from __future__ import annotations

import math
import os

import numpy as np

from sitl.world import World, conservative_radius

from . import collide_kernels as K

__all__ = ["FastWorld", "JIT", "kernels"]


def _compile():
    if os.environ.get("SITL_NO_NUMBA", "") not in ("", "0"):
        return None
    try:
        from numba import njit
    except ImportError:
        return None
    # callees first: numba resolves the module globals at compile time
    for name in ("point_clear", "in_bounds", "segment_clear", "points_clear", "segments_free", "grid_lists"):
        setattr(K, name, njit(cache=True)(getattr(K, name)))
    _warm_up()
    return K


def _warm_up():
    """Compile (or load from numba's cache) every entry point at import, outside any timed planning call."""
    z3 = np.zeros(3)
    rb = np.array([[0.0, 0.0, 1.0, 1.0]])
    bs, bi = K.grid_lists(rb, 0.0, 0.0, 1.0, 2, 2)
    G = (np.zeros((1, 3)), np.ones((1, 3)), np.zeros((1, 5)), bs, bi, bs, bi)
    F = np.array([0.0, 0.0, 1.0, 2.0, 2.0])
    P = np.zeros((1, 3))
    K.points_clear(P, z3, z3 + 2.0, 0.1, G, F, np.empty(1, bool))
    K.segments_free(P, P, z3, z3 + 2.0, 0.05, 0.1, G, F, np.empty(1, bool))


JIT = _compile()


def kernels():
    """The kernel module (its functions numba dispatchers when :data:`JIT` is set).

    Returns
    -------
    module
        :mod:`.collide_kernels`.
    """
    return K


class FastWorld:
    """A :class:`sitl.world.World` with compiled ``points_clear`` / ``segments_free`` (same API and answers).

    Every other attribute (bounds, start, goal, radii, ``contains``, ``distance``, ...) is the wrapped
    world's.

    Parameters
    ----------
    world : World
        The obstacle world (local ENU, m).
    margin : float
        Largest clearance the queries will use, m (larger queries rebuild the grid for their radius).
    """

    def __init__(self, world, margin: float):
        self.world = world
        self._lo, self._hi = np.array(world.lo, float), np.array(world.hi, float)  # writable (see grid)
        self._grids: dict = {}
        self.jit = JIT is not None and world.n_obstacles > 0
        if self.jit:
            self.grid(float(margin))

    def __getattr__(self, name):
        """Attributes not defined here are the wrapped World's."""
        return getattr(self.__dict__["world"], name)

    def grid(self, margin: float):
        """The broad-phase grid for clearances up to ``margin``, built once per margin (the smallest cached
        one that is large enough is reused).

        Parameters
        ----------
        margin : float
            Clearance, m.

        Returns
        -------
        tuple
            ``(G, F)`` as :func:`collide_kernels.point_clear` takes them.
        """
        keys = [m for m in self._grids if m >= margin]
        if keys:
            return self._grids[min(keys)]
        w = self.world
        lo, hi = w.lo, w.hi
        span = hi[:2] - lo[:2]
        cell = max(math.sqrt(span[0] * span[1] / 4096.0), 1e-6)
        nx = int(math.ceil(span[0] / cell)) + 1
        ny = int(math.ceil(span[1] / cell)) + 1
        ox, oy = float(lo[0]), float(lo[1])
        bm, bM = w.boxes
        c, R, z0, z1 = w.cylinders
        rb = np.column_stack([bm[:, 0] - margin, bm[:, 1] - margin, bM[:, 0] + margin, bM[:, 1] + margin]) \
            if len(bm) else np.zeros((0, 4))
        e = R + margin
        rc_ = np.column_stack([c[:, 0] - e, c[:, 1] - e, c[:, 0] + e, c[:, 1] + e]) if len(R) else np.zeros((0, 4))
        bs, bi = K.grid_lists(np.ascontiguousarray(rb, float), ox, oy, cell, nx, ny)
        cs, ci = K.grid_lists(np.ascontiguousarray(rc_, float), ox, oy, cell, nx, ny)
        cyl = np.column_stack([c, R, z0, z1]) if len(R) else np.zeros((0, 5))
        # writable copies: numba types the World's read-only arrays differently (another compilation)
        G = (np.array(bm, float).reshape(-1, 3), np.array(bM, float).reshape(-1, 3), np.array(cyl, float),
             bs, bi, cs, ci)
        F = np.array([ox, oy, 1.0 / cell, nx, ny], float)
        self._grids[float(margin)] = (G, F)
        return G, F

    def points_clear(self, P, radius: float) -> np.ndarray:
        """As :meth:`World.points_clear`: inside the bounds and clearance >= radius.

        Parameters
        ----------
        P : array_like, shape (N, 3)
            Points, local ENU, m.
        radius : float
            Clearance, m.

        Returns
        -------
        numpy.ndarray of bool, shape (N,)
        """
        if not self.jit:
            return self.world.points_clear(P, radius)
        P = np.require(np.asarray(P, float).reshape(-1, 3), requirements=("C", "W"))  # one compiled signature
        out = np.empty(len(P), bool)
        G, F = self.grid(float(radius))
        K.points_clear(P, self._lo, self._hi, float(radius), G, F, out)
        return out

    def segments_free(self, a, b, radius: float, step: float | None = None) -> np.ndarray:
        """As :meth:`World.segments_free`: True = every point of a[i] -> b[i] in the bounds with clearance
        >= radius.

        Parameters
        ----------
        a, b : array_like, shape (3,) or (M, 3)
            Segment end points, local ENU, m (broadcast against each other).
        radius : float
            Clearance, m.
        step : float, optional
            Sample spacing, m; default ``radius / 2`` (0.05 m for radius 0).

        Returns
        -------
        numpy.ndarray of bool, shape (M,)
        """
        if not self.jit:
            return self.world.segments_free(a, b, radius, step)
        A = np.asarray(a, float).reshape(-1, 3)
        B = np.asarray(b, float).reshape(-1, 3)
        if len(A) != len(B):
            A, B = np.broadcast_arrays(A, B)
        A, B = np.require(A, requirements=("C", "W")), np.require(B, requirements=("C", "W"))
        radius = float(radius)
        if step is None:
            step = radius / 2.0 if radius > 0 else 0.05
        rc = conservative_radius(radius, step)
        out = np.empty(len(A), bool)
        G, F = self.grid(rc)
        K.segments_free(A, B, self._lo, self._hi, float(step), rc, G, F, out)
        return out

    # the World's own polyline helpers, verbatim: they reach safety_radius, lo, hi and volume through
    # __getattr__ and the compiled points_clear / segments_free above through self
    segment_free = World.segment_free
    path_free = World.path_free
    free_volume_mc = World.free_volume_mc
