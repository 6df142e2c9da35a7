"""HITL link pieces without processes: URL parsing, liveness, the flight controller's sample clock, serial over a
pseudo-terminal, UDP on loopback, and the HITL simulator's actuator hold / stop / resume on a fake link."""
from __future__ import annotations

import os
import tty

import pytest

from autopilot.mavlink.codec import Codec
from autopilot.shell.hil_transport import (LinkDown, LinkKind, LinkSpec, LinkSpecError, LinkWatch, SerialLink, UdpLink,
                                           parse_link)
from autopilot.shell.hitl_link import SampleClock
from pymavlink.dialects.v20 import common as M
from sitl.hitl_server import ACTUATOR_HOLD_S, LINK_TIMEOUT_S, HitlServer
from sitl.lockstep import SimConfig, Simulation


# ----------------------------------------------------------------------------- URLs
def test_parse_link_urls():
    assert parse_link("serial:/dev/ttyACM0:921600") == LinkSpec(LinkKind.SERIAL, path="/dev/ttyACM0", baud=921600)
    assert parse_link("udp:127.0.0.1:14560") == LinkSpec(LinkKind.UDP, host="127.0.0.1", port=14560)
    assert parse_link("serial:/dev/ttyACM0:921600").describe() == "serial:/dev/ttyACM0:921600"


@pytest.mark.parametrize("url,words", [
    ("serial:/dev/ttyACM0:12345", ("/dev/ttyACM0", "baud rate 12345")),
    ("serial:/dev/ttyACM0", ("serial:PATH:BAUD",)),
    ("udp:127.0.0.1:70000", ("udp:HOST:PORT",)),
    ("tcp:127.0.0.1:4560", ("serial:PATH:BAUD or udp:HOST:PORT",)),
    ("ttyACM0", ("expected",)),
])
def test_bad_link_urls_give_one_line(url, words):
    with pytest.raises(LinkSpecError) as ei:
        parse_link(url, "--hitl")
    msg = str(ei.value)
    assert "\n" not in msg and "--hitl" in msg and all(w in msg for w in words), msg


# ----------------------------------------------------------------------------- liveness and clock
def test_link_watch_reports_loss_once_and_return():
    w = LinkWatch(0.3)
    assert not w.check(0.0)                      # never up: nothing to lose
    assert w.on_rx(1.0)                          # up (first time)
    assert not w.on_rx(1.1) and not w.check(1.3)
    assert w.check(1.41) and not w.check(1.5)    # lost once
    assert w.on_rx(3.0) and w.up                 # back


def test_sample_clock_undoes_batching_and_stays_on_our_clock():
    c = SampleClock()
    # samples every 4 ms of simulator time; the first arrives 2 ms late, then three arrive together 9 ms late
    t0 = c.stamp(1_000_000, 5_002_000)
    t1 = c.stamp(1_004_000, 5_006_000)
    batch = [c.stamp(1_008_000 + 4000 * k, 5_021_000) for k in range(3)]
    # true spacing kept (the envelope may rise by OFFSET_RISE: 8 us per 4 ms)
    assert [b - t0 for b in [t1, *batch]] == pytest.approx([4000, 8000, 12000, 16000], abs=40)
    assert all(b <= 5_021_000 for b in batch)                                  # never ahead of receipt
    # a repeated sample time still gets a strictly later stamp
    assert c.stamp(1_016_000, 5_022_000) > batch[-1]
    # the simulator's clock jumps back (restart): resynchronised on receipt
    assert c.stamp(0, 9_000_000) == 9_000_000
    assert c.to_local(4000, -1) == 9_004_000


# ----------------------------------------------------------------------------- transports
def test_serial_link_over_a_pty_and_unplug():
    master, slave = os.openpty()
    tty.setraw(slave)
    path = os.ttyname(slave)
    link = SerialLink(parse_link(f"serial:{path}:921600"))
    link.open()
    try:
        link.write(b"hello")
        assert os.read(master, 100) == b"hello"
        os.write(master, b"world")
        got = b""
        for _ in range(100):
            got += link.read()
            if got:
                break
        assert got == b"world"
        os.close(slave)
        os.close(master)                           # the cable is pulled
        with pytest.raises(LinkDown) as ei:
            for _ in range(100):
                link.read()
                link.write(b"x" * 10)
        assert path in str(ei.value)
    finally:
        link.close()


def test_serial_link_missing_port_names_it():
    link = SerialLink(parse_link("serial:/dev/does-not-exist:921600"))
    with pytest.raises(LinkDown) as ei:
        link.open()
    assert "/dev/does-not-exist" in str(ei.value) and "\n" not in str(ei.value)


def test_udp_server_answers_its_last_peer():
    server = UdpLink(LinkSpec(LinkKind.UDP, host="127.0.0.1", port=0), server=True)
    server.open()
    port = server.sock.getsockname()[1]
    client = UdpLink(LinkSpec(LinkKind.UDP, host="127.0.0.1", port=port), server=False)
    client.open()
    try:
        server.write(b"nobody yet")                # no peer: dropped silently
        client.write(b"ping")
        got = b""
        for _ in range(1000):
            got += server.read()
            if got:
                break
        assert got == b"ping" and server.peer is not None
        server.write(b"pong")
        got = b""
        for _ in range(1000):
            got += client.read()
            if got:
                break
        assert got == b"pong"
    finally:
        server.close()
        client.close()


# ----------------------------------------------------------------------------- the HITL simulator's actuator rule
class FakeLink:
    """A link the test feeds: ``inbox`` is read once, ``sent`` collects what the simulator writes."""

    def __init__(self):
        self.spec = LinkSpec(LinkKind.UDP, host="127.0.0.1", port=1)
        self.inbox = b""
        self.sent = []
        self.is_open = True
        self.baud = 0

    def read(self):
        data, self.inbox = self.inbox, b""
        return data

    def write(self, data):
        self.sent.append(data)

    def fileno(self):
        return None

    def open(self):
        self.is_open = True

    def close(self):
        self.is_open = False


def test_hitl_server_holds_then_stops_actuators_and_resumes():
    sim = Simulation(SimConfig(seed=1), None)
    link = FakeLink()
    srv = HitlServer(sim, link, 110, quiet=True)
    fc = Codec(111, 1)

    def actuators(u, wall):
        ctl = [u] * 6 + [0.0] * 10
        link.inbox = fc.encode(M.MAVLink_hil_actuator_controls_message(0, ctl, M.MAV_MODE_FLAG_SAFETY_ARMED, 0))
        srv._read(wall)

    actuators(0.25, 100.0)
    assert srv.started and srv.armed and srv.motors == (0.25,) * 6
    srv._tick(100.004)
    assert link.sent and sim.t_us == sim.control_period_us
    # silence: lost after LINK_TIMEOUT_S (actuators still held), rotors stopped after ACTUATOR_HOLD_S
    srv._tick(100.0 + LINK_TIMEOUT_S + 0.01)
    assert srv.stats["lost"] == 1 and srv.motors == (0.25,) * 6 and srv.armed
    srv._tick(100.0 + ACTUATOR_HOLD_S + 0.01)
    assert srv.motors == (0.0,) * 6 and not srv.armed
    # back: the new actuators apply
    actuators(0.5, 102.0)
    srv._tick(102.004)
    assert srv.motors == (0.5,) * 6 and srv.armed and srv.watch.up and srv.stats["lost"] == 1
