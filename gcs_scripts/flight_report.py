"""Flight report: one PNG with Flight Review's main plots, from any PX4 ULog (ours or PX4's).

    python -m gcs_scripts.flight_report LOG.ulg [--out DIR] [--plan FILE.plan]

writes ``DIR/<log name>_report.png`` (default DIR: next to the log) and prints its path.  Panels: altitude
and horizontal position (setpoint, estimate, ground truth when the log has ``*_groundtruth`` topics, the
planned path with ``--plan``), roll/pitch/yaw and their setpoints, body rates and their setpoints, motor
outputs, EKF test ratios and GNSS/baro innovations, battery voltage and current, the flight-mode timeline
(``vehicle_status.nav_state``, also shaded behind every time plot) and the logged messages.  A panel whose
topic is missing says so instead of failing.  Reads the log with pyulog, draws with matplotlib (Agg).
"""
from __future__ import annotations

import argparse
import os
import struct
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from pyulog.exceptions import ULogException  # noqa: E402

from gcs_scripts.report_data import TOPICS, load, mode_spans  # noqa: E402
from gcs_scripts.report_plots import (plot_altitude, plot_attitude, plot_battery, plot_ekf,  # noqa: E402
                                      plot_horizontal, plot_modes_and_events, plot_motors)


def render(log_path: str, out_dir: str | None = None, plan: str | None = None) -> str:
    """Render the report of one ULog to a PNG.

    Parameters
    ----------
    log_path : str
        The ``.ulg`` file.
    out_dir : str, optional
        Directory of the PNG (created if needed); default the log's directory.
    plan : str, optional
        A QGroundControl ``.plan`` to overlay on the horizontal position.

    Returns
    -------
    str
        Path of the written PNG (``<log name>_report.png``).
    """
    log = load(log_path)
    spans = mode_spans(log)
    n_lines = min(len(log.ulog.logged_messages), 41)
    events_h = max(0.35, 0.08 + 0.04 * n_lines)
    fig = plt.figure(figsize=(16, 27 + 2.7 * events_h), dpi=90)
    gs = fig.add_gridspec(8, 2, height_ratios=[1.6, 1, 1, 1, 1, 1, 0.5, events_h], hspace=0.42, wspace=0.18)
    ax = {(r, c): fig.add_subplot(gs[r, c]) for r in range(6) for c in range(2)}
    plot_altitude(ax[0, 0], log, spans)
    plot_horizontal(ax[0, 1], log, plan)
    plot_attitude([(ax[r, 0], ax[r, 1]) for r in (1, 2, 3)], log, spans)
    plot_motors(ax[4, 0], log, spans)
    plot_battery(ax[4, 1], log, spans)
    plot_ekf(ax[5, 0], ax[5, 1], log, spans)
    plot_modes_and_events(fig.add_subplot(gs[6, :]), fig.add_subplot(gs[7, :]), log, spans)
    name = os.path.basename(log_path)
    fig.suptitle(f"Flight report: {name}   ({log.info('sys_name', '?')} {log.info('ver_sw_branch') or ''} "
                 f"{log.info('ver_sw')[:8]}, {log.info('ver_hw')}; {log.duration_s:.1f} s)", fontsize=14, y=0.995)
    absent = [t for t in TOPICS if log.topic(t) is None]
    if absent:
        fig.text(0.05, 0.004, "topics the report reads that are not in this log (skipped): " + ", ".join(absent),
                 fontsize=8, color="0.4")
    fig.subplots_adjust(top=0.975, bottom=0.02, left=0.05, right=0.95)
    out_dir = out_dir or os.path.dirname(os.path.abspath(log_path))
    os.makedirs(out_dir, exist_ok=True)
    out = os.path.join(out_dir, os.path.splitext(name)[0] + "_report.png")
    fig.savefig(out)
    plt.close(fig)
    return out


def main(argv=None) -> int:
    """Command line: ``python -m gcs_scripts.flight_report LOG.ulg [--out DIR] [--plan FILE.plan]``.

    Parameters
    ----------
    argv : list of str, optional
        Arguments (default ``sys.argv[1:]``).

    Returns
    -------
    int
        Exit status (0 written, 2 the log could not be read: one line on stderr).
    """
    ap = argparse.ArgumentParser(prog="python -m gcs_scripts.flight_report", description=__doc__.split("\n")[0])
    ap.add_argument("log", help="PX4 ULog (.ulg)")
    ap.add_argument("--out", default=None, help="output directory (default: next to the log)")
    ap.add_argument("--plan", default=None, help="QGroundControl .plan whose mission path is overlaid")
    a = ap.parse_args(argv)
    try:
        path = render(a.log, a.out, a.plan)
    except (OSError, ValueError, struct.error, ULogException) as e:
        print(f"flight_report: {a.log}: {e}", file=sys.stderr)
        return 2
    print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
