"""Search tree with parent pointers, children lists, costs and a nearest-neighbour index."""
from __future__ import annotations

import math
import os

import numpy as np

from .nn import KDTreeNN

__all__ = ["Tree"]


class Tree:
    """Nodes ``X[:n]``, ``parent[:n]`` (-1 for the root), ``cost[:n]`` (cost-to-come along the tree).

    Arrays grow by doubling; rows at and beyond ``n`` are unused.

    Parameters
    ----------
    root : array_like of 3 float
        Root node, local ENU, m.
    capacity : int
        Initial array capacity (at least 16).

    Attributes
    ----------
    X : numpy.ndarray, shape (capacity, 3)
        Node positions, local ENU, m.
    parent : numpy.ndarray of int64, shape (capacity,)
        Parent index, -1 for the root.
    cost : numpy.ndarray, shape (capacity,)
        Cost-to-come (path length from the root along the tree), m.
    children : list of list of int
        Children of each node.
    n : int
        Number of nodes.
    nn : KDTreeNN
        Nearest-neighbour index over ``X[:n]``.
    """

    def __init__(self, root, capacity: int = 4096):
        capacity = max(16, int(capacity))
        self.X = np.empty((capacity, 3))
        self.parent = np.full(capacity, -1, np.int64)
        self.cost = np.zeros(capacity)
        self.children: list[list[int]] = [[]]
        self.X[0] = root
        self.n = 1
        self.nn = KDTreeNN(lambda: self.X)
        self.nn.added()

    def _grow(self):
        cap = 2 * len(self.X)
        for name, fill in (("X", None), ("parent", -1), ("cost", 0.0)):
            old = getattr(self, name)
            new = np.empty((cap,) + old.shape[1:], old.dtype)
            if fill is not None:
                new[:] = fill
            new[:len(old)] = old
            setattr(self, name, new)

    def add(self, x, parent: int, cost: float) -> int:
        """Append a node.

        Parameters
        ----------
        x : array_like of 3 float
            Node position, local ENU, m.
        parent : int
            Index of its parent.
        cost : float
            Its cost-to-come, m.

        Returns
        -------
        int
            Index of the new node.
        """
        if self.n == len(self.X):
            self._grow()
        i = self.n
        self.X[i] = x
        self.parent[i] = parent
        self.cost[i] = cost
        self.children.append([])
        self.children[parent].append(i)
        self.n += 1
        self.nn.added()
        return i

    def edge_length(self, i: int) -> float:
        """Length of the edge from node i's parent to node i.

        Parameters
        ----------
        i : int
            Node index.

        Returns
        -------
        float
            Edge length, m (0 for the root).
        """
        p = self.parent[i]
        return 0.0 if p < 0 else float(np.linalg.norm(self.X[i] - self.X[p]))

    def set_parent(self, j: int, new_parent: int) -> None:
        r"""Rewire: E <- E \ {(parent(j), j)} U {(new_parent, j)}, then propagate the new cost to every
        descendant of j (cost(child) = cost(parent) + |edge|, recomputed level by level).

        Parameters
        ----------
        j : int
            Node to rewire.
        new_parent : int
            Its new parent.
        """
        old = int(self.parent[j])
        if old >= 0:
            self.children[old].remove(j)
        self.parent[j] = new_parent
        self.children[new_parent].append(j)
        self.cost[j] = self.cost[new_parent] + float(np.linalg.norm(self.X[j] - self.X[new_parent]))
        self.propagate_costs(j)

    def propagate_costs(self, j: int) -> int:
        """Recompute the cost of all descendants of j from j's cost.  Returns how many were updated.

        Parameters
        ----------
        j : int
            Node whose cost changed.

        Returns
        -------
        int
            Number of descendants updated.
        """
        ch = self.children
        front = ch[j]
        count = 0
        while front:
            k = np.asarray(front, np.int64)
            p = self.parent[k]
            d = self.X[k] - self.X[p]
            self.cost[k] = self.cost[p] + np.sqrt(np.einsum("ij,ij->i", d, d))
            count += len(k)
            nxt = []
            for i in front:
                if ch[i]:
                    nxt.extend(ch[i])
            front = nxt
        return count

    def recompute_costs(self) -> None:
        """Recompute every node's cost from the root's along the tree (as :meth:`propagate_costs` of the
        root; compiled, :func:`_costs_from_root`, when numba is there: a deep tree has many levels)."""
        n = self.n
        if _COSTS is None or n < 2:
            self.propagate_costs(0)
            return
        par = np.asarray(self.parent[1:n], np.int64)
        items = np.argsort(par, kind="stable") + 1
        start = np.zeros(n + 1, np.int64)
        np.cumsum(np.bincount(par, minlength=n), out=start[1:])
        _COSTS(self.X, start, items, 0, self.cost, np.empty(n, np.int64))

    def path_to(self, i: int) -> np.ndarray:
        """The tree path from the root to node i.

        Parameters
        ----------
        i : int
            Node index.

        Returns
        -------
        numpy.ndarray, shape (k, 3)
            Waypoints root first, local ENU, m (a copy).
        """
        idx = []
        while i >= 0:
            idx.append(i)
            i = int(self.parent[i])
        return self.X[idx[::-1]].copy()

    def depth_first(self, j: int) -> list[int]:
        """Node j and all its descendants, depth-first.

        Parameters
        ----------
        j : int
            Subtree root.

        Returns
        -------
        list of int
            Indices, ``j`` first.
        """
        out, stack = [], [j]
        while stack:
            i = stack.pop()
            out.append(i)
            stack.extend(self.children[i])
        return out


def tree_from_arrays(X, parent, cost=None, capacity: int | None = None) -> Tree:
    """A Tree holding given nodes: positions, parent links and (optionally) costs, children and the NN index rebuilt.

    Parameters
    ----------
    X : numpy.ndarray, shape (n, 3)
        Node positions, m; ``X[0]`` is the root.
    parent : array_like of int, shape (n,)
        Parent index of each node (the root's is ignored for the children lists).
    cost : array_like of float, shape (n,), optional
        Cost-to-come of each node, m (default: left as the Tree initialises it; recompute with
        :meth:`Tree.propagate_costs`).
    capacity : int, optional
        Capacity of the tree (default ``max(4096, 2 n)``).

    Returns
    -------
    Tree
    """
    n = len(X)
    T = Tree(X[0], capacity or max(4096, 2 * n))
    T.X[:n] = X
    T.parent[:n] = parent
    if cost is not None:
        T.cost[:n] = cost
    T.n = n
    # children lists in ascending order (a stable sort of the non-root nodes by parent)
    par = np.asarray(T.parent[1:n], np.int64)
    order = np.argsort(par, kind="stable") + 1
    bounds = np.cumsum(np.bincount(par, minlength=n))[:-1] if n > 1 else np.zeros(0, np.int64)
    T.children = [a.tolist() for a in np.split(order, bounds)] if n > 1 else [[]]
    T.nn = type(T.nn)(lambda: T.X)
    T.nn.added(n)
    return T


def _costs_from_root(X, start, items, root, cost, stack):
    """Depth-first from ``root`` over CSR children (``items[start[i]:start[i + 1]]``):
    ``cost[k] = cost[parent] + |X[k] - X[parent]|`` for every descendant (numba-compilable)."""
    top = 0
    stack[0] = root
    while top >= 0:
        i = stack[top]
        top -= 1
        for q in range(start[i], start[i + 1]):
            k = items[q]
            d0, d1, d2 = X[k, 0] - X[i, 0], X[k, 1] - X[i, 1], X[k, 2] - X[i, 2]
            cost[k] = cost[i] + math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
            top += 1
            stack[top] = k


_COSTS = None
if os.environ.get("SITL_NO_NUMBA", "") in ("", "0"):
    try:
        from numba import njit
        _COSTS = njit(cache=True)(_costs_from_root)
    except ImportError:
        pass
if _COSTS is not None:  # compile (or load from numba's cache) at import, outside any timed planning call
    _COSTS(np.zeros((2, 3)), np.array([0, 1, 1], np.int64), np.array([1], np.int64), 0, np.zeros(2),
           np.empty(2, np.int64))
