"""Render the steps of RRT and RRT* from x_0 to x_f in an obstacle-free 2-D world, plus the rewiring.

    python examples/rrt_steps.py --out /tmp/rrt_steps [--iterations 150] [--seed 0]

Writes PNG frames (matplotlib Agg): rrt_XXX.png, rrt_star_XXX.png (the tree after selected iterations,
x_rand, x_nearest, x_new and the near ball), and rewire_1..4.png (one RRT* step: Near set, choose parent,
rewire, cost propagation).  The 2-D algorithms here are minimal re-statements of the notes' pseudo-code;
the 3-D planners live in gcs_scripts.planning.
"""
from __future__ import annotations

import argparse
import math
import os
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

X0 = np.array([1.0, 1.0])
XF = np.array([9.0, 9.0])
LO, HI = np.zeros(2), np.full(2, 10.0)
ETA = 1.0
GOAL_R = 0.5


def gamma_2d() -> float:
    mu = float(np.prod(HI - LO))
    return 1.1 * 2.0 * (1.5 ** 0.5) * (mu / math.pi) ** 0.5


def near_r(n):
    return ETA if n < 2 else min(gamma_2d() * (math.log(n) / n) ** 0.5, ETA)


def run(star: bool, iters: int, rng, snap):
    V = [X0.copy()]
    parent = [-1]
    cost = [0.0]
    children = [[]]
    for it in range(1, iters + 1):
        x_rand = XF.copy() if rng.random() < 0.05 else LO + rng.random(2) * (HI - LO)
        P = np.array(V)
        i_near = int(np.argmin(np.linalg.norm(P - x_rand, axis=1)))
        d = x_rand - P[i_near]
        L = float(np.linalg.norm(d))
        x_new = x_rand if L <= ETA else P[i_near] + d * ETA / L
        info = dict(x_rand=x_rand, x_nearest=P[i_near], x_new=x_new, r=None, near=[], rewired=[])
        x_min, c_min = i_near, cost[i_near] + float(np.linalg.norm(x_new - P[i_near]))
        near = []
        if star:  # obstacle-free world: CollisionFree is always true
            r = near_r(len(V))
            near = [int(j) for j in np.flatnonzero(np.linalg.norm(P - x_new, axis=1) <= r)]
            info["r"], info["near"] = r, near
            for j in near:
                c = cost[j] + float(np.linalg.norm(P[j] - x_new))
                if c < c_min:
                    x_min, c_min = j, c
        V.append(x_new)
        parent.append(x_min)
        cost.append(c_min)
        children.append([])
        children[x_min].append(len(V) - 1)
        new = len(V) - 1
        if star:
            for j in near:
                c = c_min + float(np.linalg.norm(P[j] - x_new))
                if c < cost[j]:
                    children[parent[j]].remove(j)
                    parent[j] = new
                    children[new].append(j)
                    delta = cost[j] - c
                    stack = [j]
                    while stack:  # propagate the cost decrease to the descendants
                        k = stack.pop()
                        cost[k] -= delta
                        stack.extend(children[k])
                    info["rewired"].append(j)
        snap(it, np.array(V), parent, cost, info)
    return np.array(V), parent, cost


def draw_tree(ax, V, parent, hl=None):
    for i in range(1, len(V)):
        p = parent[i]
        ax.plot([V[p, 0], V[i, 0]], [V[p, 1], V[i, 1]], "-", color="0.55", lw=0.8)
    ax.plot(V[:, 0], V[:, 1], ".", color="0.3", ms=3)
    ax.plot(*X0, "gs", ms=8, label="$x_0$")
    ax.add_patch(plt.Circle(XF, GOAL_R, color="r", alpha=0.25))
    ax.plot(*XF, "r*", ms=12, label="$x_f$")
    ax.set_xlim(LO[0], HI[0])
    ax.set_ylim(LO[1], HI[1])
    ax.set_aspect("equal")


def best_branch(V, parent, cost):
    d = np.linalg.norm(V - XF, axis=1)
    g = np.flatnonzero(d <= GOAL_R)
    if g.size == 0:
        return None
    i = int(g[np.argmin(np.asarray(cost)[g])])
    idx = []
    while i >= 0:
        idx.append(i)
        i = parent[i]
    return V[idx[::-1]]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="/tmp/rrt_steps", help="output directory (default /tmp/rrt_steps)")
    ap.add_argument("--iterations", type=int, default=150)
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args(argv)
    out = Path(a.out)
    os.makedirs(out, exist_ok=True)
    keep = sorted({1, 2, 3, 5, 10, 20, 40, 80, a.iterations} | set(range(0, a.iterations + 1, 25)) - {0})
    files = []

    for star, tag, title in ((False, "rrt", "RRT"), (True, "rrt_star", "RRT*")):
        def snap(it, V, parent, cost, info, tag=tag, title=title):
            if it not in keep:
                return
            fig, ax = plt.subplots(figsize=(5, 5))
            draw_tree(ax, V, parent)
            br = best_branch(V, parent, cost)
            if br is not None:
                ax.plot(br[:, 0], br[:, 1], "b-", lw=2, label=f"best path {np.sum(np.linalg.norm(np.diff(br, axis=0), axis=1)):.2f}")
            ax.plot(*info["x_rand"], "mx", ms=8, label="$x_{rand}$")
            ax.plot(*info["x_nearest"], "co", ms=6, label="$x_{nearest}$")
            ax.plot(*info["x_new"], "o", color="orange", ms=6, label="$x_{new}$")
            if info["r"]:
                ax.add_patch(plt.Circle(info["x_new"], info["r"], fill=False, ls="--", color="orange"))
            ax.set_title(f"{title}: iteration {it}, |V| = {len(V)}")
            ax.legend(loc="upper left", fontsize=7)
            f = out / f"{tag}_{it:03d}.png"
            fig.savefig(f, dpi=90)
            plt.close(fig)
            files.append(f)
        run(star, a.iterations, np.random.default_rng(a.seed), snap)

    # rewiring illustration: a hand-made tree where x_new offers a shortcut to a node and its subtree
    V = np.array([[1, 1], [3, 1.2], [5, 1.4], [6.5, 3.5], [5.5, 5.5], [7.5, 6.5], [4.2, 3.6]], float)
    parent = [-1, 0, 1, 2, 3, 4, 0]
    cost = [0.0]
    for i in range(1, len(V)):
        cost.append(cost[parent[i]] + float(np.linalg.norm(V[i] - V[parent[i]])))
    x_new = np.array([4.6, 4.4])
    r = 2.0
    steps = ["1: x_new and its Near ball", "2: choose parent (min cost-to-come)", "3: rewire x_near via x_new",
             "4: costs propagated to descendants"]
    near = [int(j) for j in np.flatnonzero(np.linalg.norm(V - x_new, axis=1) <= r)]
    c_via = {j: cost[j] + float(np.linalg.norm(V[j] - x_new)) for j in near}
    pmin = min(near, key=lambda j: c_via[j])
    c_new = c_via[pmin]
    for k, title in enumerate(steps, start=1):
        fig, ax = plt.subplots(figsize=(5.5, 5.5))
        par = list(parent)
        cs = list(cost)
        Vx = V
        if k >= 3:
            Vx = np.vstack([V, x_new])
            par = par + [pmin]
            cs = cs + [c_new]
            for j in near:
                if j != pmin and c_new + np.linalg.norm(V[j] - x_new) < cost[j]:
                    par[j] = len(Vx) - 1
            if k == 4:
                for i in range(1, len(Vx)):  # parents precede children except the rewired ones: iterate
                    pass
                order = [0]
                for _ in range(len(Vx)):
                    for i in range(1, len(Vx)):
                        if par[i] in order and i not in order:
                            order.append(i)
                for i in order[1:]:
                    cs[i] = cs[par[i]] + float(np.linalg.norm(Vx[i] - Vx[par[i]]))
        for i in range(1, len(Vx)):
            p = par[i]
            new_edge = (i == len(Vx) - 1) or (k >= 3 and p == len(Vx) - 1)
            ax.plot([Vx[p, 0], Vx[i, 0]], [Vx[p, 1], Vx[i, 1]], "-", color="b" if new_edge else "0.5",
                    lw=2 if new_edge else 1)
        for i in range(len(V)):
            ax.plot(*V[i], "ko", ms=5)
            ax.annotate(f"c={cs[i]:.2f}", V[i] + [0.1, 0.15], fontsize=7)
        ax.plot(*x_new, "o", color="orange", ms=8)
        ax.annotate("$x_{new}$", x_new + [0.1, -0.35])
        ax.add_patch(plt.Circle(x_new, r, fill=False, ls="--", color="orange"))
        if k == 2:
            for j in near:
                ax.plot([V[j, 0], x_new[0]], [V[j, 1], x_new[1]], ":", color="g" if j == pmin else "r")
        ax.set_xlim(0, 9)
        ax.set_ylim(0, 8)
        ax.set_aspect("equal")
        ax.set_title(f"RRT* rewiring {title}", fontsize=9)
        f = out / f"rewire_{k}.png"
        fig.savefig(f, dpi=90)
        plt.close(fig)
        files.append(f)
    print(f"wrote {len(files)} frames to {out}")
    return files


if __name__ == "__main__":
    main()
