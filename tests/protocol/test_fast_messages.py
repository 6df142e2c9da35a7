"""The telemetry streams' messages without pymavlink objects frame as pymavlink's ``pack`` does, byte for byte.

:mod:`autopilot.mavlink.fast_messages` generates a class per message from pymavlink's tables (a speed
measure, issue 15).  The reference is pymavlink's own generated ``pack`` method (its hand-written argument
list in wire order, its ``_pack`` trimming and CRC), and the MAVLink specification's CRC_EXTRA computed here
from the field definitions (not pymavlink's number).  Random values within the wire types: negative
numbers, NaN, infinities and -0.0, arrays as lists and tuples, strings shorter than and as long as the
field, extension fields zero and non-zero, all-zero payloads (truncated to one byte).  A class generated
from a pymavlink class whose wire order or CRC extra is wrong must fail the same comparison.
"""
import inspect
import math
import random
import struct

import pytest
from pymavlink.dialects.v20 import common as M
from pymavlink.generator.mavcrc import x25crc

from autopilot.mavlink import framing, telemetry as tm
from autopilot.mavlink.codec import Codec, Parser
from autopilot.mavlink.fast_messages import F, FastMessage, fast_class

pytestmark = pytest.mark.skipif(not framing.framing_available, reason="fastcrc not installed")

_INT = {"int8_t": (-128, 127), "uint8_t": (0, 255), "int16_t": (-2 ** 15, 2 ** 15 - 1), "uint16_t": (0, 2 ** 16 - 1),
        "int32_t": (-2 ** 31, 2 ** 31 - 1), "uint32_t": (0, 2 ** 32 - 1), "int64_t": (-2 ** 63, 2 ** 63 - 1),
        "uint64_t": (0, 2 ** 64 - 1), "uint8_t_mavlink_version": (0, 255)}
_SPECIAL = (math.nan, -math.nan, math.inf, -math.inf, -0.0, 1e-40, -3.4e38)

#: the messages the telemetry streams send (and HEARTBEAT)
STREAMED = sorted(set(tm.STREAMS) | {M.MAVLINK_MSG_ID_HEARTBEAT})


def _extensions(cls):
    """Names of the extension fields: the constructor parameters with a default (pymavlink's convention)."""
    ps = list(inspect.signature(cls.__init__).parameters.values())[1:]
    return {p.name for p in ps if p.default is not inspect.Parameter.empty}


def _scalar(rng, ftype, zero):
    if zero:
        return 0.0 if ftype in ("float", "double") else 0
    if ftype in ("float", "double"):
        r = rng.random()
        if r < 0.15:
            return rng.choice(_SPECIAL)
        return rng.uniform(-1e6, 1e6) if r < 0.9 else rng.uniform(-1.0, 1.0)
    lo, hi = _INT[ftype]
    return rng.choice((lo, hi, -1 if lo < 0 else 1)) if rng.random() < 0.2 else rng.randint(lo, hi)


def _args(cls, rng, zero):
    """Constructor arguments; ``zero(name)`` says which fields are all zero."""
    types = dict(zip(cls.fieldnames, cls.fieldtypes))
    lengths = dict(zip(cls.ordered_fieldnames, cls.array_lengths))
    args = []
    for name in cls.fieldnames:
        ftype, n, z = types[name], lengths[name], zero(name)
        if ftype == "char":
            k = 0 if z else rng.choice((1, n, rng.randint(0, n)))
            args.append("".join(rng.choice("abcXYZ_0 ") for _ in range(k)).encode())
        elif n:
            vals = [_scalar(rng, ftype, z) for _ in range(n)]
            args.append(vals if rng.random() < 0.5 else tuple(vals))
        else:
            args.append(_scalar(rng, ftype, z))
    return args


def _patterns(cls, rng):
    """Which fields are zero: none, the extensions, all but the extensions, the second half, all."""
    ext, names = _extensions(cls), cls.fieldnames
    half = set(cls.ordered_fieldnames[len(names) // 2:])
    return [lambda n: False, lambda n: n in ext, lambda n: n not in ext, lambda n: n in half, lambda n: True,
            lambda n: rng.random() < 0.5]


def _frames_agree(fast_cls, pm_cls, rng, rounds=2) -> bool:
    """Whether the fast class frames every random message as pymavlink's class packs it."""
    mav = M.MAVLink(None, 0, 0)
    for _ in range(rounds):
        for zero in _patterns(pm_cls, rng):
            args = _args(pm_cls, rng, zero)
            mav.seq, mav.srcSystem, mav.srcComponent = rng.randint(0, 255), rng.randint(1, 255), rng.randint(0, 255)
            if fast_cls(*args).frame_v2(mav.seq, mav.srcSystem, mav.srcComponent) != pm_cls(*args).pack(mav):
                return False
    return True


def _spec_crc_extra(cls) -> int:
    """CRC_EXTRA from the message definition, as the MAVLink generator computes it (base fields, wire order)."""
    crc = x25crc()
    crc.accumulate_str(cls.msgname + " ")
    types = dict(zip(cls.fieldnames, cls.fieldtypes))
    lengths = dict(zip(cls.ordered_fieldnames, cls.array_lengths))
    ext = _extensions(cls)
    for name in cls.ordered_fieldnames:
        if name in ext:
            continue
        crc.accumulate_str(types[name].replace("uint8_t_mavlink_version", "uint8_t") + " ")
        crc.accumulate_str(name + " ")
        if lengths[name]:
            crc.accumulate([lengths[name]])
    return (crc.crc & 0xFF) ^ (crc.crc >> 8)


@pytest.mark.parametrize("mid", STREAMED, ids=lambda m: M.mavlink_map[m].msgname)
def test_streamed_message_frames_as_pymavlink(mid):
    # Given a streamed message id, When random messages are framed by the fast class and by pymavlink,
    # Then the bytes are equal, and the CRC extra is the specification's
    pm = M.mavlink_map[mid]
    fast = getattr(F, pm.__name__)
    assert fast.msg_id == mid and fast._tail == bytes((_spec_crc_extra(pm),))
    assert _frames_agree(fast, pm, random.Random(mid), rounds=25)


@pytest.mark.parametrize("seed", range(2))
def test_every_dialect_message_frames_as_pymavlink(seed):
    # Given every message of the dialect, When framed both ways with random values, Then the bytes are equal
    rng = random.Random(seed)
    n = 0
    for cls in sorted(M.mavlink_map.values(), key=lambda c: c.id):
        assert _frames_agree(fast_class(cls), cls, rng), cls.msgname
        assert cls.crc_extra == _spec_crc_extra(cls), cls.msgname
        n += 1
    assert n > 200


def _doctored(pm, **changes):
    return type(pm.__name__, (pm,), changes)


def test_a_wrong_wire_order_or_crc_extra_is_caught():
    # Given pymavlink classes with two fields of the same type swapped in the wire order, or a wrong CRC
    # extra, When fast classes are made from them, Then the comparison with pymavlink's pack fails
    rng = random.Random(7)
    for pm in (M.MAVLink_attitude_message, M.MAVLink_gps_raw_int_message, M.MAVLink_battery_status_message):
        order = list(pm.ordered_fieldnames)
        i = next(k for k in range(len(order) - 1)
                 if pm.fieldtypes[pm.fieldnames.index(order[k])] == pm.fieldtypes[pm.fieldnames.index(order[k + 1])]
                 and pm.array_lengths[k] == pm.array_lengths[k + 1] == 0)
        order[i], order[i + 1] = order[i + 1], order[i]
        assert not _frames_agree(fast_class(_doctored(pm, ordered_fieldnames=order)), pm, rng), pm.msgname
        assert not _frames_agree(fast_class(_doctored(pm, crc_extra=(pm.crc_extra + 1) % 256)), pm, rng)
        assert _frames_agree(fast_class(pm), pm, rng)


def test_codec_parser_and_pack_take_fast_messages():
    # Given fast messages, When the codec encodes them, Then its sequence advances, the parser decodes the
    # values back, and pack(mav) equals pymavlink's also on a signing link and for MAVLink 1
    c = Codec(7, 1)
    msgs = [F.MAVLink_attitude_message(123, 0.5, -0.25, math.nan, 1.0, 2.0, 3.0),
            F.MAVLink_battery_status_message(0, 0, 1, 2500, [3700] * 10, 120, 500, -1, 80, 0, 1, [0, 0, 0, 0], 0, 0),
            F.MAVLink_heartbeat_message(13, 12, 81, 0, 4, 3)]
    frames = [c.encode(m) for m in msgs]
    assert c.seq == 3
    got = [Parser().feed(f)[0] for f in frames]
    assert [g.get_type() for g in got] == ["ATTITUDE", "BATTERY_STATUS", "HEARTBEAT"]
    assert got[0].roll == 0.5 and math.isnan(got[0].yaw) and got[1].voltages == [3700] * 10 and got[2].custom_mode == 0
    assert [g.get_seq() for g in got] == [0, 1, 2] and {g.get_srcSystem() for g in got} == {7}
    m = msgs[1]
    assert m.get_type() == "BATTERY_STATUS" and m.get_msgId() == 147 and m.current_battery == 120
    assert m.to_dict() == m.to_pymavlink().to_dict()
    for sign in (False, True):
        a, b = M.MAVLink(None, 3, 1), M.MAVLink(None, 3, 1)
        for mav in (a, b):
            mav.seq = 200
            if sign:
                mav.signing.secret_key, mav.signing.sign_outgoing = bytes(range(32)), True
                mav.signing.timestamp, mav.signing.link_id = 123456789, 2
        assert m.pack(a) == m.to_pymavlink().pack(b)
        assert m.pack(a, force_mavlink1=True) == m.to_pymavlink().pack(b, force_mavlink1=True)
    t = F.MAVLink_statustext_message(6, b"Takeoff detected", 9, 0)
    assert t.text == "Takeoff detected" and t.id == 9 and t._text_raw == b"Takeoff detected"


def test_fast_class_takes_pymavlinks_arguments():
    # Given the pymavlink signature, When fast messages are built positionally, by name and with defaults,
    # Then they hold the same values, and a wrong argument count fails as pymavlink's does
    q = F.MAVLink_attitude_quaternion_message(1, 1.0, 0.0, 0.0, 0.0, 0.1, 0.2, 0.3)
    assert q.repr_offset_q == (0, 0, 0, 0) and isinstance(q, FastMessage)
    k = F.MAVLink_attitude_quaternion_message(time_boot_ms=1, q1=1.0, q2=0.0, q3=0.0, q4=0.0, rollspeed=0.1,
                                              pitchspeed=0.2, yawspeed=0.3, repr_offset_q=[1, 2, 3, 4])
    assert k.repr_offset_q == [1, 2, 3, 4] and k.q1 == 1.0
    with pytest.raises(TypeError):
        F.MAVLink_attitude_message(1, 2.0)
    with pytest.raises(struct.error):
        F.MAVLink_attitude_message(1.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0).frame_v2(0, 1, 1)
    with pytest.raises(AttributeError):
        F.MAVLINK_MSG_ID_ATTITUDE
