"""One tlog per link (issue 13 item 7): ``<label><N>_<stamp>_gcs.tlog`` and ``_api.tlog``, read with pymavlink.

A LinkService on loopback (instance 219, the GCS and API targets are sockets of this test) serves a
vehicle on the ground for 6 s of vehicle time with a fake wall clock; a ground station heartbeat arrives
on the GCS link only.  Each tlog must hold its own link's stream once (HEARTBEAT at 1 Hz, not twice that)
and what that link received, as QGroundControl's tlog of that link would.
"""
import glob
import os
import socket
import time

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as M

from autopilot.param_table import build_registry
from autopilot.shell.endpoint import PortInUseError
from autopilot.shell.link_service import LinkService
from sitl.lockstep import SimConfig
from sitl.vehicle import make_vehicle

INSTANCE = 219          # (its own: tests/e2e pick 70..79 for their vehicles, this binds 18570+N unclaimed)
SECONDS = 6


class _Null:
    def write(self, b):
        pass


@pytest.fixture()
def tlogs(tmp_path):
    socks = []
    for _ in range(2):
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.bind(("127.0.0.1", 0))
        s.setblocking(False)
        socks.append(s)
    params = build_registry()
    veh = make_vehicle(SimConfig(seed=1), params)
    try:
        net = LinkService(veh.stack, params, INSTANCE, 13, log_dir=str(tmp_path), label="sitl",
                          gcs_target=socks[0].getsockname(), api_target=socks[1].getsockname())
    except PortInUseError as e:
        pytest.skip(str(e))
    gcs = M.MAVLink(_Null(), srcSystem=255, srcComponent=190)
    try:
        wall = 0.0
        while veh.t_us < SECONDS * 1_000_000:
            for _ in range(5):                         # 20 ms of vehicle time per service
                net.vehicle.on_status(veh.tick())
            wall += 0.02
            if abs(wall - 2.0) < 1e-9:                 # the ground station's heartbeat, on the GCS link only
                hb = M.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3).pack(gcs)
                socks[0].sendto(hb, ("127.0.0.1", 18570 + INSTANCE))
                time.sleep(0.02)
            net.service(veh.t_us, wall)
    finally:
        net.close()
        for s in socks:
            s.close()
    return tmp_path, net.tlog_paths


def _read(path):
    log = mavutil.mavlink_connection(path)
    out = []
    while (m := log.recv_match()) is not None:
        out.append(m)
    return out


def test_two_tlogs_named_per_link(tlogs):
    # Then the log directory holds one tlog per link, named <label><N>_<stamp>_<link>.tlog
    d, paths = tlogs
    names = sorted(os.path.basename(p) for p in glob.glob(os.path.join(d, "*.tlog")))
    assert len(names) == 2 and names[0].startswith(f"sitl{INSTANCE}_")
    assert names[0].endswith("_api.tlog") and names[1].endswith("_gcs.tlog")
    assert set(paths) == {"gcs", "api"}


@pytest.mark.parametrize("link", ["gcs", "api"])
def test_each_tlog_holds_its_link_once(tlogs, link):
    # When pymavlink reads the link's tlog, Then the vehicle's heartbeats are at 1 Hz (each frame once)
    msgs = _read(tlogs[1][link])
    hb = [m for m in msgs if m.get_type() == "HEARTBEAT" and m.get_srcSystem() == INSTANCE + 1]
    assert SECONDS - 1 <= len(hb) <= SECONDS + 1
    seqs = [m.get_seq() for m in msgs if m.get_srcSystem() == INSTANCE + 1]
    assert all(a != b for a, b in zip(seqs, seqs[1:]))      # no frame written twice in a row
    assert any(m.get_type() == "ATTITUDE" for m in msgs)


def test_received_frames_only_in_their_links_tlog(tlogs):
    # The ground station's heartbeat came on the GCS link: it is in the GCS tlog, not the API one
    gcs = _read(tlogs[1]["gcs"])
    api = _read(tlogs[1]["api"])
    assert any(m.get_srcSystem() == 255 and m.get_type() == "HEARTBEAT" for m in gcs)
    assert not any(m.get_srcSystem() == 255 for m in api)


def test_mavlink_tools_read_flight_modes(tlogs):
    # pymavlink's tlog reader (as mavflightmodes uses it) gives the vehicle's flight mode from the GCS tlog
    log = mavutil.mavlink_connection(tlogs[1]["gcs"])
    modes = set()
    while (m := log.recv_match(type="HEARTBEAT")) is not None:
        if m.get_srcSystem() == INSTANCE + 1:
            modes.add(log.flightmode)
    assert modes and all(isinstance(x, str) and x for x in modes)
