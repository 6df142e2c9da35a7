"""MAVLink command protocol, vehicle side (sans-I/O): COMMAND_LONG / COMMAND_INT / SET_MODE.

:class:`CommandHandler.handle` takes a decoded message, the simulation time and the requesting peer,
hands the flight stack a typed command (:mod:`autopilot.stack_io`), and returns the COMMAND_ACK (from our
sysid/compid, addressed to the sender, as MAVSDK requires) plus any requested messages.  A repeated command (MAVSDK retransmits after 0.5 s)
is answered again with the same result (idempotent).  Parameters that are NaN or infinite where a
number is required are refused with ``MAV_RESULT_DENIED``; unknown commands get ``UNSUPPORTED``.
"""
from __future__ import annotations

import math

from pymavlink.dialects.v20 import common as mavlink

from autopilot.calibration.types import CalibrationKind
from autopilot.mav_enums import MavFrame, MavResult
from autopilot.mavlink.component_metadata import (MSG_ID_COMPONENT_INFORMATION, MSG_ID_COMPONENT_METADATA,
                                                  metadata_message)
from autopilot.mavlink.outbox import Out
from autopilot.mavlink.telemetry import time_boot_ms
from autopilot.modes.mode_table import mode_from_custom, mode_from_main_sub
from autopilot.stack_io import (Arm, CancelCalibration, ChangeSpeed, Disarm, Land, MissionStart, Orbit, Reboot,
                                Reposition,
                                ReturnToLaunch, SetHome, SetMode, StartCalibration, Takeoff)

ACCEPTED, TEMPORARILY_REJECTED, DENIED = MavResult.ACCEPTED, MavResult.TEMPORARILY_REJECTED, MavResult.DENIED
UNSUPPORTED, FAILED = MavResult.UNSUPPORTED, MavResult.FAILED

M = mavlink
NAN = float("nan")
FORCE_MAGIC = (21196, 2989)

# messages a REQUEST_MESSAGE may ask for and we cannot produce: AVAILABLE_MODES, CURRENT_MODE,
# PROTOCOL_VERSION (no names in pymavlink 2.4.50's dialect)
UNSUPPORTED_REQUESTS = {435, 436, 300}
# COMPONENT_METADATA / COMPONENT_INFORMATION: answered once the shell serves the metadata files over
# MAVLink FTP (``MavlinkVehicle.component_metadata`` set), UNSUPPORTED before
METADATA_REQUESTS = {MSG_ID_COMPONENT_METADATA, MSG_ID_COMPONENT_INFORMATION}


def _finite(*vals) -> bool:
    return all(isinstance(v, (int, float)) and math.isfinite(v) for v in vals)


class CommandHandler:
    """Answers COMMAND_LONG, COMMAND_INT and SET_MODE for one vehicle.

    Parameters
    ----------
    vehicle : MavlinkVehicle
        The :class:`~autopilot.mavlink.vehicle_link.MavlinkVehicle` it serves: its identity (sysid,
        compid), the latest :class:`~autopilot.stack_io.FlightStatus` (``st``), the mission server,
        the message streams, and :meth:`~autopilot.mavlink.vehicle_link.MavlinkVehicle.command`, which
        hands typed commands to the flight stack.

    Attributes
    ----------
    unsupported : int
        Number of commands with an unknown MAV_CMD id (answered ``UNSUPPORTED``).
    denied : int
        Number of COMMAND_ACKs sent with ``DENIED`` or ``TEMPORARILY_REJECTED``.
    """

    def __init__(self, vehicle):
        self.v = vehicle
        self.unsupported = 0
        self.denied = 0

    def ack(self, msg, command: int, result: int, peer, text: str = "", progress: int = 0) -> list[Out]:
        """The COMMAND_ACK for a command, addressed to its sender, and a STATUSTEXT for ``text``.

        Parameters
        ----------
        msg : pymavlink message
            The received COMMAND_LONG / COMMAND_INT; its source sysid/compid become the ACK's
            ``target_system`` / ``target_component``.
        command : int
            MAV_CMD id being acknowledged.
        result : int
            MAV_RESULT value; a ``DENIED`` or ``TEMPORARILY_REJECTED`` one is counted in :attr:`denied`.
        peer : hashable
            Where the reply goes (the requester, opaque here).
        text : str
            Text for the pilot ('' = none): sent as a STATUSTEXT, severity WARNING (4) when the command
            was not accepted, INFO (6) when it was.
        progress : int
            COMMAND_ACK ``progress`` field, percent (0 for a final answer).

        Returns
        -------
        list of Out
            The COMMAND_ACK (to ``peer``), then the STATUSTEXT chunks if any (``peer`` None: every link).
        """
        out = [Out(M.MAVLink_command_ack_message(command, result, progress, 0, msg.get_srcSystem(),
                                                 msg.get_srcComponent()), peer)]
        if result != ACCEPTED:
            self.denied += result in (DENIED, TEMPORARILY_REJECTED)
        if text:
            sev = 4 if result != ACCEPTED else 6
            out += self.v.statustext(sev, text)
        return out

    def handle(self, msg, t_us: int, peer, link: str) -> list[Out]:
        """Execute one command message and answer it.

        A COMMAND_LONG / COMMAND_INT not addressed to us (``target_system`` / ``target_component``
        neither ours nor 0) is ignored; any other is answered with exactly one COMMAND_ACK, also when
        the command raises (``FAILED``).  SET_MODE (target_system must be ours, PX4 custom mode) gets no
        ACK: an accepted one is answered with a HEARTBEAT showing the new mode.

        Parameters
        ----------
        msg : pymavlink message
            A decoded COMMAND_LONG, COMMAND_INT (position ``x``/``y`` in degE7, ``z`` in m) or SET_MODE.
        t_us : int
            Vehicle (simulation) time of receipt, us.
        peer : hashable
            Where replies go (the requester, opaque here).
        link : str
            Name of the link the message arrived on (SET/GET_MESSAGE_INTERVAL act on that link's streams).

        Returns
        -------
        list of Out
            The COMMAND_ACK (with a STATUSTEXT when the stack gave a text), then any message the command
            asked for (HEARTBEAT after a mode/arming change, AUTOPILOT_VERSION, HOME_POSITION, ...).
        """
        typ = msg.get_type()
        if typ == "SET_MODE":
            return self._set_mode_msg(msg, t_us)
        if msg.target_system not in (0, self.v.sysid):
            return []
        if msg.target_component not in (0, self.v.compid):
            return []
        if typ == "COMMAND_LONG":
            p = (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7)
            frame = None
        else:   # COMMAND_INT
            x, y = msg.x, msg.y
            p = (msg.param1, msg.param2, msg.param3, msg.param4, x, y, msg.z)
            frame = msg.frame
        try:
            result, text, extra = self._dispatch(msg.command, p, frame, t_us, peer, link, typ == "COMMAND_INT")
        except Exception as e:       # never let a command take the link down
            result, text, extra = FAILED, f"Command {msg.command} failed: {type(e).__name__}", []
        return self.ack(msg, msg.command, result, peer, text) + extra

    def _set_mode_msg(self, msg, t_us: int) -> list[Out]:
        """SET_MODE (#11), as QGroundControl sends it: no ACK, the next heartbeat shows the result."""
        if msg.target_system != self.v.sysid:
            return []
        if not (msg.base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED):
            return []
        mode = mode_from_custom(msg.custom_mode)
        res, text = self.v.command(SetMode(mode), t_us)
        out = [self.v.heartbeat_now()] if res == ACCEPTED else []
        if text:
            out += self.v.statustext(4, text)
        return out

    def _dispatch(self, cmd: int, p, frame, t_us: int, peer, link: str, is_int: bool):
        v = self.v
        if cmd == M.MAV_CMD_COMPONENT_ARM_DISARM:
            if not _finite(p[0]):
                return DENIED, "Arm/disarm: invalid parameter", []
            force = _finite(p[1]) and int(p[1]) in FORCE_MAGIC
            r, t = v.command(Arm(force) if p[0] >= 0.5 else Disarm(force), t_us)
            return r, t, ([v.heartbeat_now()] if r == ACCEPTED else [])
        if cmd == M.MAV_CMD_DO_SET_MODE:
            if not _finite(p[0], p[1]):
                return DENIED, "Set mode: invalid parameters", []
            if not (int(p[0]) & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED):
                return UNSUPPORTED, "Set mode: only PX4 custom modes are supported", []
            sub = int(p[2]) if _finite(p[2]) else 0
            mode = mode_from_main_sub(int(p[1]), sub)
            r, t = v.command(SetMode(mode), t_us)
            return r, t, ([v.heartbeat_now()] if r == ACCEPTED else [])
        if cmd == M.MAV_CMD_NAV_TAKEOFF:
            alt = p[6]
            if isinstance(alt, float) and math.isinf(alt):
                return DENIED, "Takeoff: invalid altitude", []
            r, t = v.command(Takeoff(alt if _finite(alt) else NAN), t_us)
            return r, t, ([v.heartbeat_now()] if r == ACCEPTED else [])
        if cmd == M.MAV_CMD_NAV_LAND:
            r, t = v.command(Land(), t_us)
            return r, t, ([v.heartbeat_now()] if r == ACCEPTED else [])
        if cmd == M.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            r, t = v.command(ReturnToLaunch(), t_us)
            return r, t, ([v.heartbeat_now()] if r == ACCEPTED else [])
        if cmd == M.MAV_CMD_MISSION_START:
            first = int(p[0]) if _finite(p[0]) and p[0] >= 0 else -1
            r, t = v.command(MissionStart(first), t_us)
            return r, t, ([v.heartbeat_now()] if r == ACCEPTED else [])
        if cmd == M.MAV_CMD_DO_REPOSITION:
            lat, lon, alt = self._global_xyz(p, frame, is_int)
            if lat is None:
                return DENIED, "Reposition: invalid position", []
            yaw = p[3] if _finite(p[3]) else NAN
            speed = p[0] if _finite(p[0]) and p[0] > 0 else NAN
            r, t = v.command(Reposition(lat, lon, alt, yaw, speed), t_us)
            return r, t, ([v.heartbeat_now()] if r == ACCEPTED else [])
        if cmd == M.MAV_CMD_DO_ORBIT:
            return self._orbit(p, frame, t_us, is_int)
        if cmd == M.MAV_CMD_DO_CHANGE_SPEED:
            if not _finite(p[1]):
                return DENIED, "Change speed: invalid speed", []
            r, t = v.command(ChangeSpeed(p[1]), t_us)
            return r, t, []
        if cmd == M.MAV_CMD_DO_SET_HOME:
            use_current = _finite(p[0]) and p[0] >= 0.5
            if use_current:
                r, t = v.command(SetHome(True), t_us)
            else:
                lat, lon, alt = self._global_xyz(p, frame, is_int, home_frame=True)
                if lat is None or lat != lat or lon != lon or alt != alt:
                    return DENIED, "Set home: invalid position", []
                r, t = v.command(SetHome(False, lat, lon, alt), t_us)
            if r == ACCEPTED:
                v.home_changed()
            return r, t, []
        if cmd == M.MAV_CMD_DO_SET_MISSION_CURRENT:
            if not _finite(p[0]) or not v.mission.request_set_current(int(p[0])):
                return DENIED, "Set mission current: invalid item", []
            return ACCEPTED, "", []
        if cmd == M.MAV_CMD_REQUEST_MESSAGE:
            if not _finite(p[0]):
                return DENIED, "", []
            return self._request_message(int(p[0]), p, t_us, peer, link)
        if cmd == M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            return ACCEPTED, "", [Out(v.autopilot_version(), peer)]
        if cmd == M.MAV_CMD_GET_HOME_POSITION:
            hp = v.build(M.MAVLINK_MSG_ID_HOME_POSITION)
            return (ACCEPTED, "", [Out(hp, peer)]) if hp is not None else (TEMPORARILY_REJECTED, "", [])
        if cmd == M.MAV_CMD_SET_MESSAGE_INTERVAL:
            if not _finite(p[0], p[1]):
                return DENIED, "", []
            ok = v.set_interval(link, int(p[0]), p[1])
            return (ACCEPTED if ok else UNSUPPORTED), "", []
        if cmd == M.MAV_CMD_GET_MESSAGE_INTERVAL:
            if not _finite(p[0]):
                return DENIED, "", []
            iv = v.get_interval(link, int(p[0]))
            return ACCEPTED, "", [Out(M.MAVLink_message_interval_message(int(p[0]) & 0xFFFF, iv), peer)]
        if cmd == M.MAV_CMD_REQUEST_PROTOCOL_VERSION:
            return UNSUPPORTED, "", []
        if cmd == M.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN:
            return self._reboot(p, t_us)
        if cmd == M.MAV_CMD_DO_FLIGHTTERMINATION:
            if _finite(p[0]) and p[0] >= 0.5:
                if not v.st.armed:
                    return ACCEPTED, "", []
                v.command(Disarm(True, "flight termination"), t_us)
                return ACCEPTED, "Flight termination", []
            return ACCEPTED, "", []
        if cmd == M.MAV_CMD_INJECT_FAILURE:
            return v.inject_failure(p)
        if cmd == M.MAV_CMD_PREFLIGHT_CALIBRATION:
            return self._calibration(p, t_us)
        if cmd == M.MAV_CMD_DO_SET_ACTUATOR or cmd == M.MAV_CMD_DO_DIGICAM_CONTROL:
            return UNSUPPORTED, "", []
        self.unsupported += 1
        return UNSUPPORTED, "", []

    def _reboot(self, p, t_us: int):
        """PX4 commander: p1 0 does nothing (ACCEPTED), 1 reboots the flight stack when disarmed (ACCEPTED,
        the shell restarts it after this ACK), anything else (shutdown, bootloader) or armed DENIED."""
        v = self.v
        p1 = int(p[0]) if _finite(p[0]) else -1
        if p1 == 0:
            return ACCEPTED, "", []
        if p1 != 1:
            return DENIED, "", []
        r, t = v.command(Reboot(), t_us)
        if r == ACCEPTED:
            v.reboot_requested = True
        return r, t, []

    def _orbit(self, p, frame, t_us: int, is_int: bool):
        """MAV_CMD_DO_ORBIT: p1 radius (m, sign = direction, positive clockwise), p2 tangential speed (m/s),
        p3 ORBIT_YAW_BEHAVIOUR, p5..p7 centre and altitude AMSL (NaN / INT32_MAX / 0,0 for COMMAND_INT: not
        given; the altitude is AMSL in every frame, as PX4's FlightTaskOrbit reads it)."""
        radius = p[0] if _finite(p[0]) else NAN
        if radius == radius and radius == 0:
            return DENIED, "Orbit: invalid radius", []
        speed = p[1] if _finite(p[1]) else NAN
        yaw = int(p[2]) if _finite(p[2]) and 0 <= p[2] <= 4 else -1
        q = list(p)
        if is_int:
            q[4] = 0 if q[4] == 0x7FFFFFFF else q[4]
            q[5] = 0 if q[5] == 0x7FFFFFFF else q[5]
        # PX4 takes param7 as AMSL whatever the frame (MAVSDK's COMMAND_INT says GLOBAL_RELATIVE_ALT but sends AMSL)
        lat, lon, alt = self._global_xyz(q, None, is_int)
        if lat is None:
            return DENIED, "Orbit: invalid centre", []
        r, t = self.v.command(Orbit(radius, speed, yaw, lat, lon, alt), t_us)
        return r, t, ([self.v.heartbeat_now()] if r == ACCEPTED else [])

    def _calibration(self, p, t_us: int):
        """MAV_CMD_PREFLIGHT_CALIBRATION decoded in PX4 commander's order: p1=1 gyro, p2=1 mag, p5=1 accel,
        p5=2 level; nothing selected (p4=0) cancels a running calibration (ACCEPTED); temperature, baro, RC,
        quick, airspeed and ESC calibrations are UNSUPPORTED."""
        q = [int(v) if _finite(v) else 0 for v in p]
        kinds = ((q[0] == 1, CalibrationKind.GYRO), (3 in (q[0], q[4], q[6]), None), (q[1] == 1, CalibrationKind.MAG),
                 (q[2] == 1 or q[3] in (1, 2), None), (q[4] == 1, CalibrationKind.ACCEL),
                 (q[4] == 2, CalibrationKind.LEVEL), (q[4] == 4 or q[5] in (1, 2) or q[6] == 1, None))
        for match, kind in kinds:
            if match:
                if kind is None:
                    return UNSUPPORTED, "", []
                r, t = self.v.command(StartCalibration(kind), t_us)
                return r, t, []
        if q[3] != 0:
            return UNSUPPORTED, "", []
        if self.v.st.armed:
            return TEMPORARILY_REJECTED, "", []
        r, t = self.v.command(CancelCalibration(), t_us)        # all zero: cancel (or nothing to cancel)
        return r, t, []

    def _global_xyz(self, p, frame, is_int: bool, home_frame: bool = False):
        """(lat, lon, alt_amsl) from a COMMAND_LONG (p5..p7 degrees/metres) or COMMAND_INT (degE7) position."""
        x, y, z = p[4], p[5], p[6]
        if is_int:
            # degE7 integers; (0, 0) means "no position given" (QGC's pause / altitude-only reposition)
            if x == 0 and y == 0:
                lat = lon = NAN
            else:
                lat, lon = x * 1e-7, y * 1e-7
        else:
            lat = x if _finite(x) else NAN
            lon = y if _finite(y) else NAN
        if isinstance(z, float) and math.isinf(z):
            return None, None, None
        alt = z if _finite(z) else NAN
        if lat == lat and not -90 <= lat <= 90 or lon == lon and not -180 <= lon <= 180:
            return None, None, None
        if alt == alt and frame in (MavFrame.GLOBAL_RELATIVE_ALT, MavFrame.GLOBAL_RELATIVE_ALT_INT):
            h = self.v.st.home
            alt = alt + (h.alt_amsl_m if h else 0.0)
        return lat, lon, alt

    def _request_message(self, msg_id: int, p, t_us: int, peer, link: str):
        v = self.v
        if msg_id == M.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            return ACCEPTED, "", [Out(v.autopilot_version(), peer)]
        if msg_id in METADATA_REQUESTS:
            files = getattr(v, "component_metadata", None)
            if files is None:
                return UNSUPPORTED, "", []
            return ACCEPTED, "", [Out(metadata_message(msg_id, files, time_boot_ms(t_us)), peer)]
        if msg_id in UNSUPPORTED_REQUESTS:
            return UNSUPPORTED, "", []
        if msg_id == M.MAVLINK_MSG_ID_FLIGHT_INFORMATION:
            return ACCEPTED, "", [Out(v.flight_information(), peer)]
        msg = v.build(msg_id)
        if msg is None:
            if msg_id == M.MAVLINK_MSG_ID_HOME_POSITION:
                return TEMPORARILY_REJECTED, "", []
            return UNSUPPORTED, "", []
        return ACCEPTED, "", [Out(msg, peer)]
