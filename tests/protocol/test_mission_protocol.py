"""MissionServer with a fake clock (integers in microseconds) and a fake ground station."""
import math

import pytest
from pymavlink.dialects.v20 import common as mavlink

from autopilot.mavlink import mission_protocol as mp
from autopilot.mavlink.mission_protocol import MissionItem, MissionServer
from tests.protocol.mav_helpers import OTHER_PEER, PEER, Peer, roundtrip, types

NAN = float("nan")
LAT, LON = 473977420, 85455940


def wp(seq, north=0, frame=3, cmd=16, z=10.0, **kw):
    return MissionItem(seq, frame, cmd, int(seq == 0), 1, 0.0, 1.0, 0.0, NAN, LAT + north, LON, z, **kw)


def send_item(gcs, item, target=(1, 1)):
    return gcs.msg("mission_item_int", *target, item.seq, item.frame, item.command, item.current,
                   item.autocontinue, item.param1, item.param2, item.param3, item.param4, item.x, item.y,
                   item.z, item.mission_type)


def upload(srv, gcs, items, now=0, peer=PEER, mission_type=0):
    """Drive a complete upload; returns the final MISSION_ACK type (or None) and the requests seen."""
    outs = srv.handle(gcs.msg("mission_count", 1, 1, len(items), mission_type), now, peer)
    requests = []
    for _ in range(len(items) + 2):
        assert len(outs) == 1, types(outs)
        m = roundtrip(outs[0].msg)
        assert outs[0].peer == peer
        if m.get_type() == "MISSION_ACK":
            return m.type, requests
        assert m.get_type() == "MISSION_REQUEST_INT"
        assert (m.target_system, m.target_component, m.mission_type) == (245, 190, mission_type)
        requests.append(m.seq)
        now += 1000
        outs = srv.handle(send_item(gcs, items[m.seq]), now, peer)
    raise AssertionError("upload did not finish")


def download(srv, gcs, now=0, peer=PEER, mission_type=0):
    (o,) = srv.handle(gcs.msg("mission_request_list", 1, 1, mission_type), now, peer)
    c = roundtrip(o.msg)
    assert c.get_type() == "MISSION_COUNT" and c.mission_type == mission_type
    items = []
    for seq in range(c.count):
        (o,) = srv.handle(gcs.msg("mission_request_int", 1, 1, seq, mission_type), now, peer)
        m = roundtrip(o.msg)
        assert m.get_type() == "MISSION_ITEM_INT" and m.seq == seq
        items.append(MissionItem.from_msg(m))
    srv.handle(gcs.msg("mission_ack", 1, 1, 0, mission_type), now, peer)
    return items


def keys(items):
    return [it.wire_key() for it in items]


@pytest.fixture
def srv():
    return MissionServer(1, 1)


@pytest.fixture
def gcs():
    return Peer()


THREE = [wp(0), wp(1, 1000), wp(2, 2000)]


def test_upload_three_items(srv, gcs):
    # When a 3-item mission is uploaded
    ack, requests = upload(srv, gcs, THREE)
    # Then items were requested in order with MISSION_REQUEST_INT and ACCEPTED
    assert ack == mavlink.MAV_MISSION_ACCEPTED and requests == [0, 1, 2]
    assert keys(srv.mission) == keys(THREE)
    assert srv.mission_version == 1 and not srv.uploading


def test_lost_item_is_rerequested_every_250ms_then_completes(srv, gcs):
    # Given an upload whose item 1 got lost
    srv.handle(gcs.msg("mission_count", 1, 1, 3, 0), 0, PEER)
    (o,) = srv.handle(send_item(gcs, THREE[0]), 10_000, PEER)
    assert roundtrip(o.msg).seq == 1
    # When time passes without the item
    assert srv.poll(200_000) == []                 # < 250 ms after the request: nothing yet
    (r1,) = srv.poll(260_000)                      # Then re-requested after 250 ms
    assert roundtrip(r1.msg).get_type() == "MISSION_REQUEST_INT" and roundtrip(r1.msg).seq == 1
    assert r1.peer == PEER
    assert srv.poll(300_000) == []
    (r2,) = srv.poll(510_000)                      # and every 250 ms
    assert roundtrip(r2.msg).seq == 1
    # And the upload completes when the item finally arrives
    (o,) = srv.handle(send_item(gcs, THREE[1]), 600_000, PEER)
    assert roundtrip(o.msg).seq == 2
    (o,) = srv.handle(send_item(gcs, THREE[2]), 610_000, PEER)
    assert roundtrip(o.msg).get_type() == "MISSION_ACK" and roundtrip(o.msg).type == 0
    assert keys(srv.mission) == keys(THREE)


def test_lost_first_request_and_repeated_count(srv, gcs):
    srv.handle(gcs.msg("mission_count", 1, 1, 3, 0), 0, PEER)
    # the GCS repeats MISSION_COUNT (our request 0 was lost): request 0 again, same transfer
    (o,) = srv.handle(gcs.msg("mission_count", 1, 1, 3, 0), 500_000, PEER)
    assert roundtrip(o.msg).seq == 0
    for it in THREE:
        outs = srv.handle(send_item(gcs, it), 600_000, PEER)
    assert roundtrip(outs[0].msg).get_type() == "MISSION_ACK"
    assert len(srv.mission) == 3


def test_duplicate_item_is_ignored_and_last_item_repeat_reacked(srv, gcs):
    srv.handle(gcs.msg("mission_count", 1, 1, 3, 0), 0, PEER)
    srv.handle(send_item(gcs, THREE[0]), 1, PEER)
    # a duplicate of item 0 (retransmission) is ignored
    assert srv.handle(send_item(gcs, THREE[0]), 2, PEER) == []
    srv.handle(send_item(gcs, THREE[1]), 3, PEER)
    (ack,) = srv.handle(send_item(gcs, THREE[2]), 4, PEER)
    assert roundtrip(ack.msg).type == mavlink.MAV_MISSION_ACCEPTED
    # the GCS lost our ACK and resends the last item: ACCEPTED again, mission stored once
    (ack2,) = srv.handle(send_item(gcs, THREE[2]), 5, PEER)
    assert roundtrip(ack2.msg).get_type() == "MISSION_ACK" and roundtrip(ack2.msg).type == 0
    assert srv.mission_version == 1 and len(srv.mission) == 3


def test_out_of_sequence_item_is_ignored_and_rerequest_continues(srv, gcs):
    srv.handle(gcs.msg("mission_count", 1, 1, 3, 0), 0, PEER)
    # item 2 arrives while item 0 is expected
    assert srv.handle(send_item(gcs, THREE[2]), 1000, PEER) == []
    (r,) = srv.poll(300_000)
    assert roundtrip(r.msg).seq == 0
    ack, _ = upload(srv, gcs, THREE, now=400_000)
    assert ack == 0


def test_timeout_after_5s_keeps_the_old_mission(srv, gcs):
    # Given a stored mission and a new upload that stalls after one item
    upload(srv, gcs, THREE)
    old = keys(srv.mission)
    t0 = 1_000_000
    srv.handle(gcs.msg("mission_count", 1, 1, 5, 0), t0, PEER)
    srv.handle(send_item(gcs, wp(0, 5)), t0 + 1000, PEER)
    # When nothing more arrives: re-requests every 250 ms ...
    reqs = []
    for t in range(t0 + 100_000, t0 + 5_000_000, 50_000):
        reqs += srv.poll(t)
    assert len(reqs) >= 18 and set(types(reqs)) == {"MISSION_REQUEST_INT"}
    assert srv.uploading
    # ... and after 5 s without an item the transfer is abandoned
    outs = srv.poll(t0 + 1000 + 5_000_000)
    assert types(outs) == ["MISSION_ACK"]
    assert roundtrip(outs[0].msg).type == mavlink.MAV_MISSION_OPERATION_CANCELLED
    assert not srv.uploading and srv.poll(t0 + 7_000_000) == []
    # Then the previous mission is intact
    assert keys(srv.mission) == old and srv.mission_version == 1
    assert any("timeout" in e.text.lower() for e in srv.take_events())


def test_latitude_95_refused_with_invalid_param5_and_previous_mission_kept(srv, gcs):
    upload(srv, gcs, THREE)
    old = keys(srv.mission)
    bad = [wp(0), MissionItem(1, 3, 16, 0, 1, 0.0, 1.0, 0.0, NAN, 950000000, LON, 10.0), wp(2)]
    ack, requests = upload(srv, gcs, bad, now=10_000_000)
    assert ack == mavlink.MAV_MISSION_INVALID_PARAM5_X
    assert requests == [0, 1]
    assert keys(srv.mission) == old and srv.mission_version == 1
    assert keys(download(srv, gcs)) == old
    assert srv.poll(20_000_000) == []              # no lingering transfer


def test_longitude_beyond_180_refused(srv, gcs):
    bad = [MissionItem(0, 3, 16, 1, 1, 0.0, 1.0, 0.0, NAN, LAT, 1800000001, 10.0)]
    assert upload(srv, gcs, bad)[0] == mavlink.MAV_MISSION_INVALID_PARAM6_Y


def test_nan_altitude_refused_invalid(srv, gcs):
    assert upload(srv, gcs, [wp(0, z=NAN)])[0] == mavlink.MAV_MISSION_INVALID
    assert upload(srv, gcs, [wp(0, z=math.inf)])[0] == mavlink.MAV_MISSION_INVALID


def test_too_many_items_no_space(gcs):
    srv = MissionServer(1, 1, max_items=10)
    (o,) = srv.handle(gcs.msg("mission_count", 1, 1, 11, 0), 0, PEER)
    m = roundtrip(o.msg)
    assert m.get_type() == "MISSION_ACK" and m.type == mavlink.MAV_MISSION_NO_SPACE
    assert not srv.uploading


def test_mission_count_65535_no_space(srv, gcs):
    (o,) = srv.handle(gcs.msg("mission_count", 1, 1, 65535, 0), 0, PEER)
    assert roundtrip(o.msg).type == mavlink.MAV_MISSION_NO_SPACE
    assert not srv.uploading and srv.poll(1_000_000) == []


def test_unsupported_command(srv, gcs):
    ack, _ = upload(srv, gcs, [wp(0), wp(1, cmd=45678)])
    assert ack == mavlink.MAV_MISSION_UNSUPPORTED
    assert srv.mission == ()


def test_unsupported_frame(srv, gcs):
    assert upload(srv, gcs, [wp(0, frame=1)])[0] == mavlink.MAV_MISSION_UNSUPPORTED_FRAME    # LOCAL_NED
    assert upload(srv, gcs, [wp(0, frame=4)])[0] == mavlink.MAV_MISSION_UNSUPPORTED_FRAME
    assert upload(srv, gcs, [wp(0, frame=2)])[0] == mavlink.MAV_MISSION_UNSUPPORTED_FRAME    # waypoint needs a position


@pytest.mark.parametrize("frame", [0, 3, 5, 6, 10, 11])
def test_global_frames_accepted(srv, gcs, frame):
    assert upload(srv, gcs, [wp(0, frame=frame)])[0] == 0
    assert srv.mission[0].frame == frame


def test_mavsdk_style_plan_with_camera_items_accepted(srv, gcs):
    # Given the items MAVSDK's Mission plugin makes (speed, delay, photo, gimbal, RTL)
    items = [
        wp(0),
        MissionItem(1, 2, 178, 0, 1, 1.0, 5.0, -1.0, 0.0, 0, 0, NAN),
        MissionItem(2, 3, 16, 0, 1, 0.5, 2.0, 0.0, 90.0, LAT + 100, LON, 15.0),
        MissionItem(3, 2, 93, 0, 1, 3.0, -1.0, -1.0, -1.0, 0, 0, NAN),
        MissionItem(4, 2, 2000, 0, 1, 0.0, 0.0, 1.0, 0.0, 0, 0, NAN),
        MissionItem(5, 2, 1000, 0, 1, 0.0, -90.0, NAN, NAN, 0, 0, NAN),
        MissionItem(6, 2, 1001, 0, 1, -2.0, -2.0, NAN, NAN, 0, 0, NAN),
        MissionItem(7, 2, 2500, 0, 1, 0.0, 0.0, 0.0, 0.0, 0, 0, NAN),
        MissionItem(8, 2, 206, 0, 1, 10.0, 0.0, 1.0, 0.0, 0, 0, NAN),
        MissionItem(9, 2, 20, 0, 1, NAN, NAN, NAN, NAN, 0, 0, NAN),
    ]
    ack, _ = upload(srv, gcs, items)
    assert ack == 0
    assert keys(download(srv, gcs)) == keys(items)


def test_qgc_style_plan_accepted(srv, gcs):
    items = [MissionItem(0, 3, 22, 1, 1, 0.0, 0.0, 0.0, NAN, LAT, LON, 12.0),
             wp(1, 100), wp(2, 200),
             MissionItem(3, 2, 177, 0, 1, 1.0, 2.0, 0.0, 0.0, 0, 0, 0.0),     # DO_JUMP to seq 1, twice
             MissionItem(4, 3, 21, 0, 1, 0.0, 0.0, 0.0, NAN, LAT, LON, 0.0)]
    assert upload(srv, gcs, items)[0] == 0


def test_do_jump_outside_the_plan_refused(srv, gcs):
    items = [wp(0), MissionItem(1, 2, 177, 0, 1, 7.0, 1.0, 0.0, 0.0, 0, 0, 0.0)]
    assert upload(srv, gcs, items)[0] == mavlink.MAV_MISSION_INVALID_PARAM1
    assert srv.mission == ()


def test_download_round_trip_marks_active_item_current(srv, gcs):
    upload(srv, gcs, THREE)
    srv.set_active_seq(1)
    (o,) = srv.handle(gcs.msg("mission_request_int", 1, 1, 1, 0), 0, PEER)
    assert roundtrip(o.msg).current == 1
    (o,) = srv.handle(gcs.msg("mission_request_int", 1, 1, 0, 0), 0, PEER)
    assert roundtrip(o.msg).current == 0
    assert keys(download(srv, gcs)) == keys(THREE)


def test_legacy_mission_request_answered_with_item_int(srv, gcs):
    upload(srv, gcs, THREE)
    (o,) = srv.handle(gcs.msg("mission_request", 1, 1, 2, 0), 0, PEER)
    m = roundtrip(o.msg)
    assert m.get_type() == "MISSION_ITEM_INT" and m.seq == 2 and m.x == THREE[2].x


def test_legacy_mission_item_float_is_converted(srv, gcs):
    srv.handle(gcs.msg("mission_count", 1, 1, 1, 0), 0, PEER)
    (o,) = srv.handle(gcs.msg("mission_item", 1, 1, 0, 3, 16, 1, 1, 0.0, 1.0, 0.0, NAN, 47.397742, 8.545594,
                              10.0, 0), 1, PEER)
    assert roundtrip(o.msg).type == 0
    assert abs(srv.mission[0].x - 473977420) <= 40 and abs(srv.mission[0].y - 85455940) <= 10   # float32 resolution


def test_legacy_mission_item_nan_latitude_refused(srv, gcs):
    srv.handle(gcs.msg("mission_count", 1, 1, 1, 0), 0, PEER)
    (o,) = srv.handle(gcs.msg("mission_item", 1, 1, 0, 3, 16, 1, 1, 0.0, 1.0, 0.0, NAN, NAN, 8.5, 10.0, 0), 1, PEER)
    assert roundtrip(o.msg).type == mavlink.MAV_MISSION_INVALID_PARAM5_X


def test_request_beyond_the_plan_gets_error(srv, gcs):
    upload(srv, gcs, THREE)
    (o,) = srv.handle(gcs.msg("mission_request_int", 1, 1, 65535, 0), 0, PEER)
    assert roundtrip(o.msg).get_type() == "MISSION_ACK" and roundtrip(o.msg).type == mavlink.MAV_MISSION_ERROR


def test_clear_all(srv, gcs):
    upload(srv, gcs, THREE)
    (o,) = srv.handle(gcs.msg("mission_clear_all", 1, 1, 0), 0, PEER)
    m = roundtrip(o.msg)
    assert m.get_type() == "MISSION_ACK" and m.type == 0 and m.target_system == 245
    assert srv.mission == () and srv.mission_version == 2
    assert download(srv, gcs) == []


def test_count_zero_clears(srv, gcs):
    upload(srv, gcs, THREE)
    (o,) = srv.handle(gcs.msg("mission_count", 1, 1, 0, 0), 0, PEER)
    assert roundtrip(o.msg).type == 0 and srv.mission == () and not srv.uploading


def test_set_current(srv, gcs):
    upload(srv, gcs, THREE)
    assert srv.handle(gcs.msg("mission_set_current", 1, 1, 2), 0, PEER) == []
    assert srv.take_set_current() == 2
    assert srv.take_set_current() is None
    # out of range: ignored, reported
    srv.handle(gcs.msg("mission_set_current", 1, 1, 65535), 0, PEER)
    assert srv.take_set_current() is None and srv.take_events()
    # the command form (DO_SET_MISSION_CURRENT)
    assert srv.request_set_current(1) and srv.take_set_current() == 1
    assert not srv.request_set_current(float("nan"))


def test_mission_current_message(srv, gcs):
    m = roundtrip(srv.mission_current_msg())
    assert m.total == 65535 and m.mission_state == mp.MISSION_STATE_NO_MISSION
    upload(srv, gcs, THREE)
    m = roundtrip(srv.mission_current_msg(2, mp.MISSION_STATE_ACTIVE, 1))
    assert (m.seq, m.total, m.mission_state, m.mission_mode) == (2, 3, 3, 1)
    assert srv.mission_crc32() != 0


def test_not_for_us_is_ignored(srv, gcs):
    assert srv.handle(gcs.msg("mission_count", 2, 1, 3, 0), 0, PEER) == []
    assert srv.handle(gcs.msg("mission_count", 1, 50, 3, 0), 0, PEER) == []
    assert srv.handle(gcs.msg("mission_request_list", 7, 1, 0), 0, PEER) == []
    assert not srv.uploading
    # target component 0 (all) and 190 (mission planner) are accepted, like PX4
    assert types(srv.handle(gcs.msg("mission_request_list", 1, 0, 0), 0, PEER)) == ["MISSION_COUNT"]
    assert types(srv.handle(gcs.msg("mission_request_list", 1, 190, 0), 0, PEER)) == ["MISSION_COUNT"]


def test_other_partner_during_upload_gets_error_and_does_not_disturb(srv, gcs):
    srv.handle(gcs.msg("mission_count", 1, 1, 3, 0), 0, PEER)
    qgc = Peer(255, 190)
    (o,) = srv.handle(qgc.msg("mission_count", 1, 1, 2, 0), 1, OTHER_PEER)
    assert o.peer == OTHER_PEER and roundtrip(o.msg).type == mavlink.MAV_MISSION_ERROR
    # an item from the other partner is ignored
    assert srv.handle(send_item(qgc, THREE[0]), 2, OTHER_PEER) == []
    # the first upload proceeds
    for it in THREE:
        outs = srv.handle(send_item(gcs, it), 3, PEER)
    assert roundtrip(outs[0].msg).type == 0


def test_same_partner_new_count_restarts(srv, gcs):
    srv.handle(gcs.msg("mission_count", 1, 1, 3, 0), 0, PEER)
    srv.handle(send_item(gcs, THREE[0]), 1, PEER)
    # the operator retries with another mission
    two = [wp(0, 7), wp(1, 8)]
    ack, requests = upload(srv, gcs, two, now=10)
    assert ack == 0 and requests == [0, 1] and keys(srv.mission) == keys(two)


def test_cancel_by_partner(srv, gcs):
    srv.handle(gcs.msg("mission_count", 1, 1, 3, 0), 0, PEER)
    srv.handle(gcs.msg("mission_ack", 1, 1, mavlink.MAV_MISSION_OPERATION_CANCELLED, 0), 1, PEER)
    assert not srv.uploading and srv.poll(1_000_000) == []


def test_fence_and_rally_are_stored_and_served_separately(srv, gcs):
    upload(srv, gcs, THREE)
    fence = [MissionItem(i, 0, 5001, 0, 1, 4.0, 0, 0, 0, LAT + d, LON + e, 0.0, mission_type=1)
             for i, (d, e) in enumerate([(0, 0), (1000, 0), (1000, 1000), (0, 1000)])]
    fence.append(MissionItem(4, 0, 5004, 0, 1, 20.0, 0, 0, 0, LAT, LON, 0.0, mission_type=1))
    assert upload(srv, gcs, fence, mission_type=1)[0] == 0
    rally = [MissionItem(0, 3, 5100, 0, 1, 0, 0, 0, 0, LAT, LON, 30.0, mission_type=2)]
    assert upload(srv, gcs, rally, mission_type=2)[0] == 0
    assert keys(download(srv, gcs, mission_type=1)) == keys(fence)
    assert keys(download(srv, gcs, mission_type=2)) == keys(rally)
    assert keys(srv.mission) == keys(THREE) and srv.mission_version == 1
    assert srv.fence_version == 1 and srv.rally_version == 1
    # a waypoint is not a fence item; a 2-vertex polygon is refused (PX4: ERROR)
    assert upload(srv, gcs, [wp(0, mission_type=1)], mission_type=1)[0] == mavlink.MAV_MISSION_UNSUPPORTED
    two = [MissionItem(0, 0, 5001, 0, 1, 2.0, 0, 0, 0, LAT, LON, 0.0, mission_type=1)]
    assert upload(srv, gcs, two, mission_type=1)[0] == mavlink.MAV_MISSION_ERROR
    assert len(srv.fence) == 5
    # too many rally points
    (o,) = srv.handle(gcs.msg("mission_count", 1, 1, 9, 2), 0, PEER)
    assert roundtrip(o.msg).type == mavlink.MAV_MISSION_NO_SPACE
    # clear ALL clears the three
    (o,) = srv.handle(gcs.msg("mission_clear_all", 1, 1, 255), 0, PEER)
    assert roundtrip(o.msg).type == 0 and roundtrip(o.msg).mission_type == 255
    assert srv.mission == () and srv.fence == () and srv.rally == ()


def test_empty_fence_download_and_unknown_type(srv, gcs):
    assert download(srv, gcs, mission_type=1) == []
    (o,) = srv.handle(gcs.msg("mission_count", 1, 1, 3, 17), 0, PEER)
    assert roundtrip(o.msg).type == mavlink.MAV_MISSION_INVALID


def test_garbage_messages_never_raise(srv, gcs):
    # fuzz-like values as the acceptance fuzzer sends them, with spoofed ids
    import random
    rng = random.Random(3)
    upload(srv, gcs, THREE)
    for i in range(3000):
        p = Peer(rng.randrange(1, 256), rng.randrange(256))
        t = (1, 1) if rng.random() < 0.8 else (rng.randrange(256), rng.randrange(256))
        kind = rng.randrange(7)
        if kind == 0:
            m = p.msg("mission_count", *t, rng.choice([65535, 60000, rng.randrange(5000, 65536)]),
                      rng.choice([0, 1, 2, 255, 17]))
        elif kind == 1:
            m = p.msg("mission_item_int", *t, rng.randrange(65536), rng.randrange(256), rng.randrange(65536),
                      rng.randrange(256), rng.randrange(256), NAN, math.inf, -math.inf, 3.4e38,
                      rng.choice([2**31 - 1, -2**31, 950000000]), rng.choice([2**31 - 1, -2**31]),
                      rng.choice([NAN, math.inf]), rng.choice([0, 1, 2, 255]))
        elif kind == 2:
            m = p.msg("mission_item", *t, rng.randrange(65536), rng.randrange(256), rng.randrange(65536), 0, 1,
                      NAN, NAN, NAN, NAN, NAN, NAN, NAN, rng.choice([0, 255]))
        elif kind == 3:
            m = p.msg("mission_request_int", *t, rng.choice([65535, rng.randrange(65536)]), rng.choice([0, 1, 2, 255]))
        elif kind == 4:
            m = p.msg("mission_set_current", *t, rng.choice([65535, 60000]))
        elif kind == 5:
            m = p.msg("mission_ack", *t, rng.randrange(256), rng.choice([0, 1, 2, 255]))
        else:
            m = p.msg("mission_request_list", *t, rng.choice([255, 17, 3]))
        srv.handle(m, i * 500, ("fuzz", i % 3))
        srv.poll(i * 500)
    assert srv.errors == 0
    assert keys(download(srv, gcs)) == keys(THREE)


def test_lossy_link_upload_of_100_items_completes_with_rerequests():
    # Given a link that drops 20 % of datagrams each way and a GCS that, like MAVSDK, only answers
    # requests (and repeats MISSION_COUNT every 0.5 s until the first request arrives)
    import random
    rng = random.Random(11)
    srv, gcs = MissionServer(1, 1), Peer()
    items = [wp(i, 100 * i) for i in range(100)]
    lost = lambda: rng.random() < 0.2          # noqa: E731
    inbox = []                                 # what reaches the GCS

    def deliver(outs):
        inbox.extend(roundtrip(o.msg) for o in outs if not lost())

    now, got_request, last_count, ack = 0, False, -10**9, None
    rerequests = 0
    while now < 120_000_000 and ack is None:
        if not got_request and now - last_count >= 500_000:
            last_count = now
            if not lost():
                deliver(srv.handle(gcs.msg("mission_count", 1, 1, len(items), 0), now, PEER))
        while inbox:
            m = inbox.pop(0)
            if m.get_type() == "MISSION_ACK":
                ack = m.type
            elif m.get_type() == "MISSION_REQUEST_INT":
                got_request = True
                if not lost():
                    deliver(srv.handle(send_item(gcs, items[m.seq]), now, PEER))
        now += 10_000
        polled = srv.poll(now)
        rerequests += len(polled)
        deliver(polled)
    # Then every item got through thanks to the 250 ms re-requests
    assert ack == mavlink.MAV_MISSION_ACCEPTED or (ack is None and len(srv.mission) == 100)
    assert keys(srv.mission) == keys(items)
    assert rerequests > 10
