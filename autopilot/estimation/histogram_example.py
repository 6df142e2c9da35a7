"""The notes' 2-D histogram-filter localisation example (:mod:`autopilot.estimation.histogram`).

A 5 x 7 grid, known start, one marker; two steps (east, no marker seen), (east, marker seen).
``python -m autopilot.estimation.histogram [--png DIR]`` (or ``-m autopilot.estimation.histogram_example``)
prints every belief and optionally saves one PNG per step.
"""
from __future__ import annotations

import argparse
import os

import numpy as np

from autopilot.estimation.histogram import predict, update, where_is_the_robot

EXAMPLE_SHAPE = (5, 7)          # 5 rows (north-south) x 7 cols (west-east)
EXAMPLE_START = (2, 1)          # known initial cell at t = 0
EXAMPLE_MARKER = (2, 3)         # the robot reaches it at t = 2 if both moves succeed
EXAMPLE_SENSOR = dict(p_hit_at_marker=0.8, p_hit_neighbour=0.4, p_false=0.05)
EXAMPLE_STEPS = (("east", False), ("east", True))   # t = 1: u = east, z = no-marker; t = 2: u = east, z = marker


def example_marker_map() -> np.ndarray:
    """The notes' example map.

    Returns
    -------
    numpy.ndarray of bool, shape EXAMPLE_SHAPE
        True on the single marker cell ``EXAMPLE_MARKER``.
    """
    m = np.zeros(EXAMPLE_SHAPE, dtype=bool)
    m[EXAMPLE_MARKER] = True
    return m


def run_example():
    """The notes' example: known start, then (east, no marker) and (east, marker).

    Returns
    -------
    list of (str, numpy.ndarray)
        ``(label, belief)`` for t = 0 and after the motion and the observation step of t = 1 and t = 2.
    """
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
    """A grid as text (4 decimals, "." for zero), marker cells flagged with "*".

    Parameters
    ----------
    b : numpy.ndarray, shape (rows, cols)
        The belief.
    marker : numpy.ndarray of bool, shape (rows, cols), optional
        Marker cells to flag.

    Returns
    -------
    str
        One line per row, north first.
    """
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
    """``python -m autopilot.estimation.histogram [--png DIR]``: print (and plot) the notes' example.

    Parameters
    ----------
    argv : list of str, optional
        Command-line arguments (default ``sys.argv[1:]``).

    Returns
    -------
    int
        Exit status (0).
    """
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
