"""A small pymavlink ground station for benches: reads (and sets up) a vehicle's state, optionally SIGNED.

:class:`MavClient` talks to one vehicle port from its own loopback socket (the vehicle learns it as a peer
and answers there).  With a key it signs every frame as MAVProxy's ``signing setup`` does (pymavlink's own
signing, timestamps from the wall clock) and accepts only correctly signed frames.

:meth:`MavClient.read_state` returns the state a fuzz must not change without the key: every parameter
(PARAM_REQUEST_LIST), the mission, fence and rally plans (MISSION_REQUEST_LIST / MISSION_REQUEST_INT for
mission types 0, 1, 2) and arming and mode (HEARTBEAT); :func:`state_diff` compares two of them.
"""
from __future__ import annotations

import math
import socket
import time

from pymavlink.dialects.v20 import common as M

from fuzz_frames import HOME_LAT, HOME_LON, _now_ts

TYPES = {0: "mission", 1: "fence", 2: "rally"}


class _Sender:
    def __init__(self, sock, addr):
        self.sock, self.addr = sock, addr

    def write(self, data) -> None:
        try:
            self.sock.sendto(bytes(data), self.addr)
        except OSError:
            pass


class MavClient:
    """A pymavlink ground station (sysid 245, compid 190) on its own socket, talking to one vehicle port.

    Parameters
    ----------
    vehicle_sysid : int
        The vehicle's system id (component 1).
    port : int
        The vehicle's UDP port on 127.0.0.1 (its GCS link 18570+N or API link 14580+N).
    key : bytes or None
        32-byte signing key: sign outgoing frames and accept only signed ones; None = unsigned.
    """

    def __init__(self, vehicle_sysid: int, port: int, key: bytes | None = None):
        self.sysid = vehicle_sysid
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.1)
        self.mav = M.MAVLink(_Sender(self.sock, ("127.0.0.1", port)), srcSystem=245, srcComponent=190)
        self.rx = M.MAVLink(None)
        self.rx.robust_parsing = True
        if key is not None:
            for m in (self.mav, self.rx):
                m.signing.secret_key = key
                m.signing.timestamp = _now_ts()
                m.signing.link_id = 1
            self.mav.signing.sign_outgoing = True
        self._queue: list = []

    def close(self) -> None:
        self.sock.close()

    def recv(self, types, timeout_s: float, cond=lambda m: True):
        """The next message from the vehicle of one of ``types`` satisfying ``cond``, or None after ``timeout_s``."""
        end = time.monotonic() + timeout_s
        while True:
            while self._queue:
                m = self._queue.pop(0)
                if m.get_type() in types and m.get_srcSystem() == self.sysid and m.get_srcComponent() == 1 and cond(m):
                    return m
            if time.monotonic() >= end:
                return None
            try:
                data = self.sock.recv(65535)
            except socket.timeout:
                continue
            except OSError:
                return None
            try:
                self._queue.extend(m for m in (self.rx.parse_buffer(data) or []) if m.get_type() != "BAD_DATA")
            except Exception:
                pass

    def hello(self, timeout_s: float = 10.0):
        """Announce ourselves (a GCS HEARTBEAT) until a vehicle HEARTBEAT comes back; it, or None."""
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            self.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            hb = self.recv(["HEARTBEAT"], 1.0)
            if hb is not None:
                return hb
        return None

    # ------------------------------------------------------------------ reading
    def read_params(self, timeout_s: float = 20.0) -> dict:
        """Every parameter: name -> (value as repr, type); missing indices re-read one by one."""
        self.mav.param_request_list_send(self.sysid, 1)
        params, count, by_index = {}, None, {}
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            m = self.recv(["PARAM_VALUE"], 1.0)
            if m is None:
                missing = [i for i in range(count or 1) if i not in by_index]
                if count is not None and not missing:
                    break
                for i in missing[:20]:
                    self.mav.param_request_read_send(self.sysid, 1, b"", i)
                continue
            if m.param_index == 65535:
                continue
            count = m.param_count
            by_index[m.param_index] = m.param_id
            params[m.param_id] = (repr(m.param_value), m.param_type)
            if len(by_index) >= count:
                break
        if count is None or len(by_index) < count:
            raise RuntimeError(f"parameters: read {len(by_index)} of {count}")
        return params

    def read_items(self, mission_type: int, timeout_s: float = 15.0) -> list:
        """The plan of ``mission_type`` (0 mission, 1 fence, 2 rally) as a list of field tuples."""
        end = time.monotonic() + timeout_s
        count = None
        while count is None and time.monotonic() < end:
            self.mav.mission_request_list_send(self.sysid, 1, mission_type)
            m = self.recv(["MISSION_COUNT"], 1.0, lambda m: m.mission_type == mission_type)
            count = None if m is None else m.count
        if count is None:
            raise RuntimeError(f"{TYPES[mission_type]}: no MISSION_COUNT")
        items = []
        for seq in range(count):
            m = None
            while m is None and time.monotonic() < end:
                self.mav.mission_request_int_send(self.sysid, 1, seq, mission_type)
                m = self.recv(["MISSION_ITEM_INT"], 0.5, lambda m: m.seq == seq and m.mission_type == mission_type)
            if m is None:
                raise RuntimeError(f"{TYPES[mission_type]}: no item {seq}")
            items.append(tuple(repr(getattr(m, f)) for f in ("seq", "frame", "command", "autocontinue", "param1",
                                                             "param2", "param3", "param4", "x", "y", "z")))
        self.mav.mission_ack_send(self.sysid, 1, M.MAV_MISSION_ACCEPTED, mission_type)
        return items

    def read_state(self) -> dict:
        """Parameters, mission, fence, rally, and ``armed``/``base_mode``/``custom_mode`` of a fresh HEARTBEAT."""
        state = {"params": self.read_params()}
        for t, name in TYPES.items():
            state[name] = self.read_items(t)
        self._queue.clear()
        hb = self.recv(["HEARTBEAT"], 3.0)
        if hb is None:
            raise RuntimeError("no HEARTBEAT")
        state["armed"] = bool(hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
        state["base_mode"], state["custom_mode"] = hb.base_mode, hb.custom_mode
        return state

    # ------------------------------------------------------------------ setting up
    def upload(self, mission_type: int, items: list, timeout_s: float = 15.0) -> int:
        """Upload MISSION_ITEM_INT field tuples (frame, command, p1..p4, x, y, z); the MAV_MISSION_RESULT."""
        end = time.monotonic() + timeout_s
        self.mav.mission_count_send(self.sysid, 1, len(items), mission_type)
        while time.monotonic() < end:
            m = self.recv(["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"], 1.0,
                          lambda m: m.mission_type == mission_type)
            if m is None:
                self.mav.mission_count_send(self.sysid, 1, len(items), mission_type)
                continue
            if m.get_type() == "MISSION_ACK":
                return m.type
            frame, cmd, p1, p2, p3, p4, x, y, z = items[m.seq]
            self.mav.mission_item_int_send(self.sysid, 1, m.seq, frame, cmd, int(m.seq == 0), 1, p1, p2, p3, p4,
                                           x, y, z, mission_type)
        raise RuntimeError(f"{TYPES[mission_type]} upload: no MISSION_ACK")

    def set_param(self, name: str, value: float) -> None:
        """PARAM_SET (REAL32) and wait for the echo."""
        self.mav.param_set_send(self.sysid, 1, name.encode(), value, M.MAV_PARAM_TYPE_REAL32)
        if self.recv(["PARAM_VALUE"], 3.0, lambda m: m.param_id == name) is None:
            raise RuntimeError(f"PARAM_SET {name}: no PARAM_VALUE")

    def set_up_plans(self) -> None:
        """A 3-waypoint mission, a 150 m circular inclusion fence, one rally point, MIS_TAKEOFF_ALT 7.5."""
        def ll(n_m, e_m):
            return (int((HOME_LAT + n_m / 111320.0) * 1e7),
                    int((HOME_LON + e_m / (111320.0 * math.cos(math.radians(HOME_LAT)))) * 1e7))
        wps = [(6, M.MAV_CMD_NAV_WAYPOINT, 0.0, 1.0, 0.0, math.nan, *ll(n, e), 10.0)
               for n, e in ((20, 0), (20, 20), (0, 20))]
        fence = [(6, M.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, 150.0, 0.0, 0.0, 0.0, *ll(0, 0), 0.0)]
        rally = [(6, M.MAV_CMD_NAV_RALLY_POINT, 0.0, 0.0, 0.0, 0.0, *ll(-10, -10), 15.0)]
        for t, items in ((0, wps), (1, fence), (2, rally)):
            result = self.upload(t, items)
            if result != M.MAV_MISSION_ACCEPTED:
                raise RuntimeError(f"{TYPES[t]} upload refused: MAV_MISSION_RESULT {result}")
        self.set_param("MIS_TAKEOFF_ALT", 7.5)


def state_diff(before: dict, after: dict) -> list[str]:
    """The differences between two :meth:`MavClient.read_state` results, one text each ([] = identical)."""
    out = []
    pb, pa = before["params"], after["params"]
    for name in sorted(set(pb) | set(pa)):
        if pb.get(name) != pa.get(name):
            out.append(f"param {name}: {pb.get(name)} -> {pa.get(name)}")
    for name in TYPES.values():
        if before[name] != after[name]:
            out.append(f"{name}: {len(before[name])} items -> {len(after[name])} items (contents differ)")
    for key in ("armed", "base_mode", "custom_mode"):
        if before[key] != after[key]:
            out.append(f"{key}: {before[key]} -> {after[key]}")
    return out


def state_summary(state: dict) -> str:
    """``133 params, mission 3, fence 1, rally 1, disarmed, custom_mode 0x...``."""
    return (f"{len(state['params'])} params, mission {len(state['mission'])}, fence {len(state['fence'])}, "
            f"rally {len(state['rally'])}, {'armed' if state['armed'] else 'disarmed'}, "
            f"base_mode {state['base_mode']}, custom_mode 0x{state['custom_mode']:08x}")
