"""The sensors :class:`sitl.sensors.Sensors` samples below the control rate: GNSS (receiver FIFO), barometer,
magnetometer, and the failure injection of their samples.

Split out of :mod:`sitl.sensors` (moved verbatim) to keep each file short; :class:`AuxSensors` is a base class of
:class:`~sitl.sensors.Sensors` and uses its attributes (preset ``p``, ``noise``, ``home``, the schedules, the
error processes, ``failures``).
"""
from __future__ import annotations

import dataclasses
from dataclasses import replace

from autopilot.frames import ned_to_lla
from autopilot.messages import BaroSample, GpsSample, MagSample

from .geomag import field_ned_gauss
from .records import builder, replacer

_baro_sample, _mag_sample, _gps_sample = builder(BaroSample), builder(MagSample), builder(GpsSample)
_GPS_FIX_TYPE, _GPS_SATELLITES = ({f.name: f.default for f in dataclasses.fields(GpsSample)}[k]
                                  for k in ("fix_type", "satellites"))         # their defaults
_gps_restamped = replacer(GpsSample, "t_us")

#: the magnetometer's field is re-evaluated at the true position once the vehicle is this far away, m
MAG_FIELD_REEVAL_M = 1000.0

_BARO_TEMPERATURE_C = {f.name: f.default for f in dataclasses.fields(BaroSample)}["temperature_c"]   # its default, C


class AuxSensors:
    """GNSS, barometer and magnetometer sampling of :class:`sitl.sensors.Sensors` (a mixin: see the module
    docstring)."""

    def gps_due(self, t_us: int) -> bool:
        """True if :meth:`gps` samples a new fix at ``t_us`` (then it reads its ``vel_ned``).

        Parameters
        ----------
        t_us : int
            Current simulation time, us.

        Returns
        -------
        bool
        """
        return t_us >= self._next_gps

    def gps(self, t_us: int, pos_ned, vel_ned) -> GpsSample | None:
        """Sample a fix (at the GPS rate) into the receiver's FIFO; deliver the fix whose latency has elapsed.

        Parameters
        ----------
        t_us : int
            Current simulation time, us.
        pos_ned : sequence of 3 float
            True position relative to home, NED, m.
        vel_ned : sequence of 3 float or None
            True velocity, NED, m/s (read only when a fix is due: :meth:`gps_due`).

        Returns
        -------
        GpsSample or None
            The fix delivered now (``t_us`` = now; valid ``gps_delay_s`` earlier), or None.
        """
        p, n = self.p, self.noise
        if t_us >= self._next_gps:
            self._next_gps = t_us + self.gps_period_us
            o = self.gps_offset_ned_m
            e = self._gps_err.step()
            w = n.take(6)
            lat, lon, alt = ned_to_lla(pos_ned[0] + o[0] + e[0] + p.gps_pos_std_h_m * w[0],
                                       pos_ned[1] + o[1] + e[1] + p.gps_pos_std_h_m * w[1],
                                       pos_ned[2] + o[2] + e[2] + p.gps_pos_std_v_m * w[2], *self.home)
            sv, svv = p.gps_vel_std_m_s, p.gps_vel_std_v_m_s
            s = _gps_sample(t_us, lat, lon, alt, (vel_ned[0] + sv * w[3], vel_ned[1] + sv * w[4], vel_ned[2] + svv * w[5]),
                            p.gps_eph_m, p.gps_epv_m, _GPS_FIX_TYPE, _GPS_SATELLITES, self.utc_epoch_us + t_us, sv)
            self._gps_queue.append(s)
        q = self._gps_queue
        if q and t_us - q[0].t_us >= self.gps_delay_us:
            s = q.popleft()
            return self._apply_failure("gps", _gps_restamped(s, t_us), t_us)
        return None

    def baro(self, t_us: int, pos_ned) -> BaroSample | None:
        """A barometer sample if one is due.

        Parameters
        ----------
        t_us : int
            Current simulation time, us.
        pos_ned : sequence of 3 float
            True position relative to home, NED, m.

        Returns
        -------
        BaroSample or None
            Altitude AMSL with drift, correlated offset and noise, and the ISA pressure for it, or None.
        """
        if t_us < self._next_baro:
            return None
        self._next_baro = t_us + self.baro_period_us
        p = self.p
        self._baro_drift += p.baro_drift_m_s * self.baro_period_us * 1e-6
        # self._baro_err.step_take(1), inlined: the step's 3 draws, then the white noise's
        nz = self.noise
        i = nz._i
        if i + 4 <= len(nz._buf):
            nz._i = i + 4
            n0, n1, n2, n3 = nz._buf[i:i + 4]
        else:
            n0, n1, n2, n3 = nz.take(4)
        g = self._baro_err
        e, ph, q = g.value, g._phi, g._q
        e[0] = ph[0] * e[0] + q[0] * n0
        e[1] = ph[1] * e[1] + q[1] * n1
        e[2] = ph[2] * e[2] + q[2] * n2
        self.baro_offset_m = self._baro_drift + e[0]
        alt = self.home[2] - pos_ned[2] + self.baro_offset_m + p.baro_alt_std_m * n3
        # pressure_from_alt(alt), inlined (the same expression)
        s = _baro_sample(t_us, 101325.0 * (1.0 - 2.25577e-5 * alt) ** 5.25588, alt, _BARO_TEMPERATURE_C)
        if not self.failures:                      # _apply_failure's common case, inlined
            self._last["baro"] = s
            return s
        return self._apply_failure("baro", s, t_us)

    def mag(self, t_us: int, q_wxyz, pos_ned=None) -> MagSample | None:
        """A magnetometer sample if one is due: the local field rotated into the body, plus bias and noise.

        Parameters
        ----------
        t_us : int
            Current simulation time, us.
        q_wxyz : sequence of 4 float
            True attitude, body FRD -> NED.
        pos_ned : sequence of 3 float or None
            True position relative to home, NED, m (the field is re-evaluated there once the vehicle is
            ``MAG_FIELD_REEVAL_M`` from where it was last evaluated); None: the field at home.

        Returns
        -------
        MagSample or None
            Field, body FRD, gauss, or None.
        """
        if t_us < self._next_mag:
            return None
        self._next_mag = t_us + self.mag_period_us
        if pos_ned is not None:
            a = self._field_at                     # _update_field's own test, inlined
            dn, de = pos_ned[0] - a[0], pos_ned[1] - a[1]
            if dn * dn + de * de > MAG_FIELD_REEVAL_M * MAG_FIELD_REEVAL_M:
                self._update_field(pos_ned)
        # quat_rotate_inv(q_wxyz, self.field_ned): quat_rotate's arithmetic on the conjugate, inlined
        qw, qx, qy, qz = q_wxyz[0], -q_wxyz[1], -q_wxyz[2], -q_wxyz[3]
        vx, vy, vz = self.field_ned
        tx = 2.0 * (qy * vz - qz * vy)
        ty = 2.0 * (qz * vx - qx * vz)
        tz = 2.0 * (qx * vy - qy * vx)
        # self._mag_rw.step_take(3), inlined: the bias walk's 3 draws, then the white noise's 3
        nz = self.noise
        i = nz._i
        if i + 6 <= len(nz._buf):
            nz._i = i + 6
            n0, n1, n2, w3, w4, w5 = nz._buf[i:i + 6]
        else:
            n0, n1, n2, w3, w4, w5 = nz.take(6)
        g = self._mag_rw
        rw, ph, q = g.value, g._phi, g._q
        rw[0] = ph[0] * rw[0] + q[0] * n0
        rw[1] = ph[1] * rw[1] + q[1] * n1
        rw[2] = ph[2] * rw[2] + q[2] * n2
        mb, b0 = self.mag_bias, self._mag_b0
        mb[0], mb[1], mb[2] = b0[0] + rw[0], b0[1] + rw[1], b0[2] + rw[2]
        sm = self.p.mag_std_gauss
        s = _mag_sample(t_us, (vx + qw * tx + (qy * tz - qz * ty) + mb[0] + sm * w3,
                               vy + qw * ty + (qz * tx - qx * tz) + mb[1] + sm * w4,
                               vz + qw * tz + (qx * ty - qy * tx) + mb[2] + sm * w5))
        if self.offsets is not None:
            s = self.offsets.mag(s)
        if not self.failures:                      # _apply_failure's common case, inlined
            self._last["mag"] = s
            return s
        return self._apply_failure("mag", s, t_us)

    def _update_field(self, pos_ned) -> None:
        a = self._field_at
        dn, de = pos_ned[0] - a[0], pos_ned[1] - a[1]
        if dn * dn + de * de > MAG_FIELD_REEVAL_M * MAG_FIELD_REEVAL_M:
            self._field_at = (pos_ned[0], pos_ned[1])
            self.field_ned = field_ned_gauss(*ned_to_lla(pos_ned[0], pos_ned[1], pos_ned[2], *self.home))

    def _apply_failure(self, sensor: str, sample, t_us: int):
        if not self.failures:                      # the common case: no failure injected
            self._last[sensor] = sample
            return sample
        mode = self.failures.get(sensor)
        if mode == "off":
            return None
        if mode == "stuck":
            last = self._last.get(sensor)
            return replace(last, t_us=t_us) if last is not None else None
        self._last[sensor] = sample
        return sample
