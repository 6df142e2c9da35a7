"""MAVLink enumerations used by the flight stack, from one place: pymavlink's generated dialect.

The core (commander, navigator, mission logic) and the MAVLink side share these names, so a command
id, a mission state or a result code is written once.  Values come from
``pymavlink.dialects.v20.common`` (the generated MAVLink 2 ``common`` dialect); nothing here is
re-typed by hand except where the dialect has no symbol.
"""
from __future__ import annotations

from enum import IntEnum

from pymavlink.dialects.v20 import common as _m


class MavResult(IntEnum):
    """MAV_RESULT: the outcome of a command (COMMAND_ACK.result)."""
    ACCEPTED = _m.MAV_RESULT_ACCEPTED
    TEMPORARILY_REJECTED = _m.MAV_RESULT_TEMPORARILY_REJECTED
    DENIED = _m.MAV_RESULT_DENIED
    UNSUPPORTED = _m.MAV_RESULT_UNSUPPORTED
    FAILED = _m.MAV_RESULT_FAILED
    IN_PROGRESS = _m.MAV_RESULT_IN_PROGRESS


class MavSeverity(IntEnum):
    """MAV_SEVERITY: STATUSTEXT severities (0 emergency .. 7 debug)."""
    EMERGENCY = _m.MAV_SEVERITY_EMERGENCY
    ALERT = _m.MAV_SEVERITY_ALERT
    CRITICAL = _m.MAV_SEVERITY_CRITICAL
    ERROR = _m.MAV_SEVERITY_ERROR
    WARNING = _m.MAV_SEVERITY_WARNING
    NOTICE = _m.MAV_SEVERITY_NOTICE
    INFO = _m.MAV_SEVERITY_INFO
    DEBUG = _m.MAV_SEVERITY_DEBUG


class MissionState(IntEnum):
    """MISSION_STATE (MISSION_CURRENT.mission_state)."""
    UNKNOWN = _m.MISSION_STATE_UNKNOWN
    NO_MISSION = _m.MISSION_STATE_NO_MISSION
    NOT_STARTED = _m.MISSION_STATE_NOT_STARTED
    ACTIVE = _m.MISSION_STATE_ACTIVE
    PAUSED = _m.MISSION_STATE_PAUSED
    COMPLETE = _m.MISSION_STATE_COMPLETE


class MavCmd(IntEnum):
    """MAV_CMD ids the vehicle executes or answers (mission items and COMMAND_LONG/INT)."""
    NAV_WAYPOINT = _m.MAV_CMD_NAV_WAYPOINT
    NAV_LOITER_UNLIM = _m.MAV_CMD_NAV_LOITER_UNLIM
    NAV_LOITER_TURNS = _m.MAV_CMD_NAV_LOITER_TURNS
    NAV_LOITER_TIME = _m.MAV_CMD_NAV_LOITER_TIME
    NAV_RETURN_TO_LAUNCH = _m.MAV_CMD_NAV_RETURN_TO_LAUNCH
    NAV_LAND = _m.MAV_CMD_NAV_LAND
    NAV_TAKEOFF = _m.MAV_CMD_NAV_TAKEOFF
    NAV_DELAY = _m.MAV_CMD_NAV_DELAY
    DO_SET_MODE = _m.MAV_CMD_DO_SET_MODE
    DO_JUMP = _m.MAV_CMD_DO_JUMP
    DO_CHANGE_SPEED = _m.MAV_CMD_DO_CHANGE_SPEED
    DO_SET_HOME = _m.MAV_CMD_DO_SET_HOME
    DO_LAND_START = _m.MAV_CMD_DO_LAND_START
    DO_REPOSITION = _m.MAV_CMD_DO_REPOSITION
    DO_SET_MISSION_CURRENT = _m.MAV_CMD_DO_SET_MISSION_CURRENT
    COMPONENT_ARM_DISARM = _m.MAV_CMD_COMPONENT_ARM_DISARM
    MISSION_START = _m.MAV_CMD_MISSION_START
    INJECT_FAILURE = _m.MAV_CMD_INJECT_FAILURE


class MavFrame(IntEnum):
    """MAV_FRAME values a mission item or command may carry."""
    GLOBAL = _m.MAV_FRAME_GLOBAL
    LOCAL_NED = _m.MAV_FRAME_LOCAL_NED
    MISSION = _m.MAV_FRAME_MISSION
    GLOBAL_RELATIVE_ALT = _m.MAV_FRAME_GLOBAL_RELATIVE_ALT
    GLOBAL_INT = _m.MAV_FRAME_GLOBAL_INT
    GLOBAL_RELATIVE_ALT_INT = _m.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
    GLOBAL_TERRAIN_ALT = _m.MAV_FRAME_GLOBAL_TERRAIN_ALT
    GLOBAL_TERRAIN_ALT_INT = _m.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT


# plain-int aliases (STATUSTEXT severities travel as ints in the typed messages)
SEV_EMERGENCY, SEV_ALERT, SEV_CRITICAL, SEV_ERROR, SEV_WARNING, SEV_NOTICE, SEV_INFO, SEV_DEBUG = (
    int(s) for s in MavSeverity)
