"""More telemetry builders of PX4's "normal" and "onboard" stream sets (pure functions of the status and time).

ATTITUDE_TARGET, POSITION_TARGET_LOCAL_NED / _GLOBAL_INT (the setpoints), VIBRATION (with the running
metric :class:`VibrationMetric` the link updates from every status), ORBIT_EXECUTION_STATUS (while
orbiting), SYSTEM_TIME (Unix time from the GPS receiver's UTC, :func:`unix_time_us`) and PX4's own
TIMESYNC requests.  :mod:`autopilot.mavlink.telemetry` lists them in its ``STREAMS``.
"""
from __future__ import annotations

import math

from pymavlink.dialects.v20 import common as mavlink

from autopilot.frames import ned_to_lla
from autopilot.mavlink import telemetry_vibration as _tv
from autopilot.mavlink.fast_messages import F
from autopilot.stack_io import FlightStatus

M = mavlink
NAN = float("nan")

# POSITION_TARGET type_mask bits: ignore x, y, z, vx, vy, vz, afx, afy, afz, (force), yaw, yaw_rate
_IGNORE_BITS = (1, 2, 4, 8, 16, 32, 64, 128, 256)
_IGN_YAW, _IGN_YAW_RATE = 1024, 2048


def _boot_ms(t_us: int) -> int:
    return (t_us // 1000) & 0xFFFFFFFF


def setpoint_type_mask(pos, vel, acc, yaw: float) -> int:
    """POSITION_TARGET_* ``type_mask`` of a setpoint: a field that is NaN (not controlled) is marked ignored.

    Parameters
    ----------
    pos, vel, acc : tuple of 3 float
        Position (m), velocity (m/s), acceleration (m/s^2), NED; NaN = not controlled.
    yaw : float
        Yaw, rad (NaN: not controlled).

    Returns
    -------
    int
        The mask; ``yaw_rate`` is always marked ignored.
    """
    px, py, pz = pos               # the bits of _IGNORE_BITS, written out
    vx, vy, vz = vel
    ax, ay, az = acc
    return (_IGN_YAW_RATE | (1 if px != px else 0) | (2 if py != py else 0) | (4 if pz != pz else 0)
            | (8 if vx != vx else 0) | (16 if vy != vy else 0) | (32 if vz != vz else 0)
            | (64 if ax != ax else 0) | (128 if ay != ay else 0) | (256 if az != az else 0)
            | (_IGN_YAW if yaw != yaw else 0))


_NAN_SETPOINT = ((NAN, NAN, NAN), (NAN, NAN, NAN), (NAN, NAN, NAN), NAN)


def attitude_target(status: FlightStatus, t_us: int):
    """ATTITUDE_TARGET (#83): the attitude controller's setpoint.

    Reads ``att_sp_q`` (w, x, y, z; body FRD -> NED), ``rate_sp_frd_rad_s`` (rad/s, FRD) and
    ``thrust_norm`` (0..1).  ``type_mask`` 0 (all fields valid).

    Parameters
    ----------
    status : FlightStatus
        The stack's status.
    t_us : int
        Vehicle (simulation) time, us (sent as ``time_boot_ms``, ms).
    """
    w = status.rate_sp_frd_rad_s
    return _ATTITUDE_TARGET((t_us // 1000) & 0xFFFFFFFF, 0, list(status.att_sp_q), w[0], w[1], w[2],
                            float(status.thrust_norm))


def position_target_local_ned(status: FlightStatus, t_us: int):
    """POSITION_TARGET_LOCAL_NED (#85): the position controller's setpoint (all ignored while disarmed).

    Reads ``traj_sp``: ``x``, ``y``, ``z`` m, ``vx``..``vz`` m/s, ``afx``..``afz`` m/s^2, NED about the
    origin, ``yaw`` rad; NaN fields are marked ignored in ``type_mask`` (:func:`setpoint_type_mask`);
    ``coordinate_frame`` MAV_FRAME_LOCAL_NED, ``yaw_rate`` 0.  Before a setpoint exists or while
    disarmed every field is NaN and ignored (PX4 sends the stream all the same).

    Parameters
    ----------
    status : FlightStatus
        The stack's status.
    t_us : int
        Vehicle (simulation) time, us (sent as ``time_boot_ms``, ms).
    """
    sp = status.traj_sp
    p, v, a, yaw = _NAN_SETPOINT if sp is None or not status.armed else sp       # no setpoint: all NaN
    return _POSITION_TARGET_LOCAL_NED((t_us // 1000) & 0xFFFFFFFF, M.MAV_FRAME_LOCAL_NED,
                                      setpoint_type_mask(p, v, a, yaw), p[0], p[1], p[2],
                                      v[0], v[1], v[2], a[0], a[1], a[2], yaw, 0.0)


def position_target_global_int(status: FlightStatus, t_us: int):
    """POSITION_TARGET_GLOBAL_INT (#87): the position setpoint as a geodetic point, or None without one.

    Reads ``traj_sp`` and ``origin_lla``; only sent while armed with a horizontal and vertical position
    setpoint.  ``lat_int``/``lon_int`` degE7, ``alt`` m AMSL (MAV_FRAME_GLOBAL_INT), velocity and
    acceleration NED (m/s, m/s^2), ``yaw`` rad.

    Parameters
    ----------
    status : FlightStatus
        The stack's status.
    t_us : int
        Vehicle (simulation) time, us (sent as ``time_boot_ms``, ms).
    """
    sp = status.traj_sp
    if sp is None or not status.armed:          # no setpoint (every field NaN): nothing
        return None
    p, v, a, yaw = sp
    o = status.origin_lla
    if o is None or p[0] != p[0] or p[1] != p[1] or p[2] != p[2]:
        return None
    lat, lon, alt = ned_to_lla(p[0], p[1], p[2], *o)
    mask = setpoint_type_mask(p, v, a, yaw)
    return _POSITION_TARGET_GLOBAL_INT((t_us // 1000) & 0xFFFFFFFF, M.MAV_FRAME_GLOBAL_INT, mask,
                                       round(lat * 1e7), round(lon * 1e7), alt,     # (round() of a float: an int)
                                       v[0], v[1], v[2], a[0], a[1], a[2], yaw, 0.0)


def orbit_execution_status(status: FlightStatus, t_us: int):
    """ORBIT_EXECUTION_STATUS (#360) while orbiting, else None.

    Reads ``orbit``: ``radius`` m (signed: positive clockwise), ``frame`` MAV_FRAME_GLOBAL, ``x``/``y``
    the centre degE7, ``z`` the orbit altitude m AMSL.

    Parameters
    ----------
    status : FlightStatus
        The stack's status.
    t_us : int
        Vehicle (simulation) time, us (sent as ``time_usec``).
    """
    o = status.orbit
    if o is None:
        return None
    return F.MAVLink_orbit_execution_status_message(t_us, o.radius_m, M.MAV_FRAME_GLOBAL, int(round(o.lat_deg * 1e7)),
                                                    int(round(o.lon_deg * 1e7)), o.alt_amsl_m)


def unix_time_us(status: FlightStatus, t_us: int) -> int:
    """Unix time now from the GPS receiver's UTC (the simulated GPS time), or 0 before a fix told it.

    Parameters
    ----------
    status : FlightStatus
        Reads ``sensors.gps`` (``time_utc_us`` at its time of validity ``t_us``).
    t_us : int
        Vehicle (simulation) time now, us.

    Returns
    -------
    int
        Microseconds since the Unix epoch: the fix's UTC plus the vehicle time elapsed since its time of
        validity; 0 (unknown) without a sample carrying UTC.
    """
    g = status.sensors.gps
    utc = getattr(g, "time_utc_us", 0) if g is not None else 0
    if not utc:
        return 0
    return int(utc + (t_us - g.t_us))


def system_time(status: FlightStatus, t_us: int):
    """SYSTEM_TIME (#2): Unix time (:func:`unix_time_us`, 0 while unknown) and the time since boot.

    Parameters
    ----------
    status : FlightStatus
        The stack's status.
    t_us : int
        Vehicle (simulation) time, us (``time_boot_ms``, ms).
    """
    return F.MAVLink_system_time_message(unix_time_us(status, t_us), _boot_ms(t_us))


def timesync_request(status: FlightStatus, t_us: int):
    """TIMESYNC (#111) request, as PX4 sends it at 10 Hz on the onboard link: ``tc1`` 0, ``ts1`` our time, ns.

    Parameters
    ----------
    status : FlightStatus
        The stack's status (unused).
    t_us : int
        Vehicle (simulation) time, us (``ts1`` = ``t_us * 1000``, ns).
    """
    return _TIMESYNC(0, t_us * 1000)


_ATTITUDE_TARGET = F.MAVLink_attitude_target_message
_POSITION_TARGET_LOCAL_NED = F.MAVLink_position_target_local_ned_message
_POSITION_TARGET_GLOBAL_INT = F.MAVLink_position_target_global_int_message
_TIMESYNC = F.MAVLink_timesync_message


class VibrationMetric:
    """PX4 ``vehicle_imu`` vibration metrics from consecutive IMU samples (0.99 / 0.01 low-pass of the change).

    :meth:`update` only keeps the sample's six floats (it runs every control tick); the samples are folded
    into the metrics, in order and with the same arithmetic (:func:`autopilot.mavlink.telemetry_vibration.
    fold_samples`, numba-compiled unless ``compiled`` is False), when a metric or :meth:`message` is read, or
    every :data:`FOLD_EVERY` samples.

    Parameters
    ----------
    compiled : bool, optional
        Fold with the numba-compiled kernel (None: :func:`autopilot.estimation.ekf_kernel.numba_default`) once
        numba's disk cache holds it (:func:`autopilot.mavlink.telemetry_vibration.cache_warm`, checked at every
        fold; until then, and with False, the same function in Python); both paths give the same doubles.

    Attributes
    ----------
    accel_m_s2 : float
        Accelerometer vibration metric: low-passed norm of the change of specific force between
        samples, m/s^2 (VIBRATION ``vibration_z``).
    gyro_rad_s : float
        Gyro vibration metric: the same of the body rate, rad/s (``vibration_y``).
    coning_rad2_s2 : float
        Gyro coning metric: low-passed norm of the cross product of consecutive rates, rad^2/s^2
        (``vibration_x``).
    """

    #: samples kept before they are folded in (bounds the memory when VIBRATION is not streamed)
    FOLD_EVERY = 256

    def __init__(self, compiled: bool | None = None):
        tv = _tv
        self.compiled = tv.numba_default() if compiled is None else bool(compiled)
        self._m = [0.0, 0.0, 0.0]              # accel, gyro, coning metrics as of the last fold
        self._last_t_us = None
        self._pending: list = []               # the samples not folded in yet: ax, ay, az, gx, gy, gz each
        self._fold_len = 6 * self.FOLD_EVERY   # len(_pending) that triggers a fold
        self._state = [0.0] * tv.STATE_LEN     # the fold's state (a float64 array once compiled)
        self._kernel = None                    # the compiled fold once in use (None: the Python fold)
        # on a cold numba cache the Python fold runs (the same doubles) until the cache is there: no compile
        # in the flight loop (tv.warm_up writes it, e.g. from the simulator's start-up child)
        self._cold = self.compiled
        if self.compiled:
            self._try_compiled()

    def __getstate__(self) -> dict:
        """Pickle without the compiled kernel (the state as floats); :meth:`__setstate__` looks for it again."""
        d = self.__dict__.copy()
        d.pop("_np_array", None)
        d["_kernel"] = None
        d["_state"] = [float(x) for x in self._state]
        d["_cold"] = self.compiled
        return d

    def __setstate__(self, d: dict) -> None:
        """Restore a pickled metric (the same numbers) and switch to the compiled fold when its cache is there.

        Parameters
        ----------
        d : dict
            What :meth:`__getstate__` returned.
        """
        self.__dict__.update(d)
        if self.compiled:
            self._try_compiled()

    def _try_compiled(self) -> None:
        """Switch to the compiled fold if numba's cache holds it (loading is quick); the state carries over."""
        tv = _tv
        if tv.cache_warm():
            import numpy as np
            self._np_array = np.fromiter          # (from a list of floats: 0.8 of np.array's time)
            self._kernel = tv.compiled()
            # the dispatcher's call costs ~100 us from cold caches (every fold comes after 256 control ticks),
            # its compiled code's entry point ~4 us: the first call goes through the dispatcher, later ones not
            self._via_dispatcher = True
            self._state = np.array(self._state, dtype=float)
            self._cold = False

    @property
    def accel_m_s2(self) -> float:
        """Accelerometer vibration metric, m/s^2."""
        return self._fold()[0]

    @property
    def gyro_rad_s(self) -> float:
        """Gyro vibration metric, rad/s."""
        return self._fold()[1]

    @property
    def coning_rad2_s2(self) -> float:
        """Gyro coning metric, rad^2/s^2."""
        return self._fold()[2]

    def update(self, imu) -> None:
        """Take one IMU sample (a repeat of the last one, or None, is ignored).

        :meth:`autopilot.mavlink.vehicle_link.MavlinkVehicle.on_status` runs the same lines written out (every
        control tick: one call fewer).

        Parameters
        ----------
        imu : ImuSample or None
            ``accel_frd_m_s2`` (m/s^2) and ``gyro_frd_rad_s`` (rad/s), body FRD, at ``t_us``.
        """
        if imu is None or imu.t_us == self._last_t_us:
            return
        self._last_t_us = imu.t_us
        p = self._pending
        p += imu.accel_frd_m_s2
        p += imu.gyro_frd_rad_s
        if len(p) >= self._fold_len:
            self._fold()

    def _fold(self) -> list:
        """Fold the kept samples into the metrics, in order; the metrics [accel, gyro, coning]."""
        p, m = self._pending, self._m
        if not p:
            return m
        if self._cold:
            self._try_compiled()
        st = self._state
        if self._kernel is not None:
            n = len(p)
            k = self._kernel
            k(self._np_array(p, float, n), n // 6, st, 2.0)
            if self._via_dispatcher:            # the first call (it loaded the kernel from numba's cache)
                self._kernel = _tv.entry_point(k)
                self._via_dispatcher = False
        else:
            _tv.fold_samples(p, len(p) // 6, st, 2.0)
        p.clear()
        m[:] = (float(st[0]), float(st[1]), float(st[2]))
        return m

    def message(self, t_us: int):
        """VIBRATION (#241) of the metrics now; clipping counters 0.

        Parameters
        ----------
        t_us : int
            Vehicle (simulation) time, us (sent as ``time_usec``).

        Returns
        -------
        pymavlink message
            The VIBRATION message.
        """
        acc, gyr, con = self._fold()
        return F.MAVLink_vibration_message(t_us, con, gyr, acc, 0, 0, 0)
