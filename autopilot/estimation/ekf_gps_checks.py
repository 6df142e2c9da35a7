"""PX4 EKF2's GNSS quality checks (``gps_checks.cpp`` ``runGnssChecks``) and the IMU at-rest detector they need.

Per fix (at its time of validity): fix type, satellites (``EKF2_REQ_NSATS``), reported accuracies
(``EKF2_REQ_EPH`` / ``EKF2_REQ_EPV`` / ``EKF2_REQ_SACC``) and -- only while the vehicle is at rest on the
ground -- the drift of the reported position and the reported horizontal speed: the position change per
fix, divided by the interval and clamped to 10x the limit, is low-pass filtered with a 10 s time
constant (``coef = dt / 10 s``); its horizontal norm must stay below ``EKF2_REQ_HDRIFT`` (0.1 m/s) and
its vertical part below ``EKF2_REQ_VDRIFT`` (0.2 m/s); the filtered horizontal GNSS velocity below
``EKF2_REQ_HDRIFT``.  The filtered difference between the GNSS and the EKF vertical velocity is checked
against ``EKF2_REQ_VDRIFT`` always.  ``EKF2_GPS_CHECK`` selects which failures count (PX4's bit layout;
a bad fix type always counts).  In the air (the land detector's word, given to the estimator by the flight
stack) the drift checks pass and their filters are reset; on the ground but moving (the IMU's word:
:class:`MotionDetector`) the filters are reset and the last drift results kept -- PX4's three cases.

The reported flags use PX4's ``estimator_status.gps_check_fail_flags`` bit numbers (:class:`GpsCheckFail`).
"""
from __future__ import annotations

import enum
import math

from autopilot.frames import lla_to_ned

FILTER_TAU_S = 10.0
AT_REST_HOLD_US = 1_000_000        # no movement for this long: at rest
MOVE_GYRO_RAD_S = 0.1               # filtered |gyro| above this, or
MOVE_ACCEL_M_S2 = 1.0               # filtered | |f| - g | above this: moving
MOVE_LPF_ALPHA = 0.1                # per IMU sample (250 Hz: ~40 ms)
G_M_S2 = 9.80665


class GpsCheckFail(enum.IntEnum):
    """Bits of ``gps_check_fail_flags`` (PX4 ``estimator_status.msg`` ``GPS_CHECK_FAIL_*``)."""
    GPS_FIX = 0
    MIN_SAT_COUNT = 1
    MAX_PDOP = 2
    MAX_HORZ_ERR = 3
    MAX_VERT_ERR = 4
    MAX_SPD_ERR = 5
    MAX_HORZ_DRIFT = 6
    MAX_VERT_DRIFT = 7
    MAX_HORZ_SPD_ERR = 8
    MAX_VERT_SPD_ERR = 9


class GpsCheckMask(enum.IntFlag):
    """``EKF2_GPS_CHECK`` bits (PX4 ``MASK_GPS_*``): which failures block the use of GNSS."""
    NSATS = 1 << 0
    PDOP = 1 << 1
    HACC = 1 << 2
    VACC = 1 << 3
    SACC = 1 << 4
    HDRIFT = 1 << 5
    VDRIFT = 1 << 6
    HSPD = 1 << 7
    VSPD = 1 << 8


# fail bit -> the EKF2_GPS_CHECK bit that enables it
_MASK_OF = {GpsCheckFail.MIN_SAT_COUNT: GpsCheckMask.NSATS, GpsCheckFail.MAX_PDOP: GpsCheckMask.PDOP,
            GpsCheckFail.MAX_HORZ_ERR: GpsCheckMask.HACC, GpsCheckFail.MAX_VERT_ERR: GpsCheckMask.VACC,
            GpsCheckFail.MAX_SPD_ERR: GpsCheckMask.SACC, GpsCheckFail.MAX_HORZ_DRIFT: GpsCheckMask.HDRIFT,
            GpsCheckFail.MAX_VERT_DRIFT: GpsCheckMask.VDRIFT, GpsCheckFail.MAX_HORZ_SPD_ERR: GpsCheckMask.HSPD,
            GpsCheckFail.MAX_VERT_SPD_ERR: GpsCheckMask.VSPD}

#: PX4 commander's pre-arm text for the first failing check (estimatorCheck.cpp order)
PREFLIGHT_TEXT = {GpsCheckFail.GPS_FIX: "GPS fix too low", GpsCheckFail.MIN_SAT_COUNT: "not enough GPS Satellites",
                  GpsCheckFail.MAX_PDOP: "GPS PDOP too high",
                  GpsCheckFail.MAX_HORZ_ERR: "GPS Horizontal Pos Error too high",
                  GpsCheckFail.MAX_VERT_ERR: "GPS Vertical Pos Error too high",
                  GpsCheckFail.MAX_SPD_ERR: "GPS Speed Accuracy too low",
                  GpsCheckFail.MAX_HORZ_DRIFT: "GPS Horizontal Pos Drift too high",
                  GpsCheckFail.MAX_VERT_DRIFT: "GPS Vertical Pos Drift too high",
                  GpsCheckFail.MAX_HORZ_SPD_ERR: "GPS Hor Speed Drift too high",
                  GpsCheckFail.MAX_VERT_SPD_ERR: "GPS Vert Speed Drift too high"}


def preflight_text(flags: int) -> str:
    """PX4's pre-arm message for the first failing GNSS check in ``flags`` ('' when none).

    Parameters
    ----------
    flags : int
        ``gps_check_fail_flags`` (bits of :class:`GpsCheckFail`).

    Returns
    -------
    str
        E.g. ``"GPS Horizontal Pos Drift too high"``.
    """
    for bit in GpsCheckFail:
        if flags & (1 << bit):
            return PREFLIGHT_TEXT[bit]
    return ""


class MotionDetector:
    """At-rest detection from the IMU alone: low-passed |gyro| and | |f| - g | below thresholds for 1 s."""

    def __init__(self):
        self._g = 0.0
        self._a = 0.0
        self._moved_t = None
        self.at_rest = False

    def update(self, t_us: int, ax, ay, az, gx, gy, gz) -> None:
        """Feed one IMU sample.

        Parameters
        ----------
        t_us : int
            Sample time, us.
        ax, ay, az : float
            Specific force, body FRD, m/s^2.
        gx, gy, gz : float
            Angular rate, body FRD, rad/s.
        """
        k = MOVE_LPF_ALPHA
        self._g += k * (math.sqrt(gx * gx + gy * gy + gz * gz) - self._g)
        self._a += k * (abs(math.sqrt(ax * ax + ay * ay + az * az) - G_M_S2) - self._a)
        if self._moved_t is None or self._g > MOVE_GYRO_RAD_S or self._a > MOVE_ACCEL_M_S2:
            self._moved_t = t_us
        self.at_rest = t_us - self._moved_t >= AT_REST_HOLD_US


class GnssChecks:
    """PX4's per-fix GNSS quality checks with their drift filters (see the module docstring).

    Attributes
    ----------
    fail_flags : int
        Raw failures of the last fix (bits of :class:`GpsCheckFail`), before ``EKF2_GPS_CHECK``.
    drift_m_s : tuple of 3 float
        Horizontal position drift rate, vertical position drift rate, filtered horizontal speed, m/s
        (NaN while moving, as PX4).
    last_fail_us, last_pass_us : int or None
        Time of validity of the last fix that failed / passed the selected checks, us.
    """

    def __init__(self):
        self.fail_flags = 0
        self.drift_m_s = (math.nan, math.nan, math.nan)
        self.last_fail_us = None
        self.last_pass_us = None
        self._prev = None                 # (t_us, lat, lon, alt) of the previous fix
        self._reset_filters()
        self._vd_diff = 0.0

    def _reset_filters(self) -> None:
        self._dn = self._de = self._dd = 0.0
        self._vn = self._ve = 0.0
        self.drift_m_s = (math.nan, math.nan, math.nan)

    def masked(self, mask: int) -> int:
        """The failures that count under ``EKF2_GPS_CHECK`` = ``mask`` (a bad fix type always counts).

        Parameters
        ----------
        mask : int
            ``EKF2_GPS_CHECK`` bitmask (:class:`GpsCheckMask`).

        Returns
        -------
        int
            Bits of :class:`GpsCheckFail`.
        """
        f = self.fail_flags
        if not f:
            return 0                     # (every tick: the status reads it)
        out = f & (1 << GpsCheckFail.GPS_FIX)
        for bit, m in _MASK_OF.items():
            if f & (1 << bit) and mask & m:
                out |= 1 << bit
        return out

    def run(self, s, t_valid_us: int, in_air: bool, at_rest: bool, vd_est_m_s: float, p: dict) -> bool:
        """Check one fix; True when every selected check passes.

        Parameters
        ----------
        s : GpsSample
            The fix.
        t_valid_us : int
            Its time of validity, us.
        in_air : bool
            The vehicle is flying (drift checks pass).
        at_rest : bool
            The vehicle is at rest (on the ground, the drift checks run only then).
        vd_est_m_s : float
            The estimator's down velocity at that time, m/s.
        p : dict
            ``req_nsats``, ``req_eph``, ``req_epv``, ``req_sacc``, ``req_hdrift``, ``req_vdrift`` (m, m/s)
            and ``mask`` (``EKF2_GPS_CHECK``).

        Returns
        -------
        bool
            Passed.
        """
        F = GpsCheckFail
        drift_bits = (1 << F.MAX_HORZ_DRIFT) | (1 << F.MAX_VERT_DRIFT) | (1 << F.MAX_HORZ_SPD_ERR)
        flags = 0 if in_air else self.fail_flags & drift_bits       # on the ground: kept unless re-run
        if s.fix_type < 3:
            flags |= 1 << F.GPS_FIX
        if s.satellites < p["req_nsats"]:
            flags |= 1 << F.MIN_SAT_COUNT
        if s.eph_m > p["req_eph"]:
            flags |= 1 << F.MAX_HORZ_ERR
        if s.epv_m > p["req_epv"]:
            flags |= 1 << F.MAX_VERT_ERR
        if s.sacc_m_s > p["req_sacc"]:
            flags |= 1 << F.MAX_SPD_ERR
        prev = self._prev
        dt = FILTER_TAU_S if prev is None else min(FILTER_TAU_S, max(0.001, (t_valid_us - prev[0]) * 1e-6))
        c = dt / FILTER_TAU_S
        hd, vdl = p["req_hdrift"], p["req_vdrift"]
        if at_rest and not in_air:
            flags = self._drift(s, prev, dt, c, hd, vdl, flags & ~drift_bits)
        else:
            self._reset_filters()
        self._prev = (t_valid_us, s.lat_deg, s.lon_deg, s.alt_amsl_m)
        lim = 10.0 * vdl
        self._vd_diff = min(lim, max(-lim, s.vel_ned_m_s[2] - vd_est_m_s)) * c + self._vd_diff * (1.0 - c)
        if abs(self._vd_diff) > vdl:
            flags |= 1 << F.MAX_VERT_SPD_ERR
        self.fail_flags = flags
        ok = self.masked(p["mask"]) == 0
        if self.last_fail_us is None:
            self.last_fail_us = t_valid_us           # assume failed the first time through (PX4)
        if ok:
            self.last_pass_us = t_valid_us
        else:
            self.last_fail_us = t_valid_us
        return ok

    def _drift(self, s, prev, dt, c, hd, vdl, flags) -> int:
        """Update the at-rest drift filters with this fix; return ``flags`` with the drift bits set."""
        F = GpsCheckFail
        if prev is None:
            dn = de = dd = 0.0
        else:
            dn, de, _ = lla_to_ned(s.lat_deg, s.lon_deg, prev[3], prev[1], prev[2], prev[3])
            dd = prev[3] - s.alt_amsl_m
        lim_h, lim_v = 10.0 * hd, 10.0 * vdl
        self._dn = min(lim_h, max(-lim_h, dn / dt)) * c + self._dn * (1.0 - c)
        self._de = min(lim_h, max(-lim_h, de / dt)) * c + self._de * (1.0 - c)
        self._dd = min(lim_v, max(-lim_v, dd / dt)) * c + self._dd * (1.0 - c)
        vn, ve = s.vel_ned_m_s[0], s.vel_ned_m_s[1]
        self._vn = min(lim_h, max(-lim_h, vn)) * c + self._vn * (1.0 - c)
        self._ve = min(lim_h, max(-lim_h, ve)) * c + self._ve * (1.0 - c)
        h = math.hypot(self._dn, self._de)
        v = abs(self._dd)
        sp = math.hypot(self._vn, self._ve)
        self.drift_m_s = (h, v, sp)
        if h > hd:
            flags |= 1 << F.MAX_HORZ_DRIFT
        if v > vdl:
            flags |= 1 << F.MAX_VERT_DRIFT
        if sp > hd:
            flags |= 1 << F.MAX_HORZ_SPD_ERR
        return flags
