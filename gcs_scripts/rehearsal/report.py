"""A campaign's report: progress bar, table on stdout, ``campaign.json``, ``campaign.csv``, ``campaign.png``."""
from __future__ import annotations

import csv
import json
import math
import os
import sys
import time

from .record import RECORD_FIELDS, Outcome

__all__ = ["ProgressBar", "table", "summary_lines", "write_outputs", "campaign_dict"]


def _fmt(v, nd: int = 2) -> str:
    if isinstance(v, float):
        return "-" if math.isnan(v) else ("inf" if math.isinf(v) else f"{v:.{nd}f}")
    return str(v)


class ProgressBar:
    """``[#####.....] 5/10 runs  completed 4 crashed 1 failsafe 0 error 0  0:42 elapsed, ETA 0:40`` on a stream.

    On a terminal the line is redrawn in place; otherwise one line per finished run.

    Parameters
    ----------
    stream : file
        Where to draw (default stderr).
    width : int
        Bar width, characters.
    """

    def __init__(self, stream=None, width: int = 30):
        self.stream = stream or sys.stderr
        self.width = width
        self.t0 = time.monotonic()
        self.counts = {o: 0 for o in Outcome}
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())

    def __call__(self, done: int, total: int, record) -> None:
        """Draw after a finished run.

        Parameters
        ----------
        done, total : int
            Finished and asked-for runs.
        record : RunRecord
            The run that just finished.
        """
        self.counts[record.outcome] += 1
        el = time.monotonic() - self.t0
        eta = el / done * (total - done) if done else 0.0
        k = int(round(self.width * done / max(total, 1)))
        tally = " ".join(f"{o.value} {n}" for o, n in self.counts.items())
        line = (f"[{'#' * k}{'.' * (self.width - k)}] {done}/{total} runs  {tally}  "
                f"{int(el) // 60}:{int(el) % 60:02d} elapsed, ETA {int(eta) // 60}:{int(eta) % 60:02d}")
        if self.tty:
            self.stream.write("\r" + line + "\x1b[K" + ("\n" if done == total else ""))
        else:
            self.stream.write(f"{line}  (seed {record.seed}: {record.outcome.value})\n")
        self.stream.flush()


def table(result) -> str:
    """One line per run (the issue's fields, the drawn wind and failure, the reason).

    Parameters
    ----------
    result : CampaignResult

    Returns
    -------
    str
    """
    head = f"{'seed':>6} {'outcome':<9} {'clear_m':>7} {'xtrack_m':>8} {'land_m':>6} {'time_s':>6} {'Wh':>5}  conditions"
    rows = [head, "-" * len(head)]
    for r in result.records:
        cond = r.wind + (f", {r.fault}" if r.fault else "")
        why = f"  [{r.reason}]" if r.reason else ""
        rows.append(f"{r.seed:>6} {r.outcome.value:<9} {_fmt(r.min_clearance_m):>7} {_fmt(r.max_cross_track_m):>8} "
                    f"{_fmt(r.landing_error_m):>6} {_fmt(r.flight_time_s, 1):>6} {_fmt(r.energy_wh):>5}  {cond}{why}")
    return "\n".join(rows)


def summary_lines(result) -> list[str]:
    """Success rate with its Wilson interval, outcome counts, worst clearance, throughput.

    Parameters
    ----------
    result : CampaignResult

    Returns
    -------
    list of str
    """
    n = len(result.records)
    lo, hi = result.wilson_interval()
    counts = ", ".join(f"{result.count(o)} {o.value}" for o in Outcome)
    tp = result.throughput()
    radius = result.conditions.vehicle_radius_m
    out = [f"{n}/{len(result.seeds)} runs{' (interrupted)' if result.interrupted else ''}: {counts}",
           f"success rate {100 * result.success_rate:.0f} % (95 % Wilson interval {100 * lo:.0f}-{100 * hi:.0f} %)"
           if n else "no finished run",
           f"minimum true clearance over all runs {_fmt(result.min_clearance_m)} m (vehicle radius {radius} m)",
           f"{tp['flights_per_min']:.1f} flights/min, {tp['sim_s_per_wall_s_per_worker']:.2f} simulated s per wall s "
           f"per worker ({tp['n_workers']} workers, {tp['wall_s']:.1f} s wall, CPU share per worker "
           f"{tp['cpu_share_per_worker']:.2f}; {result.cluster})"]
    return out


def campaign_dict(result) -> dict:
    """``campaign.json``: ``runs`` (exactly the issue's fields), ``details``, ``summary``, ``mission``, ``conditions``.

    Parameters
    ----------
    result : CampaignResult

    Returns
    -------
    dict
    """
    c = result.conditions
    lo, hi = result.wilson_interval()
    m = result.mission
    clr = result.min_clearance_m
    return {
        "runs": [r.to_dict() for r in result.records],
        "details": [r.details() for r in result.records],
        "summary": {"runs_asked": len(result.seeds), "runs_finished": len(result.records),
                    "interrupted": result.interrupted,
                    **{o.value: result.count(o) for o in Outcome},
                    "success_rate": None if math.isnan(result.success_rate) else result.success_rate,
                    "wilson_95": [lo, hi], "min_clearance_m": clr if math.isfinite(clr) else None,
                    "throughput": result.throughput(), "cluster": result.cluster},
        "mission": {"name": m.name, "items": m.n_items, "length_m": m.length_m, "home_lla": list(m.home_lla),
                    "world": getattr(m.world, "source", None)},
        "conditions": {"wind_m_s": list(c.wind_m_s), "gust_std_m_s": list(c.gust_std_m_s),
                       "gust_tau_s": c.gust_tau_s, "sensors": c.sensors, "airframe": c.airframe,
                       "vehicle_radius_m": c.vehicle_radius_m,
                       "fault": None if c.fault is None else {"motor": c.fault.motor, "kind": c.fault.kind.value,
                                                              "value": c.fault.value,
                                                              "after_start_s": c.fault.after_start_s},
                       "truth_control": c.truth_control, "params": dict(c.params), "seeds": result.seeds},
    }


def write_outputs(result, out_dir: str) -> dict:
    """Write ``campaign.json``, ``campaign.csv``, ``campaign.png`` and the mission (``mission.plan``) into ``out_dir``.

    ``python -m gcs_scripts.rehearse --plan DIR/mission.plan [--world W]`` re-flies exactly this mission (a
    ``--world`` campaign re-plans, and RRT* within a wall-clock budget may find another path).

    Parameters
    ----------
    result : CampaignResult
    out_dir : str
        Created if missing.

    Returns
    -------
    dict
        ``{"json": path, "csv": path, "png": path, "plan": path}``.
    """
    os.makedirs(out_dir, exist_ok=True)
    files = {k: os.path.join(out_dir, f"campaign.{k}") for k in ("json", "csv", "png")}
    with open(files["json"], "w") as f:
        json.dump(campaign_dict(result), f, indent=1)
        f.write("\n")
    with open(files["csv"], "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(list(RECORD_FIELDS) + ["reason", "wind", "fault", "sim_time_s", "wall_s", "cpu_s"])
        for r in result.records:
            d = r.to_dict()
            w.writerow([("" if d[k] is None else d[k]) for k in RECORD_FIELDS] +
                       [r.reason, r.wind, r.fault, f"{r.sim_time_s:.3f}", f"{r.wall_s:.3f}", f"{r.cpu_s:.3f}"])
    from .plots import plot_campaign
    from .planfile import write_plan_file
    plot_campaign(result, files["png"])
    files["plan"] = os.path.join(out_dir, "mission.plan")
    write_plan_file(result.mission, files["plan"])
    return files
