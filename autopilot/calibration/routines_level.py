"""PX4's level-horizon calibration (``level_calibration.cpp``): trim SENS_BOARD_X_OFF / Y_OFF from the attitude."""
from __future__ import annotations

import math

from autopilot.frames import quat_to_euler

LEVEL_DURATION_US = 500_000
LEVEL_MOTION_RAD = math.radians(2.0)
LEVEL_TRIES = 50
LEVEL_MAX_RAD = 0.8
LEVEL_WAIT_ATT_US = 10_000_000      # longest wait for a valid attitude estimate


def level_routine(cal):
    """Generator: PX4's ``do_level_calibration`` on the estimated attitude (see :mod:`.routines`).

    Parameters
    ----------
    cal : Calibrator
    Texts, progress, parameters; each ``yield`` receives the next :class:`~.routines.Tick`.
    """
    had_motion, n, roll_sum, pitch_sum, waited = True, 0, 0.0, 0.0, None
    for _ in range(LEVEL_TRIES):
        lo, hi = [1e9, 1e9], [-1e9, -1e9]
        roll_sum = pitch_sum = 0.0
        n, last_report, start = 0, -100, None
        while True:
            tick = yield
            if tick.att_q is None:          # no valid attitude yet (estimator aligning): wait, bounded
                waited = tick.t_us if waited is None else waited
                if tick.t_us - waited > LEVEL_WAIT_ATT_US:
                    cal.critical("attitude estimator not running - check system boot")
                    cal.finish(False)
                    return
                continue
            start = tick.t_us if start is None else start
            if tick.t_us - start >= LEVEL_DURATION_US:
                break
            pct = 100 * (tick.t_us - start) // LEVEL_DURATION_US
            if pct >= last_report + 20:
                cal.progress(pct)
                last_report = pct
            roll, pitch, _ = quat_to_euler(tick.att_q)
            roll_sum += roll
            pitch_sum += pitch
            for i, v in enumerate((roll, pitch)):
                lo[i], hi[i] = min(lo[i], v), max(hi[i], v)
            n += 1
        had_motion = hi[0] - lo[0] > LEVEL_MOTION_RAD or hi[1] - lo[1] > LEVEL_MOTION_RAD
        if not had_motion:
            break
    cal.progress(100)
    ok = False
    if n > 10 and not had_motion:
        roll, pitch = roll_sum / n, pitch_sum / n
        if abs(roll) > LEVEL_MAX_RAD:
            cal.critical("excess roll angle")
        elif abs(pitch) > LEVEL_MAX_RAD:
            cal.critical("excess pitch angle")
        else:
            cal.set_params({"SENS_BOARD_X_OFF": cal.p["SENS_BOARD_X_OFF"] + math.degrees(roll),
                       "SENS_BOARD_Y_OFF": cal.p["SENS_BOARD_Y_OFF"] + math.degrees(pitch)})
            ok = True
    else:
        cal.critical("motion during calibration")
    cal.finish(ok)


__all__ = ["level_routine"]
