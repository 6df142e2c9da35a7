"""Path post-processing primitives: length, greedy shortcutting, random shortcuts, resampling, collinear
vertices (the polishing rounds built on them are in :mod:`.polishing`).

Every operation only accepts a modification whose new segments pass ``world.segments_free`` (guaranteed
clearance >= radius), so a collision-free input path stays collision-free.  All randomness comes from the
generator passed in; the only clock use is the optional deadline.
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["path_length", "greedy_shortcut", "random_shortcuts", "simplify_collinear"]


def path_length(P) -> float:
    """Length of a polyline.

    Parameters
    ----------
    P : array_like, shape (k, 3)
        Waypoints, m.

    Returns
    -------
    float
        Sum of segment lengths, m (0 for fewer than 2 points).
    """
    P = np.asarray(P, float)
    if len(P) < 2:
        return 0.0
    d = np.diff(P, axis=0)
    return float(np.sqrt(np.einsum("ij,ij->i", d, d)).sum())


def _seg_len(P):
    d = np.diff(P, axis=0)
    return np.sqrt(np.einsum("ij,ij->i", d, d))


def greedy_shortcut(world, P, radius: float, window: int = 64) -> np.ndarray:
    """From each kept vertex jump to the farthest later vertex (within ``window`` vertices) that it sees.

    Parameters
    ----------
    world : World
        Obstacles and bounds (local ENU, m).
    P : array_like, shape (k, 3)
        Collision-free path, m.
    radius : float
        Clearance every new segment must keep, m.
    window : int
        How many later vertices are tried from each kept one.

    Returns
    -------
    numpy.ndarray, shape (j, 3)
        A subsequence of ``P`` (first and last kept).
    """
    P = np.asarray(P, float)
    n = len(P)
    if n <= 2:
        return P.copy()
    out = [0]
    i = 0
    while i < n - 1:
        js = np.arange(min(n - 1, i + window), i + 1, -1)  # far -> near, excluding i+1 (always kept edge)
        j = i + 1
        if js.size:
            fr = world.segments_free(np.broadcast_to(P[i], (len(js), 3)), P[js], radius)
            if fr.any():
                j = int(js[np.argmax(fr)])
        out.append(j)
        i = j
    return P[out].copy()


def simplify_collinear(P, tol: float = 1e-9) -> np.ndarray:
    """Drop interior vertices that lie on the segment between their neighbours (within tol metres).

    Parameters
    ----------
    P : array_like, shape (k, 3)
        Path, m.
    tol : float
        Distance tolerance, m.

    Returns
    -------
    numpy.ndarray, shape (j, 3)
    """
    P = np.asarray(P, float)
    if len(P) <= 2:
        return P
    Q = P.tolist()  # plain floats: math.dist is far cheaper than numpy on single 3-vectors
    dist = math.dist
    keep = [0]
    a = Q[0]
    for i in range(1, len(Q) - 1):
        v, b = Q[i], Q[i + 1]
        if dist(a, v) + dist(v, b) - dist(a, b) > tol:
            keep.append(i)
            a = v
    keep.append(len(P) - 1)
    return P[keep]


def _resample(P, max_len: float) -> np.ndarray:
    """Insert evenly spaced vertices so no segment is longer than max_len."""
    L = _seg_len(P)
    k = np.maximum(1, np.ceil(L / max_len).astype(np.int64))
    if (k == 1).all():
        return P
    seg = np.repeat(np.arange(len(P) - 1), k)
    j = np.arange(len(seg)) - (np.cumsum(k) - k)[seg] + 1  # 1 .. k[i] on segment i
    t = (j / k[seg])[:, None]
    return np.vstack([P[:1], P[seg] + t * (P[seg + 1] - P[seg])])


def random_shortcuts(world, P, radius: float, rng: np.random.Generator, n_try: int = 24,
                     max_span: float | None = None) -> tuple[np.ndarray, bool]:
    """Try ``n_try`` random shortcuts between points on the path (arc-length parameters), apply the
    best non-overlapping free ones.  Returns (path, changed).

    Parameters
    ----------
    world : World
        Obstacles and bounds (local ENU, m).
    P : numpy.ndarray, shape (k, 3)
        Path, m.
    radius : float
        Clearance every new segment must keep, m.
    rng : numpy.random.Generator
        The only source of randomness.
    n_try : int
        Candidate shortcuts.
    max_span : float, optional
        Longest arc length a shortcut may skip, m (default the whole path).

    Returns
    -------
    path : numpy.ndarray, shape (j, 3)
    changed : bool
    """
    L = _seg_len(P)
    s = np.concatenate([[0.0], np.cumsum(L)])
    total = s[-1]
    if len(P) < 3 or total <= 0:
        return P, False
    span = total if max_span is None else min(total, max_span)
    u = rng.random(n_try) * total
    w = rng.random(n_try) * span
    a = np.clip(u - 0.5 * w, 0.0, total)
    b = np.clip(u + 0.5 * w, 0.0, total)

    def point(t):
        i = np.clip(np.searchsorted(s, t, side="right") - 1, 0, len(L) - 1)
        f = np.where(L[i] > 0, (t - s[i]) / np.where(L[i] > 0, L[i], 1.0), 0.0)
        return P[i] + f[:, None] * (P[i + 1] - P[i]), i

    pa, ia = point(a)
    pb, ib = point(b)
    valid = ib > ia  # at least one vertex strictly between
    if not valid.any():
        return P, False
    idx = np.flatnonzero(valid)
    saving = (b[idx] - a[idx]) - np.linalg.norm(pb[idx] - pa[idx], axis=1)
    good = saving > 1e-6
    idx, saving = idx[good], saving[good]
    if idx.size == 0:
        return P, False
    fr = world.segments_free(pa[idx], pb[idx], radius)
    idx, saving = idx[fr], saving[fr]
    if idx.size == 0:
        return P, False
    order = np.argsort(-saving)
    chosen = []
    for k in idx[order]:
        if all(b[k] <= a[c] or a[k] >= b[c] for c in chosen):
            chosen.append(k)
    chosen.sort(key=lambda k: -a[k])  # apply from the back so indices stay valid
    P = P.copy()
    for k in chosen:
        P = np.vstack([P[:ia[k] + 1], pa[k][None], pb[k][None], P[ib[k] + 1:]])
    return _dedup(P), True


def _dedup(P, tol=1e-9):
    keep = np.concatenate([[True], np.linalg.norm(np.diff(P, axis=0), axis=1) > tol])
    if not keep[-1]:  # keep the exact end point; drop the kept duplicate before it (never the start)
        j = int(np.flatnonzero(keep)[-1])
        if j > 0:
            keep[j] = False
        keep[-1] = True
    return P[keep]
