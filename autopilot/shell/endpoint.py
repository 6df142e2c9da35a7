"""UDP MAVLink links with PX4's SITL layout (thin shell: sockets only).

Each :class:`UdpLink` binds one local port, sends to a default remote, learns every peer that writes
to it and answers it at its own address (PX4 does the same), expiring silent peers after 10 s.
Received datagrams go through one :class:`~autopilot.mavlink.codec.Parser` per peer, so garbage from
one sender never disturbs another.  Only loopback by default.
"""
from __future__ import annotations

import errno
import socket
import time

from autopilot.mavlink.codec import Parser

PEER_TIMEOUT_S = 10.0


class UdpLink:
    def __init__(self, name: str, bind: tuple[str, int], default_remote: tuple[str, int] | None):
        self.name = name
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 1 << 20)
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        except OSError:
            pass
        self.sock.bind(bind)
        self.sock.setblocking(False)
        self.default_remote = default_remote
        self.peers: dict[tuple[str, int], float] = {}
        self.parsers: dict[tuple[str, int], Parser] = {}
        self.rx_datagrams = 0
        self.tx_datagrams = 0
        self.send_errors = 0

    def fileno(self) -> int:
        return self.sock.fileno()

    def receive(self, now_wall: float, max_datagrams: int = 256):
        """Yield (addr, msg, raw_frame_bytes) for every message received since the last call."""
        for _ in range(max_datagrams):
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
            self.peers[addr] = now_wall
            p = self.parsers.get(addr)
            if p is None:
                p = self.parsers[addr] = Parser()
            for msg in p.feed(data):
                yield addr, msg, data

    def targets(self, now_wall: float):
        for a, t in list(self.peers.items()):
            if now_wall - t > PEER_TIMEOUT_S:
                del self.peers[a]
                self.parsers.pop(a, None)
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

    def dropped(self) -> int:
        return sum(p.stats.dropped for p in self.parsers.values()) if self.parsers else 0

    def close(self) -> None:
        self.sock.close()


class TlogWriter:
    """A QGroundControl-style telemetry log: each frame preceded by a big-endian uint64 of unix time in us."""

    def __init__(self, path: str):
        self.f = open(path, "ab")

    def write(self, frame: bytes, wall_unix_s: float | None = None) -> None:
        t = int((time.time() if wall_unix_s is None else wall_unix_s) * 1e6)
        self.f.write(t.to_bytes(8, "big") + frame)

    def close(self) -> None:
        self.f.close()
