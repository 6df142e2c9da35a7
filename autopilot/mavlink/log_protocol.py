"""MAVLink log download, vehicle side, sans-I/O, as PX4's ``MavlinkLogHandler`` serves it.

``LogServer(store, sysid, compid).handle(msg, now_s, peer, armed) -> list[Out]`` answers
LOG_REQUEST_LIST / LOG_REQUEST_DATA / LOG_REQUEST_END / LOG_ERASE; ``poll(now_s)`` streams the rest.
The logs are reached only through the injected :class:`LogStore` port (None: no logs).

* LOG_REQUEST_LIST (target ours or 0): a new list (``start`` 0, or no list yet) takes a fresh snapshot
  of the store, oldest first; ids are **0 .. N-1** in that order (PX4; MAVSDK drops an entry whose id
  is not below ``num_logs``).  LOG_ENTRY{id, num_logs N, last_log_num = the last id of the requested
  range, time_utc (s), size (bytes)} for ids ``start .. end`` clamped to the list; an empty store
  answers one LOG_ENTRY with id 0 and num_logs 0 (never silence).  Entries go out
  ``entries_per_call`` per :meth:`handle` / :meth:`poll`, to the requester.
* LOG_REQUEST_DATA{id, ofs, count}: stops a listing; LOG_DATA{id, ofs, count <= 90, data} from ``ofs``
  for ``count`` bytes clamped to the log's size, ``data_packets_per_call`` per call; a request at or
  past the end gets one LOG_DATA with count 0; an unknown id is ignored (PX4).
* LOG_REQUEST_END: stops sending and forgets the snapshot.
* LOG_ERASE: deletes every log (the store's ``erase_all``), refused while armed (a StatusEvent says so:
  the log of the running flight is open).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Hashable, Protocol

from pymavlink.dialects.v20 import common as mavlink

from autopilot.mav_enums import SEV_WARNING
from autopilot.mavlink.outbox import Out, StatusEvent

LOG_DATA_LEN = 90
_MAX_EVENTS = 16


@dataclass(frozen=True)
class LogInfo:
    """One log as the store lists it.

    Attributes
    ----------
    time_utc_s : int
        Start of the log, UTC, s since 1970 (0 unknown).
    size_bytes : int
        File size, bytes.
    key : str
        The store's name for it (e.g. the path below the log directory).
    """
    time_utc_s: int
    size_bytes: int
    key: str


class LogStore(Protocol):
    """The log-access port of the log server (the shell's ``UlogDirectory``)."""

    def entries(self) -> list[LogInfo]:
        """Every log, oldest first."""

    def read(self, key: str, offset: int, count: int) -> bytes:
        """Up to ``count`` bytes of a log from ``offset``.

        Parameters
        ----------
        key : str
            :attr:`LogInfo.key`.
        offset : int
            Byte offset.
        count : int
            Bytes wanted.
        """

    def erase_all(self) -> int:
        """Delete every log; the number deleted."""


class _NoLogs:
    def entries(self):
        return []

    def read(self, key, offset, count):
        return b""

    def erase_all(self):
        return 0


@dataclass
class _Listing:
    next_id: int
    last_id: int
    peer: Hashable


@dataclass
class _Sending:
    log_id: int
    offset: int
    remaining: int
    peer: Hashable


class LogServer:
    """Serves a :class:`LogStore` with the MAVLink log protocol (one per vehicle, all links).

    Parameters
    ----------
    store : LogStore or None
        The logs (None: no logs, every list is empty).
    sysid, compid : int
        Our identity; requests for other targets are ignored.
    entries_per_call : int
        LOG_ENTRY messages per :meth:`handle` / :meth:`poll` call.
    data_packets_per_call : int
        LOG_DATA messages per call (90 bytes each).
    """

    def __init__(self, store: LogStore | None, sysid: int = 1, compid: int = 1, *, entries_per_call: int = 32,
                 data_packets_per_call: int = 64):
        self.store = store if store is not None else _NoLogs()
        self.sysid, self.compid = sysid, compid
        self.entries_per_call = entries_per_call
        self.data_packets_per_call = data_packets_per_call
        self.snapshot: list[LogInfo] | None = None
        self._listing: _Listing | None = None
        self._sending: _Sending | None = None
        self._events: list[StatusEvent] = []
        self.errors = 0

    def handle(self, msg, now_s: float, peer: Hashable = None, armed: bool = False) -> list[Out]:
        """Answer one LOG_* request (see the module docstring).

        Parameters
        ----------
        msg : pymavlink message
            A decoded LOG_REQUEST_LIST, LOG_REQUEST_DATA, LOG_REQUEST_END or LOG_ERASE (others ignored).
        now_s : float
            Wall-clock time, s (unused; the protocol has no timers on the vehicle side).
        peer : hashable
            Opaque return address of the requester.
        armed : bool
            Whether the vehicle is armed (LOG_ERASE is refused then).

        Returns
        -------
        list of Out
            The first LOG_ENTRY / LOG_DATA messages, to ``peer``.
        """
        t = msg.get_type()
        if t not in ("LOG_REQUEST_LIST", "LOG_REQUEST_DATA", "LOG_REQUEST_END", "LOG_ERASE"):
            return []
        if msg.target_system not in (self.sysid, 0) or msg.target_component not in (self.compid, 0):
            return []
        try:
            if t == "LOG_REQUEST_LIST":
                self._request_list(msg.start, msg.end, peer)
            elif t == "LOG_REQUEST_DATA":
                self._request_data(msg.id, msg.ofs, msg.count, peer)
            elif t == "LOG_REQUEST_END":
                self._listing = self._sending = None
                self.snapshot = None
            else:
                self._erase(armed)
        except Exception:          # a store failure must never take the link down
            self.errors += 1
            self._listing = self._sending = None
            return []
        return self.poll(now_s)

    def poll(self, now_s: float) -> list[Out]:
        """The next LOG_ENTRY or LOG_DATA messages of a running list or download.

        Parameters
        ----------
        now_s : float
            Wall-clock time, s (unused).

        Returns
        -------
        list of Out
            Messages to the requester (none when idle).
        """
        try:
            if self._listing is not None:
                return self._send_entries()
            if self._sending is not None:
                return self._send_data()
        except Exception:
            self.errors += 1
            self._listing = self._sending = None
        return []

    def take_events(self) -> list[StatusEvent]:
        """Notices for the operator since the last call (refused erase).

        Returns
        -------
        list of StatusEvent
        """
        ev, self._events = self._events, []
        return ev

    # ------------------------------------------------------------------ internals
    def _request_list(self, start: int, end: int, peer) -> None:
        if self.snapshot is None or start == 0:
            self.snapshot = list(self.store.entries())
        self._sending = None
        n = len(self.snapshot)
        if n == 0:
            self._listing = _Listing(0, 0, peer)
            return
        self._listing = _Listing(min(start, n - 1), min(end, n - 1), peer)

    def _request_data(self, log_id: int, ofs: int, count: int, peer) -> None:
        if self.snapshot is None:
            self.snapshot = list(self.store.entries())
        if log_id >= len(self.snapshot):
            return
        self._listing = None
        size = self.snapshot[log_id].size_bytes
        remaining = max(0, size - ofs)
        self._sending = _Sending(log_id, ofs, min(remaining, count), peer)

    def _erase(self, armed: bool) -> None:
        self._listing = self._sending = None
        self.snapshot = None
        if armed:
            if len(self._events) < _MAX_EVENTS:
                self._events.append(StatusEvent(SEV_WARNING, "Log erase refused while armed"))
            return
        self.store.erase_all()

    def _send_entries(self) -> list[Out]:
        out: list[Out] = []
        lst, snap = self._listing, self.snapshot or []
        while lst is not None and len(out) < self.entries_per_call:
            i = lst.next_id
            info = snap[i] if i < len(snap) else LogInfo(0, 0, "")
            out.append(Out(mavlink.MAVLink_log_entry_message(i, len(snap), lst.last_id, info.time_utc_s & 0xFFFFFFFF,
                                                             info.size_bytes & 0xFFFFFFFF), lst.peer))
            if i >= lst.last_id:
                self._listing = lst = None
            else:
                lst.next_id += 1
        return out

    def _send_data(self) -> list[Out]:
        out: list[Out] = []
        s = self._sending
        info = (self.snapshot or [])[s.log_id]
        while s is not None and len(out) < self.data_packets_per_call:
            want = min(LOG_DATA_LEN, s.remaining)
            data = self.store.read(info.key, s.offset, want) if want else b""
            out.append(Out(mavlink.MAVLink_log_data_message(s.log_id, s.offset, len(data),
                                                            list(data.ljust(LOG_DATA_LEN, b"\0"))), s.peer))
            s.offset += len(data)
            s.remaining -= len(data)
            if len(data) < LOG_DATA_LEN or s.remaining == 0:
                self._sending = s = None
        return out
