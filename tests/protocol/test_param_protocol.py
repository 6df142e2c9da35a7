"""ParamServer against a test-local ParamStore (not the flight stack's registry)."""
import struct

import pytest

from autopilot.mavlink.codec import (PARAM_INT32, PARAM_REAL32, param_raw_bytes, param_set_message,
                                     param_value_decode)
from autopilot.mavlink.param_protocol import HASH_INDEX, HASH_PARAM, ParamServer
from autopilot.params import INT32, ParamDef, ParamStore
from tests.protocol.mav_helpers import OTHER_PEER, PEER, Peer, roundtrip, types

DEFS = [
    ParamDef("MIS_TAKEOFF_ALT", 2.5, 0.0, 80.0, "m"),
    ParamDef("RTL_RETURN_ALT", 60.0, 0.0, 500.0, "m"),
    ParamDef("SYS_AUTOSTART", 4001, 0, 9999999, type=INT32),
    ParamDef("MAV_SYS_ID", 1, 1, 254, type=INT32),
    ParamDef("CAL_ACC0_ID", 1310988, -2**31, 2**31 - 1, type=INT32),
    ParamDef("MC_ROLL_P", 6.5, 0.0, 12.0),
    ParamDef("NAV_DLL_ACT", 0, 0, 6, type=INT32),
]


@pytest.fixture
def store():
    return ParamStore(DEFS)


@pytest.fixture
def srv(store):
    return ParamServer(store, sysid=1, compid=1)


@pytest.fixture
def gcs():
    return Peer()


def rx(outs):
    return [roundtrip(o.msg) for o in outs]


def value(m):
    return param_value_decode(param_raw_bytes(m), m.param_type)


def test_list_every_index_once_with_consistent_count_then_hash(srv, store, gcs):
    # When a GCS asks for the list (target component 0 = all)
    outs = srv.handle(gcs.msg("param_request_list", 1, 0), 0, PEER)
    msgs = rx(outs)
    # Then each parameter comes once, to the requester, with a constant param_count
    assert all(o.peer == PEER for o in outs)
    listed = [m for m in msgs if m.param_index != HASH_INDEX]
    assert sorted(m.param_index for m in listed) == list(range(len(store)))
    assert {m.param_count for m in msgs} == {len(store)}
    assert [m.param_id for m in listed] == store.names
    # And the types and (bytewise) values are right
    by_name = {m.param_id: m for m in listed}
    assert by_name["MIS_TAKEOFF_ALT"].param_type == PARAM_REAL32 and value(by_name["MIS_TAKEOFF_ALT"]) == 2.5
    assert by_name["SYS_AUTOSTART"].param_type == PARAM_INT32 and value(by_name["SYS_AUTOSTART"]) == 4001
    assert param_raw_bytes(by_name["SYS_AUTOSTART"]) == struct.pack("<i", 4001)
    # And _HASH_CHECK comes last with index 65535
    assert msgs[-1].param_id == HASH_PARAM and msgs[-1].param_index == HASH_INDEX
    assert struct.unpack("<I", param_raw_bytes(msgs[-1]))[0] == srv.hash_check()


def test_list_target_component_1_and_wrong_target(srv, gcs, store):
    assert len(srv.handle(gcs.msg("param_request_list", 1, 1), 0, PEER)) == len(store) + 1
    assert srv.handle(gcs.msg("param_request_list", 2, 1), 0, PEER) == []
    assert srv.handle(gcs.msg("param_request_list", 1, 50), 0, PEER) == []


def test_paced_list(store, gcs):
    srv = ParamServer(store, burst=3, interval_us=10_000)
    first = srv.handle(gcs.msg("param_request_list", 1, 1), 0, PEER)
    assert len(first) == 3 and srv.streaming
    rest = []
    t = 0
    while srv.streaming:
        t += 10_000
        rest += srv.poll(t)
    msgs = rx(first + rest)
    assert sorted(m.param_index for m in msgs[:-1]) == list(range(len(store)))
    assert msgs[-1].param_id == HASH_PARAM


def test_hash_changes_with_a_value(srv, gcs):
    h = srv.hash_check()
    srv.handle(param_set_message_rx(gcs, "MC_ROLL_P", 7.0, PARAM_REAL32), 0, PEER)
    assert srv.hash_check() != h


def param_set_message_rx(gcs, name, v, t, target=(1, 1)):
    return gcs.msg(param_set_message(target[0], target[1], name, v, t))


def test_read_by_index_and_by_name(srv, store, gcs):
    i = store.index("RTL_RETURN_ALT")
    (o,) = srv.handle(gcs.msg("param_request_read", 1, 1, b"", i), 0, PEER)
    m = roundtrip(o.msg)
    assert o.peer == PEER and m.param_id == "RTL_RETURN_ALT" and m.param_index == i and value(m) == 60.0
    (o,) = srv.handle(gcs.msg("param_request_read", 1, 1, b"CAL_ACC0_ID", -1), 0, PEER)
    m = roundtrip(o.msg)
    assert m.param_index == store.index("CAL_ACC0_ID") and value(m) == 1310988 and m.param_count == len(store)
    (o,) = srv.handle(gcs.msg("param_request_read", 1, 0, HASH_PARAM.encode(), -1), 0, PEER)
    assert roundtrip(o.msg).param_index == HASH_INDEX


def test_read_unknown_gives_nothing(srv, gcs):
    assert srv.handle(gcs.msg("param_request_read", 1, 1, b"ZZ_NO_SUCH_PRM", -1), 0, PEER) == []
    assert srv.handle(gcs.msg("param_request_read", 1, 1, b"", 30000), 0, PEER) == []


def test_set_float_echoes_stored_value_broadcast(srv, store, gcs):
    (o,) = srv.handle(param_set_message_rx(gcs, "MIS_TAKEOFF_ALT", 7.5, PARAM_REAL32), 0, PEER)
    m = roundtrip(o.msg)
    assert o.peer is None                                   # broadcast to every link
    assert m.param_id == "MIS_TAKEOFF_ALT" and m.param_type == PARAM_REAL32 and m.param_value == 7.5
    assert m.param_index == store.index("MIS_TAKEOFF_ALT") and m.param_count == len(store)
    assert store["MIS_TAKEOFF_ALT"] == 7.5
    assert srv.take_changes() == ["MIS_TAKEOFF_ALT"] and srv.take_changes() == []


def test_set_int32_bytewise(srv, store, gcs):
    # Given MAVSDK's set_param_int: INT32, the int's bytes in the float field
    (o,) = srv.handle(param_set_message_rx(gcs, "SYS_AUTOSTART", 4002, PARAM_INT32), 0, PEER)
    m = roundtrip(o.msg)
    # Then the int is stored (not the float's value) and echoed bit for bit
    assert store["SYS_AUTOSTART"] == 4002 and isinstance(store["SYS_AUTOSTART"], int)
    assert m.param_type == PARAM_INT32 and param_raw_bytes(m) == struct.pack("<i", 4002)


def test_set_negative_int_with_snan_bit_pattern(srv, store, gcs):
    (o,) = srv.handle(param_set_message_rx(gcs, "CAL_ACC0_ID", -5000000, PARAM_INT32), 0, PEER)
    assert store["CAL_ACC0_ID"] == -5000000
    assert param_raw_bytes(roundtrip(o.msg)) == struct.pack("<i", -5000000)


def test_set_out_of_range_echoes_old_value(srv, store, gcs):
    (o,) = srv.handle(param_set_message_rx(gcs, "MIS_TAKEOFF_ALT", 1000.0, PARAM_REAL32), 0, PEER)
    m = roundtrip(o.msg)
    assert o.peer is None and m.param_id == "MIS_TAKEOFF_ALT" and m.param_value == 2.5
    assert store["MIS_TAKEOFF_ALT"] == 2.5 and srv.rejected_sets == 1 and srv.take_changes() == []
    assert srv.take_events()


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), -float("inf"), 3.4e38])
def test_set_non_finite_echoes_old_value(srv, store, gcs, bad):
    (o,) = srv.handle(gcs.msg("param_set", 1, 1, b"MIS_TAKEOFF_ALT", bad, PARAM_REAL32), 0, PEER)
    assert roundtrip(o.msg).param_value == 2.5 and store["MIS_TAKEOFF_ALT"] == 2.5


@pytest.mark.parametrize("ptype", [0, 6, 200])
def test_set_with_odd_type_never_breaks(srv, store, gcs, ptype):
    (o,) = srv.handle(gcs.msg("param_set", 1, 1, b"MIS_TAKEOFF_ALT", float("nan"), ptype), 0, PEER)
    m = roundtrip(o.msg)
    assert m.param_type == PARAM_REAL32 and m.param_value == 2.5


def test_set_real32_integral_value_to_int_param(srv, store, gcs):
    (o,) = srv.handle(gcs.msg("param_set", 1, 1, b"NAV_DLL_ACT", 2.0, PARAM_REAL32), 0, PEER)
    assert store["NAV_DLL_ACT"] == 2
    assert param_raw_bytes(roundtrip(o.msg)) == struct.pack("<i", 2)


def test_set_same_value_still_echoed_not_a_change(srv, gcs):
    (o,) = srv.handle(param_set_message_rx(gcs, "MC_ROLL_P", 6.5, PARAM_REAL32), 0, PEER)
    assert roundtrip(o.msg).param_value == 6.5 and srv.take_changes() == []


def test_set_unknown_name_sends_nothing_but_is_counted(srv, store, gcs):
    before = dict(store.items())
    assert srv.handle(param_set_message_rx(gcs, "ZZ_NO_SUCH_PRM", 1.0, PARAM_REAL32), 0, PEER) == []
    assert srv.unknown_sets == 1
    ev = srv.take_events()
    assert ev and "ZZ_NO_SUCH_PRM" in ev[0].text
    assert dict(store.items()) == before
    # and the server still answers
    assert len(srv.handle(gcs.msg("param_request_read", 1, 1, b"MIS_TAKEOFF_ALT", -1), 0, PEER)) == 1


def test_set_for_another_system_ignored(srv, store, gcs):
    assert srv.handle(param_set_message_rx(gcs, "MC_ROLL_P", 7.0, PARAM_REAL32, target=(2, 1)), 0, PEER) == []
    assert store["MC_ROLL_P"] == 6.5


def test_garbage_param_set_never_raises(srv, gcs):
    import random
    rng = random.Random(5)
    for _ in range(2000):
        junk = bytes(rng.randrange(256) for _ in range(16))
        srv.handle(gcs.msg("param_set", 1, 1, junk, rng.choice([float("nan"), 1e9, -1.0]), rng.randrange(256)),
                   0, PEER)
        srv.handle(gcs.msg("param_request_read", 1, 1, junk, rng.choice([32767, -2, -32768, 30000])), 0, PEER)
    assert srv.errors == 0


# -- FTP fallback ---------------------------------------------------------------------------------

def ftp_request(gcs, opcode, seq=7, session=0, target=(1, 1)):
    payload = [0] * 251
    payload[0], payload[1], payload[2], payload[3] = seq & 0xFF, seq >> 8, session, opcode
    name = b"@PARAM/param.pck?withdefaults=1"
    payload[4] = len(name)
    payload[12:12 + len(name)] = list(name)
    return gcs.msg("file_transfer_protocol", 0, *target, payload)


@pytest.mark.parametrize("opcode,reply_opcode,error", [
    (4, 129, 10),      # OpenFileRO -> NAK FileNotFound
    (3, 129, 10),      # ListDirectory -> NAK FileNotFound
    (5, 129, 4),       # ReadFile -> NAK InvalidSession
    (9, 129, 7),       # CreateDirectory -> NAK UnknownCommand
    (1, 128, None),    # TerminateSession -> ACK
])
def test_ftp_is_answered_at_once(srv, gcs, opcode, reply_opcode, error):
    (o,) = srv.handle(ftp_request(gcs, opcode, seq=300, session=2), 0, OTHER_PEER)
    m = roundtrip(o.msg)
    p = list(m.payload)
    assert o.peer == OTHER_PEER and (m.target_system, m.target_component) == (245, 190)
    assert p[0] | (p[1] << 8) == 301 and p[2] == 2 and p[3] == reply_opcode and p[5] == opcode
    if error is not None:
        assert p[4] == 1 and p[12] == error


def test_ftp_ack_nak_and_other_targets_ignored(srv, gcs):
    assert srv.handle(ftp_request(gcs, 129), 0, PEER) == []
    assert srv.handle(ftp_request(gcs, 128), 0, PEER) == []
    assert srv.handle(ftp_request(gcs, 4, target=(9, 1)), 0, PEER) == []
    assert types(srv.handle(ftp_request(gcs, 4, target=(0, 0)), 0, PEER)) == ["FILE_TRANSFER_PROTOCOL"]
