"""Port hygiene end to end (issue 12): a second vehicle on ports in use fails at once, and the GCS link
sends where ``--gcs-target`` says.

Each test starts its own ``python -m sitl --no-zenoh`` (instances 41 and 42, reserved with
``tests.e2e.vehicle_procs.hold_instance``; skipped if held elsewhere or their ports are taken).  Loopback only:
the GCS target is a socket this test bound or a free loopback port (never UDP 14550).
"""
from __future__ import annotations

import contextlib
import os
import signal
import socket
import subprocess
import sys
import time

import pytest
from pymavlink.dialects.v20 import common as M

from tests.e2e.vehicle_procs import free_port, hold_instance, udp_free

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
pytestmark = pytest.mark.e2e


_udp_free = udp_free


def _need_instance(n: int) -> None:
    if not hold_instance(n) or not all(_udp_free(p) for p in (14540 + n, 14580 + n, 18570 + n)):
        pytest.skip(f"instance {n}: held by another test process or its UDP ports are taken")


@contextlib.contextmanager
def vehicle(*args: str, log_path: str, quiet: bool = True):
    cmd = [sys.executable, "-m", "sitl", "--no-zenoh", "--speed", "1", *args] + (["--quiet"] if quiet else [])
    with open(log_path, "wb") as log:
        p = subprocess.Popen(cmd, cwd=ROOT, stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT,
                             start_new_session=True)
    try:
        yield p
    finally:
        for sig, t in ((signal.SIGINT, 10), (signal.SIGKILL, 5)):
            if p.poll() is not None:
                break
            with contextlib.suppress(ProcessLookupError):
                p.send_signal(sig)
            with contextlib.suppress(subprocess.TimeoutExpired):
                p.wait(t)


def _wait_bound(port: int, proc, timeout_s: float, log_path: str) -> None:
    end = time.monotonic() + timeout_s
    while _udp_free(port):
        assert proc.poll() is None, f"the first vehicle exited: {open(log_path).read()[-2000:]}"
        assert time.monotonic() < end, "the first vehicle never bound its ports"
        time.sleep(0.1)


def _targets() -> tuple[str, ...]:
    """``--gcs-target``/``--api-target`` on free loopback ports (never UDP 14550)."""
    return ("--gcs-target", f"127.0.0.1:{free_port()}", "--api-target", f"127.0.0.1:{free_port()}")


def test_second_vehicle_on_the_same_instance_fails_at_once(tmp_path):
    n = 41
    _need_instance(n)
    log = str(tmp_path / "first.log")
    with vehicle("--instance", str(n), *_targets(), log_path=log) as first:
        _wait_bound(18570 + n, first, 60.0, log)
        t0 = time.monotonic()
        second = subprocess.run([sys.executable, "-m", "sitl", "--no-zenoh", "--quiet", "--instance", str(n),
                                 *_targets()],
                                cwd=ROOT, capture_output=True, text=True, timeout=30, stdin=subprocess.DEVNULL)
        elapsed = time.monotonic() - t0
        assert first.poll() is None, "the first vehicle must keep running"
    lines = [l for l in second.stderr.splitlines() if l.strip()]
    assert second.returncode != 0
    assert elapsed < 5.0, f"took {elapsed:.1f} s to fail"
    assert len(lines) == 1, second.stderr
    assert lines[0] == f"python -m sitl: instance {n}: UDP port {18570 + n} (GCS link) already in use"


def test_gcs_link_sends_to_the_configured_target(tmp_path):
    n = 42
    _need_instance(n)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as gcs:
        gcs.bind(("127.0.0.1", 0))
        gcs.settimeout(0.5)
        port = gcs.getsockname()[1]
        log = str(tmp_path / "vehicle.log")
        with vehicle("--instance", str(n), "--gcs-target", f"127.0.0.1:{port}", "--api-target",
                     f"127.0.0.1:{free_port()}", log_path=log, quiet=False) as p:
            mav = M.MAVLink(None)
            heartbeats = []
            end = time.monotonic() + 60.0
            while len(heartbeats) < 2 and time.monotonic() < end:
                assert p.poll() is None, f"the vehicle exited: {open(log).read()[-2000:]}"
                try:
                    data, src = gcs.recvfrom(65535)
                except socket.timeout:
                    continue
                for m in mav.parse_buffer(data) or []:
                    if m.get_type() == "HEARTBEAT":
                        heartbeats.append((src, m.get_srcSystem()))
            assert len(heartbeats) >= 2, "no heartbeats at the --gcs-target socket"
            assert all(src == ("127.0.0.1", 18570 + n) and sysid == n + 1 for src, sysid in heartbeats)
        with open(log) as f:
            up = [l for l in f if " up: " in l]
        assert up and f"GCS udp 127.0.0.1:{18570 + n} -> 127.0.0.1:{port}," in up[0] and ":14550" not in up[0]
