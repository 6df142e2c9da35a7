"""LinkService with configured targets and ``--insecure`` (issue 12), on loopback only.

The GCS and API targets are sockets of this test; the wall clock is fake (passed to ``service``), so
the once-a-minute insecure warning is checked without waiting.
"""
import socket
import time

import pytest
from pymavlink.dialects.v20 import common as M

from autopilot.param_table import build_registry
from autopilot.shell.endpoint import PortInUseError
from autopilot.shell.link_service import LinkService
from sitl.lockstep import SimConfig
from sitl.vehicle import make_vehicle

INSTANCE = 218          # (its own: tests/e2e pick 11..60 and 43..47 for their vehicles, this binds 18570+N unclaimed)


def _rx(sock):
    mav = M.MAVLink(None)
    out = []
    while True:
        try:
            data = sock.recv(65535)
        except BlockingIOError:
            return out
        for b in data:
            m = mav.parse_char(bytes([b]))
            if m is not None:
                out.append(m)


@pytest.fixture()
def targets():
    socks = []
    for _ in range(2):
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.bind(("127.0.0.1", 0))
        s.setblocking(False)
        socks.append(s)
    yield socks
    for s in socks:
        s.close()


def _service(targets, insecure_host=None):
    params = build_registry()
    veh = make_vehicle(SimConfig(seed=1), params, truth_control=True)
    try:
        net = LinkService(veh.stack, params, INSTANCE, 13, gcs_target=targets[0].getsockname(),
                          api_target=targets[1].getsockname(), insecure_host=insecure_host)
    except PortInUseError as e:
        pytest.skip(str(e))
    return veh, net


def test_heartbeats_go_to_the_configured_targets(targets):
    veh, net = _service(targets)
    try:
        assert f"-> 127.0.0.1:{targets[0].getsockname()[1]}" in net.describe()
        net.service(veh.sim.t_us, 10.0)
        time.sleep(0.05)
        for s in targets:
            assert any(m.get_type() == "HEARTBEAT" for m in _rx(s))
    finally:
        net.close()


def test_insecure_warning_once_a_minute(targets):
    veh, net = _service(targets, insecure_host="0.0.0.0")
    try:
        assert "INSECURE" in net.describe()
        seen = []
        for wall in (0.0, 0.5, 30.0, 59.9, 60.0, 61.0, 119.0, 120.5):
            net.service(veh.sim.t_us, wall)
            time.sleep(0.01)
            seen += [(wall, m.text) for m in _rx(targets[0]) if m.get_type() == "STATUSTEXT"
                     and m.text.startswith("Insecure")]
        assert [w for w, _ in seen] == [0.0, 60.0, 120.5]
        assert seen[0][1] == "Insecure: links bound to 0.0.0.0 without signing"
    finally:
        net.close()


def test_second_service_on_the_same_instance_is_refused(targets):
    veh, net = _service(targets)
    try:
        with pytest.raises(PortInUseError, match=f"UDP port {18570 + INSTANCE} \\(GCS link\\) already in use"):
            LinkService(veh.stack, build_registry(),
                        INSTANCE, 13, gcs_target=targets[0].getsockname(), api_target=targets[1].getsockname())
    finally:
        net.close()
