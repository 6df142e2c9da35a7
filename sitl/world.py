"""Pure world model shared by the simulator and the planner (numpy + stdlib only).

Frame: local ENU, metres (x = east, y = north, z = up above the home plane).

World file format (JSON; the shared planning-benchmark scenario format)::

    {
      "bounds": [xmin, ymin, zmin, xmax, ymax, zmax],   # admissible region of the vehicle CENTRE
      "start": [x, y, z], "goal": [x, y, z],
      "goal_radius": 1.0, "safety_radius": 0.5, "max_edge": 10.0,
      "obstacles": [
        {"type": "box", "min": [x0, y0, z0], "max": [x1, y1, z1]},
        {"type": "cylinder", "center": [cx, cy], "radius": R, "zmin": z0, "zmax": z1}
      ]
    }

Other keys (name, description, frame, reference, ...) are accepted; ``frame``, if
present, must be "ENU".

Collision model: a point p collides with radius r if it is outside ``bounds`` or its
exact Euclidean distance to some obstacle solid is < r (obstacles inflated by a ball:
rounded edges and corners).  Bounds are not inflated.

Every validation problem raises :class:`WorldError` (a ``ValueError``) with a single-line
message ``"<source>: <entry>: <problem>"``, e.g. ``world.json: obstacles[3]: unknown type 'sphere'``.
"""
from __future__ import annotations

import json
import math
from typing import NamedTuple

import numpy as np

__all__ = ["World", "WorldError", "load_world", "Boxes", "Cylinders", "conservative_radius"]

_T_CACHE: dict = {}  # n -> (n+1, 1) sample parameters of a segment
_FAR = 1e30  # coordinate of the padding obstacle in the broad-phase grid (never close to anything)


class WorldError(ValueError):
    """A malformed world description. The message is one line naming the file and the entry."""


class Boxes(NamedTuple):
    """Axis-aligned box obstacles, as arrays (read-only).

    Attributes
    ----------
    mins : numpy.ndarray, shape (Nb, 3)
        Minimum corners, local ENU, m.
    maxs : numpy.ndarray, shape (Nb, 3)
        Maximum corners, local ENU, m.
    """
    mins: np.ndarray  # (Nb, 3)
    maxs: np.ndarray  # (Nb, 3)


class Cylinders(NamedTuple):
    """Vertical cylinder obstacles, as arrays (read-only).

    Attributes
    ----------
    centers : numpy.ndarray, shape (Nc, 2)
        Axis position (east, north), local ENU, m.
    radii : numpy.ndarray, shape (Nc,)
        Radii, m.
    zmin : numpy.ndarray, shape (Nc,)
        Bottom heights (up), m.
    zmax : numpy.ndarray, shape (Nc,)
        Top heights (up), m.
    """
    centers: np.ndarray  # (Nc, 2)
    radii: np.ndarray  # (Nc,)
    zmin: np.ndarray  # (Nc,)
    zmax: np.ndarray  # (Nc,)


def conservative_radius(radius: float, step: float) -> float:
    """Inflation that makes a discrete check at spacing ``step`` exact for clearance ``radius``.

    Two points at most ``step`` apart whose clearance is >= sqrt(r^2 + step^2/4) bound the clearance
    of every point between them from below by r.

    Parameters
    ----------
    radius : float
        Required clearance from every obstacle solid, m.
    step : float
        Spacing of the samples along a segment, m.

    Returns
    -------
    float
        ``sqrt(radius^2 + step^2 / 4)``, m.
    """
    return math.sqrt(radius * radius + 0.25 * step * step)


# ----------------------------------------------------------------------------- validation helpers
def _one_line(s: str) -> str:
    return " ".join(str(s).split())


class _V:
    def __init__(self, source: str):
        self.source = source

    def fail(self, where: str, msg: str):
        raise WorldError(_one_line(f"{self.source}: {where}: {msg}" if where else f"{self.source}: {msg}"))

    def number(self, v, where, *, positive=False, nonneg=False):
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            self.fail(where, f"expected a number, got {type(v).__name__} {v!r}"[:200])
        v = float(v)
        if not math.isfinite(v):
            self.fail(where, f"must be finite, got {v!r}")
        if positive and v <= 0:
            self.fail(where, f"must be > 0, got {v:g}")
        if nonneg and v < 0:
            self.fail(where, f"must be >= 0, got {v:g}")
        return v

    def vector(self, v, n, where):
        if not isinstance(v, (list, tuple)):
            self.fail(where, f"expected a list of {n} numbers, got {type(v).__name__}")
        if len(v) != n:
            self.fail(where, f"expected {n} numbers, got {len(v)}")
        return [self.number(x, f"{where}[{i}]") for i, x in enumerate(v)]


class World:
    """Immutable obstacle world.  Build with :func:`load_world` or :meth:`World.from_dict`.

    All coordinates local ENU (x east, y north, z up above the home plane), metres.  The array
    attributes are read-only.

    Parameters
    ----------
    bounds : sequence of 6 float
        ``(xmin, ymin, zmin, xmax, ymax, zmax)``: admissible region of the vehicle centre, m.
    start, goal : sequence of 3 float
        Planning start and goal, m.
    goal_radius : float
        Distance to the goal that counts as arrived, m.
    safety_radius : float
        Default clearance required from obstacles, m.
    max_edge : float
        Longest tree edge the planners may add, m.
    box_mins, box_maxs : array_like, shape (Nb, 3)
        Box obstacle corners, m.
    cyl_centers : array_like, shape (Nc, 2)
        Cylinder axes (x, y), m.
    cyl_radii, cyl_zmin, cyl_zmax : array_like, shape (Nc,)
        Cylinder radii, bottoms and tops, m.
    name : str
        World name.
    source : str
        Where it came from (a file path), used in error messages.
    obstacles : sequence of dict
        The normalised obstacle entries, kept for :meth:`to_dict`.

    Attributes
    ----------
    lo, hi : numpy.ndarray, shape (3,)
        Lower and upper corners of ``bounds``, m.
    boxes : Boxes
        Box obstacles.
    cylinders : Cylinders
        Cylinder obstacles.
    """

    def __init__(self, *, bounds, start, goal, goal_radius, safety_radius, max_edge,
                 box_mins=(), box_maxs=(), cyl_centers=(), cyl_radii=(), cyl_zmin=(), cyl_zmax=(),
                 name: str = "", source: str = "<dict>", obstacles=()):
        self.name = name
        self.source = source
        self.bounds = np.asarray(bounds, float).reshape(6)
        self.lo = self.bounds[:3].copy()
        self.hi = self.bounds[3:].copy()
        self.start = np.asarray(start, float).reshape(3)
        self.goal = np.asarray(goal, float).reshape(3)
        self.goal_radius = float(goal_radius)
        self.safety_radius = float(safety_radius)
        self.max_edge = float(max_edge)
        self.boxes = Boxes(np.asarray(box_mins, float).reshape(-1, 3), np.asarray(box_maxs, float).reshape(-1, 3))
        self.cylinders = Cylinders(np.asarray(cyl_centers, float).reshape(-1, 2), np.asarray(cyl_radii, float).ravel(),
                                   np.asarray(cyl_zmin, float).ravel(), np.asarray(cyl_zmax, float).ravel())
        self.obstacles = tuple(obstacles)
        for a in (*self.boxes, *self.cylinders, self.bounds, self.lo, self.hi, self.start, self.goal):
            a.setflags(write=False)
        self._grids: dict = {}

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_dict(cls, d, source: str = "<dict>") -> "World":
        """Validate a world/scenario dict (the JSON format in the module docstring) and build a World.

        Parameters
        ----------
        d : dict
            The decoded JSON (ENU, metres).
        source : str
            Name used in error messages (the file path).

        Returns
        -------
        World

        Raises
        ------
        WorldError
            For the first problem, one line ``"<source>: <entry>: <problem>"``.
        """
        v = _V(source)
        if not isinstance(d, dict):
            v.fail("", f"top level must be a JSON object, got {type(d).__name__}")
        for k in ("bounds", "start", "goal", "goal_radius", "safety_radius", "max_edge", "obstacles"):
            if k not in d:
                v.fail(k, "missing required key")
        if "frame" in d and d["frame"] != "ENU":
            v.fail("frame", f"only 'ENU' is supported, got {d['frame']!r}")
        b = v.vector(d["bounds"], 6, "bounds")
        for i, ax in enumerate("xyz"):
            if not b[i] < b[i + 3]:
                v.fail("bounds", f"{ax}min {b[i]:g} must be < {ax}max {b[i + 3]:g}")
        start = v.vector(d["start"], 3, "start")
        goal = v.vector(d["goal"], 3, "goal")
        goal_radius = v.number(d["goal_radius"], "goal_radius", positive=True)
        safety_radius = v.number(d["safety_radius"], "safety_radius", nonneg=True)
        max_edge = v.number(d["max_edge"], "max_edge", positive=True)
        obs = d["obstacles"]
        if not isinstance(obs, list):
            v.fail("obstacles", f"expected a list, got {type(obs).__name__}")
        bmin, bmax, cc, cr, cz0, cz1, norm = [], [], [], [], [], [], []
        for i, o in enumerate(obs):
            w = f"obstacles[{i}]"
            if not isinstance(o, dict):
                v.fail(w, f"expected an object, got {type(o).__name__}")
            t = o.get("type")
            if t is None:
                v.fail(w, "missing key 'type'")
            if t == "box":
                for k in ("min", "max"):
                    if k not in o:
                        v.fail(w, f"box missing key {k!r}")
                lo = v.vector(o["min"], 3, f"{w}.min")
                hi = v.vector(o["max"], 3, f"{w}.max")
                for j, ax in enumerate("xyz"):
                    if lo[j] > hi[j]:
                        v.fail(w, f"box min {ax} {lo[j]:g} > max {ax} {hi[j]:g}")
                bmin.append(lo)
                bmax.append(hi)
                norm.append({"type": "box", "min": lo, "max": hi})
            elif t == "cylinder":
                for k in ("center", "radius", "zmin", "zmax"):
                    if k not in o:
                        v.fail(w, f"cylinder missing key {k!r}")
                c = v.vector(o["center"], 2, f"{w}.center")
                r = v.number(o["radius"], f"{w}.radius")
                if r <= 0:
                    v.fail(w, f"cylinder radius must be > 0, got {r:g}")
                z0 = v.number(o["zmin"], f"{w}.zmin")
                z1 = v.number(o["zmax"], f"{w}.zmax")
                if z0 > z1:
                    v.fail(w, f"cylinder zmin {z0:g} > zmax {z1:g}")
                cc.append(c)
                cr.append(r)
                cz0.append(z0)
                cz1.append(z1)
                norm.append({"type": "cylinder", "center": c, "radius": r, "zmin": z0, "zmax": z1})
            else:
                v.fail(w, f"unknown type {t!r}")
        name = d.get("name", "")
        return cls(bounds=b, start=start, goal=goal, goal_radius=goal_radius, safety_radius=safety_radius,
                   max_edge=max_edge, box_mins=bmin, box_maxs=bmax, cyl_centers=cc, cyl_radii=cr, cyl_zmin=cz0,
                   cyl_zmax=cz1, name=str(name) if name is not None else "", source=source, obstacles=norm)

    def to_dict(self) -> dict:
        """The world in the JSON format (normalised: numbers as floats, ``frame`` ``"ENU"``).

        Returns
        -------
        dict
            Accepted by :meth:`from_dict`.
        """
        return {"name": self.name, "frame": "ENU", "bounds": self.bounds.tolist(), "start": self.start.tolist(),
                "goal": self.goal.tolist(), "goal_radius": self.goal_radius, "safety_radius": self.safety_radius,
                "max_edge": self.max_edge, "obstacles": [dict(o) for o in self.obstacles]}

    def __repr__(self):
        return (f"World({self.name or self.source!r}, {len(self.boxes.mins)} boxes, "
                f"{len(self.cylinders.radii)} cylinders)")

    # ------------------------------------------------------------------ basic queries
    @property
    def n_obstacles(self) -> int:
        """Number of obstacles (boxes + cylinders)."""
        return len(self.boxes.mins) + len(self.cylinders.radii)

    @property
    def volume(self) -> float:
        """Volume of the bounds box, m^3."""
        return float(np.prod(self.hi - self.lo))

    def contains(self, p, tol: float = 0.0):
        """True where p (3,) or (N,3) lies inside the bounds (closed box, widened by tol).

        Parameters
        ----------
        p : array_like, shape (3,) or (N, 3)
            Point(s), local ENU, m.
        tol : float
            Widening of the bounds on every side, m.

        Returns
        -------
        bool or numpy.ndarray of bool, shape (N,)
        """
        P = np.asarray(p, float)
        inside = np.all((P >= self.lo - tol) & (P <= self.hi + tol), axis=-1)
        return bool(inside) if P.ndim == 1 else inside

    def distance(self, p):
        """Exact Euclidean distance from p (3,) or (N,3) to the nearest obstacle solid (0 inside one).

        ``inf`` when the world has no obstacles.  Bounds are not obstacles.

        Parameters
        ----------
        p : array_like, shape (3,) or (N, 3)
            Point(s), local ENU, m.

        Returns
        -------
        float or numpy.ndarray, shape (N,)
            Distance, m.
        """
        P = np.asarray(p, float)
        single = P.ndim == 1
        P = P.reshape(-1, 3)
        out = np.full(len(P), np.inf)
        bm, bM = self.boxes
        c, R, z0, z1 = self.cylinders
        for s in range(0, len(P), 2048):
            Q = P[s:s + 2048]
            if len(bm):
                d = np.maximum(np.maximum(bm[None] - Q[:, None], Q[:, None] - bM[None]), 0.0)
                out[s:s + 2048] = np.minimum(out[s:s + 2048], np.sqrt((d * d).sum(-1)).min(1))
            if len(R):
                rho = np.hypot(Q[:, None, 0] - c[None, :, 0], Q[:, None, 1] - c[None, :, 1])
                e = np.maximum(rho - R[None], 0.0)
                vz = np.maximum(np.maximum(z0[None] - Q[:, None, 2], Q[:, None, 2] - z1[None]), 0.0)
                out[s:s + 2048] = np.minimum(out[s:s + 2048], np.sqrt(e * e + vz * vz).min(1))
        return float(out[0]) if single else out

    def point_collides(self, p, margin: float | None = None) -> bool:
        """True if p is outside the bounds or closer than ``margin`` (default: safety_radius) to an obstacle.

        Parameters
        ----------
        p : array_like, shape (3,)
            Point, local ENU, m.
        margin : float, optional
            Clearance required, m; default :attr:`safety_radius`.

        Returns
        -------
        bool
        """
        m = self.safety_radius if margin is None else float(margin)
        p = np.asarray(p, float).reshape(3)
        if not self.contains(p):
            return True
        return self.distance(p) < m

    # ------------------------------------------------------------------ vectorised checks
    def _grid(self, margin: float):
        """2-D (x, y) broad-phase hash grid; each cell lists (padded) the obstacles whose xy footprint
        inflated by ``margin`` touches it.  Cached per margin (rounded up)."""
        key = None
        for m in self._grids:
            if m >= margin and (key is None or m < key):
                key = m
        if key is not None:
            return self._grids[key]
        span = self.hi[:2] - self.lo[:2]
        cell = max(math.sqrt(span[0] * span[1] / 4096.0), 1e-6)
        nx = int(math.ceil(span[0] / cell)) + 1
        ny = int(math.ceil(span[1] / cell)) + 1
        ox, oy = float(self.lo[0]), float(self.lo[1])

        def cells(xlo, ylo, xhi, yhi):
            i0 = max(0, int(math.floor((xlo - ox) / cell)))
            i1 = min(nx - 1, int(math.floor((xhi - ox) / cell)))
            j0 = max(0, int(math.floor((ylo - oy) / cell)))
            j1 = min(ny - 1, int(math.floor((yhi - oy) / cell)))
            return i0, i1, j0, j1

        ncell = nx * ny

        def cell_lists(rects):
            """(cell, obstacle) pairs of the footprints ``rects`` (k, 4: xlo, ylo, xhi, yhi) sorted by cell,
            obstacles in ascending order within a cell, and each pair's rank in its cell (vectorised)."""
            cid, kid = [], []
            for k, (xlo, ylo, xhi, yhi) in enumerate(rects):
                i0, i1, j0, j1 = cells(xlo, ylo, xhi, yhi)
                if i1 < i0 or j1 < j0:
                    continue
                c2 = (np.arange(i0, i1 + 1)[:, None] * ny + np.arange(j0, j1 + 1)[None, :]).ravel()
                cid.append(c2)
                kid.append(np.full(c2.size, k, np.int64))
            if not cid:
                return np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0, np.int64), 0
            cid, kid = np.concatenate(cid), np.concatenate(kid)
            order = np.argsort(cid, kind="stable")
            cid, kid = cid[order], kid[order]
            counts = np.bincount(cid, minlength=ncell)
            rank = np.arange(len(cid)) - (np.cumsum(counts) - counts)[cid]
            return cid, kid, rank, int(counts.max())

        bm, bM = self.boxes
        c, R, z0, z1 = self.cylinders
        rb = np.column_stack([bm[:, 0] - margin, bm[:, 1] - margin, bM[:, 0] + margin, bM[:, 1] + margin]) \
            if len(bm) else np.zeros((0, 4))
        e = R + margin
        rc_ = np.column_stack([c[:, 0] - e, c[:, 1] - e, c[:, 0] + e, c[:, 1] + e]) if len(R) else np.zeros((0, 4))
        cb, kb, rkb, Kb = cell_lists(rb.tolist())
        ccid, kc, rkc, Kc = cell_lists(rc_.tolist())
        g = {"cell": cell, "nx": nx, "ny": ny, "ox": ox, "oy": oy, "Kb": Kb, "Kc": Kc}
        cnt = np.zeros(ncell, np.int32)
        if Kb:
            blo = np.full((ncell, Kb, 3), _FAR)
            bhi = np.full((ncell, Kb, 3), _FAR)
            blo[cb, rkb] = bm[kb]
            bhi[cb, rkb] = bM[kb]
            cnt += np.bincount(cb, minlength=ncell).astype(np.int32)
            g["blo"], g["bhi"] = blo, bhi
        if Kc:
            cxy = np.full((ncell, Kc, 2), _FAR)
            crr = np.zeros((ncell, Kc))
            cz = np.zeros((ncell, Kc, 2))
            cxy[ccid, rkc] = c[kc]
            crr[ccid, rkc] = R[kc]
            cz[ccid, rkc, 0] = z0[kc]
            cz[ccid, rkc, 1] = z1[kc]
            cnt += np.bincount(ccid, minlength=ncell).astype(np.int32)
            g["cxy"], g["cr"], g["cz"] = cxy, crr, cz
        g["occupied"] = cnt > 0
        g["o"] = np.array([ox, oy])
        g["inv"] = 1.0 / cell
        g["ijmax"] = np.array([nx - 1, ny - 1], np.int64)
        g["ijmul"] = np.array([ny, 1], np.int64)
        self._grids[float(margin)] = g
        return g

    def points_clear(self, P, radius: float) -> np.ndarray:
        """Vectorised: True where a point of P (N,3) is inside the bounds and has clearance >= radius
        from every obstacle solid (exact distance; a hash grid only selects the candidates).

        Parameters
        ----------
        P : array_like, shape (N, 3)
            Points, local ENU, m.
        radius : float
            Required clearance from every obstacle solid, m.

        Returns
        -------
        numpy.ndarray of bool, shape (N,)
        """
        P = np.asarray(P, float).reshape(-1, 3)
        ok = np.all((P >= self.lo) & (P <= self.hi), axis=1)
        if self.n_obstacles == 0 or len(P) == 0:
            return ok
        return ok & self._clear(P, float(radius))

    def _clear(self, P: np.ndarray, radius: float) -> np.ndarray:
        """Obstacle part of points_clear (no bounds test).  P must be (N,3) float."""
        g = self._grid(max(radius, 1e-9))
        ij = ((P[:, :2] - g["o"]) * g["inv"]).astype(np.int64)
        np.maximum(ij, 0, out=ij)
        np.minimum(ij, g["ijmax"], out=ij)
        ci = ij @ g["ijmul"]
        occ = g["occupied"][ci]
        if occ.all():
            sel = None
            Q, cs = P, ci
        else:
            sel = np.flatnonzero(occ)
            if sel.size == 0:
                return np.ones(len(P), bool)
            Q, cs = P[sel], ci[sel]
        r2 = radius * radius
        good = None
        if g["Kb"]:
            q = Q[:, None, :]
            d = np.maximum(g["blo"][cs] - q, q - g["bhi"][cs])
            np.maximum(d, 0.0, out=d)
            good = (np.einsum("nkj,nkj->nk", d, d) >= r2).all(1)
        if g["Kc"]:
            cxy = g["cxy"][cs]
            dx = Q[:, None, 0] - cxy[..., 0]
            dy = Q[:, None, 1] - cxy[..., 1]
            e = np.sqrt(dx * dx + dy * dy) - g["cr"][cs]
            np.maximum(e, 0.0, out=e)
            cz = g["cz"][cs]
            vz = np.maximum(cz[..., 0] - Q[:, None, 2], Q[:, None, 2] - cz[..., 1])
            np.maximum(vz, 0.0, out=vz)
            gc = (e * e + vz * vz >= r2).all(1)
            good = gc if good is None else (good & gc)
        if sel is None:
            return good
        ok = np.ones(len(P), bool)
        ok[sel] = good
        return ok

    def segments_free(self, a, b, radius: float, step: float | None = None) -> np.ndarray:
        """Vectorised motion check of segments a[i] -> b[i] ((3,) or (M,3) each).

        Guarantee: a True entry means *every* point of the segment is inside the bounds and has
        clearance >= ``radius``.  Each segment is sampled at spacing <= step (default radius/2) and the
        samples are tested against the conservative radius sqrt(radius^2 + step^2/4); the bounds are
        convex, so testing the two end points against them suffices.

        Parameters
        ----------
        a, b : array_like, shape (3,) or (M, 3)
            Segment start and end points, local ENU, m (broadcast against each other).
        radius : float
            Required clearance from every obstacle solid, m.
        step : float, optional
            Sample spacing along a segment, m; default ``radius / 2`` (0.05 m for radius 0).

        Returns
        -------
        numpy.ndarray of bool, shape (M,)
        """
        A = np.asarray(a, float).reshape(-1, 3)
        B = np.asarray(b, float).reshape(-1, 3)
        if len(A) != len(B):
            A, B = np.broadcast_arrays(A, B)
        M = len(A)
        if M == 0:
            return np.zeros(0, bool)
        radius = float(radius)
        if step is None:
            step = radius / 2.0 if radius > 0 else 0.05
        lo, hi = self.lo, self.hi
        inb = ((A >= lo) & (A <= hi) & (B >= lo) & (B <= hi)).all(1)
        if self.n_obstacles == 0:
            return inb
        rc = conservative_radius(radius, step)
        D = B - A
        if M == 1:
            if not inb[0]:
                return inb
            L = math.sqrt(float(D[0] @ D[0]))
            n = max(1, math.ceil(L / step))
            t = _T_CACHE.get(n)
            if t is None:
                t = _T_CACHE.setdefault(n, (np.arange(n + 1) / n)[:, None])
            return np.array([bool(self._clear(A + t * D, rc).all())])
        if not inb.all():
            idx = np.flatnonzero(inb)
            if idx.size == 0:
                return inb
            inb[idx] = self.segments_free(A[idx], B[idx], radius, step)
            return inb
        L = np.sqrt(np.einsum("ij,ij->i", D, D))
        keep = None
        if L.sum() > 3000.0 * step:
            # Coarse pre-filter: a sample closer than `radius` proves a collision, so such segments are
            # rejected without the fine pass (this never turns a colliding segment into a free one).
            cs = 4.0 * step
            nc = np.maximum(1, np.ceil(L / cs)).astype(np.int64)
            segc = np.repeat(np.arange(M), nc - 1) if (nc > 1).any() else np.zeros(0, np.int64)
            if segc.size:
                kc = np.arange(len(segc)) - (np.cumsum(nc - 1) - (nc - 1))[segc] + 1
                okc = self._clear(A[segc] + (kc / nc[segc])[:, None] * D[segc], radius)
                if not okc.all():
                    keep = np.bincount(segc[~okc], minlength=M) == 0
                    if not keep.any():
                        return keep
                    idx = np.flatnonzero(keep)
                    A, D, L = A[idx], D[idx], L[idx]
                    M = len(idx)
        n = np.maximum(1, np.ceil(L / step)).astype(np.int64)
        cnt = n + 1
        seg = np.repeat(np.arange(M), cnt)
        offs = np.cumsum(cnt) - cnt
        k = np.arange(len(seg)) - offs[seg]
        t = k / n[seg]
        P = A[seg] + t[:, None] * D[seg]
        ok = self._clear(P, rc)
        res = np.ones(M, bool) if ok.all() else (np.bincount(seg[~ok], minlength=M) == 0)
        if keep is None:
            return res
        keep[keep] = res
        return keep

    def segment_free(self, a, b, radius: float | None = None, step: float | None = None) -> bool:
        """One segment: True if every point of ``a -> b`` has clearance >= radius (see :meth:`segments_free`).

        Parameters
        ----------
        a, b : array_like, shape (3,)
            Segment end points, local ENU, m.
        radius : float, optional
            Required clearance, m; default :attr:`safety_radius`.
        step : float, optional
            Sample spacing along a segment, m; default ``radius / 2`` (0.05 m for radius 0).

        Returns
        -------
        bool
        """
        r = self.safety_radius if radius is None else radius
        return bool(self.segments_free(a, b, r, step)[0])

    def path_free(self, path, radius: float | None = None, step: float | None = None) -> bool:
        """True if every segment of the polyline is free (guaranteed clearance >= radius).

        Parameters
        ----------
        path : array_like, shape (K, 3)
            Waypoints, local ENU, m (a single point is checked as a point).
        radius : float, optional
            Required clearance, m; default :attr:`safety_radius`.
        step : float, optional
            Sample spacing along a segment, m; default ``radius / 2`` (0.05 m for radius 0).

        Returns
        -------
        bool
        """
        P = np.asarray(path, float).reshape(-1, 3)
        r = self.safety_radius if radius is None else radius
        if len(P) == 1:
            return bool(self.points_clear(P, r)[0])
        return bool(self.segments_free(P[:-1], P[1:], r, step).all())

    def free_volume_mc(self, rng: np.random.Generator, n: int = 4000, radius: float | None = None) -> float:
        """Monte-Carlo estimate of the volume of the free space (clearance >= radius) inside the bounds.

        Parameters
        ----------
        rng : numpy.random.Generator
            Source of the uniform samples.
        n : int
            Number of samples.
        radius : float, optional
            Required clearance, m; default :attr:`safety_radius`.

        Returns
        -------
        float
            Free volume, m^3 (at least ``volume / n``).
        """
        r = self.safety_radius if radius is None else radius
        P = self.lo + rng.random((n, 3)) * (self.hi - self.lo)
        frac = float(self.points_clear(P, r).mean())
        return max(frac, 1.0 / n) * self.volume


def load_world(path) -> World:
    """Read and validate a world/scenario JSON file.  Raises WorldError with a one-line message.

    Parameters
    ----------
    path : str or os.PathLike
        The JSON file (format in the module docstring).

    Returns
    -------
    World

    Raises
    ------
    WorldError
        Unreadable, not UTF-8, not JSON, or invalid content.
    """
    src = str(path)
    try:
        with open(path, encoding="utf-8") as f:
            text = f.read()
    except OSError as e:
        raise WorldError(_one_line(f"{src}: cannot read: {e.strerror or e}")) from None
    except UnicodeDecodeError as e:
        raise WorldError(_one_line(f"{src}: not UTF-8 text: {e.reason}")) from None
    try:
        d = json.loads(text)
    except json.JSONDecodeError as e:
        raise WorldError(_one_line(f"{src}: invalid JSON at line {e.lineno} column {e.colno}: {e.msg}")) from None
    return World.from_dict(d, source=src)


def ring_offsets(spacing: float, n: int):
    """Candidate (east, north) offsets around a point: rings of 8, 16, ... points ``spacing`` apart.

    Shared by the fleet launcher (spawn points around the world's start) and the fleet ground script
    (goal points around the world's goal), so both place vehicles by the same rule.

    Parameters
    ----------
    spacing : float
        Radial distance between rings (ring k has radius ``k * spacing`` and ``8 k`` points), m.
    n : int
        Number of offsets wanted.

    Returns
    -------
    list of tuple of (float, float)
        At least ``n`` offsets (whole rings), (east, north) m, rounded to 1 mm, innermost first.
    """
    out = []
    ring = 1
    while len(out) < n:
        r = ring * spacing
        for k in range(8 * ring):
            a = 2 * math.pi * k / (8 * ring)
            out.append((round(r * math.cos(a), 3), round(r * math.sin(a), 3)))
        ring += 1
    return out
