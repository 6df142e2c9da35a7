"""The flight report's panels (matplotlib axes in, nothing out): one function per Flight Review plot.

Each ``plot_*`` draws from a :class:`~gcs_scripts.report_data.Log` and writes "not in this log: TOPIC" on its
panel when the topic it needs is missing.  Time axes are seconds since the log start, with the flight
modes shaded behind.  Used by :mod:`gcs_scripts.flight_report`.
"""
from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np

from autopilot.frames import lla_to_ned
from gcs_scripts.report_data import Log, local_origin, plan_path_ne, quat_to_euler_deg

C_EST, C_SP, C_GT, C_PLAN = "tab:blue", "tab:orange", "tab:green", "tab:purple"
MODE_COLORS = plt.get_cmap("tab20").colors


def _break_wraps(t, deg):
    """Insert NaN where an angle wraps (a jump over 180 deg), so the line is not drawn across the plot."""
    if len(deg) < 2:
        return t, deg
    cut = np.flatnonzero(np.abs(np.diff(deg)) > 180.0) + 1
    return np.insert(t, cut, np.nan), np.insert(deg, cut, np.nan)


def _missing(ax, what: str) -> None:
    ax.text(0.5, 0.5, f"not in this log: {what}", transform=ax.transAxes, ha="center", va="center",
            color="0.4", fontsize=10, style="italic")


def _shade_modes(ax, spans) -> None:
    for t0, t1, k, _ in spans:
        ax.axvspan(t0, t1, color=MODE_COLORS[k % len(MODE_COLORS)], alpha=0.12, lw=0)


def _time_axes(ax, title: str, ylabel: str, spans, t_end: float) -> None:
    ax.set_title(title, fontsize=11, loc="left")
    ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.3)
    ax.set_xlim(0, max(t_end, 1e-3))
    _shade_modes(ax, spans)


def _shift_truth(log: Log, gt):
    """Ground-truth local position moved into the estimate's frame (the two origins may differ)."""
    o_est = local_origin(log)
    s = log.series("vehicle_local_position_groundtruth", "ref_lat", "ref_lon", "ref_alt")
    if gt is None or o_est is None or s is None:
        return gt
    lat, lon, alt = s[1][-1], s[2][-1], s[3][-1]
    if not (np.isfinite(lat) and np.isfinite(lon)) or (lat == 0 and lon == 0):
        return gt
    dn, de, dd = lla_to_ned(float(lat), float(lon), float(alt), *o_est)
    return gt[0], gt[1] + dn, gt[2] + de, gt[3] + dd


def plot_altitude(ax, log: Log, spans) -> None:
    """Altitude above the local origin: estimate, setpoint and ground truth, m.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
        Where to draw.
    log : Log
        The log.
    spans : list
        Mode spans (:func:`gcs_scripts.report_data.mode_spans`), shaded behind.
    """
    _time_axes(ax, "Altitude (up, local frame)", "m", spans, log.duration_s)
    est = log.series("vehicle_local_position", "x", "y", "z")
    sp = log.series("vehicle_local_position_setpoint", "z") or log.series("trajectory_setpoint", "position[2]")
    gt = _shift_truth(log, log.series("vehicle_local_position_groundtruth", "x", "y", "z"))
    if est is None:
        _missing(ax, "vehicle_local_position")
        return
    if gt is not None:
        ax.plot(gt[0], -gt[3], color=C_GT, lw=2.5, alpha=0.6, label="ground truth")
    ax.plot(est[0], -est[3], color=C_EST, lw=1.2, label="estimate")
    if sp is not None:
        ax.plot(sp[0], -sp[1], color=C_SP, lw=1.0, ls="--", label="setpoint")
    ax.legend(loc="upper right", fontsize=8)


def plot_horizontal(ax, log: Log, plan: str | None) -> None:
    """Horizontal position, north over east, m: estimate, setpoint, ground truth, planned path.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
        Where to draw.
    log : Log
        The log.
    plan : str or None
        A QGroundControl ``.plan`` whose mission path is overlaid.
    """
    ax.set_title("Horizontal position (local NED)", fontsize=11, loc="left")
    ax.set_xlabel("east, m")
    ax.set_ylabel("north, m")
    ax.grid(True, alpha=0.3)
    est = log.series("vehicle_local_position", "x", "y")
    if est is None:
        _missing(ax, "vehicle_local_position")
        return
    gt = _shift_truth(log, log.series("vehicle_local_position_groundtruth", "x", "y", "z"))
    if gt is not None:
        ax.plot(gt[2], gt[1], color=C_GT, lw=2.5, alpha=0.6, label="ground truth")
    ax.plot(est[2], est[1], color=C_EST, lw=1.2, label="estimate")
    sp = log.series("vehicle_local_position_setpoint", "x", "y") or log.series(
        "trajectory_setpoint", "position[0]", "position[1]")
    if sp is not None:
        ax.plot(sp[2], sp[1], color=C_SP, lw=1.0, ls="--", label="setpoint")
    if plan:
        n, e = plan_path_ne(plan, local_origin(log))
        ax.plot(e, n, color=C_PLAN, lw=1.2, ls=":", marker="o", ms=6, label="plan")
        for i, (ee, nn) in enumerate(zip(e, n)):
            ax.annotate("H" if i == 0 else str(i), (ee, nn), textcoords="offset points", xytext=(5, 5),
                        fontsize=8, color=C_PLAN)
    ax.plot(est[2][:1], est[1][:1], "k^", ms=7, label="start")
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend(loc="best", fontsize=8)


def plot_attitude(axes, log: Log, spans) -> None:
    """Roll, pitch and yaw (deg) and body rates (deg/s) with their setpoints: three rows of two panels.

    Ground truth (``vehicle_attitude_groundtruth``) is drawn behind the estimate when logged; without
    ``vehicle_angular_velocity`` the rates come from ``vehicle_angular_velocity_groundtruth``.

    Parameters
    ----------
    axes : sequence of 3 pairs of matplotlib.axes.Axes
        ``(angle, rate)`` panels for roll, pitch and yaw.
    log : Log
        The log.
    spans : list
        Mode spans, shaded behind.
    """
    att = log.series("vehicle_attitude", "q[0]", "q[1]", "q[2]", "q[3]")
    sp = log.series("vehicle_attitude_setpoint", "q_d[0]", "q_d[1]", "q_d[2]", "q_d[3]")
    sp_eul = quat_to_euler_deg(*sp[1:]) if sp is not None else None
    if sp is None:
        old = log.series("vehicle_attitude_setpoint", "roll_body", "pitch_body", "yaw_body")
        if old is not None:
            sp, sp_eul = old, tuple(np.degrees(a) for a in old[1:])
    rate, rate_label = log.series("vehicle_angular_velocity", "xyz[0]", "xyz[1]", "xyz[2]"), "estimate"
    if rate is None:
        rate = log.series("vehicle_angular_velocity_groundtruth", "xyz[0]", "xyz[1]", "xyz[2]")
        rate_label = "ground truth"
    rsp = log.series("vehicle_rates_setpoint", "roll", "pitch", "yaw")
    eul = quat_to_euler_deg(*att[1:]) if att is not None else None
    gt = log.series("vehicle_attitude_groundtruth", "q[0]", "q[1]", "q[2]", "q[3]")
    gt_eul = quat_to_euler_deg(*gt[1:]) if gt is not None else None
    for i, name in enumerate(("Roll", "Pitch", "Yaw")):
        a_ax, r_ax = axes[i]
        _time_axes(a_ax, f"{name} angle", "deg", spans, log.duration_s)
        _time_axes(r_ax, f"{name} rate", "deg/s", spans, log.duration_s)
        if eul is None:
            _missing(a_ax, "vehicle_attitude")
        else:
            if gt_eul is not None:
                a_ax.plot(*_break_wraps(gt[0], gt_eul[i]), color=C_GT, lw=2.0, alpha=0.5, label="ground truth")
            a_ax.plot(*_break_wraps(att[0], eul[i]), color=C_EST, lw=1.0, label="estimate")
            if sp_eul is not None:
                a_ax.plot(*_break_wraps(sp[0], sp_eul[i]), color=C_SP, lw=0.9, ls="--", label="setpoint")
            a_ax.legend(loc="upper right", fontsize=8)
        if rate is None:
            _missing(r_ax, "vehicle_angular_velocity")
        else:
            r_ax.plot(rate[0], np.degrees(rate[i + 1]), color=C_EST if rate_label == "estimate" else C_GT, lw=0.8,
                      label=rate_label)
            if rsp is not None:
                r_ax.plot(rsp[0], np.degrees(rsp[i + 1]), color=C_SP, lw=0.8, ls="--", label="setpoint")
            r_ax.legend(loc="upper right", fontsize=8)


def plot_motors(ax, log: Log, spans) -> None:
    """Motor outputs (``actuator_motors.control[i]``, normalised 0..1; else ``actuator_outputs``).

    Parameters
    ----------
    ax : matplotlib.axes.Axes
        Where to draw.
    log : Log
        The log.
    spans : list
        Mode spans, shaded behind.
    """
    d = log.topic("actuator_motors")
    key, unit = "control", "normalised"
    if d is None:
        d, key, unit = log.topic("actuator_outputs"), "output", "raw"
    _time_axes(ax, "Motor outputs", unit, spans, log.duration_s)
    if d is None:
        _missing(ax, "actuator_motors / actuator_outputs")
        return
    t = (d.data["timestamp"].astype(np.int64) - log.t0_us) * 1e-6
    for i in range(16):
        v = d.data.get(f"{key}[{i}]")
        if v is None or not np.any(np.isfinite(v) & (v != 0)):
            continue
        ax.plot(t, v, lw=0.8, label=f"motor {i + 1}")
    ax.legend(loc="upper right", fontsize=7, ncol=3)


def plot_ekf(ax_ratio, ax_innov, log: Log, spans) -> None:
    """EKF innovation test ratios (``estimator_status``) and GNSS/baro innovations (``estimator_innovations``).

    Parameters
    ----------
    ax_ratio, ax_innov : matplotlib.axes.Axes
        Panels for the test ratios and the innovations.
    log : Log
        The log.
    spans : list
        Mode spans, shaded behind.
    """
    _time_axes(ax_ratio, "EKF innovation test ratios (> 1: rejected)", "ratio", spans, log.duration_s)
    s = log.series("estimator_status", "vel_test_ratio", "pos_test_ratio", "hgt_test_ratio", "mag_test_ratio")
    if s is None:
        _missing(ax_ratio, "estimator_status")
    else:
        for v, name in zip(s[1:], ("velocity", "horizontal position", "height", "magnetometer")):
            ax_ratio.plot(s[0], v, lw=0.8, label=name)
        ax_ratio.axhline(1.0, color="red", lw=0.8, ls=":")
        ax_ratio.legend(loc="upper right", fontsize=8)
    _time_axes(ax_innov, "EKF innovations", "m, m/s", spans, log.duration_s)
    d = log.topic("estimator_innovations")
    if d is None:
        _missing(ax_innov, "estimator_innovations")
        return
    t = (d.data["timestamp"].astype(np.int64) - log.t0_us) * 1e-6
    for f, name in (("gps_hpos[0]", "GNSS pos N"), ("gps_hpos[1]", "GNSS pos E"), ("gps_vpos", "GNSS height"),
                    ("baro_vpos", "baro height"), ("gps_hvel[0]", "GNSS vel N"), ("gps_hvel[1]", "GNSS vel E")):
        v = d.data.get(f)
        if v is not None and np.any(np.isfinite(v) & (v != 0)):
            ax_innov.plot(t, v, lw=0.7, label=name)
    ax_innov.legend(loc="upper right", fontsize=7, ncol=2)


def plot_battery(ax, log: Log, spans) -> None:
    """Battery voltage (V, left axis) and current (A, right axis).

    Parameters
    ----------
    ax : matplotlib.axes.Axes
        Where to draw.
    log : Log
        The log.
    spans : list
        Mode spans, shaded behind.
    """
    _time_axes(ax, "Battery", "voltage, V", spans, log.duration_s)
    s = log.series("battery_status", "voltage_v", "current_a")
    if s is None:
        _missing(ax, "battery_status")
        return
    ax.plot(s[0], s[1], color="tab:red", lw=1.0, label="voltage")
    ax2 = ax.twinx()
    ax2.plot(s[0], s[2], color="tab:gray", lw=1.0, label="current")
    ax2.set_ylabel("current, A")
    ax.legend(handles=ax.get_lines() + ax2.get_lines(), loc="upper right", fontsize=8)


def plot_modes_and_events(ax_modes, ax_events, log: Log, spans) -> None:
    """The flight-mode timeline (armed marked) and the logged messages.

    Parameters
    ----------
    ax_modes, ax_events : matplotlib.axes.Axes
        Panels for the timeline and the message list.
    log : Log
        The log.
    spans : list
        Mode spans.
    """
    ax_modes.set_title("Flight modes (vehicle_status.nav_state)", fontsize=11, loc="left")
    ax_modes.set_xlim(0, max(log.duration_s, 1e-3))
    ax_modes.set_yticks([])
    ax_modes.set_xlabel("time since log start, s")
    if not spans:
        _missing(ax_modes, "vehicle_status")
    for t0, t1, k, name in spans:
        ax_modes.axvspan(t0, t1, ymin=0.35, color=MODE_COLORS[k % len(MODE_COLORS)], alpha=0.7, lw=0)
        if t1 - t0 > 0.04 * log.duration_s:
            ax_modes.text((t0 + t1) / 2, 0.68, name, ha="center", va="center", fontsize=9, clip_on=True)
    arm = log.series("vehicle_status", "arming_state")
    if arm is not None:
        armed = arm[1] == 2
        ax_modes.fill_between(arm[0], 0, 0.3, where=armed, step="post", color="tab:red", alpha=0.5, lw=0)
        ax_modes.text(0.002, 0.15, "armed", transform=ax_modes.transAxes, fontsize=8, va="center")
    ax_modes.set_ylim(0, 1)
    msgs = log.messages()
    for t, _, _ in msgs:
        ax_modes.axvline(t, color="k", lw=0.6, alpha=0.5)
    ax_events.set_title(f"Logged messages ({len(msgs)})", fontsize=11, loc="left")
    ax_events.axis("off")
    shown = msgs[:40]
    lines = [f"{max(t, 0.0):8.2f} s  {lvl:<8} {text[:110]}" for t, lvl, text in shown]
    if len(msgs) > len(shown):
        lines.append(f"... {len(msgs) - len(shown)} more")
    ax_events.text(0.0, 1.0, "\n".join(lines) or "no logged messages", transform=ax_events.transAxes,
                   va="top", ha="left", family="monospace", fontsize=8)
