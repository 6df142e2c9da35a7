"""MAVLink 2 message signing, sans-I/O: keys, timestamps, signing and verifying frames, per-link policy.

The wire format (MAVLink 2 specification, "Message signing"): a signed frame has bit 0 of
``incompat_flags`` set (so its CRC differs from the unsigned frame) and 13 more bytes after the CRC::

    link_id (1) | timestamp (6, little endian) | signature (6)

``signature`` is the first 6 bytes of ``SHA-256(secret_key + frame[:-6])``, the frame being everything
from the magic byte up to and including the timestamp.  ``timestamp`` counts 10 us units since
2015-01-01 00:00:00 UTC (unix time 1420070400) in 48 bits.

A key is 32 bytes.  :func:`key_from_hex` reads the 64-hex-digit form (``--signing-key FILE``);
:func:`key_from_passphrase` is MAVProxy's ``signing setup <passphrase>`` convention (SHA-256 of the
UTF-8 text).  This module holds no state, reads no clock and touches no file: the per-vehicle state
(streams, counters, SETUP_SIGNING) is :class:`autopilot.mavlink.signing_gate.SigningGate`.
"""
from __future__ import annotations

import hashlib
import hmac
import struct
from enum import Enum

from pymavlink.dialects.v20 import common as mavlink

KEY_LEN = 32
SIGNATURE_LEN = mavlink.MAVLINK_SIGNATURE_BLOCK_LEN      # 13: link id + timestamp + signature
IFLAG_SIGNED = mavlink.MAVLINK_IFLAG_SIGNED
MAGIC_V2 = mavlink.PROTOCOL_MARKER_V2
HEADER_V2 = mavlink.HEADER_LEN_V2                        # 10, magic included
EPOCH_UNIX_S = 1420070400                                # 2015-01-01 00:00:00 UTC
TICKS_PER_S = 100_000                                    # timestamp unit: 10 us
TIMESTAMP_MASK = (1 << 48) - 1
STALE_TICKS = 60 * TICKS_PER_S                           # 60 s: the spec's (and pymavlink's) new-stream window

# Accepted unsigned under ``required`` (PX4 mavlink_sign_control.cpp: RADIO_STATUS, ADSB_VEHICLE,
# COLLISION; plus HEARTBEAT, as PX4 v1.18 and the MAVLink spec recommend, for link discovery).
UNSIGNED_ALLOWED = frozenset((mavlink.MAVLINK_MSG_ID_HEARTBEAT, mavlink.MAVLINK_MSG_ID_RADIO_STATUS,
                              mavlink.MAVLINK_MSG_ID_ADSB_VEHICLE, mavlink.MAVLINK_MSG_ID_COLLISION))


class SigningPolicy(Enum):
    """What a link does about signing.

    * ``OFF``: sends unsigned, accepts everything (signed input is not verified), as before signing.
    * ``SIGN_ONLY``: signs everything it sends; accepts unsigned input and correctly signed input;
      refuses signed input with a bad signature, a replayed or a stale timestamp.
    * ``REQUIRED``: signs everything it sends; accepts only correctly signed input, except the unsigned
      allow-list :data:`UNSIGNED_ALLOWED`.

    Without a key (all-zero key from SETUP_SIGNING) a link behaves as ``OFF`` whatever its policy (PX4:
    "no key, everything accepted").
    """
    OFF = "off"
    SIGN_ONLY = "sign_only"
    REQUIRED = "required"


class Refusal(Enum):
    """Why a received frame was refused (the counters of the STATUSTEXT report)."""
    UNSIGNED = "unsigned"
    BAD_SIGNATURE = "bad_signature"
    REPLAY = "replay"
    STALE = "stale"
    SETUP_DENIED = "setup_denied"       # a SETUP_SIGNING that was not acted on


class SigningConfigError(ValueError):
    """A bad key, key text or policy specification (the shell prints it as one line)."""


# ------------------------------------------------------------------------------------------ keys
def key_from_hex(text: str) -> bytes:
    """The 32-byte key written as 64 hex digits (surrounding white space ignored).

    Parameters
    ----------
    text : str
        64 hexadecimal digits.

    Returns
    -------
    bytes
        The 32-byte key.

    Raises
    ------
    SigningConfigError
        If the text is not exactly 64 hex digits.
    """
    t = text.strip()
    try:
        if len(t) != 2 * KEY_LEN:
            raise ValueError
        return bytes.fromhex(t)
    except ValueError:
        raise SigningConfigError(f"expected {2 * KEY_LEN} hex digits, got {len(t)} characters") from None


def key_from_passphrase(text: str) -> bytes:
    """MAVProxy's ``signing setup <passphrase>`` key: SHA-256 of the UTF-8 passphrase.

    Parameters
    ----------
    text : str
        The passphrase (not empty).

    Returns
    -------
    bytes
        The 32-byte key.

    Raises
    ------
    SigningConfigError
        If the passphrase is empty.
    """
    if not text:
        raise SigningConfigError("empty passphrase")
    return hashlib.sha256(text.encode("utf-8")).digest()


def key_id(key: bytes | None) -> str:
    """A short public fingerprint of a key (first 16 hex digits of its SHA-256), ``"none"`` for no key.

    Parameters
    ----------
    key : bytes or None
        A 32-byte key.

    Returns
    -------
    str
        The fingerprint; it does not reveal the key.
    """
    return "none" if key is None else hashlib.sha256(b"hexa-sitl key id" + key).hexdigest()[:16]


def is_zero_key(key: bytes) -> bool:
    """True for the all-zero key (SETUP_SIGNING's "signing off").

    Parameters
    ----------
    key : bytes
        A key.

    Returns
    -------
    bool
        Whether every byte is zero.
    """
    return not any(key)


# ------------------------------------------------------------------------------------------ time
def signing_timestamp(unix_s: float) -> int:
    """The signing timestamp of a unix time: 10 us units since 2015-01-01, 48 bits.

    Parameters
    ----------
    unix_s : float
        Seconds since 1970-01-01 UTC (``time.time()`` in the shell).

    Returns
    -------
    int
        The timestamp, in [0, 2**48).
    """
    return max(0, int((unix_s - EPOCH_UNIX_S) * TICKS_PER_S)) & TIMESTAMP_MASK


def timestamp_unix_s(timestamp: int) -> float:
    """Inverse of :func:`signing_timestamp`: unix seconds.

    Parameters
    ----------
    timestamp : int
        A signing timestamp (10 us units since 2015-01-01).

    Returns
    -------
    float
        Seconds since 1970-01-01 UTC.
    """
    return EPOCH_UNIX_S + timestamp / TICKS_PER_S


# ------------------------------------------------------------------------------------------ frames
def is_signed_frame(frame: bytes) -> bool:
    """True for a MAVLink 2 frame with the signed flag and room for the signature block.

    Parameters
    ----------
    frame : bytes-like
        One complete frame, magic byte first.

    Returns
    -------
    bool
        Whether the frame carries a signature block.
    """
    return (len(frame) >= HEADER_V2 + 2 + SIGNATURE_LEN and frame[0] == MAGIC_V2
            and bool(frame[2] & IFLAG_SIGNED))


def signature_fields(frame: bytes) -> tuple[int, int]:
    """``(link_id, timestamp)`` of a signed frame.

    Parameters
    ----------
    frame : bytes-like
        A signed frame (:func:`is_signed_frame`).

    Returns
    -------
    link_id : int
        The sender's link id, 0..255.
    timestamp : int
        The signing timestamp, 10 us units since 2015-01-01.
    """
    lo, hi = struct.unpack_from("<IH", frame, len(frame) - 12)
    return frame[-13], lo | (hi << 32)


def _digest(key: bytes, signed_part: bytes) -> bytes:
    return hashlib.sha256(key + signed_part).digest()[:6]


def signature_valid(key: bytes, frame: bytes) -> bool:
    """True if a signed frame's 6-byte signature matches ``key`` (constant-time compare).

    Parameters
    ----------
    key : bytes
        The 32-byte key.
    frame : bytes-like
        A signed frame (:func:`is_signed_frame`).

    Returns
    -------
    bool
        Whether the signature is the key's.
    """
    b = bytes(frame)
    return hmac.compare_digest(_digest(key, b[:-6]), b[-6:])


def sign_frame(frame: bytes, key: bytes, link_id: int, timestamp: int) -> bytes:
    """The signed form of an unsigned MAVLink 2 frame: flag set, CRC recomputed, signature appended.

    Parameters
    ----------
    frame : bytes
        An unsigned MAVLink 2 frame (as :class:`~autopilot.mavlink.codec.Codec` packs it).  A MAVLink 1
        or already signed frame is returned unchanged.
    key : bytes
        The 32-byte key.
    link_id : int
        Our link id for this link, 0..255.
    timestamp : int
        The signing timestamp to stamp, 10 us units since 2015-01-01 (the caller keeps it increasing).

    Returns
    -------
    bytes
        The signed frame (13 bytes longer).
    """
    if not frame or frame[0] != MAGIC_V2 or frame[2] & IFLAG_SIGNED:
        return frame
    plen = frame[1]
    end = HEADER_V2 + plen
    cls = mavlink.mavlink_map.get(frame[7] | (frame[8] << 8) | (frame[9] << 16))
    if cls is None or len(frame) != end + 2:
        return frame
    body = bytearray(frame[:end])
    body[2] |= IFLAG_SIGNED
    crc = mavlink.x25crc(body[1:])
    crc.accumulate(bytes((cls.crc_extra,)))
    body += struct.pack("<H", crc.crc)
    body += struct.pack("<BQ", link_id & 0xFF, timestamp & TIMESTAMP_MASK)[:7]
    body += _digest(key, bytes(body))
    return bytes(body)


# ------------------------------------------------------------------------------------------ policy text
def parse_policies(text: str, links: tuple[str, ...] = ("gcs", "api")) -> dict[str, SigningPolicy]:
    """``"gcs=required,api=sign_only"`` -> a policy per link (links not named stay ``OFF``).

    Parameters
    ----------
    text : str
        Comma-separated ``LINK=POLICY`` items; ``POLICY`` is ``off``, ``sign_only`` or ``required``
        (``sign-only`` accepted too).
    links : tuple of str
        The link names that exist.

    Returns
    -------
    dict of str to SigningPolicy
        One entry per link in ``links``.

    Raises
    ------
    SigningConfigError
        For an unknown link or policy, or a malformed item.
    """
    out = {name: SigningPolicy.OFF for name in links}
    for item in (t.strip() for t in text.split(",")):
        if not item:
            continue
        name, sep, value = (s.strip() for s in item.partition("="))
        if not sep or name not in out:
            raise SigningConfigError(f"{item!r}: expected LINK=POLICY with LINK one of {', '.join(links)}")
        try:
            out[name] = SigningPolicy(value.lower().replace("-", "_"))
        except ValueError:
            raise SigningConfigError(f"{item!r}: policy must be one of "
                                     f"{', '.join(p.value for p in SigningPolicy)}") from None
    return out
