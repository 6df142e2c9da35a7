"""Which PX4 topics are due at a tick, at PX4's logger intervals, and their records (pure).

Intervals are PX4's logger defaults (``src/modules/logger/logged_topics.cpp``, ``add_default_topics``;
the ``*_groundtruth`` topics at the intervals of its SITL/HITL block), and with ``SDLOG_PROFILE`` bit 4
(16) those of ``add_high_rate_topics``.  Not taken from the SITL block: its full-rate vehicle_attitude /
local / global position and 100 Hz estimator topics, which PX4 SITL logs for EKF replay (this vehicle
has no replay, and they would cost more than the 10 % of simulation speed logging may take).

Event-driven topics follow the publisher, as in PX4: a GNSS topic when a fix arrived, the
manual-control topic when sticks arrived, ``vehicle_status`` on a change (arming, mode, failsafe,
pre-flight checks) and at least every 0.5 s, ``vehicle_land_detected`` on a change and at least every 1 s.
"""
from __future__ import annotations

from autopilot.logging import ulog_topics as T
from autopilot.logging import ulog_topics_system as S
from autopilot.logging.params import PROFILE_HIGH_RATE
from autopilot.messages import GroundTruth
from autopilot.stack_io import FlightStatus

GROUNDTRUTH_TOPICS = ("vehicle_attitude_groundtruth", "vehicle_angular_velocity_groundtruth",
                      "vehicle_local_position_groundtruth", "vehicle_global_position_groundtruth")

#: topic -> logging interval of PX4's default profile, ms (0: every publication)
DEFAULT_INTERVAL_MS: dict[str, int] = {
    "vehicle_attitude": 50, "vehicle_local_position": 100, "vehicle_global_position": 200,
    "vehicle_gps_position": 100, "sensor_gps": 1000, "sensor_combined": 0,
    "vehicle_attitude_setpoint": 50, "vehicle_rates_setpoint": 20, "vehicle_thrust_setpoint": 20,
    "trajectory_setpoint": 200, "actuator_motors": 100, "vehicle_status": 0, "vehicle_land_detected": 0,
    "estimator_status": 200, "estimator_innovations": 500, "estimator_innovation_variances": 500,
    "estimator_innovation_test_ratios": 500, "battery_status": 200, "manual_control_setpoint": 200,
    "hover_thrust_estimate": 100,
    "vehicle_attitude_groundtruth": 10, "vehicle_angular_velocity_groundtruth": 10,
    "vehicle_local_position_groundtruth": 20, "vehicle_global_position_groundtruth": 100,
}

#: PX4's high-rate profile (SDLOG_PROFILE bit 4): these at every publication
HIGH_RATE_TOPICS = ("vehicle_attitude", "sensor_combined", "vehicle_attitude_setpoint", "vehicle_rates_setpoint",
                    "vehicle_thrust_setpoint", "actuator_motors", "manual_control_setpoint")

#: topics written as their publisher publishes (every tick, a new sample, a change), not on a schedule
EVENT_TOPICS = ("sensor_combined", "vehicle_gps_position", "sensor_gps", "vehicle_status", "vehicle_land_detected",
                "manual_control_setpoint")

#: the topics, in the order their message ids are given (0, 1, ...)
TOPICS: tuple[str, ...] = tuple(DEFAULT_INTERVAL_MS)

#: topics made from the status alone, always available
_STATUS_TOPICS = (("vehicle_attitude_setpoint", T.vehicle_attitude_setpoint_record),
                  ("vehicle_rates_setpoint", T.vehicle_rates_setpoint_record),
                  ("vehicle_thrust_setpoint", T.vehicle_thrust_setpoint_record),
                  ("actuator_motors", T.actuator_motors_record),
                  ("battery_status", S.battery_status_record))

STATUS_HEARTBEAT_US = 500_000       # vehicle_status at least every 0.5 s (commander)
LAND_HEARTBEAT_US = 1_000_000       # vehicle_land_detected at least every 1 s (land detector)


def intervals_us(profile: int) -> dict[str, int]:
    """Logging interval of every topic for an ``SDLOG_PROFILE`` bitmask.

    Parameters
    ----------
    profile : int
        ``SDLOG_PROFILE`` (bit 4 = 16: high rate; the other bits do not change these topics).

    Returns
    -------
    dict of str to int
        Topic -> interval, us (0: every publication).
    """
    out = {k: v * 1000 for k, v in DEFAULT_INTERVAL_MS.items()}
    if int(profile) & PROFILE_HIGH_RATE:
        for k in HIGH_RATE_TOPICS:
            out[k] = 0
    return out


class UlogRecorder:
    """Turns each step's :class:`~autopilot.stack_io.FlightStatus` into the PX4 topic records due.

    Parameters
    ----------
    profile : int
        ``SDLOG_PROFILE`` bitmask (see :func:`intervals_us`).
    ids : tuple of 3 int
        (MAV_TYPE, system id, component id) for ``vehicle_status``.
    truth_origin_lla : tuple of 3 float or None
        The simulator's home (lat deg, lon deg, alt AMSL m): reference of the ground-truth local frame.
    utc_offset_us : int
        UTC minus vehicle time, us (GNSS ``time_utc_usec``; 0 = unknown).
    """

    def __init__(self, profile: int, ids: tuple[int, int, int], truth_origin_lla: tuple | None = None,
                 utc_offset_us: int = 0):
        self.intervals = intervals_us(profile)
        self.ids = ids
        self.truth_origin_lla = truth_origin_lla
        self.utc_offset_us = utc_offset_us
        self._next = {k: -1 for k in TOPICS}
        # topics on a fixed schedule (the others follow their publisher: handled every tick)
        self._scheduled = tuple(k for k in TOPICS if k not in EVENT_TOPICS)
        self._next_any = -1
        self._last_imu_t = None
        self._status_key = None
        self._land_key = None
        self._mode_version = None
        self._nav_state_t = 0
        self._gps_t = None
        self._manual_t = -1

    def _due(self, topic: str, t: int) -> bool:
        """Is ``topic`` due at ``t`` (us)?  Advances its next due time, keeping the phase."""
        nxt = self._next[topic]
        if t < nxt:
            return False
        iv = self.intervals[topic]
        self._next[topic] = nxt + iv if nxt + iv > t else t + iv
        return True

    def step(self, st: FlightStatus, truth_fn=None) -> list[tuple[str, dict]]:
        """The records due after a step, in topic order.

        Parameters
        ----------
        st : FlightStatus
            The step's status.
        truth_fn : callable or None
            Returns the simulator's true state, a :class:`~autopilot.messages.GroundTruth` or a
            :class:`~autopilot.messages.VehicleState` (local NED about ``truth_origin_lla``; the cheaper one),
            or None; called only when a ground-truth topic is due.  None: no ground truth.

        Returns
        -------
        list of (str, dict)
            (topic, record) pairs.
        """
        t = st.t_us
        out = []
        self._sensors(st, t, out)
        self._events(st, t, out)
        if t < self._next_any:
            return out          # nothing on a schedule is due (most ticks: the shortest interval is 10 ms)
        due = self._due
        if st.state is not None:
            if due("vehicle_attitude", t):
                out.append(("vehicle_attitude", T.vehicle_attitude_record(st)))
            if due("vehicle_local_position", t):
                out.append(("vehicle_local_position", T.vehicle_local_position_record(st)))
            if st.origin_lla is not None and due("vehicle_global_position", t):
                out.append(("vehicle_global_position", T.vehicle_global_position_record(st)))
        for topic, fn in _STATUS_TOPICS:
            if due(topic, t):
                out.append((topic, fn(st)))
        if st.traj_sp is not None and due("trajectory_setpoint", t):
            out.append(("trajectory_setpoint", T.trajectory_setpoint_record(st)))
        if st.estimator is not None:
            if due("estimator_status", t):
                out.append(("estimator_status", S.estimator_status_record(st)))
            if due("estimator_innovations", t):
                due("estimator_innovation_variances", t)
                due("estimator_innovation_test_ratios", t)
                inn, var, ratio = S.estimator_innovation_records(st)
                out += [("estimator_innovations", inn), ("estimator_innovation_variances", var),
                        ("estimator_innovation_test_ratios", ratio)]
        hs = st.hover_thrust
        if hs is not None and hs.t_us > 0 and due("hover_thrust_estimate", t):     # published while estimating
            out.append(("hover_thrust_estimate", S.hover_thrust_estimate_record(st)))
        if truth_fn is not None and t >= min(map(self._next.__getitem__, GROUNDTRUTH_TOPICS)):
            gt = truth_fn()
            if gt is not None:
                topics = tuple(k for k in GROUNDTRUTH_TOPICS if due(k, t))
                if isinstance(gt, GroundTruth):
                    out += T.groundtruth_records(t, gt.state, topics, self.truth_origin_lla,
                                                 (gt.lat_deg, gt.lon_deg, gt.alt_amsl_m))
                else:
                    out += T.groundtruth_records(t, gt, topics, self.truth_origin_lla)
        self._next_any = min(map(self._next.__getitem__, self._scheduled))
        return out

    def _sensors(self, st: FlightStatus, t: int, out: list) -> None:
        """sensor_combined every tick; the GNSS topics when a new fix arrived."""
        s = st.sensors
        if s.imu is not None and self._due("sensor_combined", t):
            dt = t - self._last_imu_t if self._last_imu_t is not None else 0
            self._last_imu_t = t
            out.append(("sensor_combined", T.sensor_combined_record(t, s.imu, dt)))
        if s.gps is not None and s.gps_t_us != self._gps_t:
            self._gps_t = s.gps_t_us
            rec = None
            for topic in ("vehicle_gps_position", "sensor_gps"):
                if self._due(topic, t):
                    rec = rec or T.gps_record(st, self.utc_offset_us)
                    out.append((topic, rec))

    def _events(self, st: FlightStatus, t: int, out: list) -> None:
        """vehicle_status, vehicle_land_detected and manual_control_setpoint, as their publishers publish."""
        if st.mode_version != self._mode_version:
            self._mode_version = st.mode_version
            self._nav_state_t = t
        key = (st.armed, st.mode, bool(st.failsafe), st.prearm_ok)
        if key != self._status_key or t >= self._next["vehicle_status"]:
            self._status_key = key
            self._next["vehicle_status"] = t + STATUS_HEARTBEAT_US
            out.append(("vehicle_status", S.vehicle_status_record(st, self._nav_state_t, self.ids)))
        land = (st.landed, st.nav.landing)
        if land != self._land_key or t >= self._next["vehicle_land_detected"]:
            self._land_key = land
            self._next["vehicle_land_detected"] = t + LAND_HEARTBEAT_US
            out.append(("vehicle_land_detected", S.vehicle_land_detected_record(st)))
        if st.manual_sticks is not None and st.manual_t_us != self._manual_t and self._due("manual_control_setpoint", t):
            self._manual_t = st.manual_t_us
            out.append(("manual_control_setpoint", S.manual_control_setpoint_record(st)))

