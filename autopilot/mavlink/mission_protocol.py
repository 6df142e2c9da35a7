"""MAVLink mission protocol, vehicle side (sans-I/O), behaving like PX4's ``MavlinkMissionManager``.

``MissionServer.handle(msg, now_us, peer)`` takes one decoded message and answers at once (MAVSDK
waits 0.5 s per step); ``poll(now_us)`` drives the timers: a missing item is re-requested every
250 ms and an upload with no item for 5 s is abandoned (PX4's ``MAVLINK_MISSION_RETRY_TIMEOUT_DEFAULT``
and ``MAVLINK_MISSION_PROTOCOL_TIMEOUT_DEFAULT``).  Both return ``list[Out]``; replies go to the
``peer`` the request came from.

What the flight stack reads (intents):

* ``mission``: the stored, validated plan (``tuple[MissionItem, ...]``, mission_type 0);
  ``fence``, ``rally`` likewise for types 1 and 2.
* ``mission_version``: bumps on every accepted upload (even an identical one) and every clear of
  the mission; the navigator restarts from ``current_seq_hint`` when it changes.
* ``take_set_current() -> int | None``: a pending MISSION_SET_CURRENT (or
  :meth:`request_set_current`, for DO_SET_MISSION_CURRENT) for the navigator to act on; it must then
  send MISSION_CURRENT with that seq (MAVSDK waits for it), e.g. built with :meth:`mission_current_msg`.
* ``set_active_seq(seq)``: the navigator tells which item is active, so a download marks it
  ``current=1``.
* ``take_events()``: STATUSTEXT-worthy notices (timeouts, busy, refusals).

Behaviour chosen where PX4 leaves room (or where we deviate on purpose):

* Only MISSION_REQUEST_INT is ever sent.  An item may still arrive as legacy MISSION_ITEM (float
  lat/lon); it is converted.  A legacy MISSION_REQUEST is answered with MISSION_ITEM_INT.
* Items are validated as they arrive; the first bad one ends the upload with its MAV_MISSION_RESULT
  and the stored plan is untouched (the new one is built aside and swapped in only when complete).
  Frames: 0/5 (AMSL), 3/6 (relative), 10/11 (terrain; the navigator treats them like relative,
  as we have no terrain model), 2 (MISSION, for items without a position).  Frame 1 (LOCAL_NED) and
  the rest get UNSUPPORTED_FRAME, as in PX4.  NAV_WAYPOINT/LOITER/LAND/TAKEOFF need a global frame.
* An item with a seq other than the one requested is ignored (PX4); the re-request continues.
  After the upload ended, a repeat of its last item (the GCS lost our final ACK) is re-ACKed with
  the same result.
* A new MISSION_COUNT from the *same* partner during an upload restarts the upload (PX4 answers
  ERROR until its 5 s timeout; restarting lets an operator retry at once).  From another partner
  it gets MISSION_ACK ERROR, like PX4.
* Protocol timeout: PX4 only sends a STATUSTEXT; we also send MISSION_ACK OPERATION_CANCELLED to
  the partner so a still-waiting GCS fails fast.  A MISSION_ACK OPERATION_CANCELLED from the
  partner aborts the upload (PX4).
* Downloads are served statelessly: any MISSION_REQUEST(_INT) for an existing seq gets the item,
  with or without a preceding MISSION_REQUEST_LIST (robust on lossy links, a superset of PX4).  A
  seq beyond the plan gets MISSION_ACK ERROR (PX4).  Items are returned exactly as uploaded (PX4
  rewrites frames to the *_INT variants; the suite treats 3/6 and 0/5 as equal).
* Fence and rally are stored and served like PX4 (which advertises MISSION_FENCE/RALLY): fence
  accepts 5000-5004 in global frames (polygon vertex count >= 3, circle radius >= 0 or NaN), rally accepts
  5100.  Limits: ``max_items`` (default 1000) mission items, 64 fence items, 8 rally points
  (PX4's dataman sizes for fence/rally); a larger count gets NO_SPACE.  1000 keeps a 100-item
  MAVSDK plan or a QGC survey far inside the limit and bounds what a bogus MISSION_COUNT 65535 costs.
* MISSION_CLEAR_ALL with MAV_MISSION_TYPE_ALL (255) clears all three.  An unknown mission_type in
  MISSION_COUNT gets MAV_MISSION_INVALID (PX4), in MISSION_REQUEST_LIST a count of 0 (PX4).
* Addressing (PX4's CHECK_SYSID_COMPID_MISSION): target_system must be ours, target_component ours,
  0 (all) or 190 (MAV_COMP_ID_MISSIONPLANNER); anything else is ignored silently.
* Whole-plan check at the end of an upload: a DO_JUMP whose target seq is outside the plan gets
  INVALID_PARAM1.
"""
from __future__ import annotations

import math
import struct
import zlib
from dataclasses import dataclass, field, replace
from typing import Hashable

from pymavlink.dialects.v20 import common as mavlink

from autopilot.mav_enums import (SEV_CRITICAL, SEV_INFO, SEV_WARNING, MavCmd, MavFrame, MavMissionResult,
                                 MavMissionType, MissionState)
from autopilot.mavlink.outbox import Out, StatusEvent

# ------------------------------------------------------------------------------------------------
# constants

RETRY_US = 250_000           # PX4 MAVLINK_MISSION_RETRY_TIMEOUT_DEFAULT
PROTOCOL_TIMEOUT_US = 5_000_000   # PX4 MAVLINK_MISSION_PROTOCOL_TIMEOUT_DEFAULT
MAX_FENCE_ITEMS = 64
MAX_RALLY_ITEMS = 8

TYPE_MISSION, TYPE_FENCE, TYPE_RALLY, TYPE_ALL = MavMissionType      # 0, 1, 2, 255

# MAV_MISSION_RESULT
ACCEPTED = MavMissionResult.ACCEPTED                    # 0
ERROR = MavMissionResult.ERROR                          # 1
UNSUPPORTED_FRAME = MavMissionResult.UNSUPPORTED_FRAME  # 2
UNSUPPORTED = MavMissionResult.UNSUPPORTED              # 3
NO_SPACE = MavMissionResult.NO_SPACE                    # 4
INVALID = MavMissionResult.INVALID                      # 5
INVALID_PARAM1 = MavMissionResult.INVALID_PARAM1        # 6
INVALID_PARAM5_X = MavMissionResult.INVALID_PARAM5_X    # 10
INVALID_PARAM6_Y = MavMissionResult.INVALID_PARAM6_Y    # 11
INVALID_SEQUENCE = MavMissionResult.INVALID_SEQUENCE    # 13
DENIED = MavMissionResult.DENIED                        # 14
OPERATION_CANCELLED = MavMissionResult.OPERATION_CANCELLED  # 15

FRAME_GLOBAL, FRAME_LOCAL_NED, FRAME_MISSION = MavFrame.GLOBAL, MavFrame.LOCAL_NED, MavFrame.MISSION   # 0, 1, 2
FRAME_GLOBAL_RELATIVE_ALT = MavFrame.GLOBAL_RELATIVE_ALT                                            # 3
FRAME_GLOBAL_INT, FRAME_GLOBAL_RELATIVE_ALT_INT = MavFrame.GLOBAL_INT, MavFrame.GLOBAL_RELATIVE_ALT_INT  # 5, 6
FRAME_GLOBAL_TERRAIN_ALT = MavFrame.GLOBAL_TERRAIN_ALT                                              # 10
FRAME_GLOBAL_TERRAIN_ALT_INT = MavFrame.GLOBAL_TERRAIN_ALT_INT                                      # 11
AMSL_FRAMES = frozenset({FRAME_GLOBAL, FRAME_GLOBAL_INT})
RELATIVE_FRAMES = frozenset({FRAME_GLOBAL_RELATIVE_ALT, FRAME_GLOBAL_RELATIVE_ALT_INT})
TERRAIN_FRAMES = frozenset({FRAME_GLOBAL_TERRAIN_ALT, FRAME_GLOBAL_TERRAIN_ALT_INT})
GLOBAL_FRAMES = AMSL_FRAMES | RELATIVE_FRAMES | TERRAIN_FRAMES

# Commands the navigator executes
NAV_WAYPOINT, NAV_LOITER_UNLIM, NAV_LOITER_TIME = MavCmd.NAV_WAYPOINT, MavCmd.NAV_LOITER_UNLIM, MavCmd.NAV_LOITER_TIME
NAV_RETURN_TO_LAUNCH, NAV_LAND, NAV_TAKEOFF = MavCmd.NAV_RETURN_TO_LAUNCH, MavCmd.NAV_LAND, MavCmd.NAV_TAKEOFF
NAV_DELAY, DO_JUMP, DO_CHANGE_SPEED = MavCmd.NAV_DELAY, MavCmd.DO_JUMP, MavCmd.DO_CHANGE_SPEED
DO_SET_HOME, DO_LAND_START = MavCmd.DO_SET_HOME, MavCmd.DO_LAND_START
EXECUTED_COMMANDS = frozenset({NAV_WAYPOINT, NAV_LOITER_UNLIM, NAV_LOITER_TIME, NAV_RETURN_TO_LAUNCH,
                               NAV_LAND, NAV_TAKEOFF, NAV_DELAY, DO_JUMP, DO_CHANGE_SPEED, DO_SET_HOME,
                               DO_LAND_START})
# Accepted and skipped (camera, gimbal, ROI, conditions, VTOL, ...): marked reached at once
SKIPPED_COMMANDS = frozenset(getattr(mavlink, "MAV_CMD_" + name) for name in (
    "NAV_ROI",
    "CONDITION_DELAY", "CONDITION_CHANGE_ALT", "CONDITION_DISTANCE", "CONDITION_YAW",
    "DO_SET_ACTUATOR",
    "DO_SET_ROI_LOCATION", "DO_SET_ROI_WPNEXT_OFFSET", "DO_SET_ROI_NONE",
    "DO_CONTROL_VIDEO", "DO_SET_ROI", "DO_DIGICAM_CONFIGURE", "DO_DIGICAM_CONTROL", "DO_MOUNT_CONFIGURE",
    "DO_MOUNT_CONTROL", "DO_SET_CAM_TRIGG_DIST",
    "DO_GRIPPER",
    "DO_SET_CAM_TRIGG_INTERVAL",
    "OBLIQUE_SURVEY",
    "SET_CAMERA_MODE", "SET_CAMERA_ZOOM", "SET_CAMERA_FOCUS", "SET_CAMERA_SOURCE",
    "DO_GIMBAL_MANAGER_PITCHYAW", "DO_GIMBAL_MANAGER_CONFIGURE",
    "IMAGE_START_CAPTURE", "IMAGE_STOP_CAPTURE", "DO_TRIGGER_CONTROL", "CAMERA_TRACK_POINT",
    "VIDEO_START_CAPTURE", "VIDEO_STOP_CAPTURE",
    "DO_VTOL_TRANSITION",
))
MISSION_COMMANDS = EXECUTED_COMMANDS | SKIPPED_COMMANDS
# Commands that need a position (a global frame and a finite altitude, except LAND's)
POSITIONAL_COMMANDS = frozenset({NAV_WAYPOINT, NAV_LOITER_UNLIM, NAV_LOITER_TIME, NAV_LAND, NAV_TAKEOFF})

FENCE_RETURN_POINT = MavCmd.NAV_FENCE_RETURN_POINT                        # 5000
FENCE_POLYGON_INCLUSION = MavCmd.NAV_FENCE_POLYGON_VERTEX_INCLUSION        # 5001
FENCE_POLYGON_EXCLUSION = MavCmd.NAV_FENCE_POLYGON_VERTEX_EXCLUSION        # 5002
FENCE_CIRCLE_INCLUSION = MavCmd.NAV_FENCE_CIRCLE_INCLUSION                 # 5003
FENCE_CIRCLE_EXCLUSION = MavCmd.NAV_FENCE_CIRCLE_EXCLUSION                 # 5004
RALLY_POINT = MavCmd.NAV_RALLY_POINT                                       # 5100
FENCE_COMMANDS = frozenset({FENCE_RETURN_POINT, FENCE_POLYGON_INCLUSION, FENCE_POLYGON_EXCLUSION,
                            FENCE_CIRCLE_INCLUSION, FENCE_CIRCLE_EXCLUSION})
RALLY_COMMANDS = frozenset({RALLY_POINT})

(MISSION_STATE_UNKNOWN, MISSION_STATE_NO_MISSION, MISSION_STATE_NOT_STARTED,
 MISSION_STATE_ACTIVE, MISSION_STATE_PAUSED, MISSION_STATE_COMPLETE) = MissionState   # 0 .. 5

MISSIONPLANNER_COMPID = mavlink.MAV_COMP_ID_MISSIONPLANNER     # 190
_INT32_MIN, _INT32_MAX = -2**31, 2**31 - 1
_MAX_EVENTS = 64


# ------------------------------------------------------------------------------------------------
# mission item


@dataclass(frozen=True, slots=True)
class MissionItem:
    """One mission item, field for field as MISSION_ITEM_INT (x, y in degE7 for global frames).

    Floats may be NaN (e.g. yaw "unchanged"), so ``==`` is unreliable on them; compare
    :meth:`wire_key` values instead.

    Attributes
    ----------
    seq : int
        Index of the item in its plan (0-based).
    frame : int
        ``MAV_FRAME`` of ``x, y, z`` (``FRAME_*``: 0/5 AMSL, 3/6 relative to home, 10/11 terrain,
        2 no position).
    command : int
        ``MAV_CMD`` (``NAV_WAYPOINT`` = 16, ...).
    current : int
        1 if the item was flagged current on upload, else 0.
    autocontinue : int
        1: continue to the next item automatically.
    param1, param2, param3, param4 : float
        Command parameters, units per ``MAV_CMD`` (e.g. NAV_WAYPOINT: hold time s, acceptance
        radius m, pass radius m, yaw deg); NaN allowed where MAVLink means "unchanged".
    x : int
        Latitude, degE7 (1e-7 deg), in global frames; else as MAVLink defines for the frame.
    y : int
        Longitude, degE7, in global frames.
    z : float
        Altitude, m: AMSL in frames 0/5, above home in 3/6 (and 10/11 by our convention).
    mission_type : int
        ``MAV_MISSION_TYPE``: 0 mission, 1 fence, 2 rally.
    """
    seq: int
    frame: int
    command: int
    current: int = 0
    autocontinue: int = 1
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    x: int = 0
    y: int = 0
    z: float = 0.0
    mission_type: int = 0

    @property
    def lat_deg(self) -> float:
        """Latitude, deg (``x * 1e-7``; meaningful in global frames)."""
        return self.x * 1e-7

    @property
    def lon_deg(self) -> float:
        """Longitude, deg (``y * 1e-7``; meaningful in global frames)."""
        return self.y * 1e-7

    @property
    def is_global(self) -> bool:
        """True if the frame is a global one (AMSL, relative or terrain altitude)."""
        return self.frame in GLOBAL_FRAMES

    @property
    def alt_is_amsl(self) -> bool:
        """z is metres AMSL (frames 0/5); otherwise metres above home (3/6, and 10/11 by our convention)."""
        return self.frame in AMSL_FRAMES

    @classmethod
    def from_msg(cls, msg) -> "MissionItem":
        """From a MISSION_ITEM_INT, or a legacy MISSION_ITEM (float lat/lon in degrees).

        Parameters
        ----------
        msg : pymavlink.dialects.v20.common.MAVLink_message
            A decoded MISSION_ITEM_INT or MISSION_ITEM.

        Returns
        -------
        MissionItem

        Raises
        ------
        ValueError
            If a legacy item's x/y cannot be represented (non-finite or beyond int32).
        """
        x, y = msg.x, msg.y
        if msg.get_type() == "MISSION_ITEM":
            scale = 1e7 if msg.frame in GLOBAL_FRAMES else 1.0
            x, y = _to_int32(x, scale, "x"), _to_int32(y, scale, "y")
        return cls(int(msg.seq), int(msg.frame), int(msg.command), int(msg.current), int(msg.autocontinue),
                   float(msg.param1), float(msg.param2), float(msg.param3), float(msg.param4),
                   int(x), int(y), float(msg.z), int(getattr(msg, "mission_type", 0)))

    def to_msg(self, target_system: int, target_component: int, current: int | None = None):
        """MISSION_ITEM_INT addressed to ``target_system/target_component``.

        Parameters
        ----------
        target_system, target_component : int
            MAVLink address of the receiver (the ground station).
        current : int, optional
            Value of the ``current`` field to send; default the stored one.

        Returns
        -------
        pymavlink.dialects.v20.common.MAVLink_mission_item_int_message
        """
        return mavlink.MAVLink_mission_item_int_message(
            target_system, target_component, self.seq, self.frame, self.command,
            self.current if current is None else current, self.autocontinue,
            self.param1, self.param2, self.param3, self.param4, self.x, self.y, self.z, self.mission_type)

    def wire_key(self) -> tuple:
        """Equality key as on the wire: floats as float32 bytes (NaN equal to NaN)."""
        f = lambda v: struct.pack("<f", v) if not math.isnan(v) else b"nan"  # noqa: E731
        return (self.seq, self.frame, self.command, self.autocontinue, f(self.param1), f(self.param2),
                f(self.param3), f(self.param4), self.x, self.y, f(self.z), self.mission_type)


def _to_int32(v: float, scale: float, name: str) -> int:
    if not math.isfinite(v):
        raise ValueError(f"{name} not finite")
    r = round(v * scale)
    if not (_INT32_MIN <= r <= _INT32_MAX):
        raise ValueError(f"{name} out of range")
    return r


def validate_item(item: MissionItem, mission_type: int = TYPE_MISSION) -> int:
    """MAV_MISSION_RESULT for one item on its own (ACCEPTED if it may be stored).

    Checks frame, command (per mission type), position range and the parameters the navigator
    needs (see the module docstring).

    Parameters
    ----------
    item : MissionItem
        The item.
    mission_type : int
        ``MAV_MISSION_TYPE``: 0 mission, 1 fence, 2 rally.

    Returns
    -------
    int
        ``MAV_MISSION_RESULT`` (``ACCEPTED``, ``UNSUPPORTED_FRAME``, ``UNSUPPORTED``, ``INVALID*``, ``ERROR``).
    """
    frame, cmd = item.frame, item.command
    if frame not in GLOBAL_FRAMES and frame != FRAME_MISSION:
        return UNSUPPORTED_FRAME
    if mission_type == TYPE_MISSION:
        allowed = MISSION_COMMANDS
    elif mission_type == TYPE_FENCE:
        allowed = FENCE_COMMANDS
    elif mission_type == TYPE_RALLY:
        allowed = RALLY_COMMANDS
    else:
        return INVALID
    if cmd not in allowed:
        return UNSUPPORTED
    needs_position = cmd in POSITIONAL_COMMANDS or mission_type != TYPE_MISSION
    if needs_position and frame not in GLOBAL_FRAMES:
        return UNSUPPORTED_FRAME
    if frame in GLOBAL_FRAMES:
        if not (-900_000_000 <= item.x <= 900_000_000):
            return INVALID_PARAM5_X
        if not (-1_800_000_000 <= item.y <= 1_800_000_000):
            return INVALID_PARAM6_Y
        if needs_position and cmd != NAV_LAND and cmd not in FENCE_COMMANDS and not math.isfinite(item.z):
            return INVALID
    p1, p2 = item.param1, item.param2
    if cmd == DO_JUMP and not (math.isfinite(p1) and p1 >= 0 and math.isfinite(p2)):
        return INVALID
    if cmd == DO_CHANGE_SPEED and not math.isfinite(p2):
        return INVALID
    if cmd in (NAV_LOITER_TIME, NAV_DELAY) and not math.isfinite(p1):
        return INVALID
    if cmd in (FENCE_POLYGON_INCLUSION, FENCE_POLYGON_EXCLUSION) and not (math.isfinite(p1) and p1 >= 3):
        return ERROR             # PX4: "Fence: too few vertices" -> MAV_MISSION_ERROR
    if cmd in (FENCE_CIRCLE_INCLUSION, FENCE_CIRCLE_EXCLUSION) and (p1 < 0 or p1 == math.inf):
        return INVALID_PARAM1    # radius 0 or NaN (a placeholder) is stored (PX4 stores it), and never breaches
    return ACCEPTED


def validate_plan(items: tuple[MissionItem, ...], mission_type: int = TYPE_MISSION) -> tuple[int, int]:
    """(MAV_MISSION_RESULT, seq of the offending item) for checks that need the whole plan.

    Currently: a DO_JUMP target outside the mission gives ``INVALID_PARAM1``.

    Parameters
    ----------
    items : tuple of MissionItem
        The complete plan, in seq order.
    mission_type : int
        ``MAV_MISSION_TYPE``: 0 mission, 1 fence, 2 rally.

    Returns
    -------
    result : int
        ``MAV_MISSION_RESULT``.
    seq : int
        Seq of the offending item, -1 if accepted.
    """
    if mission_type == TYPE_MISSION:
        for it in items:
            if it.command == DO_JUMP and int(it.param1) >= len(items):
                return INVALID_PARAM1, it.seq
    return ACCEPTED, -1


def plan_crc32(items) -> int:
    """CRC32 of a plan (in the spirit of PX4's ``crc32_for_mission_item``; for MISSION_CURRENT.mission_id).

    Parameters
    ----------
    items : iterable of MissionItem
        The plan, in seq order.

    Returns
    -------
    int
        ``zlib.crc32`` over each item's frame, command, autocontinue, params, x, y, z (packed
        little-endian), 0 for an empty plan.
    """
    crc = 0
    for it in items:
        crc = zlib.crc32(struct.pack("<BHB4fiif", it.frame & 0xFF, it.command & 0xFFFF, it.autocontinue & 0xFF,
                                     it.param1, it.param2, it.param3, it.param4, it.x, it.y, it.z), crc)
    return crc


# ------------------------------------------------------------------------------------------------
# server


@dataclass
class _Upload:
    partner: tuple           # (peer, sysid, compid)
    mission_type: int
    count: int
    last_recv_us: int
    last_req_us: int
    items: list = field(default_factory=list)

    @property
    def next_seq(self) -> int:
        return len(self.items)


@dataclass(frozen=True)
class _Finished:
    partner: tuple
    mission_type: int
    seq: int                 # the last item processed
    result: int


class MissionServer:
    """Vehicle side of the mission protocol for one vehicle (all links share it).

    Not thread-safe: call ``handle``/``poll`` and the intent methods from one thread (or under one lock).

    Parameters
    ----------
    codec_sysid, codec_compid : int
        Our identity (what requests must be addressed to).
    max_items : int
        Most mission (type 0) items accepted; a larger MISSION_COUNT gets MAV_MISSION_NO_SPACE.
        Default 1000 (see the module docstring).
    max_fence : int
        Most fence (type 1) items accepted (PX4's dataman size, 64).
    max_rally : int
        Most rally (type 2) points accepted (8).

    Attributes
    ----------
    active_seq : int
        The navigator's active item (set by :meth:`set_active_seq`).
    current_seq_hint : int
        The item flagged ``current=1`` in the last accepted upload (else 0).
    errors : int
        Internal errors swallowed by :meth:`handle` / :meth:`poll`.
    """

    def __init__(self, codec_sysid: int, codec_compid: int, max_items: int = 1000,
                 max_fence: int = MAX_FENCE_ITEMS, max_rally: int = MAX_RALLY_ITEMS):
        self.sysid = codec_sysid
        self.compid = codec_compid
        self.max_items = {TYPE_MISSION: max_items, TYPE_FENCE: max_fence, TYPE_RALLY: max_rally}
        self._plans: dict[int, tuple[MissionItem, ...]] = {TYPE_MISSION: (), TYPE_FENCE: (), TYPE_RALLY: ()}
        self._versions = {TYPE_MISSION: 0, TYPE_FENCE: 0, TYPE_RALLY: 0}
        self._crc = {TYPE_MISSION: 0, TYPE_FENCE: 0, TYPE_RALLY: 0}
        self._upload: _Upload | None = None
        self._finished: _Finished | None = None
        self._set_current: int | None = None
        self._events: list[StatusEvent] = []
        self.active_seq = 0
        self.current_seq_hint = 0   # the item flagged current=1 in the last accepted upload (else 0)
        self.errors = 0             # internal errors swallowed by handle()

    # -- intents -----------------------------------------------------------------------------
    @property
    def mission(self) -> tuple[MissionItem, ...]:
        """The stored, validated mission plan (type 0), seq order."""
        return self._plans[TYPE_MISSION]

    @property
    def fence(self) -> tuple[MissionItem, ...]:
        """The stored geofence items (type 1), seq order."""
        return self._plans[TYPE_FENCE]

    @property
    def rally(self) -> tuple[MissionItem, ...]:
        """The stored rally points (type 2), seq order."""
        return self._plans[TYPE_RALLY]

    @property
    def mission_version(self) -> int:
        """Count of accepted mission uploads, clears and loads (bumps even for an identical plan)."""
        return self._versions[TYPE_MISSION]

    @property
    def fence_version(self) -> int:
        """Count of accepted fence uploads, clears and loads."""
        return self._versions[TYPE_FENCE]

    @property
    def rally_version(self) -> int:
        """Count of accepted rally uploads, clears and loads."""
        return self._versions[TYPE_RALLY]

    @property
    def uploading(self) -> bool:
        """True while an upload (any mission type) is in progress."""
        return self._upload is not None

    def mission_crc32(self, mission_type: int = TYPE_MISSION) -> int:
        """CRC32 of a stored plan (:func:`plan_crc32`; MISSION_CURRENT ``mission_id``).

        Parameters
        ----------
        mission_type : int
            ``MAV_MISSION_TYPE``: 0 mission, 1 fence, 2 rally.

        Returns
        -------
        int
            The CRC, 0 for an unknown type or a plan never stored.
        """
        return self._crc.get(mission_type, 0)

    def take_set_current(self) -> int | None:
        """The seq asked for by MISSION_SET_CURRENT (or request_set_current) since the last call."""
        s, self._set_current = self._set_current, None
        return s

    def request_set_current(self, seq: int) -> bool:
        """For MAV_CMD_DO_SET_MISSION_CURRENT: queue ``seq`` if it is in the mission.

        Parameters
        ----------
        seq : int or float
            Item index (a float from COMMAND_LONG param1 is truncated; non-finite is refused).

        Returns
        -------
        bool
            True if queued (the navigator reads it with :meth:`take_set_current`).
        """
        if isinstance(seq, float):
            if not math.isfinite(seq):
                return False
            seq = int(seq)
        if 0 <= seq < len(self.mission):
            self._set_current = seq
            return True
        return False

    def set_active_seq(self, seq: int) -> None:
        """The navigator's active item (a download marks it current=1).

        Parameters
        ----------
        seq : int
            Index of the active mission item.
        """
        self.active_seq = int(seq)

    def take_events(self) -> list[StatusEvent]:
        """Take the operator notices raised since the last call (for STATUSTEXT).

        Returns
        -------
        list of StatusEvent
            Oldest first.
        """
        ev, self._events = self._events, []
        return ev

    def mission_current_msg(self, seq: int | None = None, mission_state: int | None = None,
                            mission_mode: int = 0):
        """MISSION_CURRENT for the stored mission.  ``total`` = item count, or UINT16_MAX with no
        mission (PX4); ``mission_state`` defaults to NO_MISSION / NOT_STARTED.

        Parameters
        ----------
        seq : int, optional
            Current item; default :attr:`active_seq`.  Clamped to 0..65535.
        mission_state : int, optional
            ``MISSION_STATE`` (``MISSION_STATE_*``); default from whether a mission is stored.
        mission_mode : int
            MISSION_CURRENT ``mission_mode`` (0 unknown, 1 in mission mode, 2 suspended).

        Returns
        -------
        pymavlink.dialects.v20.common.MAVLink_mission_current_message
        """
        n = len(self.mission)
        if mission_state is None:
            mission_state = MISSION_STATE_NO_MISSION if n == 0 else MISSION_STATE_NOT_STARTED
        seq = self.active_seq if seq is None else seq
        return mavlink.MAVLink_mission_current_message(max(0, min(int(seq), 65535)), n if n else 65535,
                                                       mission_state, mission_mode)

    def load(self, items, mission_type: int = TYPE_MISSION) -> int:
        """Store a plan directly (e.g. from a file at start-up) after the same validation as an
        upload; returns the MAV_MISSION_RESULT and stores only if ACCEPTED.

        Parameters
        ----------
        items : iterable of MissionItem
            The plan; ``seq`` and ``mission_type`` are rewritten from the position and ``mission_type``.
        mission_type : int
            ``MAV_MISSION_TYPE``: 0 mission, 1 fence, 2 rally.

        Returns
        -------
        int
            ``MAV_MISSION_RESULT`` (``INVALID`` for an unknown type, ``NO_SPACE`` if too many items).
        """
        items = tuple(replace(it, seq=i, mission_type=mission_type) for i, it in enumerate(items))
        if mission_type not in self._plans:
            return INVALID
        if len(items) > self.max_items[mission_type]:
            return NO_SPACE
        for it in items:
            r = validate_item(it, mission_type)
            if r != ACCEPTED:
                return r
        r, _ = validate_plan(items, mission_type)
        if r == ACCEPTED:
            self._commit(mission_type, items)
        return r

    # -- protocol ----------------------------------------------------------------------------
    def handle(self, msg, now_us: int, peer: Hashable = None) -> list[Out]:
        """Process one decoded message; returns the replies (addressed to ``peer``).

        Also runs the timers (as :meth:`poll`).  Never raises: an internal error is counted in
        :attr:`errors` and gives no reply.

        Parameters
        ----------
        msg : pymavlink.dialects.v20.common.MAVLink_message
            A decoded message; those that are not mission protocol messages are ignored.
        now_us : int
            Current time, simulation (vehicle) time, us.
        peer : hashable, optional
            Opaque return address of the sender (see :mod:`autopilot.mavlink.outbox`).

        Returns
        -------
        list of Out
            Messages to send.
        """
        try:
            out = self._expire(now_us)
            h = self._handlers.get(msg.get_type())
            if h is not None:
                out += h(self, msg, int(now_us), peer)
            return out
        except Exception:          # a malformed message must never take the link down
            self.errors += 1
            return []

    def poll(self, now_us: int) -> list[Out]:
        """Timers: re-request the missing item every 250 ms; abandon an upload after 5 s of silence.

        Parameters
        ----------
        now_us : int
            Current time, simulation (vehicle) time, us.

        Returns
        -------
        list of Out
            Re-requests, or the timeout MISSION_ACK OPERATION_CANCELLED.
        """
        try:
            out = self._expire(now_us)
            up = self._upload
            if up is not None and now_us - up.last_req_us >= RETRY_US:
                up.last_req_us = now_us
                out.append(self._request(up, up.next_seq))
            return out
        except Exception:
            self.errors += 1
            return []

    # -- helpers -----------------------------------------------------------------------------
    def _for_me(self, msg) -> bool:
        return (getattr(msg, "target_system", None) == self.sysid
                and getattr(msg, "target_component", None) in (self.compid, 0, MISSIONPLANNER_COMPID))

    @staticmethod
    def _partner(msg, peer) -> tuple:
        return (peer, msg.get_srcSystem(), msg.get_srcComponent())

    def _event(self, severity: int, text: str) -> None:
        self._events.append(StatusEvent(severity, text))
        if len(self._events) > _MAX_EVENTS:
            del self._events[0]

    @staticmethod
    def _ack_to(partner: tuple, result: int, mission_type: int) -> Out:
        peer, sysid, compid = partner
        return Out(mavlink.MAVLink_mission_ack_message(sysid, compid, result, mission_type & 0xFF), peer)

    def _request(self, up: _Upload, seq: int) -> Out:
        peer, sysid, compid = up.partner
        return Out(mavlink.MAVLink_mission_request_int_message(sysid, compid, seq, up.mission_type), peer)

    def _expire(self, now_us: int) -> list[Out]:
        up = self._upload
        if up is None or now_us - up.last_recv_us < PROTOCOL_TIMEOUT_US:
            return []
        self._upload = None
        self._finished = _Finished(up.partner, up.mission_type, up.next_seq - 1, OPERATION_CANCELLED)
        self._event(SEV_CRITICAL, "Operation timeout, aborting transfer")
        return [self._ack_to(up.partner, OPERATION_CANCELLED, up.mission_type)]

    def _commit(self, mission_type: int, items: tuple[MissionItem, ...]) -> None:
        self._plans[mission_type] = items
        self._versions[mission_type] += 1
        self._crc[mission_type] = plan_crc32(items)
        if mission_type == TYPE_MISSION:
            cur = [it.seq for it in items if it.current]
            self.current_seq_hint = cur[0] if len(cur) == 1 else 0
            self.active_seq = self.current_seq_hint
            self._set_current = None

    def _clear(self, mission_type: int) -> None:
        self._commit(mission_type, ())

    # -- message handlers ----------------------------------------------------------------------
    def _on_count(self, msg, now_us: int, peer) -> list[Out]:
        if not self._for_me(msg):
            return []
        src = self._partner(msg, peer)
        mt, count = int(getattr(msg, "mission_type", 0)), int(msg.count)
        up = self._upload
        if up is not None:
            if up.partner != src:
                self._event(SEV_CRITICAL, "Mission upload busy")
                return [self._ack_to(src, ERROR, mt)]
            if up.mission_type == mt and up.count == count and up.next_seq == 0:
                # our first MISSION_REQUEST_INT was lost and the GCS repeats its count
                up.last_recv_us = up.last_req_us = now_us
                return [self._request(up, 0)]
            self._upload = None       # same partner starts over: restart (see module docstring)
            self._event(SEV_INFO, "Mission upload restarted")
        if mt not in self._plans:
            return [self._ack_to(src, INVALID, mt)]
        if count > self.max_items[mt]:
            self._finished = None
            self._event(SEV_WARNING, f"Mission refused: {count} items, max {self.max_items[mt]}")
            return [self._ack_to(src, NO_SPACE, mt)]
        if count == 0:
            self._clear(mt)
            self._finished = None
            return [self._ack_to(src, ACCEPTED, mt)]
        up = _Upload(src, mt, count, now_us, now_us)
        self._upload = up
        self._finished = None
        return [self._request(up, 0)]

    def _on_item(self, msg, now_us: int, peer) -> list[Out]:
        if not self._for_me(msg):
            return []
        src = self._partner(msg, peer)
        mt, seq = int(getattr(msg, "mission_type", 0)), int(msg.seq)
        up = self._upload
        if up is None or up.partner != src:
            fin = self._finished
            if up is None and fin is not None and fin.partner == src:
                if fin.mission_type == mt and seq == fin.seq:
                    return [self._ack_to(src, fin.result, mt)]     # the GCS missed our final ACK
                return [self._ack_to(src, ERROR, mt)]              # PX4: "No transfer"
            return []
        up.last_recv_us = now_us
        if mt != up.mission_type:
            return self._fail(up, ERROR, seq)
        if seq != up.next_seq:
            return []                 # ignored: an old retransmission or a jump ahead; re-request continues
        try:
            item = MissionItem.from_msg(msg)
        except ValueError:
            return self._fail(up, INVALID_PARAM5_X if not _converts(msg, "x") else INVALID_PARAM6_Y, seq)
        result = validate_item(item, mt)
        if result != ACCEPTED:
            return self._fail(up, result, seq)
        up.items.append(item)
        if up.next_seq < up.count:
            up.last_req_us = now_us
            return [self._request(up, up.next_seq)]
        items = tuple(up.items)
        result, bad_seq = validate_plan(items, mt)
        if result != ACCEPTED:
            return self._fail(up, result, bad_seq)
        self._upload = None
        self._commit(mt, items)
        self._finished = _Finished(src, mt, seq, ACCEPTED)
        return [self._ack_to(src, ACCEPTED, mt)]

    def _fail(self, up: _Upload, result: int, seq: int) -> list[Out]:
        self._upload = None
        self._finished = _Finished(up.partner, up.mission_type, seq, result)
        name = mavlink.enums["MAV_MISSION_RESULT"].get(result)
        label = name.name.replace("MAV_MISSION_", "") if name is not None else str(result)
        self._event(SEV_CRITICAL, f"Mission item {seq} refused: {label}")
        return [self._ack_to(up.partner, result, up.mission_type)]

    def _on_request_list(self, msg, now_us: int, peer) -> list[Out]:
        if not self._for_me(msg):
            return []
        mt = int(getattr(msg, "mission_type", 0))
        n = len(self._plans.get(mt, ()))
        return [Out(mavlink.MAVLink_mission_count_message(msg.get_srcSystem(), msg.get_srcComponent(), n, mt),
                    peer)]

    def _on_request(self, msg, now_us: int, peer) -> list[Out]:
        if not self._for_me(msg):
            return []
        mt, seq = int(getattr(msg, "mission_type", 0)), int(msg.seq)
        plan = self._plans.get(mt)
        src = self._partner(msg, peer)
        if plan is None or not (0 <= seq < len(plan)):
            return [self._ack_to(src, ERROR, mt)]
        item = plan[seq]
        current = int(mt == TYPE_MISSION and seq == self.active_seq)
        return [Out(item.to_msg(src[1], src[2], current=current), peer)]

    def _on_ack(self, msg, now_us: int, peer) -> list[Out]:
        if not self._for_me(msg):
            return []
        up = self._upload
        if up is not None and up.partner == self._partner(msg, peer) and msg.type == OPERATION_CANCELLED:
            self._upload = None
            self._finished = None
            self._event(SEV_INFO, "Mission upload cancelled")
        return []                     # download ACKs need nothing: downloads are stateless

    def _on_clear_all(self, msg, now_us: int, peer) -> list[Out]:
        if not self._for_me(msg):
            return []
        src = self._partner(msg, peer)
        mt = int(getattr(msg, "mission_type", 0))
        if mt != TYPE_ALL and mt not in self._plans:
            return [self._ack_to(src, INVALID, mt)]
        up = self._upload
        if up is not None:
            if up.partner != src:
                self._event(SEV_CRITICAL, "Mission clear ignored: busy")
                return [self._ack_to(src, ERROR, mt)]
            self._upload = None
        self._finished = None
        for t in (self._plans if mt == TYPE_ALL else (mt,)):
            self._clear(t)
        return [self._ack_to(src, ACCEPTED, mt)]

    def _on_set_current(self, msg, now_us: int, peer) -> list[Out]:
        if not self._for_me(msg):
            return []
        if not self.request_set_current(int(msg.seq)):
            self._event(SEV_CRITICAL, "Mission set current: seq not in list")
        return []

    _handlers = {
        "MISSION_COUNT": _on_count,
        "MISSION_ITEM_INT": _on_item,
        "MISSION_ITEM": _on_item,
        "MISSION_REQUEST_LIST": _on_request_list,
        "MISSION_REQUEST_INT": _on_request,
        "MISSION_REQUEST": _on_request,
        "MISSION_ACK": _on_ack,
        "MISSION_CLEAR_ALL": _on_clear_all,
        "MISSION_SET_CURRENT": _on_set_current,
    }


def _converts(msg, name: str) -> bool:
    """Would legacy MISSION_ITEM field ``name`` convert to an int32 (degE7 in global frames)?"""
    try:
        _to_int32(getattr(msg, name), 1e7 if msg.frame in GLOBAL_FRAMES else 1.0, name)
        return True
    except ValueError:
        return False
