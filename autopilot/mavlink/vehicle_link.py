"""The vehicle's MAVLink side, sans-I/O: dispatch of received messages and the telemetry streams.

:class:`MavlinkVehicle` is what the UDP endpoint talks to.  ``handle(msg, t_us, wall_s, peer, link)``
routes a decoded message to the mission, parameter and command handlers and to the offboard setpoint
decoder, and returns :class:`~autopilot.mavlink.outbox.Out` messages.  ``poll(t_us, wall_s)`` returns
the periodic traffic: HEARTBEAT at 1 Hz of wall time on every link (link liveness, design rule 2),
the telemetry streams at their rates in simulation time (PX4's default rates per link, changed by
SET_MESSAGE_INTERVAL), MISSION_CURRENT on change, MISSION_ITEM_REACHED and STATUSTEXT events, and
protocol retries.  ``peer`` in an Out is a (link, address) pair, a link name (all peers on that
link) or None (every link).
"""
from __future__ import annotations

import math
from collections import deque

from pymavlink.dialects.v20 import common as mavlink

from autopilot.frames import lla_to_ned
from autopilot.mavlink import telemetry as tm
from autopilot.mavlink.command_protocol import CommandHandler
from autopilot.mavlink.ftp_server import FtpServer
from autopilot.mavlink.log_protocol import LogServer
from autopilot.mavlink.mission_protocol import TYPE_FENCE as _TYPE_FENCE
from autopilot.mavlink.mission_protocol import TYPE_MISSION as _TYPE_MISSION
from autopilot.mavlink.mission_protocol import TYPE_RALLY as _TYPE_RALLY
from autopilot.mavlink.mission_protocol import MissionServer
from autopilot.mavlink.outbox import Out
from autopilot.mavlink.param_protocol import ParamServer
from autopilot.mavlink.shell import MavlinkShell
from autopilot.mavlink.telemetry_px4 import VibrationMetric
from autopilot.mavlink.telemetry_streams import IntervalTable, StreamSchedule
from autopilot.mavlink.text_limit import TextRateLimiter
from autopilot.mav_enums import MavResult
from autopilot.messages import TrajectorySetpoint
from autopilot.stack_io import (FlightStatus, FollowTarget, ManualControl, OffboardSetpoint, SetFence, SetMission,
                                SetMissionCurrent, SetRally)

ACCEPTED, DENIED, UNSUPPORTED = MavResult.ACCEPTED, MavResult.DENIED, MavResult.UNSUPPORTED

M = mavlink
NAN = float("nan")
_tuple_new = tuple.__new__
LINKS = ("gcs", "api")
STREAM_WALL_MAX_HZ = 60.0
# flight-stack events waiting for the next poll() (one poll per service, every few ms of wall time);
# beyond this the oldest are dropped and counted in pending_dropped
PENDING_MAX = 256
#: sticks (MANUAL_CONTROL) received within this much wall time count as fresh at any simulation speed
MANUAL_WALL_FLOOR_S = 0.3

# SET_POSITION_TARGET type_mask bits
_IGN_X, _IGN_Y, _IGN_Z = 1, 2, 4
_IGN_VX, _IGN_VY, _IGN_VZ = 8, 16, 32
_IGN_AX, _IGN_AY, _IGN_AZ = 64, 128, 256
_FORCE, _IGN_YAW, _IGN_YAW_RATE = 512, 1024, 2048


#: PARAM_VALUEs per chunk and chunk interval (wall time, us) of a PARAM_REQUEST_LIST answer: 1100 per second.
PARAM_BURST, PARAM_BURST_INTERVAL_US = 11, 10_000

class MavlinkVehicle:
    """The vehicle's MAVLink side (sans-I/O): message dispatch, protocol servers and telemetry streams.

    Parameters
    ----------
    stack : FlightStack
        The flight stack, used only through its typed boundary (``command``, ``set_offboard``,
        ``set_manual``, ``status``).
    params : ParamStore
        The parameter registry served over the parameter protocol.
    sysid, compid : int
        Our MAVLink identity.
    mav_type : int
        MAV_TYPE in the heartbeat.
    stream_truth : bool
        Stream the simulator's ground truth (HIL_STATE_QUATERNION) unasked, at
        :data:`~autopilot.mavlink.telemetry.TRUTH_INTERVALS` (``--stream-truth``); otherwise only after a
        SET_MESSAGE_INTERVAL asks for it (PX4).
    """

    def __init__(self, stack, params, sysid: int = 1, compid: int = 1, mav_type: int = 13,
                 stream_truth: bool = False):
        self.stack = stack
        self.params = params
        self.sysid = sysid
        self.compid = compid
        self.mav_type = mav_type
        self.mission = MissionServer(sysid, compid)
        # PARAM_REQUEST_LIST paced on wall time as PX4 streams it (~1.1 kHz: 876 in 0.8 s in the v1.15.3 recording):
        # a burst of 300 datagrams overflows a ground station's UDP receive buffer
        self.param_server = ParamServer(params, sysid, compid, burst=PARAM_BURST, interval_us=PARAM_BURST_INTERVAL_US)
        self.commands = CommandHandler(self)
        self.ftp = FtpServer(None, sysid, compid)        # MAVLink FTP; files attached by the shell
        self.logs = LogServer(None, sysid, compid)       # log download; the log store attached by the shell
        self.shell = MavlinkShell(self, sysid)  # SERIAL_CONTROL shell (QGC MAVLink Console, MAVProxy nsh)
        self.truth = None                       # GroundTruth, set by the shell each step ...
        self.truth_provider = None              # ... or a callable () -> GroundTruth, asked when one is built
        self.intervals = {link: IntervalTable((mid, (d[1] if link == "gcs" else d[2]))
                                              for mid, d in tm.STREAMS.items())
                          for link in LINKS}
        self.vibration = VibrationMetric()      # VIBRATION: PX4's metrics over every step's IMU sample
        self._next_due = {link: {} for link in LINKS}
        self._last_wall = {link: {} for link in LINKS}
        self._streams = StreamSchedule(1.0 / STREAM_WALL_MAX_HZ)
        self._builders: dict = {}               # message id -> fn(status, t_us): poll's build (resolved once)
        if stream_truth:
            self.stream_truth()
        self._next_hb_wall = 0.0
        self._next_hb_sim = 0
        self._text_id = 0
        self._hb_state = None
        self._last_mission_key = None
        self._last_home_version = -1
        self._mission_version = -1
        self._rally_version = -1
        self._fence_version = -1
        self.gcs_heartbeat_wall = None
        self.gcs_heartbeat_sim_us = None
        self.offboard_rx_wall = -1e9
        self.offboard_rx_sim_us = -10 ** 12
        self.manual_last: ManualControl | None = None    # newest MANUAL_CONTROL, and its wall time of receipt
        self.manual_rx_wall = -1e9
        self.rejected_setpoints = 0
        self._force_hb = False
        self.wall_s = 0.0
        self.t_us = 0
        self.failures_enabled_param = "SYS_FAILURE_EN"
        self.failure_hook = None               # shell-provided: (sensor, mode) -> bool
        self.motor_failure_hook = None         # shell-provided: (motor 1..n or 0 = all, kind, thrust fraction)
        self._pending_texts: deque = deque(maxlen=PENDING_MAX)      # flight-stack events not yet sent
        self._pending_reached: deque = deque(maxlen=PENDING_MAX)    # reached mission items not yet sent
        self.pending_dropped = 0
        self.text_limit = TextRateLimiter()     # STATUSTEXT: each text at most once per wall second
        # autopilot.metadata.MetadataFiles the shell serves over MAVLink FTP (general.json URI and CRC for
        # REQUEST_MESSAGE(COMPONENT_METADATA)); None = not served, the request is answered UNSUPPORTED
        self.component_metadata = None
        # a MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN the stack accepted: the shell rebuilds the stack after the ACK
        self.reboot_requested = False

    def stream_truth(self, on: bool = True) -> None:
        """Stream the ground truth (HIL_STATE_QUATERNION) unasked on both links (``--stream-truth``), or stop it.

        Parameters
        ----------
        on : bool
            True: at :data:`~autopilot.mavlink.telemetry.TRUTH_INTERVALS` (10 Hz GCS, 25 Hz API); False: off.
        """
        for link, iv in zip(LINKS, tm.TRUTH_INTERVALS):
            self.intervals[link][M.MAVLINK_MSG_ID_HIL_STATE_QUATERNION] = iv if on else None
            self._next_due[link].pop(M.MAVLINK_MSG_ID_HIL_STATE_QUATERNION, None)

    def attach_files(self, files=None, logs=None) -> None:
        """Serve files over MAVLink FTP and logs over the log protocol (the shell's ports).

        Parameters
        ----------
        files : FileAccess, optional
            The FTP server's file-access port (:class:`autopilot.shell.ftp_files.SandboxFS`); None keeps
            the current one (no files at construction: every path FileNotFound).
        logs : LogStore, optional
            The log server's store (:class:`autopilot.shell.log_store.UlogDirectory`); None keeps the
            current one (no logs: every list answers num_logs 0).
        """
        if files is not None:
            self.ftp.reset()
            self.ftp = FtpServer(files, self.sysid, self.compid)
        if logs is not None:
            self.logs = LogServer(logs, self.sysid, self.compid)

    def rebind(self, stack) -> None:
        """Serve a new flight stack (a reboot): streams restart, the stored mission is handed over again.

        Parameters
        ----------
        stack : FlightStack
            The new flight stack.
        """
        self.stack = stack
        self.reboot_requested = False
        self._next_due = {link: {} for link in self._next_due}
        self._mission_version = -1
        self._rally_version = -1
        self._fence_version = -1
        self._last_mission_key = None
        self._last_home_version = -1
        self.offboard_rx_sim_us = -10 ** 12
        self.manual_last = None
        self._pending_texts.clear()
        self._pending_reached.clear()

    # ----------------------------------------------------------------- flight stack status
    @property
    def st(self) -> FlightStatus:
        """The flight stack's current status (after its last step and any later command)."""
        return self.stack.status

    def on_status(self, status: FlightStatus) -> None:
        """Take one step's status: queue its events and reached items for the next :meth:`poll`.

        Parameters
        ----------
        status : FlightStatus
            The status a step of the flight stack returned.
        """
        try:
            imu = status.sensors.imu
        except AttributeError:                     # a status without sensor samples
            imu = None
        if imu is not None:                        # = self.vibration.update(imu), written out (every tick)
            vib = self.vibration
            if imu.t_us != vib._last_t_us:
                vib._last_t_us = imu.t_us
                p = vib._pending
                p += imu.accel_frd_m_s2
                p += imu.gyro_frd_rad_s
                if len(p) >= vib._fold_len:
                    vib._fold()
        if status.events or status.reached:         # (most steps have neither)
            for q, new in ((self._pending_texts, status.events), (self._pending_reached, status.reached)):
                if new:
                    self.pending_dropped += max(0, len(q) + len(new) - PENDING_MAX)
                    q.extend(new)

    def command(self, cmd, t_us: int):
        """Hand a typed command to the flight stack.

        Parameters
        ----------
        cmd : Arm, Disarm, SetMode, Takeoff, ... or SetMissionCurrent
            A typed command of :mod:`autopilot.stack_io`.
        t_us : int
            Vehicle (simulation) time, us.

        Returns
        -------
        tuple of (int, str)
            The MAV_RESULT and the text for the pilot ('' = none).
        """
        r = self.stack.command(cmd, t_us)
        return r.result, r.text

    # ----------------------------------------------------------------- builders used by handlers
    def statustext(self, severity: int, text: str, wall_s: float | None = None) -> list[Out]:
        """STATUSTEXT to every link; longer than 50 bytes: MAVLink 2 chunks (same id, chunk_seq 0, 1, ...).

        Rate-limited (:class:`~autopilot.mavlink.text_limit.TextRateLimiter`): a repeat of the same text
        within one second of wall time returns no message (and is counted in ``text_limit.dropped``).

        Parameters
        ----------
        severity : int
            MAV_SEVERITY (0 emergency .. 7 debug; 4 warning, 6 info).
        text : str
            The text; UTF-8 encoded and cut at 1000 bytes (20 chunks of 50).  Up to 50 bytes: one
            message with ``id`` 0; longer: chunks sharing a new ``id`` (1..65535).
        wall_s : float, optional
            Wall time, s; default the time of the last :meth:`handle` / :meth:`poll`.

        Returns
        -------
        list of Out
            The STATUSTEXT message(s), ``peer`` None (every link); none for a dropped repeat.
        """
        data = text.encode("utf-8", "replace")[:50 * 20]
        if not self.text_limit.allow(data, self.wall_s if wall_s is None else wall_s):
            return []
        if len(data) <= 50:
            return [Out(M.MAVLink_statustext_message(severity, data, 0, 0), None)]
        self._text_id = self._text_id % 65535 + 1
        chunks = [data[i:i + 50] for i in range(0, len(data), 50)]
        return [Out(M.MAVLink_statustext_message(severity, c, self._text_id, k), None) for k, c in enumerate(chunks)]

    def heartbeat_now(self) -> Out:
        """A HEARTBEAT of the current status, sent now (after an arming or mode change).

        Also makes the next :meth:`poll` send a heartbeat and restart the 1 Hz heartbeat timers.

        Returns
        -------
        Out
            The HEARTBEAT, ``peer`` None (every link).
        """
        self._force_hb = True
        return Out(tm.heartbeat(self.st, self.t_us, self.mav_type), None)

    def autopilot_version(self):
        """AUTOPILOT_VERSION for our system id (see :func:`autopilot.mavlink.telemetry.autopilot_version`).

        Returns
        -------
        pymavlink message
            The AUTOPILOT_VERSION message.
        """
        return tm.autopilot_version(self.sysid)

    def flight_information(self):
        """FLIGHT_INFORMATION (#264) from the current status.

        ``time_boot_ms`` the vehicle time, ms; ``arming_time_utc`` the vehicle time of the last arming,
        us (vehicle time, not UTC; 0 while disarmed); ``takeoff_time_utc`` and ``flight_uuid`` 0.

        Returns
        -------
        pymavlink message
            The FLIGHT_INFORMATION message.
        """
        c = self.st
        arm_us = c.t_armed_us if c.armed else 0
        return M.MAVLink_flight_information_message(self.t_us // 1000, arm_us, 0, 0)

    def home_changed(self) -> None:
        """Note that home was set by a command: the next :meth:`poll` sends HOME_POSITION (if home is set)."""
        self._last_home_version = -1

    def build(self, msg_id: int):
        """Build one message of the telemetry streams (or HEARTBEAT) from the current status, now.

        HIL_STATE_QUATERNION comes from :attr:`truth`, VIBRATION from :attr:`vibration`, MISSION_CURRENT
        from the navigator's status, SYSTEM_TIME and TIMESYNC need no state (SYSTEM_TIME carries the GPS
        receiver's UTC); every other stream needs ``status.state``.

        Parameters
        ----------
        msg_id : int
            MAVLink message id (a key of :data:`autopilot.mavlink.telemetry.STREAMS`, or HEARTBEAT).

        Returns
        -------
        pymavlink message or None
            The message; None for an id that is not a stream, before the stack has a state, or when the
            builder has nothing to send (no home, no GPS/baro sample, no truth, ...).
        """
        entry = tm.STREAMS.get(msg_id)
        st = self.st
        if entry is None:
            if msg_id == M.MAVLINK_MSG_ID_HEARTBEAT:
                return tm.heartbeat(st, self.t_us, self.mav_type)
            return None
        fn = entry[0]
        if fn == "truth":
            return tm.hil_state_quaternion(self.current_truth(), self.t_us)
        if fn == "vibration":
            return self.vibration.message(self.t_us)
        if fn in (tm.system_time, tm.timesync_request):
            return fn(st, self.t_us)
        if fn == "mission_current":
            return tm.mission_current(st, self.mission)
        if st.state is None:
            return None
        return fn(st, self.t_us)

    def current_truth(self):
        """The ground truth HIL_STATE_QUATERNION reports: :attr:`truth_provider`'s answer now, else :attr:`truth`.

        A shell in the simulator's process (``sitl.app``) sets ``truth_provider`` (the simulation's
        ``ground_truth``): the truth is computed only when a message needs it, from the state the
        simulation is in at the service (the state the former once-per-batch ``truth`` held: no tick runs
        between a batch's end and its service).

        Returns
        -------
        GroundTruth or None
            The true state, geodetic position and contact flags; None when neither is set.
        """
        provider = self.truth_provider
        return self.truth if provider is None else provider()

    def _stream_builder(self, msg_id: int):
        """:meth:`build`'s choice for a stream id, resolved once per vehicle: ``fn(status, t_us)``.

        Only for :meth:`poll` (a stream id, ``status.state`` not None, ``status`` the current status).  A
        builder wrapped in :func:`~autopilot.mavlink.telemetry_memo.last_built` is called unwrapped (pure: the
        same message): :meth:`poll` keeps each poll's messages itself.
        """
        got = self._builders.get(msg_id)
        if got is not None:
            return got
        fn = tm.STREAMS[msg_id][0]
        if fn == "truth":
            def fn(st, t_us):
                return tm.hil_state_quaternion(self.current_truth(), t_us)
        elif fn == "vibration":
            def fn(st, t_us):
                return self.vibration.message(t_us)
        elif fn == "mission_current":
            def fn(st, t_us):
                return tm.mission_current(st, self.mission)
        else:       # the pure builder itself: poll builds a stream once per poll (not through its memo)
            fn = getattr(fn, "__wrapped__", fn)
        self._builders[msg_id] = fn
        return fn

    def set_interval(self, link: str, msg_id: int, interval_us: float) -> bool:
        """MAV_CMD_SET_MESSAGE_INTERVAL for one link: change a stream's interval (its schedule restarts).

        Parameters
        ----------
        link : str
            The link whose stream changes (``"gcs"`` or ``"api"``).
        msg_id : int
            MAVLink message id of the stream.
        interval_us : float
            Interval in simulation time, us: 0 = back to the link's default, negative = stream off,
            positive = that interval (at least 2000 us).

        Returns
        -------
        bool
            True when ``msg_id`` is a stream (changed) or HEARTBEAT (accepted, stays at 1 Hz); False for
            any other id.
        """
        if msg_id not in tm.STREAMS:
            return msg_id == M.MAVLINK_MSG_ID_HEARTBEAT
        d = tm.STREAMS[msg_id]
        if interval_us == 0:
            iv = d[1] if link == "gcs" else d[2]
        elif interval_us < 0:
            iv = None
        else:
            iv = max(interval_us * 1e-6, 0.002)
        self.intervals[link][msg_id] = iv
        self._next_due[link].pop(msg_id, None)
        return True

    def get_interval(self, link: str, msg_id: int) -> int:
        """MAV_CMD_GET_MESSAGE_INTERVAL for one link (the MESSAGE_INTERVAL ``interval_us`` field).

        Parameters
        ----------
        link : str
            The link asked about (``"gcs"`` or ``"api"``).
        msg_id : int
            MAVLink message id.

        Returns
        -------
        int
            Interval in simulation time, us (HEARTBEAT 1000000); -1 when the stream is off or ``msg_id``
            is not a stream.
        """
        if msg_id == M.MAVLINK_MSG_ID_HEARTBEAT:
            return 1_000_000
        iv = self.intervals[link].get(msg_id)
        return -1 if iv is None else int(iv * 1e6)

    def inject_failure(self, p):
        """MAV_CMD_INJECT_FAILURE (p1 FAILURE_UNIT: 2 mag, 3 baro, 4 gps, 101 motor; p2 FAILURE_TYPE: 0 ok, 1 off, 2 stuck).

        Denied unless the parameter SYS_FAILURE_EN is set; a sensor failure is applied by the shell's
        :attr:`failure_hook` ``(unit, type)`` (e.g. ``("gps", "off")``), a motor failure (FAILURE_UNIT_SYSTEM_MOTOR,
        p3 the motor 1..n, 0 = all, as PX4's FailureInjector) by :attr:`motor_failure_hook`
        ``(motor, kind, fraction)`` with kind ``"ok"``, ``"off"``, ``"stuck"`` or, for FAILURE_TYPE_WRONG (4),
        ``"partial"``: the motor gives the thrust fraction p4 (0 < p4 < 1; otherwise 0.5) of its command.

        Parameters
        ----------
        p : sequence of 7 float
            The command's param1..param7 (p1 unit, p2 type; motors: p3 instance, p4 thrust fraction).

        Returns
        -------
        tuple of (int, str, list)
            MAV_RESULT (UNSUPPORTED for another unit/type or without a hook), the text for the pilot
            and the extra messages to send (none).
        """
        if not self.params.get("SYS_FAILURE_EN"):
            return DENIED, "Failure injection disabled (SYS_FAILURE_EN=0)", []
        units = {2: "mag", 3: "baro", 4: "gps"}
        types = {0: "ok", 1: "off", 2: "stuck"}
        try:
            unit, typ = units.get(int(p[0])), types.get(int(p[1]))
            if int(p[0]) == M.FAILURE_UNIT_SYSTEM_MOTOR:
                return self._inject_motor_failure(int(p[1]), int(p[2]), float(p[3]))
        except (TypeError, ValueError, OverflowError):
            return DENIED, "", []
        if unit is None or typ is None or self.failure_hook is None:
            return UNSUPPORTED, "", []
        self.failure_hook(unit, typ)
        return ACCEPTED, f"Failure injected: {unit} {typ}", []

    def _inject_motor_failure(self, typ: int, motor: int, fraction: float):
        """FAILURE_UNIT_SYSTEM_MOTOR: route ``(motor, kind, fraction)`` to :attr:`motor_failure_hook`.

        Parameters
        ----------
        typ : int
            FAILURE_TYPE: 0 ok, 1 off, 2 stuck, 4 wrong (partial thrust); others unsupported.
        motor : int
            Motor number 1..n (PX4's, 1-based), 0 = all motors.
        fraction : float
            Thrust fraction for a partial failure (param4; outside (0, 1) or NaN: 0.5).

        Returns
        -------
        tuple of (int, str, list)
            MAV_RESULT, the text for the pilot, no extra messages.
        """
        kind = {0: "ok", 1: "off", 2: "stuck", 4: "partial"}.get(typ)
        if kind is None or self.motor_failure_hook is None or motor < 0:
            return UNSUPPORTED, "", []
        if not 0.0 < fraction < 1.0:
            fraction = 0.5
        if not self.motor_failure_hook(motor, kind, fraction):
            return DENIED, "", []
        what = "all motors" if motor == 0 else f"motor {motor}"
        return ACCEPTED, f"Failure injected: {what} {kind}", []

    # ----------------------------------------------------------------- receive
    def handle(self, msg, t_us: int, wall_s: float, peer, link: str) -> list[Out]:
        """Route one received message and answer it.

        HEARTBEAT from a ground station (MAV_TYPE_GCS, or component 190/191/240) records the GCS link's
        liveness (wall and simulation time).  Messages from our own sysid/compid are ignored.  Commands
        (COMMAND_LONG / COMMAND_INT / SET_MODE) go to :class:`~autopilot.mavlink.command_protocol.CommandHandler`,
        MISSION_* to the mission server (a newly accepted plan is handed to the stack at once), PARAM_*
        to the parameter server, FILE_TRANSFER_PROTOCOL to the FTP server (:attr:`ftp`; PX4's
        ``@PARAM/param.pck`` is FileNotFound, so ground stations fall back to PARAM_REQUEST_LIST),
        LOG_* to the log server (:attr:`logs`), SERIAL_CONTROL to the MAVLink shell
        (:class:`~autopilot.mavlink.shell.MavlinkShell`); SET_POSITION_TARGET_LOCAL_NED /
        _GLOBAL_INT and SET_ATTITUDE_TARGET addressed to us become :class:`~autopilot.stack_io.OffboardSetpoint`
        (invalid ones are counted in ``rejected_setpoints``); MANUAL_CONTROL (x, y, r in -1000..1000,
        z in 0..1000, PX4's scaling) becomes :class:`~autopilot.stack_io.ManualControl` (and :meth:`poll` re-hands
        it with the current vehicle time while it is younger than :data:`MANUAL_WALL_FLOOR_S` of wall time);
        FOLLOW_TARGET (degE7, m AMSL, NED m/s) becomes :class:`~autopilot.stack_io.FollowTarget`; TIMESYNC
        requests and broadcast PINGs are answered.

        Parameters
        ----------
        msg : pymavlink message
            The decoded message.
        t_us : int
            Vehicle (simulation) time of receipt, us.
        wall_s : float
            Wall-clock time of receipt, s (monotonic; link liveness).
        peer : hashable
            Where replies go (the sender, opaque here).
        link : str
            Name of the link it arrived on (``"gcs"`` or ``"api"``).

        Returns
        -------
        list of Out
            The replies (COMMAND_ACK, mission and parameter protocol answers, TIMESYNC, PING, ...).
        """
        self.t_us, self.wall_s = t_us, wall_s
        typ = msg.get_type()
        if typ == "BAD_DATA":
            return []
        if typ == "HEARTBEAT":
            if msg.type == M.MAV_TYPE_GCS or msg.get_srcComponent() in (190, 191, 240):
                self.gcs_heartbeat_wall = wall_s
                self.gcs_heartbeat_sim_us = t_us
            return []
        if msg.get_srcSystem() == self.sysid and msg.get_srcComponent() == self.compid:
            return []      # our own echo (or a spoof): ignore
        if typ in ("COMMAND_LONG", "COMMAND_INT", "SET_MODE"):
            self._sync_mission()
            out = self.commands.handle(msg, t_us, peer, link)
            self._sync_mission()
            return out
        if typ.startswith("MISSION_"):
            out = self.mission.handle(msg, t_us, peer)
            self._sync_mission()
            return out
        if typ.startswith("PARAM_"):
            return self.param_server.handle(msg, int(wall_s * 1e6), peer)      # wall-paced list
        if typ == "FILE_TRANSFER_PROTOCOL":
            return self.ftp.handle(msg, wall_s, peer)
        if typ.startswith("LOG_"):
            return self.logs.handle(msg, wall_s, peer, armed=self.st.armed)
        if typ == "SERIAL_CONTROL":
            self._sync_mission()
            out = self.shell.handle(msg, t_us, peer, link)
            self._sync_mission()
            return out
        if typ == "SET_POSITION_TARGET_LOCAL_NED":
            self._offboard_local(msg, t_us, wall_s)
            return []
        if typ == "SET_POSITION_TARGET_GLOBAL_INT":
            self._offboard_global(msg, t_us, wall_s)
            return []
        if typ == "SET_ATTITUDE_TARGET":
            self._offboard_attitude(msg, t_us, wall_s)
            return []
        if typ == "MANUAL_CONTROL":
            if msg.target == self.sysid and all(math.isfinite(v) for v in (msg.x, msg.y, msg.z, msg.r)):
                man = ManualControl(t_us, max(-1.0, min(1.0, msg.x / 1000)), max(-1.0, min(1.0, msg.y / 1000)),
                                    max(0.0, min(1.0, msg.z / 1000)), max(-1.0, min(1.0, msg.r / 1000)))
                self.manual_last, self.manual_rx_wall = man, wall_s
                self.stack.set_manual(man)
            return []
        if typ == "TIMESYNC":       # PX4: answer a request (tc1 0) with our time in ns; our own requests'
            if msg.tc1 == 0:        # answers (tc1 != 0) need no action (the simulation clock is the authority)
                return [Out(M.MAVLink_timesync_message(t_us * 1000, msg.ts1), peer)]
            return []
        if typ == "FOLLOW_TARGET":
            if (msg.lat or msg.lon) and abs(msg.lat) <= 900_000_000 and abs(msg.lon) <= 1_800_000_000 \
                    and math.isfinite(msg.alt) and abs(msg.alt) < 1e5:
                vel = tuple(float(v) if math.isfinite(v) and abs(v) < 1e3 else NAN for v in msg.vel)   # as given
                self.stack.command(FollowTarget(msg.lat * 1e-7, msg.lon * 1e-7, float(msg.alt), vel), t_us)
            return []
        if typ == "REQUEST_DATA_STREAM":
            return []
        if typ == "PING":
            if msg.target_system == 0:
                return [Out(M.MAVLink_ping_message(msg.time_usec, msg.seq, msg.get_srcSystem(), msg.get_srcComponent()), peer)]
            return []
        return []

    # ----------------------------------------------------------------- offboard setpoints
    def _offboard_ok(self, msg) -> bool:
        return msg.target_system == self.sysid and msg.target_component in (0, self.compid)

    def store_offboard(self, sp: OffboardSetpoint, t_us: int, wall_s: float) -> None:
        """Hand an accepted offboard setpoint to the stack and note its arrival (sim and wall time) for liveness.

        Parameters
        ----------
        sp : OffboardSetpoint
            The decoded setpoint (position/velocity/acceleration NED, m, m/s, m/s^2; or attitude
            quaternion body FRD -> NED or body rates FRD, rad/s; thrust normalised).
        t_us : int
            Vehicle (simulation) time of receipt, us.
        wall_s : float
            Wall-clock time of receipt, s.
        """
        self.stack.set_offboard(sp)          # streaming from now on (the commander asks the stack)
        self.offboard_rx_wall = wall_s
        self.offboard_rx_sim_us = t_us

    def _offboard_local(self, msg, t_us, wall_s) -> None:
        if not self._offboard_ok(msg):
            return
        m = msg.type_mask
        vals = (msg.x, msg.y, msg.z, msg.vx, msg.vy, msg.vz, msg.afx, msg.afy, msg.afz, msg.yaw, msg.yaw_rate)
        used = [not (m & b) for b in (_IGN_X, _IGN_Y, _IGN_Z, _IGN_VX, _IGN_VY, _IGN_VZ, _IGN_AX, _IGN_AY, _IGN_AZ,
                                       _IGN_YAW, _IGN_YAW_RATE)]
        if any(u and not math.isfinite(v) for u, v in zip(used, vals)) or (m & _FORCE):
            self.rejected_setpoints += 1
            return
        if any(u and abs(v) > 1e5 for u, v in zip(used, vals)):
            self.rejected_setpoints += 1
            return
        f = msg.coordinate_frame
        x, y, z, vx, vy, vz, ax, ay, az, yaw, yr = (v if u else NAN for u, v in zip(used, vals))
        st = self.st.state
        if f in (M.MAV_FRAME_BODY_NED, M.MAV_FRAME_BODY_FRD, M.MAV_FRAME_BODY_OFFSET_NED):
            if st is None:
                return
            # velocities (and accelerations) given in the heading frame (MAVSDK set_velocity_body)
            from autopilot.frames import quat_yaw
            psi = quat_yaw(st.q_wxyz)
            c, s = math.cos(psi), math.sin(psi)
            def rot(a, b):
                return (c * a - s * b, s * a + c * b) if a == a and b == b else (NAN, NAN)
            vx, vy = rot(vx, vy)
            ax, ay = rot(ax, ay)
            if x == x and y == y:
                dx, dy = rot(x, y)
                x, y = st.pos_ned_m[0] + dx, st.pos_ned_m[1] + dy
                z = st.pos_ned_m[2] + z if z == z else z
            if yaw == yaw:
                yaw = psi + yaw
        elif f == M.MAV_FRAME_LOCAL_OFFSET_NED:
            if st is None:
                return
            if x == x:
                x += st.pos_ned_m[0]
            if y == y:
                y += st.pos_ned_m[1]
            if z == z:
                z += st.pos_ned_m[2]
        elif f != M.MAV_FRAME_LOCAL_NED:
            self.rejected_setpoints += 1
            return
        tr = TrajectorySetpoint(t_us, (x, y, z), (vx, vy, vz), (ax, ay, az), yaw, yr)
        self.store_offboard(OffboardSetpoint(t_us, traj=tr), t_us, wall_s)

    def _offboard_global(self, msg, t_us, wall_s) -> None:
        if not self._offboard_ok(msg):
            return
        status = self.st
        o = status.origin_lla
        if o is None:
            return
        m = msg.type_mask
        if m & (_IGN_X | _IGN_Y | _IGN_Z):
            self.rejected_setpoints += 1
            return
        lat, lon, alt = msg.lat_int * 1e-7, msg.lon_int * 1e-7, msg.alt
        if not (abs(lat) <= 90 and abs(lon) <= 180 and math.isfinite(alt)):
            self.rejected_setpoints += 1
            return
        if msg.coordinate_frame in (M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                                    M.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT, M.MAV_FRAME_GLOBAL_TERRAIN_ALT):
            h = status.home
            alt += h.alt_amsl_m if h else o[2]
        n, e, d = lla_to_ned(lat, lon, alt, *o)
        yaw = msg.yaw if not (m & _IGN_YAW) and math.isfinite(msg.yaw) else NAN
        tr = TrajectorySetpoint(t_us, (n, e, d), (NAN, NAN, NAN), (NAN, NAN, NAN), yaw, NAN)
        self.store_offboard(OffboardSetpoint(t_us, traj=tr), t_us, wall_s)

    def _offboard_attitude(self, msg, t_us, wall_s) -> None:
        if not self._offboard_ok(msg):
            return
        m = msg.type_mask
        q = tuple(msg.q)
        rates = (msg.body_roll_rate, msg.body_pitch_rate, msg.body_yaw_rate)
        if not math.isfinite(msg.thrust) or not (-1.0 <= msg.thrust <= 1.0):
            self.rejected_setpoints += 1
            return
        if not (m & 128):      # attitude used
            n = math.sqrt(sum(v * v for v in q)) if all(math.isfinite(v) for v in q) else 0.0
            if not 0.5 < n < 1.5:
                self.rejected_setpoints += 1
                return
            sp = OffboardSetpoint(t_us, att_q=tuple(v / n for v in q), thrust=msg.thrust)
        else:
            if not all(math.isfinite(v) for v in rates):
                self.rejected_setpoints += 1
                return
            sp = OffboardSetpoint(t_us, body_rate=rates, thrust=msg.thrust)
        self.store_offboard(sp, t_us, wall_s)

    def _sync_mission(self) -> None:
        """Hand a newly accepted plan (and set-current requests) to the navigator, a new fence to the geofence.

        Called after every mission-protocol message and before every command, so a MISSION_START /
        DO_SET_MODE(MISSION) that arrives right behind the upload's last item sees the new plan.
        """
        if self.mission.mission_version != self._mission_version:
            self._mission_version = self.mission.mission_version
            self.stack.command(SetMission(self.mission.mission, self._mission_version,
                                          self.mission.current_seq_hint or 0), self.t_us)
        if self.mission.rally_version != self._rally_version:
            self._rally_version = self.mission.rally_version
            self.stack.command(SetRally(self.mission.rally, self._rally_version), self.t_us)
        if self.mission.fence_version != self._fence_version:
            self._fence_version = self.mission.fence_version
            self.stack.command(SetFence(self.mission.fence, self._fence_version), self.t_us)
        sc = self.mission.take_set_current()
        if sc is not None:
            self.stack.command(SetMissionCurrent(sc), self.t_us)

    # ----------------------------------------------------------------- periodic
    def poll(self, t_us: int, wall_s: float) -> list[Out]:
        """The periodic traffic due now.

        In order: mission/parameter protocol retries, the MAVLink shell's pending output, and the
        protocols' STATUSTEXTs; the flight stack's events
        (STATUSTEXT) and reached items (MISSION_ITEM_REACHED) queued by :meth:`on_status`;
        MISSION_CURRENT when the item, mission state, plan length or mode changed; HOME_POSITION when
        home changed; HEARTBEAT every 1 s of wall time, every 1 s of simulation time and right after an
        arming or mode change; then, once the stack has a state, each link's telemetry streams at their
        intervals in simulation time, each capped at :data:`STREAM_WALL_MAX_HZ` of wall time; last, the
        next packets of a running FTP burst read or log download (and their STATUSTEXTs).

        Parameters
        ----------
        t_us : int
            Vehicle (simulation) time now, us.
        wall_s : float
            Wall-clock time now, s (monotonic).

        Returns
        -------
        list of Out
            The messages; ``peer`` None (every link) or a link name (that link's streams).
        """
        self.t_us, self.wall_s = t_us, wall_s
        man = self.manual_last
        if man is not None and t_us > man.t_us and wall_s - self.manual_rx_wall <= MANUAL_WALL_FLOOR_S:
            # a joystick at 10-20 Hz wall is still fresh at --speed 10: refresh the sticks' vehicle time
            self.stack.set_manual(ManualControl(t_us, man.x, man.y, man.z, man.r))
        out: list[Out] = []
        # protocol timers (an idle server is not asked: its poll would return nothing and change nothing)
        mission, ps = self.mission, self.param_server
        if mission._upload is not None:
            out += mission.poll(t_us)
        if ps._streams:
            out += ps.poll(int(wall_s * 1e6))
        if self.shell.sessions:
            out += self.shell.poll(t_us)
        if mission._events or ps._events:
            for ev in mission.take_events() + ps.take_events():
                out += self.statustext(ev.severity, ev.text)
        vs = mission._versions
        if (vs[_TYPE_MISSION] != self._mission_version or vs[_TYPE_RALLY] != self._rally_version
                or vs[_TYPE_FENCE] != self._fence_version or mission._set_current is not None):
            self._sync_mission()
        st = self.stack.status                          # = self.st
        nav = st.nav
        mission.active_seq = int(nav.mission_cur)         # MissionServer.set_active_seq
        # parameter changes: the stack rebuilds gains from params.version on its own
        if ps._changes:
            ps.take_changes()
        # events from the flight stack
        if self._pending_texts:
            texts = list(self._pending_texts)
            self._pending_texts.clear()
            for e in texts:
                out += self.statustext(e.severity, e.text)
        if self._pending_reached:
            reached = list(self._pending_reached)
            self._pending_reached.clear()
            for seq in reached:
                out.append(Out(M.MAVLink_mission_item_reached_message(seq), None))
        # mission current on change
        key = (nav.mission_cur, nav.mission_state, nav.mission_count, st.mode)
        if key != self._last_mission_key:
            self._last_mission_key = key
            out.append(Out(tm.mission_current(st, self.mission), None))
        # home on change
        if st.home_version != self._last_home_version and st.home is not None:
            self._last_home_version = st.home_version
            hp = tm.home_position(st, t_us)
            if hp is not None:
                out.append(Out(hp, None))
        # heartbeat: 1 Hz of wall time (link liveness) and at least 1 Hz of sim time (so a ground station
        # sees arming and mode changes as promptly, in sim time, at any speed), plus one right after a
        # change of mode or arming state
        state_key = (st.armed, st.mode)
        if state_key != self._hb_state:
            self._hb_state = state_key
            self._force_hb = True
        if wall_s >= self._next_hb_wall or t_us >= self._next_hb_sim or self._force_hb:
            self._force_hb = False
            self._next_hb_wall = wall_s + 1.0
            self._next_hb_sim = t_us + 1_000_000
            if not out or not any(o.msg.get_type() == "HEARTBEAT" for o in out):
                out.append(Out(tm.heartbeat(st, t_us, self.mav_type), None))
        # streams: simulation time, capped at STREAM_WALL_MAX_HZ of wall time per stream so a fast
        # simulation (--speed 10, 0) does not flood a ground station's receive buffer
        if st.state is not None:        # (the rule: autopilot.mavlink.telemetry_streams)
            due = self._streams.due(self.intervals, self._next_due, self._last_wall, LINKS, t_us, wall_s)
            if due:
                builders = self._builders
                built: dict = {}                # message id -> this poll's message (both links' copies: one build)
                for link, mid in due:
                    msg = built.get(mid, built)
                    if msg is built:
                        fn = builders.get(mid)  # = self.build(mid), its choice resolved once per message id
                        if fn is None:
                            fn = self._stream_builder(mid)
                        msg = built[mid] = fn(st, t_us)
                    if msg is not None:
                        out.append(_tuple_new(Out, (msg, link)))      # = Out(msg, link)
        # file and log transfers in progress (wall-time paced: one batch per poll)
        ftp, logs = self.ftp, self.logs
        if ftp.sessions or ftp._burst is not None:
            out += ftp.poll(wall_s)
        if logs._listing is not None or logs._sending is not None:
            out += logs.poll(wall_s)
        if logs._events:
            for ev in logs.take_events():
                out += self.statustext(ev.severity, ev.text)
        return out
