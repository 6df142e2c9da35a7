"""``Codec.frames`` (a batch framed in one loop, issue 15) gives the bytes and sequence numbers of ``Codec.encode``.

Two codecs with the same identity: one frames a random batch with ``frames``, the other with one ``encode`` per
message.  The batch mixes the telemetry streams' fast messages, pymavlink message objects and messages that
fail to encode (a value outside its wire type: left out, no sequence number taken); batches run past the
sequence number's wrap at 255.  The signing codec's path (pymavlink framing) is compared the same way.
"""
import random

from pymavlink.dialects.v20 import common as M

from autopilot.mavlink.codec import Codec
from autopilot.mavlink.fast_messages import F
from autopilot.mavlink.outbox import Out


def _batch(rng: random.Random, n: int) -> list:
    out = []
    for k in range(n):
        r = rng.random()
        t = rng.randrange(0, 2 ** 32)
        if r < 0.4:
            msg = F.MAVLink_attitude_message(t, rng.uniform(-3, 3), 0.0, rng.uniform(-3, 3), 0.1, 0.0, -0.2)
        elif r < 0.6:
            msg = F.MAVLink_heartbeat_message(13, 12, rng.randrange(256), rng.randrange(2 ** 32), 4, 3)
        elif r < 0.8:
            msg = M.MAVLink_command_ack_message(rng.randrange(65536), rng.randrange(10), 0, 0, 255, 190)
        elif r < 0.9:
            msg = M.MAVLink_statustext_message(6, b"text %d" % k, 0, 0)
        else:           # does not fit its wire type: struct.error at encoding
            msg = (F.MAVLink_heartbeat_message(13, 12, 300, 0, 4, 3) if rng.random() < 0.5
                   else M.MAVLink_command_ack_message(70000, 0, 0, 0, 255, 190))
        out.append(Out(msg, rng.choice((None, "gcs", ("api", ("127.0.0.1", 14540 + k))))))
    return out


def _per_message(codec: Codec, outs: list) -> list:
    got = []
    for msg, peer in outs:
        try:
            got.append((codec.encode(msg), peer))
        except Exception:
            continue
    return got


def test_frames_equal_encode_per_message():
    rng = random.Random(3)
    a, b = Codec(7, 1), Codec(7, 1)
    n_frames = n_failed = 0
    for trial in range(60):
        outs = _batch(rng, rng.randrange(0, 30))
        want = _per_message(b, outs)
        got = a.frames(outs)
        assert got == want, trial
        assert a.seq == b.seq
        n_frames += len(got)
        n_failed += len(outs) - len(got)
    assert n_frames > 300 and n_failed > 20       # past the sequence wrap, failures included


def test_frames_of_a_signing_codec_equal_encode():
    rng = random.Random(5)
    a, b = Codec(9, 1), Codec(9, 1)
    key = bytes(range(32))
    for c in (a, b):
        c._mav.signing.secret_key = key
        c._mav.signing.link_id = 1
        c._mav.signing.timestamp = 1000
        c._mav.signing.sign_outgoing = True
    for trial in range(10):
        outs = _batch(rng, 12)
        assert a.frames(outs) == _per_message(b, outs)
    assert a.seq == b.seq
