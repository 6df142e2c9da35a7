"""The calibration state machine: PX4's commander calibration routines, fed one tick of samples at a time.

PX4 runs each calibration as a blocking routine in the commander's low-priority worker thread; here
each routine is a generator that receives one :class:`Tick` per control tick (``yield`` = wait for the
next sample), so it is pure and reproducible: values and time in, ``[cal]`` texts and parameters out.

* gyro (``gyro_calibration.cpp``): 250 raw samples at rest, progress every 5 %, mean -> CAL_GYRO0_*OFF;
  a standard deviation above 0.02 rad/s on an axis counts as motion (retried, 5 tries).
* accel (``accelerometer_calibration.cpp`` + ``calibrate_from_orientation``): the six sides in any
  order, each detected from the accelerometer when still for 1.3 s, 750 raw samples averaged,
  "[cal] progress <17 n>"; offsets and scales from PX4's ``calculate_calibration_values``.
* level (``level_calibration.cpp``): (after waiting up to 10 s for a valid attitude) 0.5 s of the estimator's attitude (range under 2 deg, else
  retried, 50 tries), SENS_BOARD_X_OFF / Y_OFF += mean roll / pitch (deg).
* mag (``mag_calibration.cpp``): the CAL_MAG_SIDES sides, each detected (lenient), then rotated about
  the vertical until the gyro integral exceeds 0.5 rad, then up to 240 / sides raw samples at least
  0.02 G apart (20 s at most), "[cal] <side> side calibration: progress <n>"; a sphere fit of all
  samples -> CAL_MAG0_*OFF (hard iron).
"""
from __future__ import annotations

import math
from typing import NamedTuple

from autopilot.constants import GRAVITY_M_S2
from autopilot.frames import mat_vec
from autopilot.mav_enums import MavSeverity

from . import correction as corr
from .detector import detect_orientation
from .fit import accel_calibration_values, sphere_fit
from .routines_level import level_routine
from .routines_mag import mag_worker
from .types import (CAL_QGC_CANCELLED_MSG, CAL_QGC_DONE_MSG, CAL_QGC_FAILED_MSG, CAL_QGC_ORIENTATION_DETECTED_MSG,
                    CAL_QGC_PROGRESS_MSG, CAL_QGC_SIDE_DONE_MSG, CAL_QGC_STARTED_MSG, CalibrationKind,
                    CalibrationStatus, Side)

GYRO_SAMPLES = 250
GYRO_STILL_STD_RAD_S = 0.02
GYRO_TRIES = 5
ACCEL_SAMPLES = 750
_AXES = ("X", "Y", "Z")


class Tick(NamedTuple):
    """What a calibration routine sees each control tick.

    Attributes
    ----------
    t_us : int
        Vehicle time, us.
    raw_accel_m_s2, raw_gyro_rad_s : tuple of 3 float
        Uncorrected IMU sample, sensor frame, m/s^2 and rad/s.
    accel_frd_m_s2, gyro_frd_rad_s : tuple of 3 float
        Corrected IMU sample (current calibration applied), body FRD.
    raw_mag_gauss : tuple of 3 float or None
        Uncorrected magnetometer sample of this tick (None: none arrived), gauss.
    att_q : tuple of 4 float or None
        The estimated attitude (body FRD -> NED) the stack flies on, None when unknown.
    """
    t_us: int
    raw_accel_m_s2: tuple
    raw_gyro_rad_s: tuple
    accel_frd_m_s2: tuple
    gyro_frd_rad_s: tuple
    raw_mag_gauss: tuple | None
    att_q: tuple | None


class Calibrator:
    """Runs one calibration at a time and writes its result into the parameter registry.

    Parameters
    ----------
    params : ParamStore
        The registry (CAL_*, SENS_BOARD_* of :mod:`autopilot.calibration.correction`).
    """

    def __init__(self, params):
        self.p = params
        self._gen = None
        self.kind: CalibrationKind | None = None
        self.progress_pct = 0
        self.pending: tuple = ()
        self.pose_request: Side | None = None
        self.rotate = False
        self._texts: list = []
        self._result = None          # (kind, ok) of the calibration that ended, until taken

    # ----------------------------------------------------------------- texts
    def info(self, text: str) -> None:
        """Queue an INFO status text (PX4 ``calibration_log_info``).

        Parameters
        ----------
        text : str
            The text.
        """
        self._texts.append((MavSeverity.INFO, text))

    def critical(self, text: str) -> None:
        """Queue a CRITICAL status text (PX4 ``calibration_log_critical``).

        Parameters
        ----------
        text : str
            The text.
        """
        self._texts.append((MavSeverity.CRITICAL, text))

    def progress(self, pct: int) -> None:
        """Report progress: "[cal] progress <pct>".

        Parameters
        ----------
        pct : int
            Percent, 0..100.
        """
        self.progress_pct = pct
        self.info(CAL_QGC_PROGRESS_MSG % pct)

    def drain_texts(self) -> list:
        """Take the queued texts.

        Returns
        -------
        list of (int, str)
            (MAV_SEVERITY, text) in order.
        """
        out, self._texts = self._texts, []
        return out

    # ----------------------------------------------------------------- control
    @property
    def active(self) -> bool:
        """A calibration is running."""
        return self._gen is not None

    @property
    def status(self) -> CalibrationStatus | None:
        """The running calibration's :class:`~autopilot.calibration.types.CalibrationStatus`, None when idle."""
        if self._gen is None:
            return None
        return CalibrationStatus(self.kind, self.progress_pct, self.pending, self.pose_request, self.rotate)

    def start(self, kind: CalibrationKind) -> bool:
        """Start a calibration (texts from its first step are queued); False if one is running.

        Parameters
        ----------
        kind : CalibrationKind
            What to calibrate.

        Returns
        -------
        bool
        """
        if self._gen is not None:
            return False
        self.kind, self.progress_pct, self.pending, self.rotate = kind, 0, (), False
        self.pose_request = Side.DOWN
        routine = {CalibrationKind.GYRO: self._gyro, CalibrationKind.ACCEL: self._accel,
                   CalibrationKind.LEVEL: self._level, CalibrationKind.MAG: self._mag}[kind]
        self.info(CAL_QGC_STARTED_MSG % kind.value)
        self._gen = routine()
        next(self._gen)
        return True

    def cancel(self) -> bool:
        """Cancel the running calibration ("[cal] calibration cancelled"); False if none runs.

        Returns
        -------
        bool
        """
        if self._gen is None:
            return False
        self._gen.close()
        self._gen = None
        self.critical(CAL_QGC_CANCELLED_MSG)
        return True

    def update(self, tick: Tick) -> None:
        """Feed one tick of samples to the running calibration (nothing happens when idle).

        Parameters
        ----------
        tick : Tick
            This tick's samples and attitude.
        """
        if self._gen is None:
            return
        try:
            self._gen.send(tick)
        except StopIteration:
            self._gen = None

    def set_params(self, values: dict) -> None:
        """Write calibration results into the registry.

        Parameters
        ----------
        values : dict of str to float
            Parameter name -> value.
        """
        for name, v in values.items():
            self.p.set(name, v)

    def pop_result(self) -> tuple | None:
        """The outcome of the calibration that ended since the last call.

        Returns
        -------
        tuple of (CalibrationKind, bool) or None
            What was calibrated and whether it succeeded (parameters written); None if nothing ended.
        """
        r, self._result = self._result, None
        return r

    def finish(self, ok: bool) -> None:
        """End the calibration: "[cal] calibration done: <kind>" or "[cal] calibration failed: <kind>".

        Parameters
        ----------
        ok : bool
            Whether it succeeded (its parameters were written).
        """
        self._result = (self.kind, ok)
        name = self.kind.value
        if ok:
            self.info(CAL_QGC_DONE_MSG % name)
        else:
            self.critical(CAL_QGC_FAILED_MSG % name)

    # ----------------------------------------------------------------- routines (generators)
    def _gyro(self):
        for _ in range(GYRO_TRIES):
            s, s2, n = [0.0] * 3, [0.0] * 3, 0
            while n < GYRO_SAMPLES:
                w = (yield).raw_gyro_rad_s
                for i in range(3):
                    s[i] += w[i]
                    s2[i] += w[i] * w[i]
                n += 1
                if n % (GYRO_SAMPLES // 20) == 0:
                    self.progress(n * 100 // GYRO_SAMPLES)
            mean = [v / n for v in s]
            if all(s2[i] / n - mean[i] * mean[i] < GYRO_STILL_STD_RAD_S ** 2 for i in range(3)):
                break
            self.info("[cal] detected motion, hold still...")
        else:
            self.finish(False)
            return
        self.set_params({f"CAL_GYRO0_{a}OFF": mean[i] for i, a in enumerate(_AXES)} | {"CAL_GYRO0_ID": corr.DEVICE_ID_GYRO})
        self.progress(100)
        self.finish(True)

    def _from_orientation(self, wanted, worker, lenient: bool):
        """PX4's ``calibrate_from_orientation``: each wanted side once, in the order the user offers them."""
        done = {s: s not in wanted for s in Side}
        failures = 0
        while True:
            if failures > 4:
                self.critical(CAL_QGC_FAILED_MSG % "timeout: no motion")
                return False
            pending = tuple(s for s in Side if not done[s])
            self.pending = pending
            if not pending:
                return True
            self.pose_request = pending[0]
            self.info("[cal] pending:" + "".join(" " + s.label for s in pending))
            self.info("[cal] hold vehicle still on a pending side")
            side = yield from detect_orientation(self, lenient)
            if side is None:
                failures += 1
                self.info("[cal] detected motion, hold still...")
                continue
            if done[side]:
                failures += 1
                self.info(f"[cal] {side.label} side already completed")
                continue
            self.pose_request = side
            for _ in range(2):
                self.info(CAL_QGC_ORIENTATION_DETECTED_MSG % side.label)
            failures = 0
            ok = yield from worker(side)
            if not ok:
                return False
            for _ in range(2):
                self.info(CAL_QGC_SIDE_DONE_MSG % side.label)
            done[side] = True

    def _accel(self):
        board = corr.board_rotation(self.p)
        refs = [None] * 6
        count = [0]

        def worker(side):
            self.info(f"[cal] Hold still, measuring {side.label} side")
            s, n = [0.0] * 3, 0
            while n < ACCEL_SAMPLES:
                a = mat_vec(board, (yield).raw_accel_m_s2)
                for i in range(3):
                    s[i] += a[i]
                n += 1
            ref = tuple(v / n for v in s)
            axis, sign = divmod(int(side), 2)
            if (ref[axis] < 0.0) != bool(sign):
                self._texts.append((MavSeverity.EMERGENCY, f"[cal] accel 0 invalid {_AXES[axis]}-axis, check rotation"))
                return False
            refs[side] = ref
            self.info(f"[cal] {side.label} side result: [{ref[0]:.3f} {ref[1]:.3f} {ref[2]:.3f}]")
            count[0] += 1
            self.progress(min(100, 17 * count[0]))
            return True

        ok = yield from self._from_orientation(set(Side), worker, lenient=False)
        vals = accel_calibration_values(refs, GRAVITY_M_S2, board) if ok else None
        if vals is not None and all(math.isfinite(v) and 0.1 < v < 3.0 for v in vals[1]):
            off, scale = vals
            self.set_params({f"CAL_ACC0_{a}OFF": off[i] for i, a in enumerate(_AXES)}
                      | {f"CAL_ACC0_{a}SCALE": scale[i] for i, a in enumerate(_AXES)} | {"CAL_ACC0_ID": corr.DEVICE_ID_ACCEL})
        else:
            ok = False
        self.finish(ok)

    def _level(self):
        yield from level_routine(self)

    def _mag(self):
        mask = int(self.p["CAL_MAG_SIDES"])
        wanted = {s for s in Side if mask & (1 << int(s))}
        points: list = []
        state = {"done": 0, "n_sides": len(wanted), "last": -1}
        ok = yield from self._from_orientation(wanted, lambda side: mag_worker(self, side, points, state), lenient=True)
        if ok and len(points) >= 10:
            centre, radius = sphere_fit(points)
            ok = all(math.isfinite(v) for v in centre) and 0.05 < radius < 2.0
            if ok:
                self.set_params({f"CAL_MAG0_{a}OFF": centre[i] for i, a in enumerate(_AXES)} | {"CAL_MAG0_ID": corr.DEVICE_ID_MAG})
        else:
            ok = False
        self.finish(ok)


__all__ = ["Calibrator", "Tick"]
