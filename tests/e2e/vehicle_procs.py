"""Helpers of the end-to-end tests that start vehicle processes: ports, start/stop, a pymavlink ground station.

Loopback only; the instances come from each test (see its docstring).
"""
from __future__ import annotations

import os
import signal
import socket
import subprocess
import time

from pymavlink import mavutil

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def free_port(kind=socket.SOCK_DGRAM) -> int:
    s = socket.socket(socket.AF_INET, kind)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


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
    """pymavlink on the flight stack's API link (it sends to our port; we answer its address)."""

    def __init__(self, port: int, target_system: int):
        self.target = target_system
        self.m = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=245)
        self.texts = []
        self.m.message_hooks.append(lambda conn, msg: self.texts.append(msg.text)
                                    if msg.get_type() == "STATUSTEXT" else None)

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
