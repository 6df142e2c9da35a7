"""GNSS fusion of the EKF localizer (a mixin of :class:`autopilot.estimation.ekf.EkfEstimator`).

Delay handling: ``GpsSample.t_us`` is the delivery time; the fix was valid ``EKF2_GPS_DELAY`` earlier.  The
innovation is ``z(t_valid) - x_hat(t_valid)`` with ``x_hat(t_valid)`` interpolated from the IMU-rate
history *plus every correction applied since it was stored* (:meth:`GpsMixin._past_state`), applied to
the current state with the current covariance (the "stored-state innovation" of ArduPilot's EKF1).

Gating (PX4 semantics): ``test_ratio = innovation^2 / (gate^2 * S)``, ``S = H P H^T + R``; > 1 rejects.
Horizontal position is gated as a pair (max of N, E), velocity as a triple.  Rejection for longer than
``GPS_RESET_TIMEOUT_US`` while samples keep coming resets the state to GNSS ("EKF: GPS glitch, reset").
The first good fixes (averaged while still) set the local origin.

GNSS loss: without horizontal aiding for ``EKF2_NOAID_TOUT`` the horizontal position is declared invalid
and a fake position (noise ``EKF2_NOAID_NOISE``) is fused to keep the covariance bounded
(``CONST_POS_MODE``, as PX4); GNSS coming back then resets position and velocity to it.
"""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from autopilot.estimation.ekf_constants import (FAKE_POS_NOISE_GROUND_M, FAKE_POS_PERIOD_US, GPS_LOST_US,
                                                GPS_RESET_TIMEOUT_US, HGT_RESET_TIMEOUT_US, ORIGIN_AVG_FIXES)
from autopilot.estimation.geo_mag_table import declination_deg
from autopilot.frames import lla_to_ned
from autopilot.messages import SEV_INFO, SEV_WARNING, GpsSample


class GpsMixin:
    """Delayed GNSS position/velocity/height fusion, gating, glitch resets and the origin (part of the EKF)."""

    # ------------------------------------------------------------------ checks
    def _gps_valid(self, s: GpsSample) -> bool:
        """Whether the sample's numbers are plausible at all (finite, in range); False -> bad sample."""
        v = s.vel_ned_m_s
        try:
            vv = v[0] * v[0] + v[1] * v[1] + v[2] * v[2]
            return (-90.0 <= s.lat_deg <= 90.0 and -180.0 <= s.lon_deg <= 180.0
                    and -1000.0 < s.alt_amsl_m < 100000.0 and vv < 250000.0
                    and 0.0 <= s.eph_m < 1e6 and 0.0 <= s.epv_m < 1e6)
        except TypeError:
            return False

    def _gps_checks(self, s: GpsSample, t: int) -> bool:
        """PX4's per-fix GNSS checks (t in us); True when this fix may be used.

        A fix may be used when it passes the ``EKF2_GPS_CHECK`` selection and none failed during the last
        ``max(1 s, EKF2_REQ_GPS_H / 10)``; the start of aiding (origin, reset to GNSS) also needs the checks
        to have passed once for ``EKF2_REQ_GPS_H`` (latched, :attr:`_gps_checks_passed`), as PX4's
        ``controlGpsFusion``.  Also looks the declination up (:meth:`_lookup_declination`).
        """
        t_valid = s.t_us - self._gps_delay_us
        vd = self._past_state(t_valid)[5] if self._aligned else 0.0
        c = self._gnss
        in_air, at_rest = self._in_air, self._motion.at_rest
        if in_air is None:              # no land detector: the IMU and the fix's speed stand for it
            v = s.vel_ned_m_s
            at_rest = at_rest and v[0] * v[0] + v[1] * v[1] + v[2] * v[2] < 0.25
            in_air = not at_rest
        ok = c.run(s, t_valid, in_air, at_rest, vd, self._gps_req)
        self._lookup_declination(s, t)
        if ok and t_valid - c.last_fail_us >= max(1_000_000, self._req_gps_h_us // 10):
            if t_valid - c.last_fail_us >= self._req_gps_h_us:
                self._gps_checks_passed = True
            if self._gps_ok_since is None:
                self._gps_ok_since = t
            return True
        self._gps_ok_since = None
        return False

    def _lookup_declination(self, s: GpsSample, t: int) -> None:
        """Every second, with a rough fix: the table's declination at the fix (``EKF2_DECL_TYPE`` bit 0).

        Taken when it changed by more than 1 deg (PX4 ``collect_gps``); when it is the declination in
        use, the yaw of an aligned filter is reset by the change (so the heading fusion does not have
        to pull it over, possibly beyond its gate).
        """
        if self._wmm_check_t is not None and t - self._wmm_check_t < 1_000_000:
            return
        self._wmm_check_t = t
        if s.fix_type < 2 or s.eph_m >= 1000.0 or not (self._gps_checks_passed or self._origin is None):
            return
        d = math.radians(declination_deg(s.lat_deg, s.lon_deg))
        if not math.isfinite(d):
            return
        if self._decl_table is None or abs(d - self._decl_table) > math.radians(1.0):
            self._decl_table = d
        if self._decl_type & 1 and self._decl_table != self._decl:
            delta = (self._decl_table - self._decl + math.pi) % (2.0 * math.pi) - math.pi
            self._decl = self._decl_table
            self.events.add(t, SEV_INFO, f"EKF: declination {math.degrees(self._decl):.1f} deg from the table")
            if self._aligned:
                kf = self._kf
                kf.x = np.zeros((15, 1))
                kf.x[2, 0] = delta
                self._inject()

    # ------------------------------------------------------------------ the sample
    def _on_gps(self, s: GpsSample, t: int) -> None:
        """Fuse one GNSS sample that arrived at ``t`` (us); valid at ``s.t_us``."""
        self._sq = False                # (the status's inputs change: _build_outputs builds it in full)
        if not self._gps_valid(s):
            self._bad_sample("GPS", t)
            return
        if s.fix_type < 3:
            return
        self._last_gps_t = t
        self._gps_lost_check = t + GPS_LOST_US + 1
        self._set_noaid_due()
        if self._gps_lost_reported:
            self._gps_lost_reported = False
            self.events.add(t, SEV_INFO, "EKF: GPS regained")
        usable = self._gps_checks(s, t)
        checks = usable and self._gps_checks_passed
        ctrl = self._gps_ctrl
        if self._origin is None:
            if checks and ctrl & 1:
                self._origin_fix(s, t)
            return
        if not usable:
            return          # PX4: a fix failing the checks is not fused
        n, e, d = lla_to_ned(s.lat_deg, s.lon_deg, s.alt_amsl_m, *self._origin)
        ppn, ppe, ppd, pvn, pve, pvd = self._past_state(s.t_us - self._gps_delay_us)
        gvn, gve, gvd = s.vel_ned_m_s
        haid = self._last_haid is not None and t - self._last_haid <= self._noaid_tout
        if not haid:
            # (re)start of horizontal aiding: reset to GNSS
            if not checks:
                return
            self._reset_h_to_gps(t, n - ppn, e - ppe, gvn - pvn, gve - pve, gvd - pvd, s)
            self.events.add(t, SEV_INFO, "EKF: GPS aiding started, position reset")
            return
        idx: list[int] = []
        ys: list[float] = []
        rs: list[float] = []
        if ctrl & 4:
            self._gps_vel(t, (gvn - pvn, gve - pve, gvd - pvd), idx, ys, rs)
        if ctrl & 1:
            self._gps_hpos(s, t, n - ppn, e - ppe, idx, ys, rs)
        if ctrl & 2 and self._hgt_ref == 1:
            self._gps_hgt(s, t, d - ppd, idx, ys, rs)
        if (3 in idx) or (6 in idx):
            self._last_haid = t
            self._set_noaid_due()
            self._gps_ever_fused = True
            self._fake_pos = None
            self._noaid_reported = False
        if idx:
            key = tuple(idx)
            H = self._h_rows.get(key)
            if H is None:               # rows of I15, made once per index set (filterpy only reads H)
                H = self._h_rows[key] = self._I15[idx]
            self._kf.update(np.array(ys).reshape(-1, 1), np.diag(rs), H)
            self._inject()

    def _origin_fix(self, s: GpsSample, t: int) -> None:
        """Collect a fix for the origin; set it after ``ORIGIN_AVG_FIXES`` still fixes (or one moving).

        One fix carries the full GNSS noise (0.5-0.7 m) into the origin, and the baro then holds the
        height at that error: average the first fixes while (nearly) still.
        """
        fixes = self._origin_fixes
        fixes.append(s)
        moving = math.sqrt(sum(v * v for v in s.vel_ned_m_s)) > 0.5
        if moving or len(fixes) >= ORIGIN_AVG_FIXES:
            k = len(fixes)
            avg = replace(s, lat_deg=sum(f.lat_deg for f in fixes) / k,
                          lon_deg=sum(f.lon_deg for f in fixes) / k,
                          alt_amsl_m=sum(f.alt_amsl_m for f in fixes) / k) if not moving else s
            self._origin_fixes = []
            self._set_origin(avg, t)

    # ------------------------------------------------------------------ the three gated parts
    def _gps_vel(self, t: int, yv: tuple, idx: list, ys: list, rs: list) -> None:
        """Gate the 3D velocity innovation ``yv`` (NED, m/s); append it to the update or count/reset."""
        Pi = self._kf.P.item               # the variances as Python floats (the same doubles as P[i, i])
        rv = self._gps_v_noise ** 2
        gate2 = self._gps_v_gate ** 2
        y0, y1, y2 = yv
        var = (float(Pi(3, 3) + rv), float(Pi(4, 4) + rv), float(Pi(5, 5) + rv))
        rat = (float(y0 * y0 / (gate2 * var[0])), float(y1 * y1 / (gate2 * var[1])), float(y2 * y2 / (gate2 * var[2])))
        ratio = max(rat)
        self._r_vel = ratio
        self._note_innovations(gps_vel_ned_m_s=(float(y0), float(y1), float(y2)), gps_vel_var_m2_s2=var,
                               gps_vel_ratio=rat)
        if ratio <= 1.0:
            idx += [3, 4, 5]
            ys += yv
            rs += [rv, rv, rv]
            self._last_vel_fuse = t
        else:
            self.gps_rejected_count += 1
            if t - self._last_vel_fuse > GPS_RESET_TIMEOUT_US:
                self._shift_state(dv=yv)
                self._reset_cov_block((3, 4, 5), (rv, rv, rv))
                self._last_vel_fuse = t
                self.events.add(t, SEV_WARNING, "EKF: GPS velocity reset")

    def _gps_hpos(self, s: GpsSample, t: int, yn: float, ye: float, idx: list, ys: list, rs: list) -> None:
        """Gate the horizontal position innovation (``yn``, ``ye``: N, E, m) as a pair; glitch handling."""
        Pi = self._kf.P.item
        rp = max(s.eph_m, self._gps_p_noise) ** 2
        gate2 = self._gps_p_gate ** 2
        vn, ve = float(Pi(6, 6) + rp), float(Pi(7, 7) + rp)
        rn, re_ = float(yn * yn / (gate2 * vn)), float(ye * ye / (gate2 * ve))
        ratio = max(rn, re_)
        self._r_pos = ratio
        self._note_innovations(gps_pos_ne_m=(float(yn), float(ye)), gps_pos_var_m2=(vn, ve), gps_pos_ratio=(rn, re_))
        if ratio <= 1.0:
            idx += [6, 7]
            ys += [yn, ye]
            rs += [rp, rp]
            self._last_hpos_fuse = t
            self._glitch = False
            self._glitch_reported = False
        else:
            self.gps_rejected_count += 1
            self._glitch = True
            if not self._glitch_reported:
                self._glitch_reported = True
                self.events.add(t, SEV_WARNING, "EKF: GPS glitch, position rejected")
            if t - self._last_hpos_fuse > GPS_RESET_TIMEOUT_US:
                self._shift_state(dp=(yn, ye, 0.0))
                self._reset_cov_block((6, 7), (rp, rp))
                self._last_hpos_fuse = t
                self._glitch = False
                self._glitch_reported = False
                self.events.add(t, SEV_WARNING, "EKF: GPS glitch, reset")

    def _gps_hgt(self, s: GpsSample, t: int, yd: float, idx: list, ys: list, rs: list) -> None:
        """Gate the GNSS height innovation ``yd`` (down, m); reset after persistent rejection."""
        rh = max(s.epv_m, 1.5 * self._gps_p_noise) ** 2
        var = float(self._kf.P.item(8, 8) + rh)
        ratio = float(yd * yd / (self._baro_gate ** 2 * var))
        self._r_hgt = ratio
        self._note_innovations(gps_hgt_m=float(yd), gps_hgt_var_m2=var, gps_hgt_ratio=ratio)
        if ratio <= 1.0:
            idx.append(8)
            ys.append(yd)
            rs.append(rh)
            self._last_gps_hgt_fuse = t
            self._hgt_rej_since = None
        else:
            if self._hgt_rej_since is None:
                self._hgt_rej_since = t
            elif t - self._hgt_rej_since > HGT_RESET_TIMEOUT_US:
                self._shift_state(dp=(0.0, 0.0, yd))
                self._reset_cov_block((8,), (rh,))
                self._hgt_rej_since = None
                self._last_gps_hgt_fuse = t
                self.events.add(t, SEV_WARNING, "EKF: GPS height reset")

    # ------------------------------------------------------------------ origin, resets, history
    def _set_origin(self, s: GpsSample, t: int) -> None:
        """First good fix: the local frame's origin.  z stays continuous (origin alt from the fix)."""
        ppn, ppe, ppd, pvn, pve, pvd = self._past_state(s.t_us - self._gps_delay_us)
        origin_alt = s.alt_amsl_m + ppd      # keep the current local z: alt = origin_alt - p_d
        self._origin = (s.lat_deg, s.lon_deg, origin_alt)
        # baro model baro = ref - p_d + b: keep it consistent across the reference change
        self._baro_b += self._ref_alt - origin_alt
        self._ref_alt = origin_alt
        gvn, gve, gvd = s.vel_ned_m_s
        self._reset_h_to_gps(t, -ppn, -ppe, gvn - pvn, gve - pve, gvd - pvd, s)
        self.events.add(t, SEV_INFO, f"EKF: GPS origin set ({s.lat_deg:.7f}, {s.lon_deg:.7f}, {origin_alt:.1f} m)")

    def _reset_h_to_gps(self, t, dpn, dpe, dvn, dve, dvd, s: GpsSample) -> None:
        """Step the horizontal position (``dpn``, ``dpe``, m) and velocity (NED, m/s) onto GNSS."""
        rp = max(s.eph_m, self._gps_p_noise) ** 2
        rv = self._gps_v_noise ** 2
        self._shift_state(dv=(dvn, dve, dvd), dp=(dpn, dpe, 0.0))
        self._reset_cov_block((3, 4, 5, 6, 7), (rv, rv, rv, rp, rp))
        self._last_haid = t
        self._set_noaid_due()
        self._last_hpos_fuse = t
        self._last_vel_fuse = t
        self._gps_ever_fused = True
        self._fake_pos = None
        self._glitch = False
        self._noaid_reported = False

    # ------------------------------------------------------------------ no aiding
    def _fake_pos_step(self, t: int) -> None:
        """GNSS-lost notice and, without horizontal aiding, the held fake position fusion (t in us)."""
        self._sq = False                # (the status's inputs change: _build_outputs builds it in full)
        lg = self._last_gps_t
        if lg is not None:
            self._gps_lost_check = lg + GPS_LOST_US + 1
            if not self._gps_lost_reported and t - lg > GPS_LOST_US:
                self._gps_lost_reported = True
                self.events.add(t, SEV_WARNING, "EKF: GPS lost, dead reckoning")
                self._gps_lost_check = 1 << 62
            self._set_noaid_due()
        haid = self._last_haid is not None and t - self._last_haid <= self._noaid_tout
        if haid:
            return
        if self._gps_ever_fused and not self._noaid_reported:
            self._noaid_reported = True
            self.events.add(t, SEV_WARNING, "EKF: no horizontal aiding, position invalid")
        x = self._x
        if self._fake_pos is None:
            self._fake_pos = (x[7], x[8])
            self._fake_t = t
            return
        if t - self._fake_t < FAKE_POS_PERIOD_US:
            return
        self._fake_t = t
        noise = self._noaid_noise if self._gps_ever_fused else FAKE_POS_NOISE_GROUND_M
        r = noise * noise
        P = self._kf.P
        gate2 = self._gps_p_gate ** 2
        for i in (0, 1):
            y = self._fake_pos[i] - self._x[7 + i]
            if y * y > gate2 * (P.item(6 + i, 6 + i) + r):
                self._fake_pos = (self._x[7], self._x[8])   # moving: re-anchor
                return
        for i in (0, 1):
            y = self._fake_pos[i] - self._x[7 + i]
            self._fuse_scalar(y, r, self._I15[6 + i:7 + i])
