"""Codec / Parser / bytewise parameter encoding / PX4 custom mode."""
import random
import struct

import pytest
from pymavlink.dialects.v20 import common as mavlink

from autopilot.mavlink.codec import (PARAM_INT32, PARAM_REAL32, PARAM_UINT32, Codec, Parser, RawFloat,
                                     param_raw_bytes, param_set_message, param_value_decode, param_value_encode,
                                     param_value_message, px4_custom_mode, px4_mode_from_custom)


def heartbeat(codec):
    return codec.message("heartbeat", 13, 12, 1, 0x03040000, 3)


# -- encoder --------------------------------------------------------------------------------------

def test_encode_is_mavlink2_with_our_identity_and_counting_sequence():
    # Given a codec for 1/1
    c = Codec(1, 1)
    # When three frames are packed
    frames = [c.encode(heartbeat(c)) for _ in range(3)]
    # Then they are MAVLink 2 from 1/1 with sequence 0, 1, 2
    assert all(f[0] == 0xFD for f in frames)
    msgs = [Parser().feed(f)[0] for f in frames]
    assert [m.get_seq() for m in msgs] == [0, 1, 2]
    assert {(m.get_srcSystem(), m.get_srcComponent()) for m in msgs} == {(1, 1)}


def test_sequence_wraps_at_256():
    c = Codec(3, 1)
    for _ in range(256):
        c.pack("heartbeat", 13, 12, 1, 0, 3)
    assert c.seq == 0


def test_pack_by_name_equals_pack_of_message():
    a, b = Codec(1, 1), Codec(1, 1)
    assert a.pack("mission_ack", 245, 190, 0, 0) == b.encode(b.message("mission_ack", 245, 190, 0, 0))


def test_round_trip_fields():
    c = Codec(1, 1)
    m = c.message("mission_item_int", 245, 190, 7, 3, 16, 1, 1, 0.0, 2.0, 0.0, float("nan"),
                  473977420, 85455940, 15.0, 0)
    (back,) = Parser().feed(c.encode(m))
    assert back.get_type() == "MISSION_ITEM_INT"
    assert (back.seq, back.frame, back.command, back.x, back.y, back.z) == (7, 3, 16, 473977420, 85455940, 15.0)
    assert back.param4 != back.param4   # NaN survives


def test_bad_identity_rejected():
    with pytest.raises(ValueError):
        Codec(0, 1)


# -- parser ---------------------------------------------------------------------------------------

def test_several_frames_and_garbage_in_one_datagram():
    c = Codec(1, 1)
    p = Parser()
    dgram = b"junk" + c.encode(heartbeat(c)) + b"\x00\x01\x02" + c.encode(heartbeat(c))
    assert [m.get_type() for m in p.feed(dgram)] == ["HEARTBEAT", "HEARTBEAT"]
    assert p.stats.frames_ok == 2 and p.stats.garbage_bytes == 7


def test_mavlink1_frame_is_accepted():
    mav = mavlink.MAVLink(None, srcSystem=42, srcComponent=7)
    frame = mav.heartbeat_encode(6, 8, 0, 0, 4).pack(mav, force_mavlink1=True)
    assert frame[0] == 0xFE
    p = Parser()
    (m,) = p.feed(frame)
    assert m.get_type() == "HEARTBEAT" and m.get_srcSystem() == 42 and m.get_srcComponent() == 7
    assert p.stats.mavlink1 == 1


def test_mavlink1_mission_count_has_mission_type_zero():
    mav = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    (m,) = Parser().feed(mav.mission_count_encode(1, 1, 5, 0).pack(mav, force_mavlink1=True))
    assert m.count == 5 and m.mission_type == 0


def test_signed_frame_is_accepted_without_a_key():
    # Given a signing peer
    mav = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    mav.signing.secret_key = bytes(range(32))
    mav.signing.sign_outgoing = True
    mav.signing.link_id = 3
    mav.signing.timestamp = 123456789
    frame = mav.heartbeat_encode(6, 8, 0, 0, 4).pack(mav)
    assert frame[2] & 1      # incompat flag SIGNED
    # When parsed with no key configured
    p = Parser()
    msgs = p.feed(frame)
    # Then it is accepted (as MAVSDK does)
    assert [m.get_type() for m in msgs] == ["HEARTBEAT"] and p.stats.signed == 1


def test_bad_crc_is_dropped_and_counted():
    c = Codec(1, 1)
    f = bytearray(c.encode(heartbeat(c)))
    f[-1] ^= 0xFF
    p = Parser()
    assert p.feed(bytes(f)) == []
    assert p.stats.bad_crc == 1 and p.stats.frames_ok == 0


def test_truncated_frame_is_dropped_and_the_next_datagram_parses():
    c = Codec(1, 1)
    f = c.encode(heartbeat(c))
    p = Parser()
    assert p.feed(f[:-3]) == []
    assert p.stats.truncated == 1
    assert len(p.feed(f)) == 1     # datagram mode: nothing left over to corrupt the next one


def test_unknown_message_id_is_counted():
    # A well-formed MAVLink 2 frame with a message id no dialect knows (the CRC cannot be checked)
    payload = b"\x01\x02\x03"
    frame = bytes([0xFD, len(payload), 0, 0, 9, 1, 1]) + (0xABCDEF).to_bytes(3, "little") + payload + b"\x00\x00"
    p = Parser()
    assert p.feed(frame) == []
    assert p.stats.unknown_id == 1


def test_bad_incompat_flags_counted_as_error():
    c = Codec(1, 1)
    f = bytearray(c.encode(heartbeat(c)))
    f[2] = 0x80
    p = Parser()
    assert p.feed(bytes(f)) == [] and p.stats.errors >= 1


def test_stream_mode_joins_a_frame_split_over_two_feeds():
    c = Codec(1, 1)
    f = c.encode(heartbeat(c)) + c.encode(heartbeat(c))
    p = Parser(stream=True)
    assert p.feed(f[:15]) == []
    assert len(p.feed(f[15:])) == 2


def test_frame_hidden_behind_a_bad_crc_frame_is_found():
    c = Codec(1, 1)
    bad = bytearray(c.encode(heartbeat(c)))
    bad[12] ^= 0x55
    p = Parser()
    msgs = p.feed(bytes(bad) + c.encode(heartbeat(c)))
    assert len(msgs) == 1 and p.stats.bad_crc == 1


def _valid_frames(rng, n):
    """A mix of valid MAVLink 1/2 frames from spoofed ids, as the acceptance fuzzer sends."""
    mav = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    makers = [
        lambda: mav.heartbeat_encode(rng.randrange(256), rng.randrange(256), rng.randrange(256),
                                     rng.randrange(2**32), rng.randrange(256)),
        lambda: mav.mission_count_encode(1, 1, 65535, rng.choice([0, 1, 2, 255])),
        lambda: mav.mission_item_int_encode(1, 1, rng.randrange(65536), rng.randrange(256), rng.randrange(65536),
                                            0, 1, float("nan"), float("inf"), 1e38, -1.0, 2**31 - 1, -2**31,
                                            float("nan"), 0),
        lambda: mav.param_set_encode(1, 1, bytes(rng.randrange(256) for _ in range(16)), float("nan"),
                                     rng.randrange(256)),
        lambda: mav.command_long_encode(1, 1, rng.randrange(65536), 0, *[float("nan")] * 7),
        lambda: mav.file_transfer_protocol_encode(0, 1, 1, [rng.randrange(256) for _ in range(251)]),
        lambda: mav.statustext_encode(6, b"hello"),
    ]
    out = []
    for _ in range(n):
        mav.srcSystem = rng.randrange(256)
        mav.seq = rng.randrange(256)
        m = rng.choice(makers)()
        out.append(m.pack(mav, force_mavlink1=(m.get_msgId() < 256 and rng.random() < 0.2)))
    return out


def test_fuzz_20000_frames_never_raise_and_are_counted():
    # Given 20 000 datagrams: random bytes, bad CRC, truncated and valid frames
    rng = random.Random(1)
    valid = _valid_frames(rng, 2000)
    p = Parser()
    sent_valid = 0
    for i in range(20000):
        k = rng.random()
        if k < 0.25:
            head = rng.choice([b"", b"\xfd", b"\xfe", bytes([0xFD, rng.randrange(256), 0, 0])])
            d = head + bytes(rng.randrange(256) for _ in range(rng.randint(1, 280)))
        else:
            f = bytearray(rng.choice(valid))
            if k < 0.40:
                j = rng.randrange(1, len(f))
                f[j] ^= rng.randint(1, 255)
            elif k < 0.55:
                f = f[:rng.randint(1, len(f) - 1)]
            else:
                sent_valid += 1
            d = bytes(f)
        # When each is fed; Then nothing raises
        p.feed(d)
    s = p.stats
    # Then every intact frame was decoded and the rest counted as dropped or garbage
    assert s.frames_ok >= sent_valid
    assert s.bad_crc > 0 and s.truncated > 0 and s.garbage_bytes > 0
    assert s.mavlink1 > 0
    # And the parser still works
    c = Codec(1, 1)
    assert len(p.feed(c.encode(heartbeat(c)))) == 1


def test_feed_accepts_any_bytes_like_and_empty():
    p = Parser()
    assert p.feed(b"") == [] and p.feed(bytearray(b"\xfd")) == [] and p.feed(memoryview(b"\xfe\x00")) == []


# -- bytewise parameters --------------------------------------------------------------------------

INTS = [0, 1, -1, 42, 4010, -4010, 2**31 - 1, -2**31, 1310988,
        -5000000, -8388607, -4194305, 2139095041, 2143289343, 2143289344]   # includes sNaN bit patterns


@pytest.mark.parametrize("v", INTS)
def test_int32_bytewise_round_trip_on_the_wire(v):
    # Given an INT32 value encoded PX4-style in a PARAM_VALUE
    m = param_value_message("SYS_AUTOSTART", v, PARAM_INT32, 30, 3)
    (back,) = Parser().feed(Codec(1, 1).encode(m))
    # Then the raw bytes are the int's own and decode to the same int
    assert param_raw_bytes(back) == struct.pack("<i", v)
    assert param_value_decode(param_raw_bytes(back), PARAM_INT32) == v


@pytest.mark.parametrize("v", [0, 1, -1, 4010, -123456, 2**31 - 1, -2**31])
def test_int32_encode_decode_as_floats(v):
    f = param_value_encode(v, PARAM_INT32)
    assert isinstance(f, float) and isinstance(f, RawFloat)
    assert f.raw == struct.pack("<i", v)
    assert param_value_decode(f, PARAM_INT32) == v


def test_int_encoding_is_bitwise_not_a_cast():
    assert param_value_encode(1, PARAM_INT32) == struct.unpack("<f", struct.pack("<i", 1))[0]   # 1.4e-45
    assert param_value_encode(1, PARAM_INT32) != 1.0


def test_real32_passes_through():
    assert param_value_encode(7.5, PARAM_REAL32) == 7.5
    assert param_value_decode(7.5, PARAM_REAL32) == 7.5


def test_param_set_message_round_trip():
    m = param_set_message(1, 1, "SYS_AUTOSTART", -5000000, PARAM_INT32)
    (back,) = Parser().feed(Codec(245, 190).encode(m))
    assert back.param_id == "SYS_AUTOSTART"
    assert param_value_decode(param_raw_bytes(back), PARAM_INT32) == -5000000


def test_uint32_and_errors():
    assert param_value_decode(param_value_encode(0xDEADBEEF, PARAM_UINT32), PARAM_UINT32) == 0xDEADBEEF
    with pytest.raises(ValueError):
        param_value_encode(2**31, PARAM_INT32)
    with pytest.raises(ValueError):
        param_value_encode(1.5, PARAM_INT32)
    with pytest.raises(ValueError):
        param_value_encode(1, 77)


# -- PX4 custom mode ------------------------------------------------------------------------------

@pytest.mark.parametrize("main,sub,value", [
    (1, 0, 65536), (2, 0, 131072), (3, 0, 196608), (4, 1, 17039360), (4, 2, 33816576), (4, 3, 50593792),
    (4, 4, 67371008), (4, 5, 84148224), (4, 6, 100925440), (4, 7, 117702656), (4, 8, 134479872),
    (5, 0, 327680), (6, 0, 393216), (7, 0, 458752), (8, 0, 524288)])
def test_px4_custom_mode_table(main, sub, value):
    assert px4_custom_mode(main, sub) == value
    assert px4_mode_from_custom(value) == (main, sub)


def test_px4_custom_mode_range():
    with pytest.raises(ValueError):
        px4_custom_mode(256, 0)
    assert px4_mode_from_custom(0xFFFFFFFF) == (255, 255)
