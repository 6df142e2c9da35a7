"""End to end: ``python -m sitl --signing api=required`` against pymavlink ground stations (issue 12).

One vehicle on instance 37 (reserved: ``tests.e2e.vehicle_procs.hold_instance``; API link: the vehicle binds 14617
and sends to ``--api-target 127.0.0.1:14577``; GCS link to a free loopback port); nothing is sent to 14550.
A pymavlink connection signing with ``setup_signing(sha256(X))`` (MAVProxy's ``signing setup X``)
arms and takes off; an unsigned connection's arm is refused (no ACK, still disarmed).
"""
from __future__ import annotations

import contextlib
import hashlib
import os
import signal
import subprocess
import sys
import time

import pytest
from pymavlink import mavutil

from tests.e2e.vehicle_procs import free_port, hold_instance, udp_free

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
INSTANCE = 37
API_BIND, API_REMOTE = 14580 + INSTANCE, 14540 + INSTANCE
PASSPHRASE = "e2e signing passphrase"
pytestmark = pytest.mark.e2e
M = mavutil.mavlink


@pytest.fixture(autouse=True)
def mavlink2():
    """mavutil speaks MAVLink 2 (and so can sign) only with MAVLINK20 set, as MAVProxy sets it for signing."""
    global M
    old, dialect = os.environ.get("MAVLINK20"), mavutil.current_dialect
    os.environ["MAVLINK20"] = "1"
    mavutil.set_dialect("common")
    M = mavutil.mavlink
    yield
    if old is None:
        del os.environ["MAVLINK20"]
    else:
        os.environ["MAVLINK20"] = old
    mavutil.set_dialect(dialect)


def _ports_free() -> bool:
    return udp_free(API_REMOTE, API_BIND, 18570 + INSTANCE)


@pytest.fixture
def vehicle(tmp_path):
    if not hold_instance(INSTANCE) or not _ports_free():
        pytest.skip(f"instance {INSTANCE} is held by another test process or its ports are taken")
    log = open(tmp_path / "sitl.log", "wb")
    cmd = [sys.executable, "-m", "sitl", "--signing", "api=required", "--signing-passphrase", PASSPHRASE,
           "--signing-state", str(tmp_path / "signing.json"), "--instance", str(INSTANCE), "--no-zenoh",
           "--speed", "5", "--gcs-target", f"127.0.0.1:{free_port()}",          # (never UDP 14550)
           "--api-target", f"127.0.0.1:{API_REMOTE}"]
    p = subprocess.Popen(cmd, cwd=ROOT, stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT,
                         start_new_session=True)
    yield p
    early = p.poll()
    rc = None
    for sig, t in ((signal.SIGINT, 10), (signal.SIGKILL, 5)):
        with contextlib.suppress(ProcessLookupError):
            p.send_signal(sig)
        try:
            code = p.wait(t)
            rc = code if sig == signal.SIGINT else None
            break
        except subprocess.TimeoutExpired:
            continue
    log.close()
    assert early is None, f"the SITL exited by itself ({early}): {(tmp_path / 'sitl.log').read_text()[-500:]}"
    assert rc == 0, f"the SITL did not stop cleanly on SIGINT ({rc})"
    assert (tmp_path / "signing.json").exists()


TEXTS: list[str] = []          # every STATUSTEXT any connection saw


def recv(conn, types, timeout):
    """The next message of one of ``types`` (STATUSTEXTs are recorded on the way), or None."""
    m = conn.recv_match(type=list(types) + ["STATUSTEXT"], blocking=True, timeout=timeout)
    if m is not None and m.get_type() == "STATUSTEXT":
        TEXTS.append(m.text)
        return m if "STATUSTEXT" in types else None
    return m


def command(conn, cmd, *p, timeout=3.0):
    """Send COMMAND_LONG; the COMMAND_ACK for it, or None."""
    p = list(p) + [0.0] * (7 - len(p))
    conn.mav.command_long_send(1 + INSTANCE, 1, cmd, 0, *p)
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        m = recv(conn, ["COMMAND_ACK"], 0.2)
        if m is not None and m.command == cmd:
            return m
    return None


def armed(conn) -> bool:
    end = time.monotonic() + 5
    while time.monotonic() < end:
        hb = recv(conn, ["HEARTBEAT"], 0.5)
        if hb is not None and hb.get_srcSystem() == 1 + INSTANCE:
            return bool(hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
    raise AssertionError("no heartbeat")


def test_signed_ground_station_flies_and_an_unsigned_one_cannot_arm(vehicle):
    signed = mavutil.mavlink_connection(f"udpin:127.0.0.1:{API_REMOTE}", source_system=245, source_component=190)
    unsigned = mavutil.mavlink_connection(f"udpout:127.0.0.1:{API_BIND}", source_system=246, source_component=190)
    try:
        signed.setup_signing(hashlib.sha256(PASSPHRASE.encode()).digest(), sign_outgoing=True)
        hb = signed.wait_heartbeat(timeout=30)
        assert hb is not None and hb.get_signed(), "the vehicle's heartbeat is not signed with our key"
        # Given an unsigned ground station (it announces itself with a heartbeat, accepted unsigned)
        unsigned.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        # When it tries to arm, Then there is no ACK and the vehicle stays disarmed
        assert command(unsigned, M.MAV_CMD_COMPONENT_ARM_DISARM, 1.0) is None
        assert not armed(signed)
        # When the signed ground station arms (retrying while the estimator converges) and takes off
        end = time.monotonic() + 60
        ack = None
        while time.monotonic() < end:
            ack = command(signed, M.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)
            if ack is not None and ack.result == M.MAV_RESULT_ACCEPTED:
                break
            time.sleep(1.0)
        assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED, f"arm: {ack}"
        ack = command(signed, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, float("nan"), float("nan"), float("nan"),
                      float("nan"))
        assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED, f"takeoff: {ack}"
        # Then it climbs, and the refusals were reported in a STATUSTEXT
        end, alt = time.monotonic() + 40, 0.0
        while time.monotonic() < end and alt < 2.0:
            m = recv(signed, ["GLOBAL_POSITION_INT"], 0.5)
            if m is not None:
                alt = m.relative_alt / 1000.0
        assert alt >= 2.0, f"did not climb (relative altitude {alt:.1f} m)"
        assert any(t.startswith("Signing: refused") for t in TEXTS), TEXTS
    finally:
        signed.close()
        unsigned.close()


@pytest.mark.parametrize("module", ["sitl", "autopilot"])
def test_signing_flag_errors_are_one_line(module, tmp_path):
    key = tmp_path / "key"
    key.write_text("ab" * 32)
    os.chmod(key, 0o644)
    for args, needle in ((["--signing", "api=required"], "needs a key"),
                         (["--signing", "api=sometimes", "--signing-passphrase", "x"], "--signing"),
                         (["--signing", "gcs=required", "--signing-key", str(key)], f"{key}: mode 0644")):
        p = subprocess.run([sys.executable, "-m", module, "--instance", "59", *args,
                            "--gcs-target", f"127.0.0.1:{free_port()}", "--api-target", f"127.0.0.1:{free_port()}"],
                           cwd=ROOT, capture_output=True, text=True, timeout=60, stdin=subprocess.DEVNULL)
        lines = [l for l in p.stderr.splitlines() if l.strip()]
        assert p.returncode == 2 and len(lines) == 1 and needle in lines[0], p.stderr
