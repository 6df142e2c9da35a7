"""Helpers for the protocol tests: build messages as a peer would send them and parse them back,
so every handler sees a message exactly as the Parser hands it over (header, extensions, raw bytes)."""
from __future__ import annotations

from autopilot.mavlink.codec import Codec, Parser

GCS = (245, 190)        # MAVSDK's ground-station identity
PEER = ("api", ("127.0.0.1", 14540))
OTHER_PEER = ("gcs", ("127.0.0.1", 14550))


class Peer:
    """A fake ground station: ``send("mission_count", 1, 1, 3)`` returns the decoded message."""

    def __init__(self, sysid: int = GCS[0], compid: int = GCS[1]):
        self.codec = Codec(sysid, compid)
        self.parser = Parser()

    def msg(self, name_or_msg, *args, **kwargs):
        frame = self.codec.pack(name_or_msg, *args, **kwargs)
        (m,) = self.parser.feed(frame)
        return m


def roundtrip(msg, sysid: int = 1, compid: int = 1):
    """What a peer receives when we send ``msg`` (encode with our codec, parse)."""
    (m,) = Parser().feed(Codec(sysid, compid).encode(msg))
    return m


def types(outs) -> list[str]:
    return [o.msg.get_type() for o in outs]
