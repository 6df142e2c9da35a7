"""The magnetometer side worker of PX4's ``mag_calibration.cpp`` (rotate about the vertical, collect samples)."""
from __future__ import annotations

from .types import Side

ROTATION_THRESHOLD_RAD = 0.5          # gyro integral that proves the vehicle rotates
INTERVAL_PER_SIDE_US = 20_000_000     # longest collection per side
TOTAL_POINTS = 240
MIN_SAMPLE_DIST_GAUSS = 0.02


def mag_worker(cal, side: Side, points: list, state: dict):
    """Generator: one side of the magnetometer calibration; returns True when the side was collected.

    Parameters
    ----------
    cal : Calibrator
        Texts, progress and the ``rotate`` request flag.
    side : Side
        The side that was detected.
    points : list
        All collected raw samples (gauss, body FRD); this side's are appended.
    state : dict
        ``done`` (sides finished), ``n_sides``, ``last`` (last progress reported), shared by the sides.

    Returns
    -------
    bool
        (as the generator's return value) False: the vehicle was not rotated.
    """
    n_sides = state["n_sides"]
    per_side = TOTAL_POINTS // n_sides
    cal.info("[cal] Rotate vehicle around the detected orientation")
    cal.info(f"[cal] Continue rotation for {side.label} {INTERVAL_PER_SIDE_US * 1e-6:.1f} s")
    cal.rotate = True
    tick = yield
    t_prev = t0 = tick.t_us
    integral = [0.0, 0.0, 0.0]
    while max(abs(v) for v in integral) < ROTATION_THRESHOLD_RAD:
        tick = yield
        if tick.t_us - t0 > 5 * INTERVAL_PER_SIDE_US:
            cal.rotate = False
            cal.critical("Failed: This calibration requires rotation.")
            return False
        dt = (tick.t_us - t_prev) * 1e-6
        t_prev = tick.t_us
        for i in range(3):
            integral[i] += tick.gyro_frd_rad_s[i] * dt
    mine: list = []
    t_end = tick.t_us + INTERVAL_PER_SIDE_US
    while tick.t_us < t_end and len(mine) < per_side:
        tick = yield
        b = tick.raw_mag_gauss
        if b is None:
            continue
        if any(sum((b[i] - q[i]) ** 2 for i in range(3)) < MIN_SAMPLE_DIST_GAUSS ** 2 for q in mine):
            continue
        mine.append(tuple(b))
        pct = state["done"] * 100 // n_sides + int(100 / n_sides * len(mine) / per_side)
        if pct > state["last"]:
            state["last"] = pct
            cal.progress_pct = pct
            cal.info(f"[cal] {side.label} side calibration: progress <{pct}>")
    cal.rotate = False
    points.extend(mine)
    state["done"] += 1
    return True


__all__ = ["mag_worker"]
