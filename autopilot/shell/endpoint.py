"""UDP MAVLink links with PX4's SITL layout (thin shell: sockets only).

Each :class:`UdpLink` binds one local port (exclusively: no ``SO_REUSEADDR``, so a second vehicle on the
same ports fails at once with :class:`PortInUseError`), sends to a default remote, learns every peer that
writes to it and answers it at its own address (PX4 does the same), expiring silent peers after 10 s.
Received datagrams go through one :class:`~autopilot.mavlink.codec.Parser` per peer, so garbage from
one sender never disturbs another.  Only loopback by default.

Bounds (issue 12): at most :data:`MAX_PEERS` learned peers (and parsers) per link, the least recently
heard one is forgotten first; at most ``max_datagrams`` (256) datagrams per :meth:`UdpLink.receive`;
kernel buffers 1 MiB each way; a datagram parser keeps no state between datagrams; a tlog stops at
:data:`TLOG_MAX_BYTES` (frames after that are counted, not written).
"""
from __future__ import annotations

import errno
import socket
import time
from dataclasses import fields

from autopilot.mavlink.codec import Parser, ParserStats

PEER_TIMEOUT_S = 10.0
MAX_PEERS = 16                    # learned peers per link (MAVSDK, QGC, MAVProxy instances...)
TLOG_MAX_BYTES = 1 << 30          # 1 GiB of tlog per flight (about 12 h of default telemetry)


class PortInUseError(OSError):
    """A local port another process already holds.  ``str()`` is one line, e.g.
    ``UDP port 18573 (GCS link) already in use``.

    Parameters
    ----------
    proto : str
        ``"UDP"`` or ``"TCP"``.
    port : int
        The local port.
    role : str
        What the port is for (``"GCS link"``, ``"API link"``, ``"simulator link"``, ``"zenoh"``).
    """

    def __init__(self, proto: str, port: int, role: str):
        super().__init__(errno.EADDRINUSE, f"{proto} port {port} ({role}) already in use")
        self.proto, self.port, self.role = proto, port, role

    def __str__(self) -> str:
        return self.strerror


class PeerTable:
    """Peers learned from incoming datagrams (sans-I/O): address -> wall time last heard, bounded.

    Parameters
    ----------
    max_peers : int
        Most peers kept; a new peer beyond it replaces the least recently heard one.
    timeout_s : float
        A peer silent for longer than this (wall s) is forgotten.
    """

    def __init__(self, max_peers: int = MAX_PEERS, timeout_s: float = PEER_TIMEOUT_S):
        self.max_peers = max_peers
        self.timeout_s = timeout_s
        self.last_heard: dict[tuple[str, int], float] = {}   # least recently heard first
        self.evicted = 0

    def heard(self, addr: tuple[str, int], now_wall: float) -> list[tuple[str, int]]:
        """Note a datagram from ``addr`` at wall time ``now_wall`` (s).

        Returns
        -------
        list of tuple
            The addresses forgotten to make room (expired or least recently heard).
        """
        gone = []
        if self.last_heard.pop(addr, None) is None and len(self.last_heard) >= self.max_peers:
            gone = self.expire(now_wall)
            while len(self.last_heard) >= self.max_peers:
                oldest = next(iter(self.last_heard))
                del self.last_heard[oldest]
                gone.append(oldest)
                self.evicted += 1
        self.last_heard[addr] = now_wall
        return gone

    def expire(self, now_wall: float) -> list[tuple[str, int]]:
        """Forget the peers silent for longer than ``timeout_s`` at wall time ``now_wall`` (s); returns them."""
        gone = [a for a, t in self.last_heard.items() if now_wall - t > self.timeout_s]
        for a in gone:
            del self.last_heard[a]
        return gone

    def __len__(self) -> int:
        return len(self.last_heard)

    def __contains__(self, addr) -> bool:
        return addr in self.last_heard


class UdpLink:
    """One MAVLink UDP link: a local port, a default remote and the peers that write to it.

    Parameters
    ----------
    name : str
        Link name (``"gcs"``, ``"api"``).
    bind : tuple of (str, int)
        Local address and port.
    default_remote : tuple of (str, int) or None
        Where to send with no peer known (PX4 ``mavlink start -o``/``-t``).
    role : str, optional
        Name of the port in errors (default: ``"<NAME> link"``).

    Raises
    ------
    PortInUseError
        If the local port is already taken.
    """

    def __init__(self, name: str, bind: tuple[str, int], default_remote: tuple[str, int] | None,
                 role: str | None = None):
        self.name = name
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 1 << 20)
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        except OSError:
            pass
        try:
            self.sock.bind(bind)
        except OSError as e:
            self.sock.close()
            if e.errno == errno.EADDRINUSE:
                raise PortInUseError("UDP", bind[1], role or f"{name.upper()} link") from None
            raise
        self.sock.setblocking(False)
        self.default_remote = default_remote
        self.peer_table = PeerTable()
        self.peers = self.peer_table.last_heard
        self.parsers: dict[tuple[str, int], Parser] = {}   # one per peer in peer_table (same bound)
        self.retired_stats = ParserStats()                 # counters of the parsers of forgotten peers
        self.rx_datagrams = 0
        self.tx_datagrams = 0
        self.send_errors = 0

    def fileno(self) -> int:
        return self.sock.fileno()

    def receive(self, now_wall: float, max_datagrams: int = 256, budget_s: float | None = None):
        """Yield (addr, msg, raw_frame_bytes) for the messages received since the last call.

        Parameters
        ----------
        now_wall : float
            Wall clock, s (peer bookkeeping).
        max_datagrams : int
            Most datagrams read in this call.
        budget_s : float or None
            Stop reading new datagrams once this much wall time (``time.monotonic()``, s) has passed
            since the call, handling of the yielded messages included (the rest waits in the kernel
            buffer), so a flood cannot hold off the heartbeats.  None: no time limit.
        """
        deadline = None if budget_s is None else time.monotonic() + budget_s
        for _ in range(max_datagrams):
            if deadline is not None and time.monotonic() > deadline:
                return
            try:
                data, addr = self.sock.recvfrom(65535)
            except BlockingIOError:
                return
            except OSError as e:
                if e.errno in (errno.ECONNREFUSED, errno.EAGAIN):
                    continue
                return
            self.rx_datagrams += 1
            addr = (addr[0], addr[1])
            for gone in self.peer_table.heard(addr, now_wall):
                self._forget(gone)
            p = self.parsers.get(addr)
            if p is None:
                p = self.parsers[addr] = Parser()
            for msg in p.feed(data):
                yield addr, msg, data

    def targets(self, now_wall: float):
        for a in self.peer_table.expire(now_wall):
            self._forget(a)
        out = set(self.peers)
        if self.default_remote is not None:
            out.add(self.default_remote)
        return out

    def send(self, data: bytes, addr) -> None:
        try:
            self.sock.sendto(data, addr)
            self.tx_datagrams += 1
        except OSError:
            self.send_errors += 1

    def _forget(self, addr) -> None:
        p = self.parsers.pop(addr, None)
        if p is not None:
            _add_stats(self.retired_stats, p.stats)

    def parser_stats(self) -> ParserStats:
        """The counters of every parser this link has had (current peers and forgotten ones), summed.

        Returns
        -------
        ParserStats
            A new object; frames, drops per reason, garbage bytes since the link was opened.
        """
        total = ParserStats()
        _add_stats(total, self.retired_stats)
        for p in self.parsers.values():
            _add_stats(total, p.stats)
        return total

    def dropped(self) -> int:
        return sum(p.stats.dropped for p in self.parsers.values()) if self.parsers else 0

    def close(self) -> None:
        self.sock.close()


def _add_stats(into: ParserStats, other: ParserStats) -> None:
    for f in fields(ParserStats):
        setattr(into, f.name, getattr(into, f.name) + getattr(other, f.name))


class TlogWriter:
    """A QGroundControl-style telemetry log: each frame preceded by a big-endian uint64 of unix time in us.

    Bounded: a 64 KiB write buffer in memory, at most ``max_bytes`` on disk (later frames are counted
    in ``dropped`` and not written).
    """

    def __init__(self, path: str, max_bytes: int = TLOG_MAX_BYTES):
        self.f = open(path, "ab", buffering=1 << 16)
        self.max_bytes = max_bytes
        self.written = self.f.tell()
        self.dropped = 0

    def write(self, frame: bytes, wall_unix_s: float | None = None) -> None:
        if self.written + 8 + len(frame) > self.max_bytes:
            self.dropped += 1
            return
        t = int((time.time() if wall_unix_s is None else wall_unix_s) * 1e6)
        self.f.write(t.to_bytes(8, "big") + frame)
        self.written += 8 + len(frame)

    def close(self) -> None:
        self.f.close()
