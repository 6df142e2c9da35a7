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

Run ``python -m autopilot.estimation.histogram [--png DIR]`` for the notes' example.
"""
from __future__ import annotations

import argparse
import os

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
    """[(probability, (d_row, d_col))] of the notes' motion model for one action."""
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
    """Motion update  bel_bar(x_t) = sum_{x_{t-1}} P(x_t | x_{t-1}, u_t) bel(x_{t-1})."""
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
    """P(z = marker | x) for every cell."""
    m = np.asarray(marker_map)
    if m.dtype == bool:
        near = _neighbour_sum(m.astype(float)) > 0
        return np.where(m, p_hit_at_marker, np.where(near, p_hit_neighbour, p_false)).astype(float)
    pm = m.astype(float)        # distribution of one marker's position
    return p_false + (p_hit_at_marker - p_false) * pm + (p_hit_neighbour - p_false) * _neighbour_sum(pm)


def likelihood(z: bool, marker_map, p_hit_at_marker: float, p_hit_neighbour: float, p_false: float) -> np.ndarray:
    hit = hit_probability(marker_map, p_hit_at_marker, p_hit_neighbour, p_false)
    return hit if z else 1.0 - hit


def update(belief: np.ndarray, z: bool, marker_map, p_hit_at_marker: float, p_hit_neighbour: float,
           p_false: float) -> np.ndarray:
    """Observation update  bel(x_t) = eta P(z_t | x_t) bel_bar(x_t), normalised over the whole grid."""
    post = likelihood(z, marker_map, p_hit_at_marker, p_hit_neighbour, p_false) * np.asarray(belief, dtype=float)
    total = post.sum()
    if not total > 0.0:
        raise ValueError("observation has zero probability under the current belief")
    return post / total


def normalize(belief: np.ndarray) -> np.ndarray:
    b = np.asarray(belief, dtype=float)
    return b / b.sum()


def where_is_the_robot(belief: np.ndarray) -> tuple[tuple[int, int], float]:
    """(row, col) of the most probable cell and its probability (first one on ties, row-major)."""
    i = int(np.argmax(belief))
    rc = np.unravel_index(i, belief.shape)
    return (int(rc[0]), int(rc[1])), float(belief.flat[i])


# ------------------------------------------------------------------------------ the notes' example
EXAMPLE_SHAPE = (5, 7)          # 5 rows (north-south) x 7 cols (west-east)
EXAMPLE_START = (2, 1)          # known initial cell at t = 0
EXAMPLE_MARKER = (2, 3)         # the robot reaches it at t = 2 if both moves succeed
EXAMPLE_SENSOR = dict(p_hit_at_marker=0.8, p_hit_neighbour=0.4, p_false=0.05)
EXAMPLE_STEPS = (("east", False), ("east", True))   # t = 1: u = east, z = no-marker; t = 2: u = east, z = marker


def example_marker_map() -> np.ndarray:
    m = np.zeros(EXAMPLE_SHAPE, dtype=bool)
    m[EXAMPLE_MARKER] = True
    return m


def run_example():
    """[(label, belief)] for t = 0, and the motion and observation steps of t = 1 and t = 2."""
    b = np.zeros(EXAMPLE_SHAPE)
    b[EXAMPLE_START] = 1.0
    out = [("t=0 prior (known start)", b)]
    marker = example_marker_map()
    for t, (u, z) in enumerate(EXAMPLE_STEPS, start=1):
        b = predict(b, u)
        out.append((f"t={t} after motion u={u}", b))
        b = update(b, z, marker, **EXAMPLE_SENSOR)
        out.append((f"t={t} after observation z={'marker' if z else 'no-marker'}", b))
    return out


def format_grid(b: np.ndarray, marker: np.ndarray | None = None) -> str:
    lines = []
    for r in range(b.shape[0]):
        cells = []
        for c in range(b.shape[1]):
            s = f"{b[r, c]:6.4f}" if b[r, c] > 0 else "   .  "
            if marker is not None and marker[r, c]:
                s += "*"
            else:
                s += " "
            cells.append(s)
        lines.append(" ".join(cells))
    return "\n".join(lines)


def _save_png(path: str, label: str, b: np.ndarray, marker: np.ndarray) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4.2))
    im = ax.imshow(b, cmap="viridis", vmin=0.0, vmax=max(0.5, float(b.max())))
    for r in range(b.shape[0]):
        for c in range(b.shape[1]):
            if b[r, c] > 0:
                ax.text(c, r, f"{b[r, c]:.3f}", ha="center", va="center", fontsize=7,
                        color="white" if b[r, c] < 0.3 else "black")
    mr, mc = np.nonzero(marker)
    ax.scatter(mc, mr, marker="s", s=420, facecolors="none", edgecolors="red", linewidths=2, label="marker")
    ax.set_title(label)
    ax.set_xlabel("col (west -> east)")
    ax.set_ylabel("row (north -> south)")
    ax.legend(loc="upper right", fontsize=7)
    fig.colorbar(im, ax=ax, fraction=0.03)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description="The notes' 2-D histogram-filter localisation example")
    ap.add_argument("--png", metavar="DIR", help="save one PNG per step into DIR")
    args = ap.parse_args(argv)
    marker = example_marker_map()
    print(f"grid {EXAMPLE_SHAPE[0]} rows (north->south) x {EXAMPLE_SHAPE[1]} cols (west->east); "
          f"start {EXAMPLE_START}; marker * at {EXAMPLE_MARKER}")
    print(f"motion: 0.6 success, 0.1 stay, 0.1 too far, 0.1 slip up, 0.1 slip down; "
          f"sensor: P(marker|at)={EXAMPLE_SENSOR['p_hit_at_marker']}, "
          f"P(marker|neighbour)={EXAMPLE_SENSOR['p_hit_neighbour']}, P(marker|else)={EXAMPLE_SENSOR['p_false']}")
    steps = run_example()
    if args.png:
        os.makedirs(args.png, exist_ok=True)
    for i, (label, b) in enumerate(steps):
        print(f"\n{label}   (sum = {b.sum():.6f})")
        print(format_grid(b, marker))
        if args.png:
            name = os.path.join(args.png, f"histogram_step{i}.png")
            _save_png(name, label, b, marker)
            print(f"saved {name}")
    (r, c), p = where_is_the_robot(steps[-1][1])
    print(f"\nWhere is the robot?  most likely cell (row {r}, col {c}) with probability {p:.4f}"
          f"{' -- the marker cell' if marker[r, c] else ''}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
