"""Barometric height fusion of the EKF localizer (a mixin of :class:`autopilot.estimation.ekf.EkfEstimator`).

Samples are averaged and fused at ``BARO_FUSE_PERIOD_US`` (10 Hz) with ``R / n`` (the same information
as n sequential updates, 1/n the cost); gate ``EKF2_BARO_GATE`` in PX4's squared test-ratio form.
"""
from __future__ import annotations

from autopilot.estimation.ekf_constants import BARO_FUSE_PERIOD_US, BARO_OFFSET_TAU_S, HGT_RESET_TIMEOUT_US
from autopilot.estimation.ekf_status import FLAG_POS_VERT_ABS
from autopilot.messages import SEV_WARNING, BaroSample


class BaroMixin:
    """Baro height fusion, offset tracking against GNSS height, height reset (part of the EKF)."""

    def _on_baro(self, s: BaroSample, t: int) -> None:
        """Accumulate one baro sample (arrived at ``t``, us); fuse the averaged innovation at 10 Hz.

        The baro model is ``alt = ref_alt - p_d + b``: with GNSS as the height reference
        (``EKF2_HGT_REF`` = 1 and GNSS height fused within 1 s) the offset ``b`` tracks slowly
        (``BARO_OFFSET_TAU_S``) and the ratio is not reported; with baro as the reference a rejection
        lasting ``HGT_RESET_TIMEOUT_US`` resets the height to the baro.
        """
        alt = s.alt_amsl_m
        if not (-1000.0 < alt < 100000.0):
            self._bad_sample("baro", t)
            return
        dtb = (t - self._baro_t) * 1e-6 if self._baro_alt is not None else 0.0
        self._baro_alt = alt
        self._baro_t = t
        if not self._baro_ctrl:
            return
        pd = self._x[9]
        lg = self._last_gps_hgt_fuse
        gps_hgt = self._hgt_ref == 1 and lg is not None and t - lg < 1_000_000
        self._baro_gps_hgt = gps_hgt
        ref = self._ref_alt
        b = self._baro_b
        if gps_hgt and dtb > 0.0:
            # GNSS is the height reference: track the baro offset slowly
            k = dtb / BARO_OFFSET_TAU_S
            if not k < 1.0:                 # min(1.0, k) without the call (the same pick, NaN included)
                k = 1.0
            b += k * ((alt - ref + pd) - b)
            self._baro_b = b
        # innovation of this sample (measured p_d minus predicted), averaged until the fusion time
        self._baro_sum += -(alt - ref - b) - pd
        self._baro_n += 1
        if t - self._baro_fuse_t < BARO_FUSE_PERIOD_US:
            return
        self._baro_fuse_t = t
        nb = self._baro_n
        y = self._baro_sum / nb
        self._baro_sum = 0.0
        self._baro_n = 0
        r = self._baro_noise ** 2 / nb      # the average of nb samples: same information as nb updates
        S = self._kf.P.item(8, 8) + r         # (a Python float: the same double as P[8, 8])
        ratio = y * y / (self._baro_gate ** 2 * S)
        n = self._innov_new             # (_note_innovations' stores, without the call and the keywords' dict)
        n["baro_hgt_m"] = float(y)
        n["baro_hgt_var_m2"] = float(S)
        n["baro_hgt_ratio"] = float(ratio)
        if not gps_hgt:
            self._r_hgt = float(ratio)
        if ratio <= 1.0:
            self._fuse_scalar(y, r, self._H_pd)
            st = self._status
            if st is None or not st.flags & FLAG_POS_VERT_ABS:
                self._sq = False        # (the height aiding starts: the status's validity changes; while it holds,
                #                          a later fusion time only moves the repeat's deadline, which stays earlier)
            self._last_baro_fuse = t
            if not gps_hgt:
                self._hgt_rej_since = None
        elif not gps_hgt:
            if self._hgt_rej_since is None:
                self._hgt_rej_since = t
            elif t - self._hgt_rej_since > HGT_RESET_TIMEOUT_US:
                self._shift_state(dp=(0.0, 0.0, y))
                self._reset_cov_block((8,), (self._baro_noise ** 2,))
                self._hgt_rej_since = None
                self._last_baro_fuse = t
                self.events.add(t, SEV_WARNING, "EKF: baro height reset")
