"""2-D grid (histogram) Bayes filter of the notes' State Estimation section, in plain numpy.

Grid orientation: ``belief[row, col]``; **row 0 is the northern edge and rows grow southwards; col 0
is the western edge and cols grow eastwards** (a north-up map printed as text).  Actions move one
cell: north = (-1, 0), east = (0, +1), south = (+1, 0), west = (0, -1) in (d_row, d_col).

Motion model (notes: "60 % success rate, 10 % to stay / move too far / move one up / move one
down"), for a commanded direction ``d`` from cell ``x``:

=========  ==========================  ===========
prob       outcome                     target cell
=========  ==========================  ===========
0.6        success                     x + d
0.1        stay                        x
0.1        move too far                x + 2d
0.1        slip "up"                   x + d + l   (l = d rotated 90 deg counter-clockwise on the map)
0.1        slip "down"                 x + d - l
=========  ==========================  ===========

"Up/down" are the two perpendicular neighbours of the target cell; for u = east, up = north and down
= south as in the notes' picture; for u = north, "up" is west (the left-hand side of the motion).
The model is symmetric in up/down, so the convention only matters for labelling.

Boundary: a move whose target lies outside the grid ends in the nearest cell inside (each
coordinate clamped) -- the robot stops at the wall, so probability mass never leaves the grid and
``predict`` conserves it exactly.  (filterpy's ``discrete_bayes`` is not used: it mis-normalises 2-D
grids and wraps across rows, see anchors.md Part 2 §A.4.)

Sensor model: binary marker detector.  ``P(z = marker | x)`` is ``p_hit_at_marker`` on a marker cell,
``p_hit_neighbour`` on its 4-connected neighbours (N/E/S/W) and ``p_false`` elsewhere.  A *float*
``marker_map`` is read as the probability distribution of a single marker's position (it is then
marginalised: ``P(z|x) = sum_m P(m) P(z|x, m)``), which is how the "moving marker" question is
answered in ``docs/estimation.md``.

Run ``python -m autopilot.estimation.histogram [--png DIR]`` for the notes' example
(:mod:`autopilot.estimation.histogram_example`).
"""
from __future__ import annotations

import numpy as np

ACTIONS: dict[str, tuple[int, int]] = {"north": (-1, 0), "east": (0, 1), "south": (1, 0), "west": (0, -1)}
P_SUCCESS, P_STAY, P_OVERSHOOT, P_SLIP_UP, P_SLIP_DOWN = 0.6, 0.1, 0.1, 0.1, 0.1


def _direction(action) -> tuple[int, int]:
    if isinstance(action, str):
        try:
            return ACTIONS[action.lower()]
        except KeyError:
            raise ValueError(f"unknown action {action!r}; use one of {sorted(ACTIONS)}") from None
    dr, dc = int(action[0]), int(action[1])
    if abs(dr) + abs(dc) != 1:
        raise ValueError(f"action {action!r} is not a unit N/E/S/W move")
    return dr, dc


def motion_outcomes(action) -> list[tuple[float, tuple[int, int]]]:
    """The notes' motion model for one action: the five outcomes and their probabilities.

    Parameters
    ----------
    action : str or tuple of 2 int
        "north" / "east" / "south" / "west" (any case) or a unit move ``(d_row, d_col)``.

    Returns
    -------
    list of (float, (int, int))
        ``(probability, (d_row, d_col))`` for success, stay, too far, slip up, slip down (sum 1).

    Raises
    ------
    ValueError
        If the action is not one of the four unit moves.
    """
    dr, dc = _direction(action)
    lr, lc = -dc, dr            # 90 deg counter-clockwise on a north-up map: east -> north, north -> west
    return [(P_SUCCESS, (dr, dc)), (P_STAY, (0, 0)), (P_OVERSHOOT, (2 * dr, 2 * dc)),
            (P_SLIP_UP, (dr + lr, dc + lc)), (P_SLIP_DOWN, (dr - lr, dc - lc))]


def _shift_clamped(b: np.ndarray, dr: int, dc: int) -> np.ndarray:
    rows, cols = b.shape
    tr = np.clip(np.arange(rows) + dr, 0, rows - 1)
    tc = np.clip(np.arange(cols) + dc, 0, cols - 1)
    out = np.zeros_like(b)
    np.add.at(out, (tr[:, None], tc[None, :]), b)
    return out


def predict(belief: np.ndarray, action) -> np.ndarray:
    """Motion update  bel_bar(x_t) = sum_{x_{t-1}} P(x_t | x_{t-1}, u_t) bel(x_{t-1}).

    Parameters
    ----------
    belief : numpy.ndarray, shape (rows, cols)
        Probability of each cell (row 0 north, col 0 west); sums to 1.
    action : str or tuple of 2 int
        "north" / "east" / "south" / "west" (any case) or a unit move ``(d_row, d_col)``.

    Returns
    -------
    numpy.ndarray, shape (rows, cols)
        The predicted belief; moves past the edge stop at the wall, so the sum is conserved.

    Raises
    ------
    ValueError
        If ``belief`` is not 2-D or the action is not a unit move.
    """
    b = np.asarray(belief, dtype=float)
    if b.ndim != 2:
        raise ValueError("belief must be a 2-D grid")
    out = np.zeros_like(b)
    for p, (dr, dc) in motion_outcomes(action):
        out += p * _shift_clamped(b, dr, dc)
    return out


def _neighbour_sum(m: np.ndarray) -> np.ndarray:
    """For each cell, the sum of m over its 4-connected neighbours (zero outside the grid)."""
    s = np.zeros_like(m, dtype=float)
    s[1:, :] += m[:-1, :]
    s[:-1, :] += m[1:, :]
    s[:, 1:] += m[:, :-1]
    s[:, :-1] += m[:, 1:]
    return s


def hit_probability(marker_map: np.ndarray, p_hit_at_marker: float, p_hit_neighbour: float,
                    p_false: float) -> np.ndarray:
    """P(z = marker | x) for every cell.

    Parameters
    ----------
    marker_map : numpy.ndarray, shape (rows, cols)
        bool: marker cells; float: the probability distribution of one marker's position.
    p_hit_at_marker : float
        P(z = marker | x on a marker cell), in [0, 1].
    p_hit_neighbour : float
        P(z = marker | x 4-connected to a marker cell), in [0, 1].
    p_false : float
        P(z = marker | x elsewhere) (false detection), in [0, 1].

    Returns
    -------
    numpy.ndarray, shape (rows, cols)
        Detection probability per cell (marginalised over the marker position for a float map).
    """
    m = np.asarray(marker_map)
    if m.dtype == bool:
        near = _neighbour_sum(m.astype(float)) > 0
        return np.where(m, p_hit_at_marker, np.where(near, p_hit_neighbour, p_false)).astype(float)
    pm = m.astype(float)        # distribution of one marker's position
    return p_false + (p_hit_at_marker - p_false) * pm + (p_hit_neighbour - p_false) * _neighbour_sum(pm)


def likelihood(z: bool, marker_map, p_hit_at_marker: float, p_hit_neighbour: float, p_false: float) -> np.ndarray:
    """P(z | x) for every cell.

    Parameters
    ----------
    z : bool
        The observation: True = marker detected.
    marker_map : numpy.ndarray, shape (rows, cols)
        bool: marker cells; float: the probability distribution of one marker's position.
    p_hit_at_marker : float
        P(z = marker | x on a marker cell), in [0, 1].
    p_hit_neighbour : float
        P(z = marker | x 4-connected to a marker cell), in [0, 1].
    p_false : float
        P(z = marker | x elsewhere) (false detection), in [0, 1].

    Returns
    -------
    numpy.ndarray, shape (rows, cols)
        :func:`hit_probability` for z = True, its complement for z = False.
    """
    hit = hit_probability(marker_map, p_hit_at_marker, p_hit_neighbour, p_false)
    return hit if z else 1.0 - hit


def update(belief: np.ndarray, z: bool, marker_map, p_hit_at_marker: float, p_hit_neighbour: float,
           p_false: float) -> np.ndarray:
    """Observation update  bel(x_t) = eta P(z_t | x_t) bel_bar(x_t), normalised over the whole grid.

    Parameters
    ----------
    belief : numpy.ndarray, shape (rows, cols)
        Probability of each cell (row 0 north, col 0 west); sums to 1.
    z : bool
        The observation: True = marker detected.
    marker_map : numpy.ndarray, shape (rows, cols)
        bool: marker cells; float: the probability distribution of one marker's position.
    p_hit_at_marker : float
        P(z = marker | x on a marker cell), in [0, 1].
    p_hit_neighbour : float
        P(z = marker | x 4-connected to a marker cell), in [0, 1].
    p_false : float
        P(z = marker | x elsewhere) (false detection), in [0, 1].

    Returns
    -------
    numpy.ndarray, shape (rows, cols)
        The posterior belief (sums to 1).

    Raises
    ------
    ValueError
        If the observation has zero probability under ``belief``.
    """
    post = likelihood(z, marker_map, p_hit_at_marker, p_hit_neighbour, p_false) * np.asarray(belief, dtype=float)
    total = post.sum()
    if not total > 0.0:
        raise ValueError("observation has zero probability under the current belief")
    return post / total


def normalize(belief: np.ndarray) -> np.ndarray:
    """Scale a non-negative grid to sum 1.

    Parameters
    ----------
    belief : numpy.ndarray, shape (rows, cols)
        Non-negative weights with a positive sum.

    Returns
    -------
    numpy.ndarray, shape (rows, cols)
        ``belief / belief.sum()`` as float.
    """
    b = np.asarray(belief, dtype=float)
    return b / b.sum()


def where_is_the_robot(belief: np.ndarray) -> tuple[tuple[int, int], float]:
    """The most probable cell.

    Parameters
    ----------
    belief : numpy.ndarray, shape (rows, cols)
        Probability of each cell (row 0 north, col 0 west); sums to 1.

    Returns
    -------
    ((int, int), float)
        ``(row, col)`` of the most probable cell (first one on ties, row-major) and its probability.
    """
    i = int(np.argmax(belief))
    rc = np.unravel_index(i, belief.shape)
    return (int(rc[0]), int(rc[1])), float(belief.flat[i])


if __name__ == "__main__":
    # the worked example lives in its own module (it imports this one): run it as the script
    import runpy
    runpy.run_module("autopilot.estimation.histogram_example", run_name="__main__")
