"""Telemetry messages without pymavlink message objects: field values in a tuple, framed with one struct call.

A pymavlink message costs its construction (``MAVLink_message.__init__``, a ``MAVLink_header`` object, one
attribute store per field) and its packing (attribute loads, ``_pack``'s trimming loop and CRC objects).
The telemetry streams send thousands a second at ``--speed 0``, so their builders use the classes made
here instead: :func:`fast_class` generates, from a pymavlink message class at import (one source of truth:
its ``fieldnames``, ``ordered_fieldnames``, ``fieldtypes``, ``array_lengths``, ``crc_extra``, the signature
of its ``__init__`` with the extension fields' defaults, and its own precompiled ``unpacker`` struct, in
wire order: fields sorted by size, extension fields last), a class that

* takes the same arguments as the pymavlink class (positional or by name, the same defaults) and keeps
  them in one tuple;
* reads like a pymavlink message for the few things callers ask (``get_type()``, ``get_msgId()``, the
  fields as attributes, a ``char`` field decoded as pymavlink decodes it, ``to_dict()``);
* frames itself (:meth:`FastMessage.frame_v2`): the payload from the ``unpacker``, trailing zero bytes
  cut (at least one kept), the v2 header, CRC-16/MCRF4XX (``fastcrc``, as pymavlink) over the header
  without the magic byte, the payload and the CRC extra, exactly as pymavlink's ``MAVLink_message._pack``;
* packs through pymavlink (:meth:`FastMessage.to_pymavlink`) for anything else: a signing ``MAVLink``
  object, MAVLink 1, or no ``fastcrc``.

``tests/protocol/test_fast_messages.py`` compares the frames with pymavlink's ``pack`` for every message
type of the dialect over random values.  :data:`F` holds the classes of the streamed messages (and any
other, made on first use): ``F.MAVLink_attitude_message(...)``.  Pure: no clocks or I/O.
"""
from __future__ import annotations

import inspect
import struct

from pymavlink.dialects.v20 import common as mavlink

from autopilot.mavlink.framing import crc_mcrf4xx

_V2_HEAD = struct.Struct("<BBBBBBBHB").pack    # magic, len, incompat, compat, seq, sys, comp, msgid (24 bit)
_V2_CORE = struct.Struct("<BBBBBBHB").pack      # the same without the magic byte
_CRC = struct.Struct("<H").pack


def _decode_char(raw):
    """A ``char[]`` field as pymavlink's message classes show it (text before the first NUL, ASCII)."""
    return raw.split(b"\x00", 1)[0].decode("ascii", errors="replace")


class FastMessage:
    """Base of the generated message classes: the field values (MAVLink declaration order) in ``_v``.

    Class attributes (set by :func:`fast_class`): ``msgname``, ``msg_id``, ``crc_extra``, ``fieldnames``
    (declaration order), ``pymavlink_class``.
    """
    __slots__ = ("_v",)
    msgname = ""
    msg_id = -1
    crc_extra = 0
    fieldnames: list = []
    pymavlink_class = None
    _tail = b""                                  # CRC extra byte
    _payload = None                              # (values tuple) -> payload bytes, wire order

    def get_type(self) -> str:
        """The message name, as pymavlink's ``get_type()`` (e.g. ``"ATTITUDE"``)."""
        return self.msgname

    def get_msgId(self) -> int:
        """The MAVLink message id (e.g. 30 for ATTITUDE)."""
        return self.msg_id

    def get_fieldnames(self) -> list:
        """The field names in MAVLink declaration order (pymavlink's ``fieldnames``)."""
        return self.fieldnames

    def to_dict(self) -> dict:
        """``{"mavpackettype": name, field: value, ...}`` as pymavlink's ``to_dict()``."""
        return self.to_pymavlink().to_dict()

    def to_pymavlink(self):
        """The same message as a pymavlink message object.

        Returns
        -------
        pymavlink.dialects.v20.common.MAVLink_message
            Built from the same arguments (for its own ``pack``, signing or MAVLink 1).
        """
        return self.pymavlink_class(*self._v)

    def __repr__(self) -> str:
        return f"{self.msgname} {dict(zip(self.fieldnames, self._v))}"

    def frame_v2(self, seq: int, sysid: int, compid: int) -> bytes:
        """The unsigned MAVLink 2 frame of the message, pymavlink's ``pack`` byte for byte.

        Parameters
        ----------
        seq : int
            Sequence number, 0..255.
        sysid : int
            Sender's system id, 0..255.
        compid : int
            Sender's component id, 0..255.

        Returns
        -------
        bytes
            Magic 0xFD, header, payload with trailing zero bytes cut (at least one kept), CRC.

        Raises
        ------
        struct.error
            A field value that does not fit its wire type (as pymavlink's ``pack``).
        """
        payload = self._payload(self._v)
        if payload[-1] == 0:
            payload = payload.rstrip(b"\0") or b"\0"
        mid = self.msg_id
        frame = _V2_HEAD(0xFD, len(payload), 0, 0, seq, sysid, compid, mid & 0xFFFF, mid >> 16) + payload
        return frame + _CRC(crc_mcrf4xx(frame[1:] + self._tail, 0xFFFF))

    def pack(self, mav, force_mavlink1: bool = False) -> bytes:
        """As pymavlink's ``msg.pack(mav)``: the frame from ``mav``'s identity and sequence number.

        Parameters
        ----------
        mav : pymavlink.dialects.v20.common.MAVLink
            Sender identity and sequence number (not advanced); a signing one packs through pymavlink.
        force_mavlink1 : bool
            MAVLink 1 framing (through pymavlink).

        Returns
        -------
        bytes
            The frame.
        """
        if force_mavlink1 or mav.signing.sign_outgoing or crc_mcrf4xx is None:
            return self.to_pymavlink().pack(mav, force_mavlink1=force_mavlink1)
        return self.frame_v2(mav.seq, mav.srcSystem, mav.srcComponent)


def _layout(pm_cls) -> tuple[list, list]:
    """The pymavlink class's constructor parameters and the unpacker's argument expressions (wire order)."""
    params = list(inspect.signature(pm_cls.__init__).parameters.values())[1:]
    names = [p.name for p in params]
    if names != list(pm_cls.fieldnames):
        raise ValueError(f"{pm_cls.msgname}: constructor {names} is not the field list {pm_cls.fieldnames}")
    types = dict(zip(pm_cls.fieldnames, pm_cls.fieldtypes))                 # declaration order
    lengths = dict(zip(pm_cls.ordered_fieldnames, pm_cls.array_lengths))    # wire order
    args = []
    for name in pm_cls.ordered_fieldnames:
        i, n = names.index(name), lengths[name]
        if n and types[name] != "char":
            args += [f"v[{i}][{k}]" for k in range(n)]      # arrays flattened, as pymavlink's pack
        else:
            args.append(f"v[{i}]")                          # char[n]: the raw bytes ("<n>s")
    return params, args


def fast_class(pm_cls) -> type:
    """A :class:`FastMessage` class equivalent to one pymavlink message class.

    Parameters
    ----------
    pm_cls : type
        A generated pymavlink message class (``pymavlink.dialects.v20.common.MAVLink_xxx_message``).

    Returns
    -------
    type
        The class, named like ``pm_cls``; its constructor takes the same arguments.

    Raises
    ------
    ValueError
        When the pymavlink class's tables disagree with each other (constructor, fields, unpacker).
    """
    params, args = _layout(pm_cls)
    unpacker = pm_cls.unpacker
    if len(args) != len(unpacker.unpack(bytes(unpacker.size))):
        raise ValueError(f"{pm_cls.msgname}: {len(args)} values for the unpacker {unpacker.format}")
    env = {"_p": unpacker.pack, "_d": [p.default for p in params]}
    sig = ", ".join(p.name if p.default is inspect.Parameter.empty else f"{p.name}=_d[{i}]"
                    for i, p in enumerate(params))
    vals = "".join(p.name + ", " for p in params)
    mid = pm_cls.id
    # the header after the magic byte and the untrimmed payload in one struct: len (the full payload's),
    # incompat 0, compat 0, seq, sysid, compid, msgid (24 bit), then the payload's fields in wire order
    body = struct.Struct("<BBBBBBHB" + unpacker.format.lstrip("<=!@>"))
    if body.size != 9 + unpacker.size:
        raise ValueError(f"{pm_cls.msgname}: header + payload {body.size} bytes, not 9 + {unpacker.size}")
    env.update(_body=body.pack, _core=_V2_CORE, _crc=_CRC, _mc=crc_mcrf4xx, _tail=bytes((pm_cls.crc_extra,)))
    lo, hi = mid & 0xFFFF, mid >> 16
    # frame_v2 written out per class: FastMessage.frame_v2's bytes with the header packed with the payload
    # (one struct call; the header packed again only when trailing zero bytes are cut) and the id inlined
    src = (f"def __init__(self, {sig}):\n    self._v = ({vals})\n"
           f"def _payload(v):\n    return _p({', '.join(args)})\n"
           f"def frame_v2(self, seq, sysid, compid):\n    v = self._v\n"
           f"    body = _body({unpacker.size}, 0, 0, seq, sysid, compid, {lo}, {hi}, {', '.join(args)})\n"
           f"    if body[-1] == 0:\n        n = len(body.rstrip(b'\\0')) - 9\n"    # (all zero: into the header)
           f"        if n < 1:\n            n = 1\n"
           f"        body = _core(n, 0, 0, seq, sysid, compid, {lo}, {hi}) + body[9:9 + n]\n"
           f"    return b'\\xfd' + body + _crc(_mc(body + _tail, 0xFFFF))\n")
    exec(compile(src, f"<fast {pm_cls.msgname}>", "exec"), env)
    env["frame_v2"].__doc__ = FastMessage.frame_v2.__doc__
    ns = {"__slots__": (), "__init__": env["__init__"], "_payload": staticmethod(env["_payload"]),
          "frame_v2": env["frame_v2"],
          "msgname": pm_cls.msgname, "msg_id": pm_cls.id, "crc_extra": pm_cls.crc_extra,
          "fieldnames": list(pm_cls.fieldnames), "pymavlink_class": pm_cls, "_tail": bytes((pm_cls.crc_extra,)),
          "__doc__": f"{pm_cls.msgname} (#{pm_cls.id}) without a pymavlink object; arguments as "
                     f":class:`pymavlink.dialects.v20.common.{pm_cls.__name__}`."}
    if "id" not in pm_cls.fieldnames:
        ns["id"] = pm_cls.id
    types = dict(zip(pm_cls.fieldnames, pm_cls.fieldtypes))
    for i, name in enumerate(pm_cls.fieldnames):
        if types[name] == "char":
            ns[name] = property(lambda self, i=i: _decode_char(self._v[i]))
            ns[f"_{name}_raw"] = property(lambda self, i=i: self._v[i])
        else:
            ns[name] = property(lambda self, i=i: self._v[i])
    return type(pm_cls.__name__, (FastMessage,), ns)


class _FastClasses:
    """Namespace of fast classes by pymavlink class name, each generated on first use and kept."""

    def make(self, *pm_classes) -> None:
        """Generate the classes of these pymavlink message classes now (at import, not at the first message).

        Parameters
        ----------
        *pm_classes : type
            pymavlink message classes.
        """
        for pm_cls in pm_classes:
            getattr(self, pm_cls.__name__)

    def __getattr__(self, name: str) -> type:
        pm_cls = getattr(mavlink, name)
        if not (isinstance(pm_cls, type) and issubclass(pm_cls, mavlink.MAVLink_message)):
            raise AttributeError(name)
        cls = fast_class(pm_cls)
        setattr(self, name, cls)
        return cls


#: the fast classes: ``F.MAVLink_attitude_message(time_boot_ms, roll, ...)``
F = _FastClasses()
