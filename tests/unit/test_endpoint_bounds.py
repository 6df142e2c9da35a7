"""Endpoint bounds and port hygiene (issue 12): the learned-peer list is capped and expires, the UDP
ports are exclusive (PortInUseError names protocol, port and role), the tlog stops at its cap.

Loopback only: the senders are sockets of this test, the links' default remote is None.
"""
import socket
import time

import pytest
from pymavlink.dialects.v20 import common as M

from autopilot.shell.endpoint import MAX_PEERS, PEER_TIMEOUT_S, PeerTable, PortInUseError, TlogWriter, UdpLink


def test_peer_table_capped_least_recently_heard_first():
    t = PeerTable(max_peers=4, timeout_s=10.0)
    for k in range(4):
        assert t.heard(("127.0.0.1", 1000 + k), 1.0 + k) == []
    t.heard(("127.0.0.1", 1000), 5.0)                       # heard again: now the most recent
    assert t.heard(("127.0.0.1", 2000), 6.0) == [("127.0.0.1", 1001)]
    assert len(t) == 4 and ("127.0.0.1", 1000) in t and t.evicted == 1


def test_peer_table_expires_stale_peers_first():
    t = PeerTable(max_peers=3, timeout_s=10.0)
    t.heard(("127.0.0.1", 1), 0.0)
    t.heard(("127.0.0.1", 2), 8.0)
    t.heard(("127.0.0.1", 3), 9.0)
    assert t.heard(("127.0.0.1", 4), 10.5) == [("127.0.0.1", 1)]     # expired, not an eviction
    assert t.evicted == 0
    assert sorted(t.expire(19.5)) == [("127.0.0.1", 2), ("127.0.0.1", 3)]
    assert len(t) == 1


def _hb_frame():
    mav = M.MAVLink(None, srcSystem=245, srcComponent=190)
    return bytes(M.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3).pack(mav))


def test_udp_link_peer_list_bounded_with_parsers():
    link = UdpLink("api", ("127.0.0.1", 0), None)
    port = link.sock.getsockname()[1]
    senders = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(MAX_PEERS + 8)]
    try:
        frame = _hb_frame()
        got = 0
        for k, s in enumerate(senders):
            s.sendto(frame, ("127.0.0.1", port))
            time.sleep(0.002)
            got += sum(1 for _ in link.receive(100.0 + k * 0.01))
        for _ in range(50):
            got += sum(1 for _ in link.receive(101.0))
            if got >= len(senders):
                break
        assert got == len(senders)
        assert len(link.peers) == MAX_PEERS and len(link.parsers) == MAX_PEERS
        assert set(link.parsers) == set(link.peers)
        assert link.peer_table.evicted == len(senders) - MAX_PEERS
        assert link.targets(101.0 + PEER_TIMEOUT_S + 1) == set()        # all silent: expired
        assert link.parsers == {}
    finally:
        for s in senders:
            s.close()
        link.close()


def test_second_bind_fails_with_a_named_port():
    first = UdpLink("gcs", ("127.0.0.1", 0), None)
    port = first.sock.getsockname()[1]
    try:
        with pytest.raises(PortInUseError) as e:
            UdpLink("gcs", ("127.0.0.1", port), None)
        assert str(e.value) == f"UDP port {port} (GCS link) already in use"
        assert isinstance(e.value, OSError)
    finally:
        first.close()
    UdpLink("gcs", ("127.0.0.1", port), None).close()         # free again once the first is closed


def test_tlog_capped(tmp_path):
    path = tmp_path / "t.tlog"
    w = TlogWriter(str(path), max_bytes=100)
    for _ in range(10):
        w.write(b"x" * 22, 0.0)                          # 30 bytes a record
    w.close()
    assert path.stat().st_size == 90 and w.dropped == 7
