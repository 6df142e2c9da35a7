"""The codec's fast MAVLink 2 framing gives pymavlink's bytes, for every message type of the dialect.

:func:`autopilot.mavlink.framing.frame_v2` frames the payload the message class builds (a speed measure,
issue 15); pymavlink's ``msg.pack(mav)`` is the reference.  Each message class is filled with random field
values within its wire types (arrays, strings, trailing zeros, all-zero payloads), packed both ways with
the same identity and sequence numbers, and compared byte for byte.
"""
import random
import struct

import pytest
from pymavlink.dialects.v20 import common as M

from autopilot.mavlink import framing
from autopilot.mavlink.codec import Codec, Parser

_INT = {"int8_t": (-128, 127), "uint8_t": (0, 255), "int16_t": (-2 ** 15, 2 ** 15 - 1), "uint16_t": (0, 2 ** 16 - 1),
        "int32_t": (-2 ** 31, 2 ** 31 - 1), "uint32_t": (0, 2 ** 32 - 1), "int64_t": (-2 ** 63, 2 ** 63 - 1),
        "uint64_t": (0, 2 ** 64 - 1), "uint8_t_mavlink_version": (0, 255)}


def _value(rng, ftype, zero):
    if ftype in ("float", "double"):
        return 0.0 if zero else struct.unpack("<f", struct.pack("<f", rng.uniform(-1e4, 1e4)))[0]
    lo, hi = _INT[ftype]
    return 0 if zero else rng.randint(lo, hi)


def _message(cls, rng, zero_tail):
    args = []
    types = dict(zip(cls.fieldnames, cls.fieldtypes))                 # pymavlink: fieldnames order
    lengths = dict(zip(cls.ordered_fieldnames, cls.array_lengths))    # pymavlink: wire order
    names = cls.fieldnames
    for k, name in enumerate(names):
        ftype, n = types[name], lengths[name]
        zero = zero_tail and k >= len(names) // 2
        if ftype == "char":
            text = "" if zero else "".join(rng.choice("abcXYZ_0") for _ in range(rng.randint(0, n)))
            args.append(text.encode())
        elif n:
            args.append([_value(rng, ftype, zero) for _ in range(n)])
        else:
            args.append(_value(rng, ftype, zero))
    return cls(*args)


@pytest.mark.skipif(not framing.framing_available, reason="fastcrc not installed: the codec uses pymavlink's framing")
@pytest.mark.parametrize("seed", range(3))
def test_every_message_type_frames_as_pymavlink_does(seed):
    rng = random.Random(seed)
    ours, ref = Codec(rng.randint(1, 255), rng.randint(0, 255)), M.MAVLink(None, 0, 0)
    ref.srcSystem, ref.srcComponent = ours.sysid, ours.compid
    n = 0
    for cls in sorted(M.mavlink_map.values(), key=lambda c: c.id):
        for zero_tail in (False, True):
            msg = _message(cls, rng, zero_tail)
            ref.seq = ours.seq
            want = msg.pack(ref)
            got = ours.encode(msg)
            assert got == want, cls.msgname
            n += 1
    assert n > 300
    # and the parser takes them back
    frames = [ours.encode(M.MAVLink_statustext_message(6, b"Takeoff detected", 7, 0)),
              ours.encode(M.MAVLink_heartbeat_message(2, 12, 81, 0, 4, 3))]
    msgs = [Parser().feed(f)[0] for f in frames]
    assert [m.get_type() for m in msgs] == ["STATUSTEXT", "HEARTBEAT"] and msgs[0].id == 7
