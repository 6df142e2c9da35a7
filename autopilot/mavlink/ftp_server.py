"""MAVLink FTP server (FILE_TRANSFER_PROTOCOL), vehicle side, sans-I/O, with PX4's semantics.

``FtpServer(files, sysid, compid).handle(msg, now_s, peer) -> list[Out]`` answers one request;
``poll(now_s)`` streams the rest of a burst read and closes idle sessions.  Files are reached only
through the injected :class:`~autopilot.mavlink.ftp_payload.FileAccess` port (None: no file system,
every path is FileNotFound).  Behaviour, after PX4's ``mavlink_ftp.cpp``:

* requests addressed to our sysid/compid or 0 are served; ACK/NAK frames from others are ignored;
  the reply carries ``seq + 1``, ``req_opcode`` = the request's opcode, and is addressed to the sender;
* a request repeated byte for byte by the same sender (its reply was lost) gets the same reply again,
  without being executed twice;
* ``size`` > 239 -> NAK InvalidDataSize; an unknown opcode -> NAK UnknownCommand; None -> ACK;
* sessions: at most ``max_sessions`` open files (NoSessionsAvailable beyond), ids 0.. lowest free;
  Read/Write/Burst/Terminate on a session that is not open -> InvalidSession; a session idle for
  ``session_timeout_s`` (PX4: 10 s) is closed by :meth:`poll`; ResetSessions closes all;
* OpenFileRO / OpenFileWO / CreateFile ACK ``size`` 4, data = the file size (u32) at open;
* ReadFile: offset at or past the end -> NAK EOF, else up to 239 bytes (the request's ``size`` if
  1..239) from ``offset``; WriteFile ACKs the byte count (u32);
* BurstReadFile: no ACK of its own; ACK packets of data with consecutive ``seq`` from the request's
  ``seq + 1``, ``burst_complete`` 1 on the packet that completes ``burst_chunk_bytes`` (the client
  asks again from there), a NAK EOF after the last byte of the file; ``burst_packets_per_call``
  packets per :meth:`handle` / :meth:`poll`;
* ListDirectory: entries from index ``offset`` (``F<name>\\t<size>``, ``D<name>``, NUL-terminated) as
  many as fit; ``offset`` at or past the end (an empty directory included) -> NAK EOF;
* CalcFileCRC32: PX4's CRC-32 of the whole file, u32: NuttX ``crc32part(data, len, 0)``, the reflected
  0xEDB88320 polynomial without zlib's pre/post inversion (``zlib.crc32(data, 0xFFFFFFFF) ^ 0xFFFFFFFF``;
  MAVSDK's ``are_files_identical`` compares with this one); Rename takes two NUL-separated paths;
  TruncateFile truncates the path to ``offset`` bytes;
* a refusal of the port (:class:`~autopilot.mavlink.ftp_payload.FtpFault`) becomes its NAK (the
  sandbox refuses ``..`` and links out of the root with FileProtected, missing paths FileNotFound).
"""
from __future__ import annotations

import struct
import zlib
from collections import OrderedDict
from dataclasses import dataclass
from typing import Any, Hashable

from pymavlink.dialects.v20 import common as mavlink

from autopilot.mavlink.ftp_payload import (MAX_DATA, DirEntry, EntryKind, FileAccess, FtpError, FtpFault,
                                           FtpOpcode as Op, OpenMode, Payload)
from autopilot.mavlink.outbox import Out

_U32 = struct.Struct("<I")
_REPLY_CACHE_PEERS = 8
_CRC_CHUNK = 4096
_OPEN_MODES = {Op.OPEN_FILE_RO: OpenMode.READ, Op.OPEN_FILE_WO: OpenMode.WRITE, Op.CREATE_FILE: OpenMode.CREATE}


class _NoFiles:
    """A port without files: every operation is FileNotFound."""

    def __getattr__(self, name):
        def refuse(*args, **kwargs):
            raise FtpFault(FtpError.FILE_NOT_FOUND)
        return refuse


@dataclass
class _Session:
    handle: Any
    size: int
    mode: OpenMode
    last_s: float


@dataclass
class _Burst:
    session: int
    offset: int
    seq: int
    peer: Hashable
    target: tuple[int, int]
    sent_bytes: int = 0


class FtpServer:
    """The MAVLink FTP server of one vehicle (all links share it, as PX4's sessions are per instance).

    Parameters
    ----------
    files : FileAccess or None
        The file-access port (None: no files).
    sysid, compid : int
        Our identity; requests for other targets are ignored.
    max_sessions : int
        Open files at most at once.
    session_timeout_s : float
        Wall seconds without a request after which :meth:`poll` closes a session.
    burst_chunk_bytes : int
        Bytes per burst before ``burst_complete`` (PX4: ~35000).
    burst_packets_per_call : int
        Burst packets per :meth:`handle` / :meth:`poll` call (pacing).
    """

    def __init__(self, files: FileAccess | None, sysid: int = 1, compid: int = 1, *, max_sessions: int = 2,
                 session_timeout_s: float = 10.0, burst_chunk_bytes: int = 35000, burst_packets_per_call: int = 32):
        self.files = files if files is not None else _NoFiles()
        self.sysid, self.compid = sysid, compid
        self.max_sessions = max_sessions
        self.session_timeout_s = session_timeout_s
        self.burst_chunk_bytes = burst_chunk_bytes
        self.burst_packets_per_call = burst_packets_per_call
        self.sessions: dict[int, _Session] = {}
        self._burst: _Burst | None = None
        self._replies: OrderedDict = OrderedDict()      # sender -> (request bytes, replies)
        self.errors = 0

    # ------------------------------------------------------------------ entry points
    def handle(self, msg, now_s: float, peer: Hashable = None) -> list[Out]:
        """Answer one FILE_TRANSFER_PROTOCOL message (see the module docstring).

        Parameters
        ----------
        msg : pymavlink message
            A decoded FILE_TRANSFER_PROTOCOL message.
        now_s : float
            Wall-clock time, s (session inactivity).
        peer : hashable
            Opaque return address of the sender.

        Returns
        -------
        list of Out
            The reply (or the first burst packets), to ``peer``; nothing for frames not for us.
        """
        if msg.target_system not in (self.sysid, 0) or msg.target_component not in (self.compid, 0):
            return []
        raw = bytes(msg.payload)
        req = Payload.decode(raw)
        if req.opcode in (Op.ACK, Op.NAK):
            return []
        target = (msg.get_srcSystem(), msg.get_srcComponent())
        key = (peer, target)
        cached = self._replies.get(key)
        if cached is not None and cached[0] == raw and req.opcode != Op.BURST_READ_FILE:
            return cached[1]
        try:
            replies = self._dispatch(req, now_s, peer, target)
        except Exception:          # a port bug must never take the link down
            self.errors += 1
            replies = [self._nak(req, FtpFault(FtpError.FAIL))]
        outs = [Out(self._message(p, target), peer) for p in replies]
        self._replies[key] = (raw, outs)
        self._replies.move_to_end(key)
        while len(self._replies) > _REPLY_CACHE_PEERS:
            self._replies.popitem(last=False)
        return outs

    def poll(self, now_s: float) -> list[Out]:
        """The next packets of a running burst; sessions idle for ``session_timeout_s`` are closed.

        Parameters
        ----------
        now_s : float
            Wall-clock time, s.

        Returns
        -------
        list of Out
            Burst packets (none when no burst runs).
        """
        for sid in [s for s, ses in self.sessions.items() if now_s - ses.last_s > self.session_timeout_s]:
            self._close(sid)
        b = self._burst
        if b is None:
            return []
        return [Out(self._message(p, b.target), b.peer) for p in self._stream(now_s)]

    def reset(self) -> None:
        """Close every session (ResetSessions; also for the shell's shutdown)."""
        for sid in list(self.sessions):
            self._close(sid)

    # ------------------------------------------------------------------ replies
    def _message(self, p: Payload, target):
        return mavlink.MAVLink_file_transfer_protocol_message(0, target[0], target[1], p.encode())

    @staticmethod
    def _ack(req: Payload, data: bytes = b"", **fields) -> Payload:
        return Payload(seq=(req.seq + 1) & 0xFFFF, session=fields.get("session", req.session), opcode=Op.ACK,
                       size=len(data), req_opcode=req.opcode, offset=req.offset, data=data)

    @staticmethod
    def _nak(req: Payload, fault: FtpFault) -> Payload:
        data = bytes([fault.error]) + (bytes([fault.errno]) if fault.error == FtpError.FAIL_ERRNO else b"")
        return Payload(seq=(req.seq + 1) & 0xFFFF, session=req.session, opcode=Op.NAK, size=len(data),
                       req_opcode=req.opcode, offset=req.offset, data=data)

    # ------------------------------------------------------------------ operations
    def _dispatch(self, req: Payload, now_s: float, peer, target) -> list[Payload]:
        if req.size > MAX_DATA:
            return [self._nak(req, FtpFault(FtpError.INVALID_DATA_SIZE))]
        try:
            op = Op(req.opcode)
        except ValueError:
            return [self._nak(req, FtpFault(FtpError.UNKNOWN_COMMAND))]
        try:
            if op == Op.BURST_READ_FILE:
                self._start_burst(req, now_s, peer, target)
                return self._stream(now_s)
            return [self._run(op, req, now_s)]
        except FtpFault as fault:
            return [self._nak(req, fault)]

    def _run(self, op: Op, req: Payload, now_s: float) -> Payload:
        """One request other than a burst read: its ACK (raises FtpFault for a NAK)."""
        f = self.files
        if op == Op.NONE:
            return self._ack(req)
        if op == Op.TERMINATE_SESSION:
            self._session(req.session, now_s)
            self._close(req.session)
            return self._ack(req)
        if op == Op.RESET_SESSIONS:
            self.reset()
            return self._ack(req)
        if op == Op.LIST_DIRECTORY:
            return self._ack(req, self._list(req))
        if op in _OPEN_MODES:
            return self._open(req, _OPEN_MODES[op], now_s)
        if op == Op.READ_FILE:
            ses = self._session(req.session, now_s)
            if req.offset >= ses.size:
                raise FtpFault(FtpError.EOF)
            count = req.size if 0 < req.size <= MAX_DATA else MAX_DATA
            return self._ack(req, f.read(ses.handle, req.offset, count))
        if op == Op.WRITE_FILE:
            ses = self._session(req.session, now_s)
            if ses.mode == OpenMode.READ:
                raise FtpFault(FtpError.INVALID_SESSION)
            n = f.write(ses.handle, req.offset, req.data[:req.size])
            ses.size = max(ses.size, req.offset + n)
            return self._ack(req, _U32.pack(n))
        if op == Op.REMOVE_FILE:
            f.remove_file(req.path())
        elif op == Op.CREATE_DIRECTORY:
            f.make_dir(req.path())
        elif op == Op.REMOVE_DIRECTORY:
            f.remove_dir(req.path())
        elif op == Op.TRUNCATE_FILE:
            f.truncate(req.path(), req.offset)
        elif op == Op.RENAME:
            src, dst = req.two_paths()
            if dst is None:
                raise FtpFault(FtpError.FAIL_ERRNO, 22)        # EINVAL, as PX4
            f.rename(src, dst)
        elif op == Op.CALC_FILE_CRC32:
            return self._ack(req, _U32.pack(self._crc32(req.path())))
        else:
            raise FtpFault(FtpError.UNKNOWN_COMMAND)
        return self._ack(req)

    def _session(self, sid: int, now_s: float) -> _Session:
        ses = self.sessions.get(sid)
        if ses is None:
            raise FtpFault(FtpError.INVALID_SESSION)
        ses.last_s = now_s
        return ses

    def _close(self, sid: int) -> None:
        ses = self.sessions.pop(sid, None)
        if self._burst is not None and self._burst.session == sid:
            self._burst = None
        if ses is not None:
            try:
                self.files.close(ses.handle)
            except Exception:
                self.errors += 1

    def _open(self, req: Payload, mode: OpenMode, now_s: float) -> Payload:
        free = [i for i in range(self.max_sessions) if i not in self.sessions]
        if not free:
            raise FtpFault(FtpError.NO_SESSIONS_AVAILABLE)
        handle, size = self.files.open(req.path(), mode)
        self.sessions[free[0]] = _Session(handle, int(size), mode, now_s)
        return self._ack(req, _U32.pack(int(size) & 0xFFFFFFFF), session=free[0])

    def _list(self, req: Payload) -> bytes:
        entries: list[DirEntry] = self.files.list_dir(req.path())
        if req.offset >= len(entries):
            raise FtpFault(FtpError.EOF)
        out = bytearray()
        for e in entries[req.offset:]:
            text = f"{e.name}\t{e.size_bytes}" if e.kind == EntryKind.FILE else e.name
            item = e.kind.value.encode() + text.encode("utf-8", "replace") + b"\0"
            if len(out) + len(item) > MAX_DATA:
                break
            out += item
        return bytes(out)

    def _crc32(self, path: str) -> int:
        handle, size = self.files.open(path, OpenMode.READ)
        crc, offset = 0xFFFFFFFF, 0          # zlib's register: PX4's crc32part(..., 0) = zlib.crc32(d, ~0) ^ ~0
        try:
            while True:
                chunk = self.files.read(handle, offset, _CRC_CHUNK)
                if not chunk:
                    break
                crc = zlib.crc32(chunk, crc)
                offset += len(chunk)
        finally:
            self.files.close(handle)
        return (crc ^ 0xFFFFFFFF) & 0xFFFFFFFF

    # ------------------------------------------------------------------ burst read
    def _start_burst(self, req: Payload, now_s: float, peer, target) -> None:
        self._session(req.session, now_s)
        self._burst = _Burst(req.session, req.offset, (req.seq + 1) & 0xFFFF, peer, target)

    def _stream(self, now_s: float) -> list[Payload]:
        """Up to ``burst_packets_per_call`` packets of the running burst."""
        out: list[Payload] = []
        while self._burst is not None and len(out) < self.burst_packets_per_call:
            b = self._burst
            ses = self.sessions.get(b.session)
            if ses is None:
                self._burst = None
                break
            ses.last_s = now_s
            p = Payload(seq=b.seq, session=b.session, opcode=Op.ACK, req_opcode=Op.BURST_READ_FILE, offset=b.offset)
            b.seq = (b.seq + 1) & 0xFFFF
            try:
                data = self.files.read(ses.handle, b.offset, MAX_DATA) if b.offset < ses.size else b""
            except FtpFault as fault:
                data, p.opcode = b"", Op.NAK
                p.data = bytes([fault.error, fault.errno])[:2 if fault.error == FtpError.FAIL_ERRNO else 1]
            if p.opcode == Op.NAK or not data:
                if p.opcode == Op.ACK:
                    p.opcode, p.data = Op.NAK, bytes([FtpError.EOF])
                p.size = len(p.data)
                self._burst = None
            else:
                p.data, p.size = data, len(data)
                b.offset += len(data)
                b.sent_bytes += len(data)
                if b.sent_bytes >= self.burst_chunk_bytes:
                    p.burst_complete = 1
                    self._burst = None
            out.append(p)
        return out
