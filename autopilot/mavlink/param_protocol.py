"""MAVLink parameter protocol, vehicle side (sans-I/O), behaving like PX4's ``MavlinkParametersManager``.

``ParamServer(store).handle(msg, now_us, peer) -> list[Out]`` answers PARAM_REQUEST_LIST,
PARAM_REQUEST_READ, PARAM_SET and FILE_TRANSFER_PROTOCOL at once; ``poll(now_us)`` paces a long
list if pacing is configured.

* Encoding: PX4 bytewise.  Only MAV_PARAM_TYPE_REAL32 (9) and INT32 (6) are served (ParamDef type
  FLOAT / INT32); INT32 values travel as their raw 4 bytes in the float field, exactly (see
  :mod:`autopilot.mavlink.codec` on signalling-NaN bit patterns).
* PARAM_REQUEST_LIST (target_system ours or 0, target_component ours or 0): every parameter once,
  ``param_index`` 0..count-1 in the store's (sorted-by-name) order with a constant
  ``param_count``, then ``_HASH_CHECK`` with index 65535 and type UINT32 carrying the CRC32 of the
  set (PX4 sends it first; we send it last, so a GCS counting PARAM_VALUEs until quiet never sees
  it before real parameters).  Sent to the requesting peer.  With the default ``burst=0`` the whole
  list is returned by ``handle`` (fine for a few hundred parameters on loopback); ``burst=N``
  returns N now and N more on each ``poll`` every ``interval_us``.
* PARAM_REQUEST_READ by index (>= 0) or by name (index < 0, including ``_HASH_CHECK``): one
  PARAM_VALUE to the requesting peer; unknown name / index: nothing (PX4).
* PARAM_SET (target ours or 0): the value is decoded per the message's ``param_type`` (REAL32 as
  float, integer types bytewise; an unknown type is read as our own type, as PX4 memcpy's) and
  stored with ``store.set`` (range and finiteness checked).  The PARAM_VALUE echo is **broadcast**
  to every link with the stored value, or with the old value if the set was refused.  An unknown
  name gets no answer (PX4), is counted in ``unknown_sets`` and reported through ``take_events()``
  (PX4 says "[pm] unknown param: NAME").
* ``take_changes()``: names whose stored value changed through PARAM_SET since the last call, so
  the flight stack can rebuild gains (``store.version`` also bumps).
* FILE_TRANSFER_PROTOCOL: we have no MAVLink FTP server, so every request gets an immediate answer
  so QGC / MAVProxy give up on ``@PARAM/param.pck`` at once and fall back to PARAM_REQUEST_LIST:
  TerminateSession / ResetSessions -> ACK (there is nothing to close); OpenFileRO, ListDirectory,
  CalcFileCRC32 -> NAK FileNotFound (10); ReadFile, WriteFile, BurstReadFile -> NAK InvalidSession
  (4); anything else -> NAK UnknownCommand (7).  The reply mirrors ``seq + 1``, ``session`` and
  ``req_opcode``.  ACK/NAK frames from others are ignored (no ping-pong).
"""
from __future__ import annotations

import struct
import zlib
from dataclasses import dataclass
from typing import Hashable

from pymavlink.dialects.v20 import common as mavlink

from autopilot.mavlink.codec import (PARAM_INT32, PARAM_REAL32, PARAM_UINT32, _INT_FORMATS, param_raw_bytes,
                                     param_value_decode, param_value_message)
from autopilot.mav_enums import SEV_WARNING
from autopilot.mavlink.outbox import Out, StatusEvent
from autopilot.params import INT32, ParamError, ParamStore

HASH_PARAM = "_HASH_CHECK"
HASH_INDEX = 65535
_MAX_EVENTS = 64

# MAVLink FTP (https://mavlink.io/en/services/ftp.html)
FTP_NONE = mavlink.MAV_FTP_OPCODE_NONE                                  # 0
FTP_TERMINATE_SESSION = mavlink.MAV_FTP_OPCODE_TERMINATESESSION          # 1
FTP_RESET_SESSIONS = mavlink.MAV_FTP_OPCODE_RESETSESSION                 # 2
FTP_LIST_DIRECTORY = mavlink.MAV_FTP_OPCODE_LISTDIRECTORY                # 3
FTP_OPEN_FILE_RO = mavlink.MAV_FTP_OPCODE_OPENFILERO                     # 4
FTP_READ_FILE = mavlink.MAV_FTP_OPCODE_READFILE                          # 5
FTP_CREATE_FILE = mavlink.MAV_FTP_OPCODE_CREATEFILE                      # 6
FTP_WRITE_FILE = mavlink.MAV_FTP_OPCODE_WRITEFILE                        # 7
FTP_REMOVE_FILE = mavlink.MAV_FTP_OPCODE_REMOVEFILE                      # 8
FTP_CALC_FILE_CRC32 = mavlink.MAV_FTP_OPCODE_CALCFILECRC                 # 14
FTP_BURST_READ_FILE = mavlink.MAV_FTP_OPCODE_BURSTREADFILE               # 15
FTP_ACK, FTP_NAK = mavlink.MAV_FTP_OPCODE_ACK, mavlink.MAV_FTP_OPCODE_NAK   # 128, 129
FTP_ERR_INVALID_SESSION = mavlink.MAV_FTP_ERR_INVALIDSESSION             # 4
FTP_ERR_UNKNOWN_COMMAND = mavlink.MAV_FTP_ERR_UNKNOWNCOMMAND             # 7
FTP_ERR_FILE_NOT_FOUND = mavlink.MAV_FTP_ERR_FILENOTFOUND                # 10
_FTP_PAYLOAD_LEN = 251
_FTP_NOT_FOUND_OPS = frozenset({FTP_LIST_DIRECTORY, FTP_OPEN_FILE_RO, FTP_CALC_FILE_CRC32})
_FTP_SESSION_OPS = frozenset({FTP_READ_FILE, FTP_WRITE_FILE, FTP_BURST_READ_FILE})


def mav_param_type(store: ParamStore, name: str) -> int:
    """MAV_PARAM_TYPE of a stored parameter: INT32 (6) or REAL32 (9).

    Parameters
    ----------
    store : ParamStore
        The registry.
    name : str
        A registered parameter name.

    Returns
    -------
    int
        ``PARAM_INT32`` or ``PARAM_REAL32``.
    """
    return PARAM_INT32 if store.definition(name).type == INT32 else PARAM_REAL32


def ftp_reply(msg, peer: Hashable, sysid: int, compid: int) -> list[Out]:
    """The immediate answer to one FILE_TRANSFER_PROTOCOL request (see the module docstring).

    Parameters
    ----------
    msg : pymavlink.dialects.v20.common.MAVLink_message
        A decoded FILE_TRANSFER_PROTOCOL message.
    peer : hashable
        Opaque return address of the requester (see :mod:`autopilot.mavlink.outbox`).
    sysid, compid : int
        Our identity; requests addressed elsewhere get no answer.

    Returns
    -------
    list of Out
        One ACK/NAK to ``peer``, or nothing (not for us, or itself an ACK/NAK).
    """
    if getattr(msg, "target_system", None) not in (sysid, 0) or \
            getattr(msg, "target_component", None) not in (compid, 0):
        return []
    p = list(msg.payload)[:_FTP_PAYLOAD_LEN]
    p += [0] * (_FTP_PAYLOAD_LEN - len(p))
    seq, session, opcode = p[0] | (p[1] << 8), p[2], p[3]
    if opcode in (FTP_ACK, FTP_NAK, FTP_NONE):
        return []
    reply = [0] * _FTP_PAYLOAD_LEN
    reply[0], reply[1] = (seq + 1) & 0xFF, ((seq + 1) >> 8) & 0xFF
    reply[2] = session
    reply[5] = opcode          # req_opcode
    if opcode in (FTP_TERMINATE_SESSION, FTP_RESET_SESSIONS):
        reply[3], reply[4] = FTP_ACK, 0
    else:
        err = (FTP_ERR_FILE_NOT_FOUND if opcode in _FTP_NOT_FOUND_OPS
               else FTP_ERR_INVALID_SESSION if opcode in _FTP_SESSION_OPS else FTP_ERR_UNKNOWN_COMMAND)
        reply[3], reply[4], reply[12] = FTP_NAK, 1, err
    return [Out(mavlink.MAVLink_file_transfer_protocol_message(0, msg.get_srcSystem(), msg.get_srcComponent(),
                                                               reply), peer)]


@dataclass
class _Stream:
    next_index: int
    last_us: int


class ParamServer:
    """Serves a :class:`~autopilot.params.ParamStore` over MAVLink (one per vehicle, all links).

    Not thread-safe: call ``handle``/``poll``/``take_*`` from one thread (or under one lock), the
    same that changes the store.

    Parameters
    ----------
    store : ParamStore
        The registry served (PARAM_SET writes to it).
    sysid, compid : int
        Our MAVLink identity (what requests must be addressed to).
    burst : int
        0: answer PARAM_REQUEST_LIST in one go; N > 0: N PARAM_VALUEs now and N per ``interval_us``.
    interval_us : int
        Pacing interval for ``burst > 0``, us.

    Attributes
    ----------
    unknown_sets : int
        PARAM_SETs for names we do not have.
    rejected_sets : int
        PARAM_SETs refused by the store (out of range, not finite, ...).
    errors : int
        Internal errors swallowed by :meth:`handle` / :meth:`poll`.
    """

    def __init__(self, store: ParamStore, sysid: int = 1, compid: int = 1, burst: int = 0,
                 interval_us: int = 20_000):
        self.store = store
        self.sysid = sysid
        self.compid = compid
        self.burst = max(0, int(burst))
        self.interval_us = int(interval_us)
        self._streams: dict[Hashable, _Stream] = {}   # one per requesting peer (the endpoint keeps <= 16 a link)
        self._changes: list[str] = []
        self._events: list[StatusEvent] = []
        self.unknown_sets = 0
        self.rejected_sets = 0
        self.errors = 0

    # -- intents -----------------------------------------------------------------------------
    def take_changes(self) -> list[str]:
        """Names changed by PARAM_SET since the last call (each once, in order of first change)."""
        ch, self._changes = self._changes, []
        return list(dict.fromkeys(ch))

    def take_events(self) -> list[StatusEvent]:
        """Take the operator notices raised since the last call (for STATUSTEXT).

        Returns
        -------
        list of StatusEvent
            Oldest first.
        """
        ev, self._events = self._events, []
        return ev

    @property
    def streaming(self) -> bool:
        """True while a paced PARAM_REQUEST_LIST answer is still being sent."""
        return bool(self._streams)

    # -- messages we build -------------------------------------------------------------------
    def value_msg(self, name: str):
        """PARAM_VALUE for a stored parameter.

        Parameters
        ----------
        name : str
            A registered parameter name.

        Returns
        -------
        pymavlink.dialects.v20.common.MAVLink_param_value_message
            Current value (bytewise for INT32), ``param_count`` and ``param_index``.
        """
        st = self.store
        return param_value_message(name, st[name], mav_param_type(st, name), len(st), st.index(name))

    def value_out(self, name: str) -> Out:
        """A broadcast PARAM_VALUE (for a change made by the vehicle itself, as PX4 announces them).

        Parameters
        ----------
        name : str
            A registered parameter name.

        Returns
        -------
        Out
            The PARAM_VALUE with ``peer=None``.
        """
        return Out(self.value_msg(name), None)

    def hash_check(self) -> int:
        """CRC32 over every name and its 4 value bytes, in index order (in the spirit of PX4's
        ``param_hash_check``; not bit-identical to PX4's value)."""
        crc = 0
        st = self.store
        for name in st.names:
            raw = struct.pack("<i", int(st[name])) if mav_param_type(st, name) == PARAM_INT32 \
                else struct.pack("<f", st[name])
            crc = zlib.crc32(raw, zlib.crc32(name.encode("ascii"), crc))
        return crc

    def hash_msg(self):
        """The ``_HASH_CHECK`` PARAM_VALUE: index 65535, type UINT32, value :meth:`hash_check`.

        Returns
        -------
        pymavlink.dialects.v20.common.MAVLink_param_value_message
        """
        return param_value_message(HASH_PARAM, self.hash_check(), PARAM_UINT32, len(self.store), HASH_INDEX)

    # -- protocol ----------------------------------------------------------------------------
    def handle(self, msg, now_us: int, peer: Hashable = None) -> list[Out]:
        """Process one decoded message; returns the replies (see the module docstring per message type).

        Never raises: an internal error is counted in :attr:`errors` and gives no reply.

        Parameters
        ----------
        msg : pymavlink.dialects.v20.common.MAVLink_message
            A decoded message; types other than PARAM_* and FILE_TRANSFER_PROTOCOL are ignored.
        now_us : int
            Current time, us (vehicle time; only used for pacing).
        peer : hashable
            Opaque return address of the requester (see :mod:`autopilot.mavlink.outbox`).

        Returns
        -------
        list of Out
            Messages to send (PARAM_SET echoes are broadcast).
        """
        try:
            t = msg.get_type()
            if t == "PARAM_REQUEST_LIST":
                return self._on_list(msg, int(now_us), peer)
            if t == "PARAM_REQUEST_READ":
                return self._on_read(msg, peer)
            if t == "PARAM_SET":
                return self._on_set(msg)
            if t == "FILE_TRANSFER_PROTOCOL":
                return ftp_reply(msg, peer, self.sysid, self.compid)
            return []
        except Exception:          # a malformed message must never take the link down
            self.errors += 1
            return []

    def poll(self, now_us: int) -> list[Out]:
        """Next chunk of each paced PARAM_REQUEST_LIST answer (only with ``burst > 0``).

        Parameters
        ----------
        now_us : int
            Current time, us (vehicle time).

        Returns
        -------
        list of Out
            PARAM_VALUEs due now, to their requesting peers.
        """
        out: list[Out] = []
        try:
            for peer, s in list(self._streams.items()):
                if now_us - s.last_us >= self.interval_us:
                    s.last_us = now_us
                    out += self._chunk(peer, s)
        except Exception:
            self.errors += 1
            self._streams.clear()
        return out

    # -- handlers ----------------------------------------------------------------------------
    def _targets_me(self, msg, allow_broadcast_system: bool = False) -> bool:
        ts = getattr(msg, "target_system", None)
        ok_sys = ts == self.sysid or (allow_broadcast_system and ts == 0)
        return ok_sys and getattr(msg, "target_component", None) in (self.compid, 0)

    def _on_list(self, msg, now_us: int, peer) -> list[Out]:
        if not self._targets_me(msg, allow_broadcast_system=True):
            return []
        s = _Stream(0, now_us)
        if self.burst == 0:
            return self._chunk(peer, s, len(self.store) + 1)
        self._streams[peer] = s          # a repeated request restarts that peer's list
        return self._chunk(peer, s)

    def _chunk(self, peer, s: _Stream, n: int | None = None) -> list[Out]:
        n = self.burst if n is None else n
        st = self.store
        out = []
        while n > 0 and s.next_index < len(st):
            out.append(Out(self.value_msg(st.name_at(s.next_index)), peer))
            s.next_index += 1
            n -= 1
        if s.next_index >= len(st) and n > 0:
            out.append(Out(self.hash_msg(), peer))
            self._streams.pop(peer, None)
        return out

    def _on_read(self, msg, peer) -> list[Out]:
        if not self._targets_me(msg):
            return []
        idx = int(msg.param_index)
        if idx >= 0:
            name = self.store.name_at(idx)
            return [] if name is None else [Out(self.value_msg(name), peer)]
        name = _name(msg)
        if name == HASH_PARAM:
            return [Out(self.hash_msg(), peer)]
        if name in self.store:
            return [Out(self.value_msg(name), peer)]
        return []

    def _on_set(self, msg) -> list[Out]:
        if not self._targets_me(msg):
            return []
        name = _name(msg)
        st = self.store
        if name not in st:
            self.unknown_sets += 1
            self._event(SEV_WARNING, f"[pm] unknown param: {_printable(name)}")
            return []
        ours = mav_param_type(st, name)
        mtype = int(msg.param_type)
        raw = param_raw_bytes(msg)
        if mtype == PARAM_REAL32 or (mtype not in _INT_FORMATS and ours == PARAM_REAL32):
            value = param_value_decode(raw, PARAM_REAL32)
        elif mtype in _INT_FORMATS:
            value = param_value_decode(raw, mtype)
        else:
            value = param_value_decode(raw, PARAM_INT32)
        old = st[name]
        try:
            new = st.set(name, value)
        except (ParamError, ValueError, TypeError, OverflowError) as e:
            self.rejected_sets += 1
            self._event(SEV_WARNING, f"{name}: refused ({_short(e)})")
        else:
            if new != old:
                self._changes.append(name)
        return [Out(self.value_msg(name), None)]

    def _event(self, severity: int, text: str) -> None:
        self._events.append(StatusEvent(severity, text[:50]))
        if len(self._events) > _MAX_EVENTS:
            del self._events[0]


def _name(msg) -> str:
    pid = msg.param_id
    if isinstance(pid, (bytes, bytearray)):
        pid = bytes(pid).split(b"\x00", 1)[0].decode("ascii", errors="replace")
    return pid.split("\x00", 1)[0]


def _printable(s: str) -> str:
    return "".join(c if c.isascii() and c.isprintable() else "?" for c in s)


def _short(e: Exception) -> str:
    s = str(e)
    return s if len(s) <= 30 else s[:29] + "~"
