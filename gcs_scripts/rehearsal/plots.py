"""``campaign.png``: every run's true track over the world (top and side views), histograms, success rate."""
from __future__ import annotations

import math

import numpy as np

from .record import Outcome

__all__ = ["plot_campaign"]

COLORS = {Outcome.COMPLETED: "tab:green", Outcome.CRASHED: "tab:red", Outcome.FAILSAFE: "tab:orange",
          Outcome.ERROR: "tab:gray"}


def _obstacles(ax, bx, world) -> None:
    from matplotlib.patches import Circle, Rectangle
    for o in world.obstacles:
        if o["type"] == "cylinder":
            (cx, cy), rad = o["center"], o["radius"]
            ax.add_patch(Circle((cx, cy), rad, color="0.45", zorder=2))
            bx.add_patch(Rectangle((cx - rad, o["zmin"]), 2 * rad, o["zmax"] - o["zmin"], color="0.45", alpha=0.25,
                                   lw=0, zorder=1))
        else:
            (x0, y0, z0), (x1, y1, z1) = o["min"], o["max"]
            ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, color="saddlebrown", alpha=0.8, zorder=2))
            bx.add_patch(Rectangle((x0, z0), x1 - x0, z1 - z0, color="saddlebrown", alpha=0.3, lw=0, zorder=1))


def _hist(ax, values, title: str, xlabel: str, ref=None, ref_label: str = "") -> None:
    v = [x for x in values if x is not None and np.isfinite(x)]
    if v:
        ax.hist(v, bins=min(20, max(5, len(v))), color="tab:blue", alpha=0.8)
    else:
        ax.text(0.5, 0.5, "no finite values", ha="center", va="center", transform=ax.transAxes)
    if ref is not None:
        ax.axvline(ref, color="tab:red", ls="--", lw=1.2, label=ref_label)
        ax.legend(fontsize=8)
    ax.set(title=title, xlabel=xlabel, ylabel="runs")


def plot_campaign(result, path: str) -> None:
    """Write the campaign figure.

    Top row: all true tracks (world ENU) over the obstacles, top view (x-y) and side view (x-z), the mission
    polyline dashed, coloured by outcome.  Bottom row: histogram of the minimum clearance (the vehicle radius
    marked), histogram of the landing error, success rate with its 95 % Wilson interval and the outcome counts.

    Parameters
    ----------
    result : CampaignResult
        The campaign.
    path : str
        PNG file to write.
    """
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    m = result.mission
    fig = plt.figure(figsize=(15, 9.5))
    gs = fig.add_gridspec(2, 3, height_ratios=(1.25, 1.0))
    ax, bx = fig.add_subplot(gs[0, :2]), fig.add_subplot(gs[0, 2])
    if m.world is not None:
        _obstacles(ax, bx, m.world)
    P = m.polyline_enu
    ax.plot(P[:, 0], P[:, 1], "k--", lw=1.2, zorder=4, label="mission")
    bx.plot(P[:, 0], P[:, 2], "k--", lw=1.2, zorder=4)
    for r in result.records:
        T = np.asarray(r.track_enu, float)
        if len(T):
            c = COLORS[r.outcome]
            ax.plot(T[:, 0], T[:, 1], "-", color=c, lw=0.8, alpha=0.6, zorder=3)
            bx.plot(T[:, 0], T[:, 2], "-", color=c, lw=0.8, alpha=0.6, zorder=3)
    for o, c in COLORS.items():
        ax.plot([], [], "-", color=c, label=f"{o.value} ({result.count(o)})")
    allp = [P] + [np.asarray(r.track_enu, float) for r in result.records if len(r.track_enu)]
    Q = np.concatenate(allp)
    lo, hi = Q.min(0) - 3.0, Q.max(0) + 3.0
    ax.set(xlim=(lo[0], hi[0]), ylim=(lo[1], hi[1]), aspect="equal", xlabel="x east (m)", ylabel="y north (m)",
           title="true tracks, top view")
    ax.legend(fontsize=8, loc="best")
    bx.set(xlim=(lo[0], hi[0]), ylim=(-0.5, hi[2]), xlabel="x east (m)", ylabel="z up (m)", title="side view")
    radius = result.conditions.vehicle_radius_m
    _hist(fig.add_subplot(gs[1, 0]), [r.min_clearance_m for r in result.records], "minimum true clearance",
          "clearance to obstacles (m)", radius, f"vehicle radius {radius} m")
    _hist(fig.add_subplot(gs[1, 1]), [r.landing_error_m for r in result.records], "landing error",
          "horizontal distance from the landing point (m)")
    cx = fig.add_subplot(gs[1, 2])
    n = len(result.records)
    rate = result.success_rate if n else 0.0
    lo95, hi95 = result.wilson_interval()
    cx.bar([0], [100 * rate], color="tab:green", width=0.5)
    cx.errorbar([0], [100 * rate], yerr=[[100 * (rate - lo95)], [100 * (hi95 - rate)]], color="k", capsize=8)
    counts = "\n".join(f"{o.value}: {result.count(o)}" for o in Outcome)
    cx.text(0.55, 0.5, counts, transform=cx.transAxes, fontsize=10, va="center")
    cx.set(xlim=(-0.6, 1.6), ylim=(0, 105), xticks=[], ylabel="success rate (%)",
           title=f"success {100 * rate:.0f} % of {n} (95 % Wilson {100 * lo95:.0f}-{100 * hi95:.0f} %)")
    clr = result.min_clearance_m
    fig.suptitle(f"rehearsal of {m.name}: {n} runs, wind {result.conditions.wind_m_s[0]:g}-"
                 f"{result.conditions.wind_m_s[1]:g} m/s, min clearance "
                 f"{clr:.2f} m" if math.isfinite(clr) else f"rehearsal of {m.name}: {n} runs")
    fig.tight_layout(rect=(0, 0, 1, 0.96))
    fig.savefig(path, dpi=100)
    plt.close(fig)
