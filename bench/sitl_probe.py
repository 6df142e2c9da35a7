"""Helpers for benches that run ``python -m sitl`` as a child process and watch it over loopback.

* :class:`VehicleProcess` starts ``python -m sitl --no-zenoh --instance N --gcs-target ... --api-target ...``
  (always loopback targets the bench bound), stops it with SIGINT and reads its log (the ``link:``
  counters line :meth:`LinkService.summary` writes at shutdown) and its resident memory.
* :class:`HeartbeatWatcher` binds the two target ports and times every HEARTBEAT of the vehicle with the
  kernel's receive timestamp (``SO_TIMESTAMPNS``), so the bench's own scheduling does not widen the gaps.
* :func:`machine` describes the host (nproc, CPU model, load average).

Used by ``bench/fuzz_mavlink.py``, ``bench/soak.py`` and ``tests/e2e/test_fuzz.py``.
"""
from __future__ import annotations

import contextlib
import os
import re
import select
import signal
import socket
import struct
import subprocess
import sys
import threading
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
HEARTBEAT_LIMIT_S = 1.5
_SO_TIMESTAMPNS = getattr(socket, "SO_TIMESTAMPNS", 35)


def machine() -> str:
    """``nproc 2, AMD EPYC, load 1.0 2.0 2.6``: the host the figures were measured on."""
    model = "unknown CPU"
    with contextlib.suppress(OSError):
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    model = line.split(":", 1)[1].strip()
                    break
    load = " ".join(f"{x:.2f}" for x in os.getloadavg())
    return f"nproc {os.cpu_count()}, {model}, load average {load}"


def udp_free(port: int) -> bool:
    """True if UDP ``127.0.0.1:port`` can be bound now."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


def free_udp_port() -> int:
    """A UDP port on 127.0.0.1 that was free a moment ago (for a client that binds it itself, e.g. MAVSDK)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def vehicle_ports(instance: int) -> tuple[int, int]:
    """The (GCS, API) ports vehicle ``instance`` binds: 18570+N and 14580+N."""
    return 18570 + instance, 14580 + instance


class HeartbeatWatcher:
    """Receives on two loopback sockets (the vehicle's GCS and API targets) and times its heartbeats.

    Parameters
    ----------
    sysid : int
        The vehicle's system id (component 1).
    names : tuple of str
        The links to watch (default both, ``"gcs"`` and ``"api"``).

    Attributes
    ----------
    ports : dict of str to int
        Local port per link name (``"gcs"``, ``"api"``): pass them as ``--gcs-target``/``--api-target``.
    """

    def __init__(self, sysid: int, names=("gcs", "api")):
        self.sysid = sysid
        self.socks, self.ports = {}, {}
        for name in names:
            s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            s.bind(("127.0.0.1", 0))
            with contextlib.suppress(OSError):
                s.setsockopt(socket.SOL_SOCKET, _SO_TIMESTAMPNS, 1)
                s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
            self.socks[name], self.ports[name] = s, s.getsockname()[1]
        self._lock = threading.Lock()
        self.reset()
        self.datagrams = {n: 0 for n in self.socks}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="heartbeat-watcher", daemon=True)

    def reset(self) -> None:
        """Start a new measurement window: counts and gaps from now on (the last heartbeat is kept)."""
        with self._lock:
            self.count = {n: 0 for n in self.socks}
            self.max_gap_s = {n: 0.0 for n in self.socks}
            self.max_gap_end = {n: None for n in self.socks}     # unix time the longest gap ended
            self.missed = {n: 0 for n in self.socks}      # gaps longer than HEARTBEAT_LIMIT_S
            self.last = {n: None for n in self.socks}
            self.window_start = time.time()

    def start(self) -> "HeartbeatWatcher":
        self._thread.start()
        return self

    def wait_first(self, timeout_s: float, alive=lambda: True) -> bool:
        """Wait until both links have delivered a heartbeat (False after ``timeout_s`` or if not ``alive()``)."""
        end = time.monotonic() + timeout_s
        while time.monotonic() < end and alive():
            if all(self.count.values()):
                return True
            time.sleep(0.05)
        return False

    def gaps(self) -> dict:
        """Longest gap per link (s) in this window, including the time since the last heartbeat until now."""
        now = time.time()
        with self._lock:
            return {n: max(self.max_gap_s[n], now - (self.last[n] or self.window_start)) for n in self.socks}

    def _run(self) -> None:
        socks = list(self.socks.items())
        by_fd = {s.fileno(): n for n, s in socks}
        while not self._stop.is_set():
            try:
                ready, _, _ = select.select([s for _, s in socks], [], [], 0.2)
            except (OSError, ValueError):
                return
            for s in ready:
                name = by_fd[s.fileno()]
                for _ in range(256):
                    try:
                        data, anc, _flags, _addr = s.recvmsg(65535, 64, socket.MSG_DONTWAIT)
                    except (BlockingIOError, InterruptedError):
                        break
                    except OSError:
                        break
                    self.datagrams[name] += 1
                    if len(data) >= 10 and data[0] == 0xFD and data[7:10] == b"\0\0\0" \
                            and data[5] == self.sysid and data[6] == 1:
                        self._heartbeat(name, _kernel_time(anc))

    def _heartbeat(self, name: str, t: float) -> None:
        with self._lock:
            last = self.last[name]
            if last is not None and t > last:
                gap = t - last
                if gap > self.max_gap_s[name]:
                    self.max_gap_s[name] = gap
                    self.max_gap_end[name] = t
                if gap > HEARTBEAT_LIMIT_S:
                    self.missed[name] += 1
            self.last[name] = t
            self.count[name] += 1

    def close(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(2.0)
        for s in self.socks.values():
            s.close()


def _kernel_time(anc) -> float:
    for level, kind, data in anc:
        if level == socket.SOL_SOCKET and kind == _SO_TIMESTAMPNS and len(data) >= 16:
            sec, nsec = struct.unpack("qq", data[:16])
            return sec + nsec * 1e-9
    return time.time()


class VehicleProcess:
    """``python -m sitl`` as a child process (loopback targets only), its log in a file.

    Parameters
    ----------
    instance : int
        Vehicle instance N (ports 18570+N, 14580+N; sysid N+1).
    targets : dict of str to int
        Local ports for ``--gcs-target`` and ``--api-target`` (keys ``"gcs"``, ``"api"``).
    args : list of str
        More arguments (``--speed``, ``--signing``, ...).
    log_path : str
        Where stdout and stderr go.
    """

    def __init__(self, instance: int, targets: dict, args: list, log_path: str):
        busy = [p for p in vehicle_ports(instance) if not udp_free(p)]
        if busy:
            raise RuntimeError(f"instance {instance}: UDP port(s) {busy} already in use")
        self.instance, self.log_path = instance, log_path
        self.cmd = [sys.executable, "-m", "sitl", "--no-zenoh", "--instance", str(instance),
                    "--gcs-target", f"127.0.0.1:{targets['gcs']}", "--api-target", f"127.0.0.1:{targets['api']}",
                    *args]
        env = dict(os.environ, PYTHONPATH=ROOT + os.pathsep + os.environ.get("PYTHONPATH", ""))
        with open(log_path, "wb") as log:
            self.proc = subprocess.Popen(self.cmd, cwd=ROOT, env=env, stdin=subprocess.DEVNULL, stdout=log,
                                         stderr=subprocess.STDOUT, start_new_session=True)
        self.returncode = None

    @property
    def pid(self) -> int:
        return self.proc.pid

    def alive(self) -> bool:
        return self.proc.poll() is None

    def rss_kib(self) -> int | None:
        """Resident memory (VmRSS of /proc/PID/status), KiB; None once the process is gone."""
        with contextlib.suppress(OSError):
            with open(f"/proc/{self.proc.pid}/status") as f:
                for line in f:
                    if line.startswith("VmRSS:"):
                        return int(line.split()[1])
        return None

    def stop(self, timeout_s: float = 20.0) -> int | None:
        """SIGINT, then SIGKILL after ``timeout_s``; the exit status (None if it had to be killed)."""
        for sig, t in ((signal.SIGINT, timeout_s), (signal.SIGKILL, 5.0)):
            if self.proc.poll() is not None:
                break
            with contextlib.suppress(ProcessLookupError):
                self.proc.send_signal(sig)
            try:
                code = self.proc.wait(t)
                self.returncode = code if sig == signal.SIGINT else None
                return self.returncode
            except subprocess.TimeoutExpired:
                continue
        if self.returncode is None and self.proc.returncode is not None:
            self.returncode = self.proc.returncode
        return self.returncode

    def log_text(self) -> str:
        with open(self.log_path, encoding="utf-8", errors="replace") as f:
            return f.read()

    def counters(self) -> dict | None:
        """The ``link:`` line of the log parsed into numbers (None if the vehicle wrote none)."""
        line = next((l for l in reversed(self.log_text().splitlines()) if "] link: rx " in l), None)
        if line is None:
            return None
        text = line.split("] link: ", 1)[1]
        out: dict = {"line": "link: " + text}
        for key, pattern in (("rx_datagrams", r"rx (\d+) datagrams"), ("messages", r"(\d+) messages"),
                             ("handler_errors", r"handler errors (\d+)"), ("garbage_bytes", r"garbage bytes (\d+)"),
                             ("parser_dropped", r"parser dropped (\d+)"), ("signing_refused", r"signing refused (\d+)"),
                             ("accepted_signed", r"accepted signed (\d+)")):
            m = re.search(pattern, text)
            if m:
                out[key] = int(m.group(1))
        for group in ("parser dropped", "signing refused"):
            m = re.search(group + r" \d+ \(([^)]*)\)", text)
            if m:
                out[group.replace(" ", "_") + "_by_reason"] = {k: int(v) for k, v in
                                                              re.findall(r"(\w+) (\d+)", m.group(1))}
        return out
