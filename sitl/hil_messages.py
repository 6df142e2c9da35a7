"""What the simulator sends a flight stack over PX4's simulator MAVLink API, encoded once for every link.

Used by the lockstep TCP server (:mod:`sitl.hil_server`, every control period) and the free-running HITL
link (:mod:`sitl.hitl_server`, at PX4's HITL rates).  One :class:`SimMessages` per connection keeps the
state the messages need (last magnetometer / barometer sample, next battery report, crash reports sent).
"""
from __future__ import annotations

import math

from pymavlink.dialects.v20 import common as mavlink

M = mavlink
UINT16_MAX = 65535
BATTERY_PERIOD_US = 100_000
FIELDS_IMU = 0x7 | 0x38
FIELDS_MAG = 0x1C0
FIELDS_BARO = 0x200 | 0x800 | 0x1000


def _i16(v: float) -> int:
    return max(-32768, min(32767, int(round(v)))) if v == v else 0


def _u16(v: float) -> int:
    return max(0, min(UINT16_MAX - 1, int(round(v)))) if v == v else UINT16_MAX


class SimMessages:
    """Encoder of one simulation's outgoing HIL messages.

    Parameters
    ----------
    codec : autopilot.mavlink.codec.Codec
        Frames the messages (system / component id of the simulator).
    log : callable or None
        Called with each crash report text (one line) as it is sent.
    """

    def __init__(self, codec, log=None):
        self.codec = codec
        self.log = log
        self._events_seen = 0
        self._next_battery = 0
        self._last_mag = (0.0, 0.0, 0.0)
        self._last_baro = None

    def tick(self, sim, frame, truth: bool = True) -> list[bytes]:
        """The frames for sim time ``sim.t_us``, HIL_SENSOR last (the lockstep trigger).

        Parameters
        ----------
        sim : sitl.lockstep.Simulation
            The simulation (ground truth, battery, crash events).
        frame : SensorFrame
            This period's sensor samples (``sim.sample_sensors()``): IMU always, GPS / mag / baro when sampled.
        truth : bool
            Include HIL_STATE_QUATERNION (ground truth).

        Returns
        -------
        list of bytes
            HIL_GPS (when the receiver delivers a fix), HIL_STATE_QUATERNION, BATTERY_STATUS (10 Hz),
            STATUSTEXT (crash reports), HIL_SENSOR.
        """
        enc = self.codec.encode
        t = sim.t_us
        out = []
        g = frame.gps
        if g is not None:
            vn, ve, vd = g.vel_ned_m_s
            vel = math.hypot(vn, ve)
            cog = int(round(math.degrees(math.atan2(ve, vn)) * 100)) % 36000 if vel > 0.05 else UINT16_MAX
            out.append(enc(M.MAVLink_hil_gps_message(
                g.t_us, int(g.fix_type), int(round(g.lat_deg * 1e7)), int(round(g.lon_deg * 1e7)),
                int(round(g.alt_amsl_m * 1000)), _u16(g.eph_m * 100), _u16(g.epv_m * 100), _u16(vel * 100),
                _i16(vn * 100), _i16(ve * 100), _i16(vd * 100), cog, int(g.satellites))))
        if truth:
            gt = sim.ground_truth()
            st = gt.state
            v, w = st.vel_ned_m_s, st.rate_frd_rad_s
            out.append(enc(M.MAVLink_hil_state_quaternion_message(
                t, [float(x) for x in st.q_wxyz], float(w[0]), float(w[1]), float(w[2]),
                int(round(gt.lat_deg * 1e7)), int(round(gt.lon_deg * 1e7)), int(round(gt.alt_amsl_m * 1000)),
                _i16(v[0] * 100), _i16(v[1] * 100), _i16(v[2] * 100), _u16(math.hypot(v[0], v[1]) * 100),
                _u16(math.hypot(v[0], v[1]) * 100), 0, 0, 0)))
        if t >= self._next_battery:
            self._next_battery = t + BATTERY_PERIOD_US
            b = sim.battery
            volts = [_u16(sim.voltage_v * 1000)] + [UINT16_MAX] * 9
            out.append(enc(M.MAVLink_battery_status_message(
                0, M.MAV_BATTERY_FUNCTION_ALL, M.MAV_BATTERY_TYPE_LIPO, 2000, volts, _i16(sim.current_a * 100),
                int((1.0 - b.soc) * b.capacity_mah), -1, int(round(b.soc * 100)))))
        if len(sim.events) > self._events_seen:
            for e in sim.events[self._events_seen:]:
                if self.log is not None:
                    self.log(e)
                out.append(enc(M.MAVLink_statustext_message(M.MAV_SEVERITY_CRITICAL, e.encode()[:50])))
            self._events_seen = len(sim.events)
        out.append(self._sensor(t, frame))
        return out

    def _sensor(self, t: int, frame) -> bytes:
        fields = FIELDS_IMU
        if frame.mag is not None:
            fields |= FIELDS_MAG
            self._last_mag = frame.mag.field_frd_gauss
        if frame.baro is not None:
            fields |= FIELDS_BARO
            self._last_baro = frame.baro
        mag, baro = self._last_mag, self._last_baro
        p_hpa, p_alt, temp = (baro.pressure_pa / 100.0, baro.alt_amsl_m, baro.temperature_c) if baro else \
            (1013.25, 0.0, 20.0)
        a, gy = frame.imu.accel_frd_m_s2, frame.imu.gyro_frd_rad_s
        return self.codec.encode(M.MAVLink_hil_sensor_message(
            t, float(a[0]), float(a[1]), float(a[2]), float(gy[0]), float(gy[1]), float(gy[2]),
            float(mag[0]), float(mag[1]), float(mag[2]), float(p_hpa), 0.0, float(p_alt), float(temp), fields, 0))
