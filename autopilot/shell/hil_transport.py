"""Byte links between a simulator and a flight controller: serial/USB (pyserial), UDP and TCP URLs.

PX4's HITL link (``SYS_HITL=1`` on the board) is MAVLink over the board's USB/serial port or over UDP; both
sides of this project use the same links (shell: sockets and file descriptors live here, never in the core):

* ``serial:PATH:BAUD`` (``serial:/dev/ttyACM0:921600``): :class:`SerialLink`, pyserial, raw 8N1, no flow
  control, non-blocking.  An unplugged port (read/write error, hang-up) raises :class:`LinkDown`; the owner
  closes it and re-opens it every ``REOPEN_S`` until the device is back.
* ``udp:HOST:PORT``: :class:`UdpLink`.  The simulator (``server=True``) binds ``HOST:PORT`` and answers the
  address the flight controller last sent from; the flight controller (``server=False``) sends to ``HOST:PORT``
  from an ephemeral port (so it must speak first: it sends a HEARTBEAT every second).
* ``tcp:HOST:PORT``: the lockstep simulator link (``python -m sitl --sim-only``), parsed here and served by
  :mod:`sitl.hil_server` / :mod:`autopilot.shell.hil_client`.

:class:`LinkWatch` is the liveness rule both sides report with one line each: the link is lost after
``timeout_s`` without a received byte and back at the next one.
"""
from __future__ import annotations

import errno
import os
import socket
from dataclasses import dataclass
from enum import Enum

REOPEN_S = 0.5                 # wall s between two attempts to re-open a lost serial port
UDP_MAX = 65507


class LinkKind(Enum):
    """The transport of a simulator link."""
    TCP = "tcp"
    UDP = "udp"
    SERIAL = "serial"


class LinkSpecError(ValueError):
    """A link URL that cannot be used (one-line message naming the URL / port)."""


class LinkDown(OSError):
    """The link failed (serial port unplugged or closed, socket error); message names the port."""


@dataclass(frozen=True, slots=True)
class LinkSpec:
    """A parsed link URL.

    Attributes
    ----------
    kind : LinkKind
        Transport.
    host : str
        TCP/UDP host ('' for serial).
    port : int
        TCP/UDP port (0 for serial).
    path : str
        Serial device path ('' for TCP/UDP).
    baud : int
        Serial baud rate, bit/s (0 for TCP/UDP).
    """
    kind: LinkKind
    host: str = ""
    port: int = 0
    path: str = ""
    baud: int = 0

    def describe(self) -> str:
        """The URL again (``serial:/dev/ttyACM0:921600``, ``udp:127.0.0.1:14560``)."""
        if self.kind == LinkKind.SERIAL:
            return f"serial:{self.path}:{self.baud}"
        return f"{self.kind.value}:{self.host}:{self.port}"


def _standard_bauds() -> tuple[int, ...]:
    try:
        import serial
        return tuple(int(b) for b in serial.Serial.BAUDRATES if b > 0)
    except ImportError:                 # pyserial missing: the error comes when a serial port is opened
        return (9600, 19200, 38400, 57600, 115200, 230400, 460800, 500000, 576000, 921600, 1000000, 1500000,
                2000000, 3000000, 4000000)


def parse_link(text: str, option: str = "--hitl", kinds: tuple[LinkKind, ...] = (LinkKind.SERIAL, LinkKind.UDP)
               ) -> LinkSpec:
    """Parse ``serial:PATH:BAUD``, ``udp:HOST:PORT`` or ``tcp:HOST:PORT``.

    Parameters
    ----------
    text : str
        The URL.
    option : str
        The command-line option, for the error message.
    kinds : tuple of LinkKind
        The transports this option accepts.

    Returns
    -------
    LinkSpec

    Raises
    ------
    LinkSpecError
        Unknown scheme, bad port, bad or non-standard baud rate (one line naming the URL).
    """
    scheme, sep, rest = text.strip().partition(":")
    try:
        kind = LinkKind(scheme)
    except ValueError:
        kind = None
    if not sep or kind is None or kind not in kinds:
        names = " or ".join({LinkKind.SERIAL: "serial:PATH:BAUD", LinkKind.UDP: "udp:HOST:PORT",
                             LinkKind.TCP: "tcp:HOST:PORT"}[k] for k in kinds)
        raise LinkSpecError(f"{option} {text!r}: expected {names}")
    rest = rest[2:] if rest.startswith("//") else rest
    head, sep, tail = rest.rpartition(":")
    if kind == LinkKind.SERIAL:
        if not sep or not head or not tail.isdigit():
            raise LinkSpecError(f"{option} {text!r}: expected serial:PATH:BAUD (e.g. serial:/dev/ttyACM0:921600)")
        baud = int(tail)
        if baud not in _standard_bauds():
            raise LinkSpecError(f"{option} {text!r}: serial port {head}: baud rate {baud} is not a standard rate "
                                f"(e.g. 57600, 115200, 921600)")
        return LinkSpec(kind, path=head, baud=baud)
    try:
        port = int(tail)
        if not sep or not head or not 0 < port < 65536:
            raise ValueError
    except ValueError:
        raise LinkSpecError(f"{option} {text!r}: expected {kind.value}:HOST:PORT") from None
    return LinkSpec(kind, host=head, port=port)


class SerialLink:
    """A serial/USB port (pyserial): raw 8N1, no flow control, non-blocking reads and writes.

    Parameters
    ----------
    spec : LinkSpec
        ``serial:PATH:BAUD``.
    """

    def __init__(self, spec: LinkSpec):
        self.spec = spec
        self.port = None
        self.dropped_bytes = 0

    def open(self) -> None:
        """Open the port.

        Raises
        ------
        LinkDown
            The port cannot be opened (missing device, no permission, not a tty); the message names it.
        """
        try:
            import serial
        except ImportError:
            raise LinkDown(f"serial port {self.spec.path}: pyserial is not installed") from None
        try:
            self.port = serial.Serial(self.spec.path, self.spec.baud, timeout=0, write_timeout=0,
                                      rtscts=False, xonxoff=False, dsrdtr=False)
        except (serial.SerialException, OSError, ValueError) as e:
            self.port = None
            why = os.strerror(e.args[0]) if e.args and isinstance(e.args[0], int) else str(e)
            raise LinkDown(f"serial port {self.spec.path}: cannot open at {self.spec.baud} baud: {why}") from None

    @property
    def is_open(self) -> bool:
        """True while the port is open."""
        return self.port is not None

    def fileno(self) -> int | None:
        """The file descriptor to ``select`` on, or None when closed."""
        return self.port.fileno() if self.port is not None else None

    def read(self) -> bytes:
        """Whatever arrived (``b''`` for nothing).

        Raises
        ------
        LinkDown
            The device went away (hang-up, read error).
        """
        if self.port is None:
            return b""
        import serial
        try:
            return self.port.read(1 << 16)
        except (serial.SerialException, OSError) as e:
            raise LinkDown(f"serial port {self.spec.path}: {e}") from None

    def write(self, data: bytes) -> None:
        """Send ``data``; what the port cannot take now is dropped (counted in ``dropped_bytes``).

        Raises
        ------
        LinkDown
            The device went away.
        """
        if self.port is None:
            return
        fd = self.port.fileno()
        try:
            n = os.write(fd, data)
        except BlockingIOError:
            n = 0
        except OSError as e:
            if e.errno in (errno.EAGAIN, errno.EWOULDBLOCK):
                n = 0
            else:
                raise LinkDown(f"serial port {self.spec.path}: {e.strerror or e}") from None
        self.dropped_bytes += len(data) - n

    def close(self) -> None:
        """Close the port (it may be re-opened with :meth:`open`)."""
        if self.port is not None:
            try:
                self.port.close()
            except OSError:
                pass
            self.port = None


class UdpLink:
    """A UDP link: the server binds and answers its last peer, the client sends to a fixed address.

    Parameters
    ----------
    spec : LinkSpec
        ``udp:HOST:PORT``.
    server : bool
        Bind ``HOST:PORT`` (the simulator) instead of sending to it (the flight controller).
    """

    def __init__(self, spec: LinkSpec, server: bool):
        self.spec = spec
        self.server = server
        self.sock = None
        self.peer = None if server else (spec.host, spec.port)
        self.dropped_bytes = 0

    def open(self) -> None:
        """Create (and for the server bind) the socket.

        Raises
        ------
        LinkDown
            The address cannot be bound (in use, not local); the message names it.
        """
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            s.bind((self.spec.host, self.spec.port) if self.server else ("0.0.0.0", 0))
        except OSError as e:
            s.close()
            raise LinkDown(f"udp {self.spec.host}:{self.spec.port}: cannot bind: {e.strerror or e}") from None
        s.setblocking(False)
        self.sock = s

    @property
    def is_open(self) -> bool:
        """True while the socket exists."""
        return self.sock is not None

    def fileno(self) -> int | None:
        """The file descriptor to ``select`` on, or None when closed."""
        return self.sock.fileno() if self.sock is not None else None

    def read(self) -> bytes:
        """All datagrams waiting, concatenated (MAVLink frames never span datagrams)."""
        out = []
        while self.sock is not None:
            try:
                data, addr = self.sock.recvfrom(UDP_MAX)
            except (BlockingIOError, InterruptedError):
                break
            except OSError as e:
                if e.errno in (errno.ECONNREFUSED, errno.EAGAIN):      # ICMP from an earlier send: ignore
                    break
                raise LinkDown(f"udp {self.spec.host}:{self.spec.port}: {e.strerror or e}") from None
            if self.server:
                self.peer = addr
            out.append(data)
        return b"".join(out)

    def write(self, data: bytes) -> None:
        """Send ``data`` to the peer (nothing before the server has heard from one); a full buffer drops it."""
        if self.sock is None or self.peer is None:
            return
        try:
            self.sock.sendto(data, self.peer)
        except (BlockingIOError, InterruptedError, ConnectionRefusedError):
            self.dropped_bytes += len(data)
        except OSError as e:
            if e.errno in (errno.EAGAIN, errno.ECONNREFUSED, errno.ENOBUFS):
                self.dropped_bytes += len(data)
            else:
                raise LinkDown(f"udp {self.spec.host}:{self.spec.port}: {e.strerror or e}") from None

    def close(self) -> None:
        """Close the socket."""
        if self.sock is not None:
            self.sock.close()
            self.sock = None


def open_link(spec: LinkSpec, *, server: bool):
    """An unopened :class:`SerialLink` or :class:`UdpLink` for ``spec`` (call ``open()``).

    Parameters
    ----------
    spec : LinkSpec
        A serial or UDP link.
    server : bool
        The simulator's side (UDP: bind and answer the peer).

    Returns
    -------
    SerialLink or UdpLink
    """
    if spec.kind == LinkKind.SERIAL:
        return SerialLink(spec)
    if spec.kind == LinkKind.UDP:
        return UdpLink(spec, server)
    raise LinkSpecError(f"{spec.describe()}: the tcp link is the lockstep simulator link (python -m sitl --sim-only)")


class LinkWatch:
    """Liveness of a link from the wall times bytes arrive (pure: times in, transitions out).

    Parameters
    ----------
    timeout_s : float
        The link is lost after this long (wall s) without a received message.
    """

    def __init__(self, timeout_s: float):
        self.timeout_s = timeout_s
        self.last_rx = None
        self.up = False
        self.ever_up = False

    def on_rx(self, wall_s: float) -> bool:
        """A message arrived at ``wall_s``; True if the link was down (it is back, or up the first time)."""
        self.last_rx = wall_s
        was = self.up
        self.up = True
        self.ever_up = True
        return not was

    def check(self, wall_s: float) -> bool:
        """True once, when the link has just been lost (``timeout_s`` without a message)."""
        if self.up and self.last_rx is not None and wall_s - self.last_rx > self.timeout_s:
            self.up = False
            return True
        return False

    def silence_s(self, wall_s: float) -> float:
        """Wall seconds since the last message (infinite before the first one)."""
        return float("inf") if self.last_rx is None else wall_s - self.last_rx
