"""MAVLink framing: an encoder with our identity and a parser that never raises (sans-I/O).

* :class:`Codec` packs messages as **MAVLink 2** frames from our sysid/compid with a per-codec
  sequence number (one Codec per vehicle identity, used from one thread).
* :class:`Parser` turns received bytes into decoded messages.  One Parser per peer/link.  It accepts
  MAVLink 1 and 2, signed frames (no key configured = accept, as MAVSDK does) and drops and counts
  everything else: garbage, bad CRC, unknown message ids, truncated frames.  It never raises.
* PX4 "bytewise" parameter encoding helpers (INT32 values travel as their 4 raw bytes inside the
  float ``param_value`` field) and the PX4 ``custom_mode`` layout.

Uses the pymavlink generated dialect ``pymavlink.dialects.v20.common`` only (no ``mavutil``: it keeps
global state and reads the wall clock).

A note on exactness: a float32 whose bits form a *signalling* NaN does not survive a trip through a
Python float (the float32->double conversion quiets it).  INT32 values in [-8388607, -4194305] and
[2139095041, 2143289343] have such bit patterns.  So the helpers carry the raw 4 bytes:
:func:`param_value_encode` returns a :class:`RawFloat` (a float that remembers its bytes),
:func:`param_value_message` packs those bytes verbatim, and the Parser attaches the received raw
bytes of PARAM_SET / PARAM_VALUE as ``msg._raw_param_value`` (see :func:`param_raw_bytes`).
"""
from __future__ import annotations

import math
import struct
from dataclasses import asdict, dataclass

from pymavlink.dialects.v20 import common as mavlink

from autopilot.mavlink.fast_messages import FastMessage
from autopilot.mavlink.framing import frame_v2, framing_available

# ------------------------------------------------------------------------------------------------
# constants

MAGIC_V1 = mavlink.PROTOCOL_MARKER_V1      # 0xFE
MAGIC_V2 = mavlink.PROTOCOL_MARKER_V2      # 0xFD
HEADER_V1 = mavlink.HEADER_LEN_V1          # 6 incl. magic
HEADER_V2 = mavlink.HEADER_LEN_V2          # 10 incl. magic
SIGNATURE_LEN = mavlink.MAVLINK_SIGNATURE_BLOCK_LEN   # 13
IFLAG_SIGNED = mavlink.MAVLINK_IFLAG_SIGNED

# MAV_PARAM_TYPE
PARAM_UINT8, PARAM_INT8 = mavlink.MAV_PARAM_TYPE_UINT8, mavlink.MAV_PARAM_TYPE_INT8            # 1, 2
PARAM_UINT16, PARAM_INT16 = mavlink.MAV_PARAM_TYPE_UINT16, mavlink.MAV_PARAM_TYPE_INT16         # 3, 4
PARAM_UINT32, PARAM_INT32 = mavlink.MAV_PARAM_TYPE_UINT32, mavlink.MAV_PARAM_TYPE_INT32         # 5, 6
PARAM_REAL32 = mavlink.MAV_PARAM_TYPE_REAL32                                                    # 9
_INT_FORMATS = {PARAM_UINT8: "<B", PARAM_INT8: "<b", PARAM_UINT16: "<H", PARAM_INT16: "<h",
                PARAM_UINT32: "<I", PARAM_INT32: "<i"}


class _NullFile:
    def write(self, _buf) -> None:  # pragma: no cover - never used for I/O
        pass


# ------------------------------------------------------------------------------------------------
# encoder


class Codec:
    """Encoder with our identity: MAVLink 2 frames, sequence number per codec.

    ``encode(msg)`` packs any pymavlink message object; ``pack("heartbeat", 13, 12, ...)`` builds the
    message from the dialect's ``<name>_encode`` arguments and packs it; ``message(name, ...)`` only
    builds it (for handlers that return message objects).

    Parameters
    ----------
    sysid : int
        Our MAVLink system id, 1..255.
    compid : int
        Our MAVLink component id, 0..255 (``MAV_COMP_ID_AUTOPILOT1`` = 1 for the vehicle).

    Raises
    ------
    ValueError
        If the identity is out of range.
    """

    def __init__(self, sysid: int, compid: int):
        if not (1 <= sysid <= 255 and 0 <= compid <= 255):
            raise ValueError(f"bad MAVLink identity {sysid}/{compid}")
        self._mav = mavlink.MAVLink(_NullFile(), srcSystem=sysid, srcComponent=compid)

    @property
    def sysid(self) -> int:
        """Our MAVLink system id (source of every frame)."""
        return self._mav.srcSystem

    @property
    def compid(self) -> int:
        """Our MAVLink component id (source of every frame)."""
        return self._mav.srcComponent

    @property
    def seq(self) -> int:
        """Sequence number the next frame will carry."""
        return self._mav.seq

    def message(self, name: str, *args, **kwargs):
        """Build a dialect message object: ``message("mission_ack", 245, 190, 0, 0)``.

        Parameters
        ----------
        name : str
            Message name, any case (``"HEARTBEAT"``, ``"heartbeat"``).
        *args, **kwargs
            Arguments of the dialect's ``<name>_encode`` method, in MAVLink field order and units.

        Returns
        -------
        pymavlink.dialects.v20.common.MAVLink_message
            The message (not packed; the sequence number is not advanced).
        """
        return getattr(self._mav, name.lower() + "_encode")(*args, **kwargs)

    def encode(self, msg) -> bytes:
        """Pack ``msg`` as a MAVLink 2 frame from our sysid/compid (and advance the sequence).

        Parameters
        ----------
        msg : pymavlink.dialects.v20.common.MAVLink_message or FastMessage
            Any dialect message, or one of :mod:`autopilot.mavlink.fast_messages` (framed without
            pymavlink unless the codec signs).

        Returns
        -------
        bytes
            The complete frame.
        """
        mav = self._mav
        if mav.signing.sign_outgoing or not framing_available:
            buf = msg.pack(mav)               # pymavlink's framing (never taken by the vehicle: signing is separate)
        elif type(msg).__base__ is FastMessage:     # the telemetry streams (autopilot.mavlink.fast_messages)
            buf = msg.frame_v2(mav.seq, mav.srcSystem, mav.srcComponent)
            mav.seq = (mav.seq + 1) % 256
            return buf
        else:
            buf = frame_v2(msg, mav)
        mav.seq = (mav.seq + 1) % 256
        return bytes(buf)

    def frames(self, outs) -> list:
        """:meth:`encode` each message of a batch, in order: ``[(frame, peer), ...]``.

        The same frames and sequence numbers as one :meth:`encode` per message (a message that fails to
        encode is left out and takes no sequence number), in one loop: the telemetry streams' messages
        (:mod:`autopilot.mavlink.fast_messages`) frame themselves with the sequence number kept in a local.

        Parameters
        ----------
        outs : iterable of (message, peer)
            :class:`~autopilot.mavlink.outbox.Out` values (or any ``(msg, peer)`` pairs).

        Returns
        -------
        list of (bytes, object)
            Each encodable message's frame with its ``peer``, in the order given.
        """
        mav = self._mav
        res = []
        if mav.signing.sign_outgoing or not framing_available:
            for msg, peer in outs:
                try:
                    res.append((self.encode(msg), peer))
                except Exception:
                    continue
            return res
        seq, sysid, compid = mav.seq, mav.srcSystem, mav.srcComponent
        append = res.append
        try:
            for msg, peer in outs:
                try:
                    if type(msg).__base__ is FastMessage:
                        buf = msg.frame_v2(seq, sysid, compid)
                    else:
                        mav.seq = seq
                        buf = bytes(frame_v2(msg, mav))
                except Exception:
                    continue
                seq = (seq + 1) % 256
                append((buf, peer))
        finally:
            mav.seq = seq
        return res

    def pack(self, name_or_msg, *args, **kwargs) -> bytes:
        """``pack(msg)`` or ``pack("name", *encode_args)``: the frame bytes.

        Parameters
        ----------
        name_or_msg : str or pymavlink.dialects.v20.common.MAVLink_message
            A message object, or a message name to build with :meth:`message`.
        *args, **kwargs
            With a name: the ``<name>_encode`` arguments.

        Returns
        -------
        bytes
            The complete MAVLink 2 frame.
        """
        msg = self.message(name_or_msg, *args, **kwargs) if isinstance(name_or_msg, str) else name_or_msg
        return self.encode(msg)


# ------------------------------------------------------------------------------------------------
# parser


@dataclass
class ParserStats:
    """Counters of one :class:`Parser`.  ``garbage_bytes`` counts every byte skipped while hunting
    for a frame start (including the magic byte of a frame rejected for a bad CRC).

    Attributes
    ----------
    frames_ok : int
        Frames decoded and returned.
    bad_crc : int
        Frames whose checksum did not match.
    garbage_bytes : int
        Bytes skipped while searching for a frame start.
    unknown_id : int
        Frames with a message id the dialect does not know (skipped whole).
    truncated : int
        Datagrams that ended inside a frame (datagram mode).
    errors : int
        Bad incompatibility flags, payloads that do not decode, internal errors.
    mavlink1 : int
        Of ``frames_ok``, MAVLink 1 frames.
    signed : int
        Of ``frames_ok``, signed MAVLink 2 frames.
    """
    frames_ok: int = 0
    bad_crc: int = 0
    garbage_bytes: int = 0
    unknown_id: int = 0
    truncated: int = 0
    errors: int = 0          # bad incompat flags, payload that does not decode
    mavlink1: int = 0        # of frames_ok
    signed: int = 0          # of frames_ok

    @property
    def dropped(self) -> int:
        """Frames dropped: bad CRC + unknown id + truncated + errors."""
        return self.bad_crc + self.unknown_id + self.truncated + self.errors

    def as_dict(self) -> dict:
        """The counters as a plain dict.

        Returns
        -------
        dict of str to int
            Field name to count.
        """
        return asdict(self)

    def __getitem__(self, key: str) -> int:   # dict-like read access
        return getattr(self, key)


class Parser:
    """Bytes in, decoded pymavlink messages out; never raises.

    ``stream=False`` (default) treats every ``feed()`` as one UDP datagram: a frame cut short at the
    end of the datagram is dropped and counted as ``truncated``.  ``stream=True`` keeps the tail for
    the next ``feed()`` (TCP/serial).  After a bad CRC the parser resynchronises on the next byte
    (so a valid frame hidden behind garbage is still found); a frame with an unknown message id is
    skipped whole (its CRC cannot be checked without the id's CRC_EXTRA).

    Signed MAVLink 2 frames are accepted without checking the signature (no key configured); the
    message's ``_signed`` flag is not set in that case, exactly as pymavlink does.

    Parameters
    ----------
    stream : bool
        False: datagram mode (UDP); True: byte-stream mode (TCP, serial).

    Attributes
    ----------
    stats : ParserStats
        Counters since construction.
    """

    MAX_FRAME = HEADER_V2 + 255 + 2 + SIGNATURE_LEN

    def __init__(self, stream: bool = False):
        self.stream = stream
        self.stats = ParserStats()
        self._mav = mavlink.MAVLink(_NullFile())
        self._tail = b""

    def feed(self, data: bytes) -> list:
        """Parse received bytes (one datagram, or the next chunk of a stream).

        Parameters
        ----------
        data : bytes-like
            The received bytes.

        Returns
        -------
        list of pymavlink.dialects.v20.common.MAVLink_message
            The messages decoded, in order (possibly empty).  PARAM_SET / PARAM_VALUE messages carry
            ``_raw_param_value`` (see :func:`param_raw_bytes`).
        """
        try:
            return self._feed(bytes(data))
        except Exception:   # belt and braces: the contract is "never raises"
            self.stats.errors += 1
            self._tail = b""
            return []

    def _feed(self, data: bytes) -> list:
        buf = self._tail + data if self._tail else data
        self._tail = b""
        out: list = []
        st = self.stats
        n = len(buf)
        i = 0
        cut_short = False
        while i < n:
            magic = buf[i]
            if magic != MAGIC_V2 and magic != MAGIC_V1:
                # skip to the next possible frame start in one go
                j1, j2 = buf.find(b"\xfd", i + 1), buf.find(b"\xfe", i + 1)
                j = min(x for x in (j1, j2, n) if x >= 0)
                st.garbage_bytes += j - i
                i = j
                continue
            if magic == MAGIC_V2:
                if n - i < 3:
                    total = None
                else:
                    plen, iflags = buf[i + 1], buf[i + 2]
                    if iflags & ~IFLAG_SIGNED:
                        st.errors += 1
                        st.garbage_bytes += 1
                        i += 1
                        continue
                    hlen = HEADER_V2
                    total = hlen + plen + 2 + (SIGNATURE_LEN if iflags & IFLAG_SIGNED else 0)
            else:
                if n - i < 2:
                    total = None
                else:
                    plen = buf[i + 1]
                    hlen = HEADER_V1
                    total = hlen + plen + 2
            if total is None or n - i < total:
                if self.stream:
                    self._tail = buf[i:]
                    return out
                if not cut_short:
                    st.truncated += 1
                    cut_short = True
                st.garbage_bytes += 1
                i += 1
                continue
            if magic == MAGIC_V2:
                msgid = buf[i + 7] | (buf[i + 8] << 8) | (buf[i + 9] << 16)
            else:
                msgid = buf[i + 5]
            cls = mavlink.mavlink_map.get(msgid)
            if cls is None:
                st.unknown_id += 1
                i += total
                continue
            crc_end = i + hlen + plen
            (crc,) = struct.unpack_from("<H", buf, crc_end)
            x = mavlink.x25crc(buf[i + 1:crc_end])
            x.accumulate(bytes((cls.crc_extra,)))
            if x.crc != crc:
                st.bad_crc += 1
                st.garbage_bytes += 1
                i += 1
                continue
            frame = bytearray(buf[i:i + total])
            try:
                msg = self._mav.decode(frame)
            except Exception:
                st.errors += 1
                i += total
                continue
            if msgid in (mavlink.MAVLINK_MSG_ID_PARAM_SET, mavlink.MAVLINK_MSG_ID_PARAM_VALUE):
                raw = bytes(buf[i + hlen:i + hlen + min(plen, 4)])
                msg._raw_param_value = raw + bytes(4 - len(raw))   # MAVLink 2 trims trailing zeros
            st.frames_ok += 1
            if magic == MAGIC_V1:
                st.mavlink1 += 1
            elif buf[i + 2] & IFLAG_SIGNED:
                st.signed += 1
            out.append(msg)
            i += total
        return out


# ------------------------------------------------------------------------------------------------
# PX4 bytewise parameter encoding


class RawFloat(float):
    """A float32 value that remembers its exact 4 bytes (little endian) in ``raw``.

    Needed because a signalling-NaN bit pattern does not survive float32 -> Python float -> float32.
    """
    __slots__ = ("raw",)

    def __new__(cls, raw: bytes):
        self = super().__new__(cls, struct.unpack("<f", raw)[0])
        self.raw = bytes(raw)
        return self


def param_value_encode(value, param_type: int) -> float:
    """The float to put in PARAM_VALUE/PARAM_SET.param_value for ``value`` of MAV_PARAM_TYPE ``param_type``.

    REAL32: the value itself.  Integer types: PX4 bytewise, i.e. the integer's little-endian bytes
    (zero-extended to 4) reinterpreted as a float32; returned as a :class:`RawFloat`.

    Parameters
    ----------
    value : int or float
        The parameter value (integral for the integer types).
    param_type : int
        ``MAV_PARAM_TYPE`` (``PARAM_REAL32``, ``PARAM_INT32``, ...).

    Returns
    -------
    float or RawFloat
        The wire value.

    Raises
    ------
    ValueError
        For an integer that does not fit the type, a non-integral value, or an unsupported type.
    """
    if param_type == PARAM_REAL32:
        return float(value)
    fmt = _INT_FORMATS.get(param_type)
    if fmt is None:
        raise ValueError(f"unsupported MAV_PARAM_TYPE {param_type}")
    iv = int(value)
    if iv != value:
        raise ValueError(f"{value!r} is not an integer")
    try:
        b = struct.pack(fmt, iv)
    except struct.error as e:
        raise ValueError(f"{iv} does not fit MAV_PARAM_TYPE {param_type}") from e
    return RawFloat(b + bytes(4 - len(b)))


def _raw4(float_value) -> bytes:
    raw = getattr(float_value, "raw", None)
    if isinstance(raw, (bytes, bytearray)) and len(raw) == 4:
        return bytes(raw)
    if isinstance(float_value, (bytes, bytearray)):
        return bytes(float_value[:4]).ljust(4, b"\x00")
    try:
        return struct.pack("<f", float_value)
    except (OverflowError, struct.error):
        return struct.pack("<f", math.copysign(math.inf, float_value))


def param_value_decode(float_value, param_type: int):
    """Inverse of :func:`param_value_encode`: int for integer types, float for REAL32.

    Parameters
    ----------
    float_value : float or RawFloat or bytes
        The float from the message, a :class:`RawFloat`, or the 4 raw bytes
        (``param_raw_bytes(msg)``), which is the exact form.
    param_type : int
        ``MAV_PARAM_TYPE`` of the parameter.

    Returns
    -------
    int or float
        The parameter value.

    Raises
    ------
    ValueError
        For an unsupported type.
    """
    raw = _raw4(float_value)
    if param_type == PARAM_REAL32:
        return struct.unpack("<f", raw)[0]
    fmt = _INT_FORMATS.get(param_type)
    if fmt is None:
        raise ValueError(f"unsupported MAV_PARAM_TYPE {param_type}")
    size = struct.calcsize(fmt)
    return struct.unpack(fmt, raw[:size])[0]


def param_raw_bytes(msg) -> bytes:
    """The exact 4 bytes of a received PARAM_SET/PARAM_VALUE ``param_value`` field.

    Parameters
    ----------
    msg : pymavlink.dialects.v20.common.MAVLink_message
        A PARAM_SET or PARAM_VALUE message, ideally from :class:`Parser` (which attaches the raw
        bytes); otherwise the float field is repacked as float32.

    Returns
    -------
    bytes
        4 bytes, little-endian.
    """
    raw = getattr(msg, "_raw_param_value", None)
    if isinstance(raw, (bytes, bytearray)) and len(raw) == 4:
        return bytes(raw)
    return _raw4(msg.param_value)


class _RawParamValueMessage(mavlink.MAVLink_param_value_message):
    """PARAM_VALUE that packs ``param_value`` from its exact raw bytes."""

    def __init__(self, param_id: bytes, raw: bytes, param_type: int, param_count: int, param_index: int):
        super().__init__(param_id, RawFloat(raw), param_type, param_count, param_index)
        self._raw_param_value = bytes(raw)

    def pack(self, mav, force_mavlink1: bool = False) -> bytes:
        payload = bytearray(self.unpacker.pack(0.0, self.param_count, self.param_index, self._param_id_raw,
                                               self.param_type))
        payload[0:4] = self._raw_param_value
        return self._pack(mav, self.crc_extra, bytes(payload), force_mavlink1=force_mavlink1)


class _RawParamSetMessage(mavlink.MAVLink_param_set_message):
    """PARAM_SET that packs ``param_value`` from its exact raw bytes (for GCS-side tools and tests)."""

    def __init__(self, target_system: int, target_component: int, param_id: bytes, raw: bytes, param_type: int):
        super().__init__(target_system, target_component, param_id, RawFloat(raw), param_type)
        self._raw_param_value = bytes(raw)

    def pack(self, mav, force_mavlink1: bool = False) -> bytes:
        payload = bytearray(self.unpacker.pack(0.0, self.target_system, self.target_component,
                                               self._param_id_raw, self.param_type))
        payload[0:4] = self._raw_param_value
        return self._pack(mav, self.crc_extra, bytes(payload), force_mavlink1=force_mavlink1)


def _param_id(name: str | bytes) -> bytes:
    b = name.encode("ascii") if isinstance(name, str) else bytes(name)
    if len(b) > 16:
        raise ValueError(f"parameter name {name!r} longer than 16 characters")
    return b


def param_value_message(name: str, value, param_type: int, param_count: int, param_index: int):
    """PARAM_VALUE for ``value`` (a number, encoded bytewise for integer types) with exact bytes.

    Parameters
    ----------
    name : str
        Parameter name, at most 16 ASCII characters.
    value : int or float
        The value, in the parameter's unit.
    param_type : int
        ``MAV_PARAM_TYPE``.
    param_count : int
        Total number of parameters on the vehicle.
    param_index : int
        Index of this parameter (0-based).

    Returns
    -------
    pymavlink.dialects.v20.common.MAVLink_param_value_message
        A message that packs ``param_value`` from its exact 4 bytes.

    Raises
    ------
    ValueError
        Name longer than 16 characters, or a value that :func:`param_value_encode` rejects.
    """
    raw = _raw4(param_value_encode(value, param_type))
    return _RawParamValueMessage(_param_id(name), raw, param_type, param_count, param_index)


def param_set_message(target_system: int, target_component: int, name: str, value, param_type: int):
    """PARAM_SET for ``value`` encoded as PX4 does (bytewise for integer types), with exact bytes.

    Parameters
    ----------
    target_system, target_component : int
        MAVLink address of the vehicle.
    name : str
        Parameter name, at most 16 ASCII characters.
    value : int or float
        The new value, in the parameter's unit.
    param_type : int
        ``MAV_PARAM_TYPE``.

    Returns
    -------
    pymavlink.dialects.v20.common.MAVLink_param_set_message
        A message that packs ``param_value`` from its exact 4 bytes.

    Raises
    ------
    ValueError
        As :func:`param_value_message`.
    """
    raw = _raw4(param_value_encode(value, param_type))
    return _RawParamSetMessage(target_system, target_component, _param_id(name), raw, param_type)


# ------------------------------------------------------------------------------------------------
# PX4 custom mode


def px4_custom_mode(main: int, sub: int = 0) -> int:
    """PX4 ``custom_mode``: main mode in byte 2, sub mode in byte 3 (bytes 0-1 reserved).

    Parameters
    ----------
    main : int
        PX4 main mode (``PX4_CUSTOM_MAIN_MODE_*``), 0..255.
    sub : int
        PX4 sub mode (``PX4_CUSTOM_SUB_MODE_AUTO_*``), 0..255.

    Returns
    -------
    int
        HEARTBEAT / SET_MODE ``custom_mode`` value.

    Raises
    ------
    ValueError
        If a mode is out of 0..255.
    """
    if not (0 <= main <= 255 and 0 <= sub <= 255):
        raise ValueError(f"PX4 mode ({main}, {sub}) out of range")
    return (main << 16) | (sub << 24)


def px4_mode_from_custom(custom_mode: int) -> tuple[int, int]:
    """Inverse of :func:`px4_custom_mode`: ``(main, sub)``.

    Parameters
    ----------
    custom_mode : int
        HEARTBEAT / SET_MODE ``custom_mode`` value.

    Returns
    -------
    main, sub : int
        PX4 main and sub mode.
    """
    return (int(custom_mode) >> 16) & 0xFF, (int(custom_mode) >> 24) & 0xFF
