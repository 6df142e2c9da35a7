"""The MAVLink shell end to end: ``python -m sitl`` driven by clients nobody here wrote.

* pymavlink's ``mavutil.MavlinkSerialPort`` (device 10), as PX4's ``Tools/mavlink_shell.py`` opens it;
* raw SERIAL_CONTROL messages exactly as ``Tools/mavlink_shell.py`` sends them (RESPOND | EXCLUSIVE,
  70-byte data, ``recv_match(condition='SERIAL_CONTROL.count!=0')``);
* a scripted MAVProxy session (``nsh start``, commands, ``.``), when MAVProxy is installed (it is not a
  project dependency: ``pip install --no-deps mavproxy==1.8.75 pyserial``).

One vehicle per xdist worker (an instance of 90..94 reserved with ``claim_instance``, no zenoh), its GCS and
API links sent to sockets on loopback ports this test picked; skipped if none of them is free.
"""
from __future__ import annotations

import contextlib
import importlib.util
import os
import signal
import socket
import subprocess
import sys
import time

import pytest

from tests.e2e.vehicle_procs import reserve_instance

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
INSTANCES = (90, 94)
pytestmark = pytest.mark.e2e


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def vehicle(tmp_path_factory):
    n = reserve_instance(*INSTANCES)        # (the module fixture runs once per xdist worker: one instance each)
    if n is None:
        pytest.skip(f"no free instance in {INSTANCES[0]}..{INSTANCES[1]}")
    gcs, api = _free_port(), _free_port()
    log_path = tmp_path_factory.mktemp("shell") / "vehicle.log"
    cmd = [sys.executable, "-m", "sitl", "--no-zenoh", "--quiet", "--speed", "1", "--instance", str(n),
           "--gcs-target", f"127.0.0.1:{gcs}", "--api-target", f"127.0.0.1:{api}"]
    with open(log_path, "wb") as log:
        p = subprocess.Popen(cmd, cwd=ROOT, stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT,
                             start_new_session=True)
    try:
        # the vehicle must be up before a test opens pymavlink's MavlinkSerialPort: its constructor waits for a
        # heartbeat without a time-out (a vehicle that exited at start-up hung the whole run)
        from pymavlink import mavutil
        probe = mavutil.mavlink_connection(f"udpin:127.0.0.1:{gcs}", source_system=255)
        try:
            if probe.wait_heartbeat(timeout=30) is None:
                pytest.fail(f"no heartbeat from the vehicle (exit status {p.poll()}): "
                            f"{log_path.read_text(errors='replace')[-500:]}")
        finally:
            probe.close()
        yield {"gcs": gcs, "api": api, "proc": p, "log": log_path, "n": n}
    finally:
        for sig, t in ((signal.SIGINT, 10), (signal.SIGKILL, 5)):
            if p.poll() is not None:
                break
            with contextlib.suppress(ProcessLookupError):
                p.send_signal(sig)
            with contextlib.suppress(subprocess.TimeoutExpired):
                p.wait(t)


def _read_until_prompt(read, prompts: int = 1, timeout_s: float = 15.0) -> str:
    buf = b""
    end = time.monotonic() + timeout_s
    while time.monotonic() < end and buf.count(b"nsh> ") < prompts:
        buf += bytes(read())
    return buf.decode("utf-8", "replace")


def test_pymavlink_mavlink_serial_port(vehicle):
    from pymavlink import mavutil
    port = mavutil.MavlinkSerialPort(f"udpin:127.0.0.1:{vehicle['gcs']}", 0, devnum=10, timeout=1)
    try:
        port.write(b"\n")                     # mavlink_shell.py: "make sure the shell is started"
        first = _read_until_prompt(lambda: port.read(4096), prompts=2)
        assert "NuttShell (NSH)" in first
        port.write(b"ver all\n")
        text = _read_until_prompt(lambda: port.read(4096))
        assert text.startswith("ver all\n") and "HW arch: PX4_SITL" in text and "PX4 version: Release 1.16.0" in text
        port.write(b"param set MPC_XY_CRUISE 7.5\n")
        assert "MPC_XY_CRUISE: curr: 5.0000 -> new: 7.5000" in _read_until_prompt(lambda: port.read(4096))
        port.write(b"param show MPC_XY_CRUISE\n")
        assert "x * MPC_XY_CRUISE [" in _read_until_prompt(lambda: port.read(4096))
        port.write(b"commander status\n")
        assert "INFO  [commander] Disarmed" in _read_until_prompt(lambda: port.read(4096))
        port.write(b"listener vehicle_status\n")
        assert f"system_id: {vehicle['n'] + 1}" in _read_until_prompt(lambda: port.read(4096))
    finally:
        port.mav.mav.serial_control_send(10, 0, 0, 0, 0, [0] * 70)      # close, as mavlink_shell.py does
        port.mav.close()


def test_px4_mavlink_shell_py_messages(vehicle):
    from pymavlink import mavutil
    mav = mavutil.mavlink_connection(f"udpin:127.0.0.1:{vehicle['gcs']}", source_system=255)
    try:
        assert mav.wait_heartbeat(timeout=30) is not None

        def write(text: str) -> None:
            b = text.encode()
            while b:
                n = min(len(b), 70)
                mav.mav.serial_control_send(10, mavutil.mavlink.SERIAL_CONTROL_FLAG_EXCLUSIVE
                                            | mavutil.mavlink.SERIAL_CONTROL_FLAG_RESPOND,
                                            0, 0, n, list(b[:n]) + [0] * (70 - n))
                b = b[n:]

        def read() -> bytes:
            m = mav.recv_match(condition="SERIAL_CONTROL.count!=0", type="SERIAL_CONTROL", blocking=True,
                               timeout=0.03)
            return bytes(m.data[:m.count]) if m is not None else b""

        write("\n")
        _read_until_prompt(read, prompts=2)
        write("ekf2 status\n")
        text = _read_until_prompt(read)
        assert "INFO  [ekf2] ekf2:0" in text and "test ratios" in text
        write("listener battery_status 2\n")            # a second message once a newer status is there
        text = _read_until_prompt(read)
        assert text.count("    voltage_v: ") == 2
        write("nosuch\n")
        assert "nsh: nosuch: command not found" in _read_until_prompt(read)
        write("echo " + "y" * 120 + "\n")               # a line over two messages, output over several
        assert ("y" * 120 + "\nnsh> ") in _read_until_prompt(read)
        mav.mav.serial_control_send(10, 0, 0, 0, 0, [0] * 70)
    finally:
        mav.close()


@pytest.mark.skipif(importlib.util.find_spec("MAVProxy") is None, reason="MAVProxy is not installed")
def test_mavproxy_nsh_session(vehicle, tmp_path):
    script = [(6.0, "nsh start"), (3.0, "ver all"), (2.0, "param show MPC_XY_C*"), (2.0, "commander status"),
              (2.0, "."), (1.0, "exit")]
    p = subprocess.Popen([sys.executable, "-m", "MAVProxy.mavproxy", f"--master=udpin:127.0.0.1:{vehicle['api']}",
                          "--default-modules=nsh", f"--state-basedir={tmp_path}", "--nowait"],
                         cwd=tmp_path, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                         start_new_session=True)
    try:
        for delay_s, line in script:
            time.sleep(delay_s)
            p.stdin.write((line + "\n").encode())
            p.stdin.flush()
        out, _ = p.communicate(timeout=30)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait(5)
    text = out.decode("utf-8", "replace")
    assert "NuttShell (NSH)" in text, text[-3000:]
    assert "HW arch: PX4_SITL" in text and "PX4 version: Release 1.16.0" in text
    assert "x   MPC_XY_CRUISE [" in text or "x * MPC_XY_CRUISE [" in text
    assert "INFO  [commander] navigation mode: Hold" in text
