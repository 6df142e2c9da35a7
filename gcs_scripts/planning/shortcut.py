"""Path post-processing: greedy shortcutting, random shortcuts and an elastic "pull-tight" smoother.

Every operation only accepts a modification whose new segments pass ``world.segments_free`` (guaranteed
clearance >= radius), so a collision-free input path stays collision-free.  All randomness comes from the
generator passed in; the only clock use is the optional deadline.
"""
from __future__ import annotations

import math
import time

import numpy as np

__all__ = ["path_length", "greedy_shortcut", "random_shortcuts", "polish", "simplify_collinear"]


def path_length(P) -> float:
    P = np.asarray(P, float)
    if len(P) < 2:
        return 0.0
    d = np.diff(P, axis=0)
    return float(np.sqrt(np.einsum("ij,ij->i", d, d)).sum())


def _seg_len(P):
    d = np.diff(P, axis=0)
    return np.sqrt(np.einsum("ij,ij->i", d, d))


def greedy_shortcut(world, P, radius: float, window: int = 64) -> np.ndarray:
    """From each kept vertex jump to the farthest later vertex (within ``window`` vertices) that it sees."""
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
    """Drop interior vertices that lie on the segment between their neighbours (within tol metres)."""
    P = np.asarray(P, float)
    if len(P) <= 2:
        return P
    keep = [0]
    for i in range(1, len(P) - 1):
        a, v, b = P[keep[-1]], P[i], P[i + 1]
        if np.linalg.norm(v - a) + np.linalg.norm(b - v) - np.linalg.norm(b - a) > tol:
            keep.append(i)
    keep.append(len(P) - 1)
    return P[keep]


def _resample(P, max_len: float) -> np.ndarray:
    """Insert evenly spaced vertices so no segment is longer than max_len."""
    L = _seg_len(P)
    k = np.maximum(1, np.ceil(L / max_len).astype(np.int64))
    if (k == 1).all():
        return P
    out = [P[:1]]
    for i in range(len(P) - 1):
        t = (np.arange(1, k[i] + 1) / k[i])[:, None]
        out.append(P[i] + t * (P[i + 1] - P[i]))
    return np.vstack(out)


def random_shortcuts(world, P, radius: float, rng: np.random.Generator, n_try: int = 24,
                     max_span: float | None = None) -> tuple[np.ndarray, bool]:
    """Try ``n_try`` random shortcuts between points on the path (arc-length parameters), apply the
    best non-overlapping free ones.  Returns (path, changed)."""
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


def _pull(world, P, radius, alpha, parity, goal=None, goal_radius=None):
    """Move every interior vertex of the given parity a fraction alpha towards the closest point of the
    chord between its neighbours; accept where both new segments are free."""
    n = len(P)
    idx = np.arange(1 + parity, n - 1, 2)
    moved = 0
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
            fr = world.segments_free(np.vstack([P[sel - 1], C]), np.vstack([C, P[sel + 1]]), radius)
            ok = fr[:len(sel)] & fr[len(sel):]
            P[sel[ok]] = C[ok]
            alpha[sel[ok]] = np.minimum(1.0, alpha[sel[ok]] * 2.0)
            alpha[sel[~ok]] *= 0.5
            moved = int(ok.sum())
    # the last vertex may slide inside the goal ball towards the previous vertex
    if goal is not None and n >= 2 and (n - 1) % 2 == parity:
        prev = P[-2]
        g = np.asarray(goal, float)
        d = prev - g
        dn = float(np.linalg.norm(d))
        rad = goal_radius * (1.0 - 1e-6) - 1e-6
        target = prev if dn <= rad else g + d * (rad / dn)
        step = target - P[-1]
        if float(step @ step) > 1e-14:
            c = P[-1] + alpha[-1] * step
            if world.segments_free(prev, c, radius)[0]:
                P[-1] = c
                alpha[-1] = min(1.0, alpha[-1] * 2.0)
                moved += 1
            else:
                alpha[-1] *= 0.5
    return moved


def polish(world, path, radius: float, rng: np.random.Generator, *, goal=None, goal_radius: float | None = None,
           deadline: float | None = None, clock=time.perf_counter, max_rounds: int = 400,
           min_seg: float | None = None, tol: float = 1e-5) -> np.ndarray:
    """Shortcut and pull the path tight.  Stops at convergence (relative length change < tol over a
    round at the finest resolution), after ``max_rounds`` or at the deadline.  If ``goal`` is given the last
    vertex may move within the goal ball (``goal_radius``) to shorten the path."""
    P = np.array(path, float)
    if len(P) < 2:
        return P
    P = greedy_shortcut(world, P, radius)
    min_seg = min_seg if min_seg is not None else max(2.0 * radius, 0.25)
    total = path_length(P)
    seg = max(min_seg, total / 8.0)
    best = total
    alpha = None
    stall = 0
    for rnd in range(max_rounds):
        if deadline is not None and clock() >= deadline:
            break
        P = _resample(P, seg)
        alpha = np.ones(len(P))
        for _ in range(3):
            m = _pull(world, P, radius, alpha, 0, goal, goal_radius)
            m += _pull(world, P, radius, alpha, 1, goal, goal_radius)
            if deadline is not None and clock() >= deadline:
                break
        P, _ = random_shortcuts(world, P, radius, rng, max_span=8.0 * seg)
        P = simplify_collinear(P, 1e-7)
        L = path_length(P)
        rel = (best - L) / max(best, 1e-9)
        best = min(best, L)
        if rel < tol:
            if seg <= min_seg * 1.0001:
                stall += 1
                if stall >= 3:
                    break
            seg = max(min_seg, seg * 0.5)
        else:
            stall = 0
    return P
