"""The datagrams LinkService sends are pymavlink's own frames of the same messages, in order (issue 15 item 4).

The telemetry path frames its stream messages without pymavlink objects (autopilot.mavlink.fast_messages,
Codec.frames) and sends them in one loop (LinkService.send).  A vehicle on loopback (instance 187, the GCS and
API targets are sockets of this test) flies a takeoff (at 5 s) for 14 s of vehicle time at RTF 10 on a fake wall clock;
every message poll() returns is also packed by pymavlink (``to_pymavlink().pack`` with the sequence number the
codec gives it) and routed as LinkService routes it (None: both links; a link name: that link).  Each sink
must receive exactly that sequence of datagrams, byte for byte.
"""
import socket

import pytest
from pymavlink.dialects.v20 import common as M

from autopilot.mavlink.fast_messages import FastMessage
from autopilot.param_table import build_registry
from autopilot.shell.endpoint import PortInUseError
from autopilot.shell.link_service import LinkService
from sitl.lockstep import SimConfig
from sitl.vehicle import make_vehicle

INSTANCE = 187
SECONDS = 14


class _Null:
    def write(self, b):
        pass


def _drain(sock, into):
    while True:
        try:
            into.append(sock.recv(65535))
        except BlockingIOError:
            return


def test_sent_datagrams_are_pymavlinks_frames_in_order():
    # Given a flying vehicle's telemetry, When LinkService sends each poll's messages to two sinks,
    # Then every sink receives pymavlink's frame of each message routed to its link, in order, and nothing else
    sinks = []
    for _ in range(2):
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.bind(("127.0.0.1", 0))
        s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
        s.setblocking(False)
        sinks.append(s)
    params = build_registry()
    veh = make_vehicle(SimConfig(seed=1), params)
    try:
        net = LinkService(veh.stack, params, INSTANCE, 13, gcs_target=sinks[0].getsockname(),
                          api_target=sinks[1].getsockname())
    except PortInUseError as e:
        pytest.skip(str(e))
    ref = M.MAVLink(_Null(), srcSystem=net.sysid, srcComponent=1)
    gcs, parse = M.MAVLink(_Null(), srcSystem=255, srcComponent=190), M.MAVLink(_Null())
    v = net.vehicle
    got = {"gcs": [], "api": []}
    want = {"gcs": [], "api": []}
    fast = 0

    def expect(outs):
        nonlocal fast
        for msg, peer in outs:
            pm = msg.to_pymavlink() if isinstance(msg, FastMessage) else msg
            fast += isinstance(msg, FastMessage)
            buf = bytes(pm.pack(ref))
            ref.seq = (ref.seq + 1) % 256
            for link in (("gcs", "api") if peer is None else (peer,) if isinstance(peer, str) else (peer[0],)):
                want[link].append(buf)

    nan = float("nan")
    try:
        while veh.t_us < SECONDS * 1_000_000:
            for _ in range(10):                        # 40 ms of vehicle time per service, 4 ms of wall time
                v.on_status(veh.tick())
            t, wall = veh.t_us, 1000.0 + veh.t_us * 1e-7
            if t == 5_000_000:                         # takeoff, then arm (as a ground station would)
                for c in (M.MAVLink_command_long_message(net.sysid, 1, 22, 0, 0, 0, 0, nan, nan, nan, nan),
                          M.MAVLink_command_long_message(net.sysid, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)):
                    c = parse.decode(bytearray(c.pack(gcs)))
                    gcs.seq = (gcs.seq + 1) % 256
                    outs = v.handle(c, t, wall, ("gcs", sinks[0].getsockname()), "gcs")
                    expect(outs)
                    net.send(outs, wall)
            outs = v.poll(t, wall)
            expect(outs)
            net.send(outs, wall)
            for link, s in zip(("gcs", "api"), sinks):
                _drain(s, got[link])
    finally:
        net.close()
        for s in sinks:
            s.close()
    print(f"datagrams gcs {len(got['gcs'])} api {len(got['api'])}, fast messages {fast}")
    assert veh.stack.status.armed and fast > 1000
    for link in ("gcs", "api"):
        assert len(got[link]) == len(want[link]) > 500
        assert got[link] == want[link], link
