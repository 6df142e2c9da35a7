"""Helpers of the end-to-end tests that start vehicle processes: ports, start/stop, a pymavlink ground station.

Loopback only; the instances come from each test (see its docstring).
"""
from __future__ import annotations

import fcntl
import math
import os
import signal
import socket
import subprocess
import tempfile
import time

from pymavlink import mavutil

from autopilot.frames import lla_to_ned

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def free_port(kind=socket.SOCK_DGRAM) -> int:
    s = socket.socket(socket.AF_INET, kind)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


#: cross-process instance reservations (flock: released when the holding process exits)
LOCK_DIR = os.path.join(tempfile.gettempdir(), "sitl-e2e-instances")
_HELD: dict = {}


def udp_free(*ports: int) -> bool:
    """True when every UDP port in ``ports`` can be bound on 127.0.0.1 now (a probe: see :func:`claim_instance`)."""
    for port in ports:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            try:
                s.bind(("127.0.0.1", port))
            except OSError:
                return False
    return True


_udp_free = udp_free


def claim_instance(k: int) -> bool:
    """Reserve vehicle instance ``k`` for this process (True), unless another process holds it or its ports are taken.

    Probing a port and binding it later races with a parallel worker probing the same instance (both see it free,
    the second vehicle then exits with "port already in use"); an exclusive ``flock`` on
    ``LOCK_DIR/<k>.lock`` does not.  The reservation is held until this process exits (each test process asks
    for a new instance per vehicle, so a range needs one instance per test that uses it).

    Parameters
    ----------
    k : int
        The instance (ports 14540+k, 14580+k, 18570+k on 127.0.0.1 must be free too).

    Returns
    -------
    bool
        True if this process now holds ``k`` (and did not hold it before).
    """
    if k in _HELD:
        return False
    os.makedirs(LOCK_DIR, exist_ok=True)
    fd = os.open(os.path.join(LOCK_DIR, f"{k}.lock"), os.O_RDWR | os.O_CREAT, 0o666)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        os.close(fd)
        return False
    if not all(_udp_free(p) for p in (14540 + k, 14580 + k, 18570 + k)):
        os.close(fd)                  # (closing releases the lock)
        return False
    _HELD[k] = fd
    return True


def reserve_instance(first: int, last: int) -> int | None:
    """The first instance of ``first..last`` (inclusive) that :func:`claim_instance` gets, None if none."""
    for k in range(first, last + 1):
        if claim_instance(k):
            return k
    return None


def hold_instance(k: int) -> bool:
    """True if this process holds the fixed instance ``k``: claimed now (:func:`claim_instance`) or before.

    For tests with one fixed instance that several tests of a module use one after the other (each vehicle is
    stopped before the next test starts it again).
    """
    return k in _HELD or claim_instance(k)


def release_instance(k: int) -> None:
    """Give back a reservation of :func:`claim_instance` held by this process (no-op if not held)."""
    fd = _HELD.pop(k, None)
    if fd is not None:
        os.close(fd)


def reserve_instances(first: int, last: int, count: int) -> int | None:
    """``count`` consecutive instances of ``first..last`` (a fleet's N..N+count-1) claimed together: N, or None.

    Parameters
    ----------
    first, last : int
        The test's instance range, inclusive.
    count : int
        How many consecutive instances (vehicle k of the fleet is instance N+k).

    Returns
    -------
    int or None
        The first instance N of the block (this process holds N..N+count-1), None if no block is free.
    """
    for n in range(first, last - count + 2):
        got = []
        for k in range(n, n + count):
            if not claim_instance(k):
                break
            got.append(k)
        if len(got) == count:
            return n
        for k in got:
            release_instance(k)
    return None


def start(cmd, log_path):
    log = open(log_path, "wb")
    try:
        return subprocess.Popen(cmd, cwd=ROOT, stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT,
                                start_new_session=True, env={**os.environ, "PYTHONPATH": ROOT})
    finally:
        log.close()


def stop(p) -> int | None:
    try:
        os.killpg(p.pid, signal.SIGINT)
    except ProcessLookupError:
        pass
    try:
        return p.wait(timeout=8)
    except subprocess.TimeoutExpired:
        os.killpg(p.pid, signal.SIGKILL)
        p.wait()
        return None


def text(path) -> str:
    try:
        with open(path, "rb") as f:
            return f.read().decode(errors="replace")
    except OSError:
        return ""


class Gcs:
    """pymavlink on the flight stack's API link (it sends to our port; we answer its address).

    Keeps the STATUSTEXTs (``texts``) and the ground truth the flight stack forwards (HIL_STATE_QUATERNION, once
    requested with :meth:`request_truth`): ``truth`` = (wall s, (n, e, d) m about the first sample, tilt deg),
    ``track`` all of them.  Call :meth:`pump` (or :meth:`command`) to keep receiving.
    """

    def __init__(self, port: int, target_system: int):
        self.target = target_system
        self.m = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=245)
        self.texts = []
        self.origin = None
        self.truth = None
        self.track = []
        self.m.message_hooks.append(self._hook)

    def _hook(self, conn, msg) -> None:
        typ = msg.get_type()
        if typ == "STATUSTEXT":
            self.texts.append(msg.text)
        elif typ == "HIL_STATE_QUATERNION":
            lla = (msg.lat * 1e-7, msg.lon * 1e-7, msg.alt * 1e-3)
            if self.origin is None:
                self.origin = lla
            ned = lla_to_ned(*lla, *self.origin)
            qw, qx, qy, qz = msg.attitude_quaternion
            tilt = math.degrees(math.acos(max(-1.0, min(1.0, 1.0 - 2.0 * (qx * qx + qy * qy)))))
            self.truth = (time.monotonic(), ned, tilt)
            self.track.append(self.truth)

    def request_truth(self, interval_us: int = 20000) -> int | None:
        """SET_MESSAGE_INTERVAL for HIL_STATE_QUATERNION (the simulator's truth, forwarded by the flight stack)."""
        return self.command(511, 115, interval_us)

    def pump(self, seconds: float) -> None:
        """Receive (and so track) for ``seconds`` of wall time."""
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.m.recv_match(blocking=True, timeout=0.02)

    def until(self, cond, timeout_s: float) -> bool:
        """Pump until ``cond()`` holds (True) or ``timeout_s`` passes (False)."""
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            if cond():
                return True
            self.pump(0.05)
        return cond()

    def track_text(self, every_s: float = 0.5) -> str:
        """The truth track, one line per ``every_s`` (for failure messages)."""
        out, last = [], -1e9
        t0 = self.track[0][0] if self.track else 0.0
        for t, (n, e, d), tilt in self.track:
            if t - last >= every_s:
                last = t
                out.append(f"{t - t0:6.2f} s  n {n:6.2f} e {e:6.2f} alt {-d:6.2f} tilt {tilt:5.1f}")
        return "\n".join(out[-60:]) + f"\nSTATUSTEXT: {self.texts}"

    def command(self, cmd, *params, timeout=2.0) -> int | None:
        p = list(params) + [0.0] * (7 - len(params))
        self.m.mav.command_long_send(self.target, 1, cmd, 0, *p)
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            ack = self.m.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.2)
            if ack is not None and ack.command == cmd:
                return ack.result
        return None


def wait_for(cond, timeout_s, step=0.05) -> bool:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(step)
    return False
