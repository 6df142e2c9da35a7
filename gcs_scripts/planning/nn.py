"""Nearest-neighbour structure for the planners' trees.

A scipy ``cKDTree`` over the older nodes plus a small brute-force buffer of the newest ones.
The KD-tree is rebuilt when the buffer grows past ``max(min_buffer, rebuild_ratio * n_tree)``, so the
amortised rebuild cost is O(log n) per insertion and Nearest/Near queries are sub-linear.
"""
from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

__all__ = ["KDTreeNN"]


class KDTreeNN:
    """Indexes the first ``n`` rows of ``points()`` (a callable returning the tree's node array, which may
    be reallocated as the tree grows).  Call :meth:`added` after appending a node.

    Parameters
    ----------
    points : callable
        Returns the node array, shape (capacity, 3) (local ENU, m).
    min_buffer : int
        Smallest brute-force buffer that triggers a KD-tree rebuild.
    rebuild_ratio : float
        Rebuild when the buffer exceeds this fraction of the KD-tree's size.

    Attributes
    ----------
    n : int
        Nodes indexed.
    n_tree : int
        Nodes in the KD-tree (the rest are in the buffer).
    rebuilds : int
        KD-tree rebuilds so far.
    """

    def __init__(self, points, min_buffer: int = 48, rebuild_ratio: float = 0.3):
        self._points = points
        self.n = 0
        self.n_tree = 0
        self.kd = None
        self.min_buffer = int(min_buffer)
        self.rebuild_ratio = float(rebuild_ratio)
        self.rebuilds = 0

    def added(self, count: int = 1) -> None:
        """Register nodes appended to the array (rebuilds the KD-tree when the buffer is too large).

        Parameters
        ----------
        count : int
            Number of nodes appended.
        """
        self.n += count
        if self.n - self.n_tree > max(self.min_buffer, self.rebuild_ratio * self.n_tree):
            self.kd = cKDTree(self._points()[:self.n].copy(), balanced_tree=False, compact_nodes=False)
            self.n_tree = self.n
            self.rebuilds += 1

    def nearest(self, x) -> tuple[int, float]:
        """Index of and distance to the node nearest to x.

        Parameters
        ----------
        x : array_like of 3 float
            Query point, m.

        Returns
        -------
        index : int
            Nearest node (-1 if the index is empty).
        distance : float
            Its Euclidean distance, m.
        """
        X = self._points()
        best_i, best_d = -1, np.inf
        if self.kd is not None:
            d, i = self.kd.query(x)
            best_i, best_d = int(i), float(d)
        if self.n > self.n_tree:
            B = X[self.n_tree:self.n] - x
            d2 = np.einsum("ij,ij->i", B, B)
            j = int(np.argmin(d2))
            dj = float(np.sqrt(d2[j]))
            if dj < best_d:
                best_i, best_d = self.n_tree + j, dj
        return best_i, best_d

    def near(self, x, r: float) -> np.ndarray:
        """Indices (int64 array, unsorted) of all nodes within distance r of x.

        Parameters
        ----------
        x : array_like of 3 float
            Query point, m.
        r : float
            Radius, m (inclusive).

        Returns
        -------
        numpy.ndarray of int64
        """
        X = self._points()
        parts = []
        if self.kd is not None:
            idx = self.kd.query_ball_point(x, r, return_sorted=False)
            if idx:
                parts.append(np.asarray(idx, np.int64))
        if self.n > self.n_tree:
            B = X[self.n_tree:self.n] - x
            d2 = np.einsum("ij,ij->i", B, B)
            m = np.flatnonzero(d2 <= r * r)
            if m.size:
                parts.append(m + self.n_tree)
        if not parts:
            return np.zeros(0, np.int64)
        return parts[0] if len(parts) == 1 else np.concatenate(parts)

    def nearest_many(self, Q) -> tuple[np.ndarray, np.ndarray]:
        """Vectorised :meth:`nearest` for the rows of Q (m, 3): (indices int64 (m,), distances (m,)).

        Parameters
        ----------
        Q : array_like, shape (m, 3)
            Query points, m.

        Returns
        -------
        indices : numpy.ndarray of int64, shape (m,)
        distances : numpy.ndarray, shape (m,)
            m (metres).
        """
        Q = np.asarray(Q, float).reshape(-1, 3)
        X = self._points()
        m = len(Q)
        best_i = np.full(m, -1, np.int64)
        best_d = np.full(m, np.inf)
        if self.kd is not None:
            d, i = self.kd.query(Q)
            best_i[:] = i
            best_d[:] = d
        if self.n > self.n_tree:
            B = X[self.n_tree:self.n]
            D2 = (np.einsum("ij,ij->i", Q, Q)[:, None] - 2.0 * Q @ B.T
                  + np.einsum("ij,ij->i", B, B)[None, :])
            j = np.argmin(D2, axis=1)
            Dj = Q - B[j]
            dj = np.sqrt(np.einsum("ij,ij->i", Dj, Dj))  # exact distance of the chosen buffer node
            better = dj < best_d
            best_i[better] = self.n_tree + j[better]
            best_d[better] = dj[better]
        return best_i, best_d
