"""HITL: ``python -m sitl --hitl`` (free-running at real time) flown by ``python -m autopilot --simulator ...``.

Both processes talk through a relay in this test: over two pseudo-terminal pairs (``os.openpty()``; each side
opens its slave path with pyserial, as it would open /dev/ttyACM0) or two UDP sockets.  The relay can cut the
link (both directions, bytes dropped) to test a link that drops and comes back.  The flight stack is commanded
over its API link (pymavlink, loopback) and flies on its EKF; takeoff and hold are judged on the simulator's
truth (HIL_STATE_QUATERNION, forwarded by the flight stack on SET_MESSAGE_INTERVAL).

Real time on a shared machine: a process starved for a few hundred ms (load far above the core count) makes the
simulator hold stale actuators, as a real HITL bench would; the limits are for an unstarved run.

Instances 115..119 only (reserved, see tests/e2e/vehicle_procs.claim_instance); loopback only.
"""
from __future__ import annotations

import math
import os
import re
import select
import socket
import subprocess
import sys
import threading
import time
import tty

import pytest
from pymavlink.dialects.v20 import common as M

from tests.e2e.vehicle_procs import ROOT, Gcs, free_port, reserve_instance, start, stop, text

pytestmark = pytest.mark.e2e
pytest.importorskip("serial")

_INSTANCES: dict = {}


def _instance(role: str = "flight") -> int:
    """This process's instance for ``role`` (reserved in 115..119 on first use; the RTL test flies 110..114)."""
    if role not in _INSTANCES:
        k = reserve_instance(115, 119)
        if k is None:
            pytest.skip("no free instance in 115..119")
        _INSTANCES[role] = k
    return _INSTANCES[role]


ALT_M = 5.0
_LOG_LINE = re.compile(rb"\[sim\d+ t= *\d+\.\d\d\] ")      # the simulator's log line prefix


class _FdEnd:
    """One end of the relay on a pty master."""

    def __init__(self, fd):
        self.fd = fd

    def fileno(self):
        return self.fd

    def recv(self) -> bytes:
        try:
            return os.read(self.fd, 1 << 16)
        except (BlockingIOError, OSError):
            return b""

    def send(self, data: bytes) -> None:
        try:
            os.write(self.fd, data)
        except (BlockingIOError, OSError):
            pass


class _UdpEnd:
    """One end of the relay on a UDP socket: bound locally, replies to its last peer or to a fixed address."""

    def __init__(self, peer=None):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        self.port = self.sock.getsockname()[1]
        self.peer = peer

    def fileno(self):
        return self.sock.fileno()

    def recv(self) -> bytes:
        out = b""
        while True:
            try:
                data, addr = self.sock.recvfrom(65535)
            except (BlockingIOError, ConnectionRefusedError, OSError):
                return out
            if self.peer is None or self.peer[1] != addr[1]:
                self.peer = self.peer or addr
            out += data

    def send(self, data: bytes) -> None:
        if self.peer is not None:
            try:
                self.sock.sendto(data, self.peer)
            except OSError:
                pass


class Relay(threading.Thread):
    """Forwards bytes between the simulator end and the flight-controller end (no parsing); can cut the link."""

    def __init__(self, sim_end, fc_end):
        super().__init__(daemon=True)
        self.sim_end, self.fc_end = sim_end, fc_end
        self.cut = False
        self.stop = False
        self.bytes_to_fc = 0
        self.text_on_wire = []

    def run(self):
        ends = [self.sim_end, self.fc_end]
        while not self.stop:
            r, _, _ = select.select(ends, [], [], 0.05)
            for e in r:
                data = e.recv()
                if not data or self.cut:
                    continue
                if e is self.sim_end:
                    hit = _LOG_LINE.search(data)    # a log line read here: the relay read a reused fd number
                    if hit:
                        self.text_on_wire.append(data[hit.start():][:200])
                    self.fc_end.send(data)
                    self.bytes_to_fc += len(data)
                else:
                    self.sim_end.send(data)


def _hitl_pair(tmp_path, sim_url, fc_url):
    api, gcs, n = free_port(), free_port(), _instance()
    sim = start([sys.executable, "-m", "sitl", "--hitl", sim_url, "--instance", str(n), "--no-zenoh",
                 "--seed", "3", "--gcs-target", f"127.0.0.1:{gcs}", "--api-target", f"127.0.0.1:{api}"],
                tmp_path / "sim.log")
    ap = start([sys.executable, "-m", "autopilot", "--simulator", fc_url, "--instance", str(n),
                "--gcs-target", f"127.0.0.1:{gcs}", "--api-target", f"127.0.0.1:{api}",
                "--param", f"MIS_TAKEOFF_ALT={ALT_M}"], tmp_path / "ap.log")
    threading.Thread(target=_watch_log_writes, args=(sim, tmp_path), daemon=True).start()
    return sim, ap, Gcs(api, n + 1)


LOG_WRITES: dict = {}


def _watch_log_writes(proc, tmp_path) -> None:
    """How many bytes ``proc`` has written to its stderr (its fd 2 offset), kept in ``LOG_WRITES[tmp_path]``
    until it exits: a log that reads back shorter than that was not lost by the process."""
    while proc.poll() is None:
        try:
            with open(f"/proc/{proc.pid}/fdinfo/2") as f:
                LOG_WRITES[tmp_path] = int(f.readline().split()[1])
        except (OSError, ValueError, IndexError):
            pass
        time.sleep(0.2)


def _ready(g: Gcs) -> None:
    assert g.m.wait_heartbeat(timeout=20) is not None, "no heartbeat from the flight stack"
    assert g.request_truth() == M.MAV_RESULT_ACCEPTED


def _takeoff_and_hold(g: Gcs, hold_s: float):
    """Arm (once the EKF allows it), take off to ALT_M, hold; returns (alt min, alt max, drift, max tilt)."""
    armed = g.until(lambda: g.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1.0) == M.MAV_RESULT_ACCEPTED, 40)
    assert armed, "arming never accepted" + g.track_text()
    assert g.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, *[float("nan")] * 4) == M.MAV_RESULT_ACCEPTED
    assert g.until(lambda: g.truth is not None and abs(-g.truth[1][2] - ALT_M) < 0.3, 40), \
        f"no takeoff\n{g.track_text()}"
    g.pump(4.0)                                      # settle
    t0 = time.monotonic()
    _, (n0, e0, _), _ = g.truth
    alts, drift, tilt = [], 0.0, 0.0
    while time.monotonic() - t0 < hold_s:
        g.pump(0.05)
        _, (n, e, d), tl = g.truth
        alts.append(-d)
        drift = max(drift, math.hypot(n - n0, e - e0))
        tilt = max(tilt, tl)
    return min(alts), max(alts), drift, tilt


def _pty_pair():
    m1, s1 = os.openpty()
    m2, s2 = os.openpty()
    for fd in (s1, s2):
        tty.setraw(fd)
    for fd in (m1, m2):
        os.set_blocking(fd, False)
    return (m1, s1), (m2, s2)


def test_hitl_serial_link_drop_then_takeoff_and_hold(tmp_path):
    """Over pseudo-terminals: the link drops for 2 s on the ground (both sides report it, one line each, the
    world keeps running), comes back (both report it), and then the flight stack arms, takes off and holds."""
    (m_sim, s_sim), (m_fc, s_fc) = _pty_pair()
    relay = Relay(_FdEnd(m_sim), _FdEnd(m_fc))
    relay.start()
    sim = ap = None
    try:
        sim, ap, g = _hitl_pair(tmp_path, f"serial:{os.ttyname(s_sim)}:921600", f"serial:{os.ttyname(s_fc)}:921600")
        _ready(g)
        assert g.until(lambda: g.truth is not None, 20), "no ground truth from the simulator"
        g.pump(1.0)
        relay.cut = True                          # the cable is pulled for 2 s
        n_cut = relay.bytes_to_fc
        g.pump(2.0)
        relay.cut = False
        assert g.until(lambda: relay.bytes_to_fc > n_cut + 10000, 5), "the simulator did not resume sending"
        lo, hi, drift, tilt = _takeoff_and_hold(g, 8.0)
        print(f"\nHITL serial (pty), after a 2 s link drop: hold at {ALT_M} m on truth {lo:.2f}..{hi:.2f} m, "
              f"drift {drift:.2f} m, max tilt {tilt:.1f} deg")
        assert ALT_M - 0.5 <= lo and hi <= ALT_M + 0.5 and drift < 1.0, g.track_text()
    finally:
        # the simulator first: a flight controller stopped under a flying vehicle would crash it (rotors stop)
        rc_sim, rc_ap = (stop(sim) if sim else None), (stop(ap) if ap else None)
        relay.stop = True
        # the relay must be gone before its descriptors close: a relay still in its loop would read (and forward)
        # whatever file next gets one of their numbers -- the log file opened just below (its text then "on the
        # wire", the log read back empty)
        relay.join()
        for fd in (m_sim, s_sim, m_fc, s_fc):
            os.close(fd)
    sim_log, ap_log = text(tmp_path / "sim.log"), text(tmp_path / "ap.log")
    print("simulator:", [ln for ln in sim_log.splitlines() if "link" in ln])
    print("flight stack:", [ln for ln in ap_log.splitlines() if "simulator link" in ln])
    # (a process starved for more than 0.3 s on a loaded machine is a real silence too: reported as well)
    assert not relay.text_on_wire, relay.text_on_wire[:3]
    assert sim_log.count("flight controller link lost") >= 1 and sim_log.count("flight controller link back") >= 1, \
        (sim_log[-3000:], f"simulator wrote {LOG_WRITES.get(tmp_path)} bytes to its log, read back {len(sim_log)}")
    assert ap_log.count("simulator link lost") >= 1 and ap_log.count("simulator link back") >= 1, ap_log[-3000:]
    assert "crash" not in sim_log.lower()
    assert "Traceback" not in sim_log + ap_log
    assert rc_ap == 0 and rc_sim == 0, (rc_ap, rc_sim)


def test_hitl_udp_takeoff_and_hold(tmp_path):
    sim_port = free_port()
    sim_end = _UdpEnd(("127.0.0.1", sim_port))           # the relay is the simulator's flight controller
    fc_end = _UdpEnd()                                   # and the flight controller's simulator
    relay = Relay(sim_end, fc_end)
    relay.start()
    sim = ap = None
    try:
        sim, ap, g = _hitl_pair(tmp_path, f"udp:127.0.0.1:{sim_port}", f"udp:127.0.0.1:{fc_end.port}")
        _ready(g)
        lo, hi, drift, tilt = _takeoff_and_hold(g, 6.0)
        print(f"\nHITL udp: hold at {ALT_M} m on truth {lo:.2f}..{hi:.2f} m, drift {drift:.2f} m, "
              f"max tilt {tilt:.1f} deg")
        assert ALT_M - 0.5 <= lo and hi <= ALT_M + 0.5 and drift < 1.0, g.track_text()
    finally:
        # the simulator first: a flight controller stopped under a flying vehicle would crash it (rotors stop)
        rc_sim, rc_ap = (stop(sim) if sim else None), (stop(ap) if ap else None)
        relay.stop = True
        relay.join()
    assert rc_ap == 0 and rc_sim == 0, (rc_ap, rc_sim, text(tmp_path / "sim.log")[-2000:])


@pytest.mark.parametrize("argv,port", [
    (["-m", "sitl", "--hitl", "serial:/dev/geom-no-such-tty:921600"], "/dev/geom-no-such-tty"),
    (["-m", "sitl", "--hitl", "serial:/dev/ttyACM0:12345"], "/dev/ttyACM0"),
    (["-m", "autopilot", "--simulator", "serial:/dev/geom-no-such-tty:921600"], "/dev/geom-no-such-tty"),
    (["-m", "autopilot", "--simulator", "serial:/dev/ttyACM0:1234"], "/dev/ttyACM0"),
])
def test_bad_port_or_baud_is_one_line_naming_the_port(argv, port):
    api, gcs = free_port(), free_port()
    p = subprocess.run([sys.executable, *argv, "--instance", str(_instance("bad port")),
                        "--gcs-target", f"127.0.0.1:{gcs}", "--api-target", f"127.0.0.1:{api}"]
                       + (["--no-zenoh"] if argv[1] == "sitl" else []),
                       capture_output=True, text=True, timeout=60, env={**os.environ, "PYTHONPATH": ROOT})
    lines = [ln for ln in p.stderr.splitlines() if ln.strip()]
    assert p.returncode == 2 and len(lines) == 1 and port in lines[0], p.stderr
