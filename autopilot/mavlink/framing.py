"""Fast MAVLink 2 framing of pymavlink message objects: the bytes pymavlink's ``msg.pack(mav)`` returns.

pymavlink's ``MAVLink_message._pack`` frames in Python (a byte loop trimming the payload, a header object,
two CRC accumulations): about two thirds of an encode.  :func:`frame_v2` lets the message class build its
payload as always and frames it with one header ``struct.pack`` and one CRC call (``fastcrc``, which
pymavlink uses too).  Unsigned frames only; :class:`autopilot.mavlink.codec.Codec` falls back to pymavlink
for a signing ``MAVLink`` object or without ``fastcrc``.  ``tests/protocol/test_codec_framing.py`` compares
the two byte for byte over every message type of the dialect.
"""
from __future__ import annotations

import struct

try:                                          # pymavlink uses it too when installed
    from fastcrc.crc16 import mcrf4xx as _mcrf4xx
except ImportError:                           # pragma: no cover - without it: pymavlink's own framing
    _mcrf4xx = None

#: :func:`frame_v2` can run (``fastcrc`` is installed)
framing_available = _mcrf4xx is not None
#: ``crc_mcrf4xx(data, 0xFFFF)``: MAVLink's X.25 CRC-16 of ``data`` (``fastcrc``), None without it
crc_mcrf4xx = _mcrf4xx

_V2_CORE = struct.Struct("<BBBBBBHB").pack          # the v2 header after the magic byte 0xFD
_EXTRA = tuple(bytes((i,)) for i in range(256))   # CRC extra byte of each value
_CRC = struct.Struct("<H").pack


class _PayloadCapture:
    """Stands in for ``MAVLink_message._pack`` during one ``msg.pack``: keeps the payload pymavlink built."""
    __slots__ = ("payload", "crc_extra")

    def __call__(self, mav, crc_extra, payload, force_mavlink1=False):
        self.payload, self.crc_extra = payload, crc_extra


_CAPTURE = _PayloadCapture()


def frame_v2(msg, mav) -> bytes:
    """The unsigned MAVLink 2 frame of ``msg`` from ``mav``'s identity and sequence number.

    The payload is the message class's own (its ``pack`` runs with ``_pack`` captured); then, as pymavlink's
    ``MAVLink_message._pack``: trailing zero bytes trimmed (at least one byte kept), the v2 header with
    ``mav.seq``, ``mav.srcSystem``, ``mav.srcComponent``, CRC-16/MCRF4XX over the header without the magic
    byte, the payload and the message's CRC extra.  The sequence number is not advanced.

    Parameters
    ----------
    msg : pymavlink.dialects.v20.common.MAVLink_message
        Any dialect message.
    mav : pymavlink.dialects.v20.common.MAVLink
        The sender's identity and sequence number (its signing must be off).

    Returns
    -------
    bytes
        The complete frame, equal to ``msg.pack(mav)``.
    """
    msg._pack = _CAPTURE                      # an instance attribute shadows the method for this call
    try:
        msg.pack(mav)
    finally:
        del msg._pack
    payload = _CAPTURE.payload
    trimmed = payload.rstrip(b"\0") or payload[:1]
    mid = type(msg).id                       # (the class attribute: some messages have a field "id")
    # the CRC covers the header without the magic byte, the payload and the CRC extra
    core = _V2_CORE(len(trimmed), 0, 0, mav.seq, mav.srcSystem, mav.srcComponent, mid & 0xFFFF, mid >> 16) + trimmed
    return b"\xfd" + core + _CRC(_mcrf4xx(core + _EXTRA[_CAPTURE.crc_extra], 0xFFFF))
