"""LinkService's receive path (issue 15): one readiness check over the links' sockets per service.

A datagram on either link is read and handled in the same service, in link order; a service with nothing
waiting reads no socket; without ``select.poll`` (the fallback) every link is read as before.  Loopback only;
the targets are sockets of this test and the wall clock is fake.
"""
import select
import socket
import time

import pytest
from pymavlink.dialects.v20 import common as M

from autopilot.param_table import build_registry
from autopilot.shell.endpoint import PortInUseError
from autopilot.shell.link_service import LinkService
from sitl.lockstep import SimConfig
from sitl.vehicle import make_vehicle

INSTANCE = 216


class _Null:
    def write(self, b):
        pass


@pytest.fixture()
def net():
    socks = []
    for _ in range(2):
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.bind(("127.0.0.1", 0))
        s.setblocking(False)
        socks.append(s)
    params = build_registry()
    veh = make_vehicle(SimConfig(seed=1), params, truth_control=True)
    try:
        n = LinkService(veh.stack, params, INSTANCE, 13, gcs_target=socks[0].getsockname(),
                        api_target=socks[1].getsockname())
    except PortInUseError as e:
        pytest.skip(str(e))
    n.sender = socks
    yield n
    n.close()
    for s in socks:
        s.close()


def _reads(net):
    """Count UdpLink.receive calls per link (the wrapped method still reads)."""
    calls = {name: 0 for name in net.links}
    for name, link in net.links.items():
        orig = link.receive

        def counted(*a, _orig=orig, _name=name, **kw):
            calls[_name] += 1
            return _orig(*a, **kw)
        link.receive = counted
    return calls


def _heartbeat(net, sock, port):
    mav = M.MAVLink(_Null(), srcSystem=255, srcComponent=190)
    sock.sendto(bytes(M.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3).pack(mav)), ("127.0.0.1", port))


def _wait_readable(net):
    select.select([link.sock for link in net.links.values()], [], [], 1.0)


@pytest.mark.parametrize("fallback", [False, True])
def test_a_datagram_on_either_link_is_read_in_the_same_service(net, fallback):
    if fallback:
        net._rx_poll = None                       # no select.poll: every link read every service
    calls = _reads(net)
    net.service(1000, 100.0)
    assert net.rx_messages == 0
    quiet = dict(calls)
    assert quiet == ({"gcs": 1, "api": 1} if fallback else {"gcs": 0, "api": 0})
    _heartbeat(net, net.sender[1], 14580 + INSTANCE)        # API link only
    _wait_readable(net)
    net.service(2000, 100.01)
    assert net.rx_messages == 1
    assert calls["api"] == quiet["api"] + 1
    assert calls["gcs"] == quiet["gcs"] + (1 if fallback else 0)
    _heartbeat(net, net.sender[0], 18570 + INSTANCE)        # both links
    _heartbeat(net, net.sender[1], 14580 + INSTANCE)
    _wait_readable(net)
    time.sleep(0.01)                                        # both datagrams delivered
    net.service(3000, 100.02)
    assert net.rx_messages == 3
    assert net.vehicle.gcs_heartbeat_wall == 100.02         # the GCS link's heartbeat was handled
