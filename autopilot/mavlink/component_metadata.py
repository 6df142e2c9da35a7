"""COMPONENT_METADATA (#397) and COMPONENT_INFORMATION (#395), which pymavlink 2.4.50's dialects lack.

pymavlink 2.4.50's generated ``common`` (and ``all``, ``development``) dialect has neither message, so
the two classes below are written the way the generator writes them (same base class, ``pack`` through
``MAVLink_message._pack``, so signing and MAVLink 2 payload truncation work as for every other
message) from MAVLink ``common.xml``:

* COMPONENT_METADATA (397): ``time_boot_ms`` uint32 (ms), ``file_crc`` uint32, ``uri`` char[100];
  CRC extra 182.
* COMPONENT_INFORMATION (397's deprecated predecessor, 395): ``time_boot_ms`` uint32,
  ``general_metadata_file_crc`` uint32, ``general_metadata_uri`` char[100],
  ``peripherals_metadata_file_crc`` uint32, ``peripherals_metadata_uri`` char[100]; CRC extra 0.

The CRC extras are recomputed from these field lists in ``tests/protocol/test_component_metadata.py``
(the algorithm of pymavlink's ``mavparse``) and agree with MAVLink's generated C headers.
:func:`metadata_message` builds either answer from a :class:`~autopilot.metadata.MetadataFiles`.
"""
from __future__ import annotations

import struct

from pymavlink.dialects.v20 import common as mavlink

MSG_ID_COMPONENT_INFORMATION = 395
MSG_ID_COMPONENT_METADATA = 397


def _uri_bytes(uri: str) -> bytes:
    raw = uri.encode("utf-8")
    if len(raw) > 99:
        raise ValueError(f"URI {uri!r} does not fit char[100] with its terminator")
    return raw


class MAVLink_component_metadata_message(mavlink.MAVLink_message):
    """COMPONENT_METADATA (#397): where the general metadata file is and its CRC.

    Parameters
    ----------
    time_boot_ms : int
        Time since boot, ms.
    file_crc : int
        CRC-32 of the general metadata file.
    uri : str
        ``mftp://`` URI of the general metadata file (at most 99 bytes).
    """
    id = MSG_ID_COMPONENT_METADATA
    msgname = "COMPONENT_METADATA"
    fieldnames = ["time_boot_ms", "file_crc", "uri"]
    ordered_fieldnames = ["time_boot_ms", "file_crc", "uri"]
    fieldtypes = ["uint32_t", "uint32_t", "char"]
    fielddisplays_by_name: dict = {}
    fieldenums_by_name: dict = {}
    fieldunits_by_name: dict = {"time_boot_ms": "ms"}
    native_format = bytearray(b"<IIc")
    orders = [0, 1, 2]
    lengths = [1, 1, 1]
    array_lengths = [0, 0, 100]
    crc_extra = 182
    unpacker = struct.Struct("<II100s")
    instance_field = None
    instance_offset = -1

    def __init__(self, time_boot_ms: int, file_crc: int, uri: str):
        mavlink.MAVLink_message.__init__(self, self.id, self.msgname)
        self._fieldnames = self.fieldnames
        self._instance_field = self.instance_field
        self._instance_offset = self.instance_offset
        self.time_boot_ms = int(time_boot_ms) & 0xFFFFFFFF
        self.file_crc = int(file_crc) & 0xFFFFFFFF
        self._uri_raw = _uri_bytes(uri)
        self.uri = uri

    def pack(self, mav, force_mavlink1: bool = False) -> bytes:
        """The frame bytes (MAVLink 2: a MAVLink 1 frame cannot carry message id 397).

        Parameters
        ----------
        mav : pymavlink.dialects.v20.common.MAVLink
            The encoder (our identity, sequence, signing).
        force_mavlink1 : bool
            Ignored by MAVLink 1 receivers anyway (ids above 255 exist only in MAVLink 2).

        Returns
        -------
        bytes
        """
        return self._pack(mav, self.crc_extra, self.unpacker.pack(self.time_boot_ms, self.file_crc, self._uri_raw),
                          force_mavlink1=force_mavlink1)


class MAVLink_component_information_message(mavlink.MAVLink_message):
    """COMPONENT_INFORMATION (#395, deprecated since 2022-04; QGC asks it when #397 is refused).

    Parameters
    ----------
    time_boot_ms : int
        Time since boot, ms.
    general_metadata_file_crc : int
        CRC-32 of the general metadata file.
    general_metadata_uri : str
        Its ``mftp://`` URI (at most 99 bytes).
    peripherals_metadata_file_crc : int
        CRC-32 of the peripherals metadata file (0: none).
    peripherals_metadata_uri : str
        Its URI ('' = none).
    """
    id = MSG_ID_COMPONENT_INFORMATION
    msgname = "COMPONENT_INFORMATION"
    fieldnames = ["time_boot_ms", "general_metadata_file_crc", "general_metadata_uri",
                  "peripherals_metadata_file_crc", "peripherals_metadata_uri"]
    ordered_fieldnames = ["time_boot_ms", "general_metadata_file_crc", "peripherals_metadata_file_crc",
                          "general_metadata_uri", "peripherals_metadata_uri"]
    fieldtypes = ["uint32_t", "uint32_t", "char", "uint32_t", "char"]
    fielddisplays_by_name: dict = {}
    fieldenums_by_name: dict = {}
    fieldunits_by_name: dict = {"time_boot_ms": "ms"}
    native_format = bytearray(b"<IIIcc")
    orders = [0, 1, 3, 2, 4]
    lengths = [1, 1, 1, 1, 1]
    array_lengths = [0, 0, 0, 100, 100]
    crc_extra = 0
    unpacker = struct.Struct("<III100s100s")
    instance_field = None
    instance_offset = -1

    def __init__(self, time_boot_ms: int, general_metadata_file_crc: int, general_metadata_uri: str,
                 peripherals_metadata_file_crc: int = 0, peripherals_metadata_uri: str = ""):
        mavlink.MAVLink_message.__init__(self, self.id, self.msgname)
        self._fieldnames = self.fieldnames
        self._instance_field = self.instance_field
        self._instance_offset = self.instance_offset
        self.time_boot_ms = int(time_boot_ms) & 0xFFFFFFFF
        self.general_metadata_file_crc = int(general_metadata_file_crc) & 0xFFFFFFFF
        self._general_raw = _uri_bytes(general_metadata_uri)
        self.general_metadata_uri = general_metadata_uri
        self.peripherals_metadata_file_crc = int(peripherals_metadata_file_crc) & 0xFFFFFFFF
        self._peripherals_raw = _uri_bytes(peripherals_metadata_uri)
        self.peripherals_metadata_uri = peripherals_metadata_uri

    def pack(self, mav, force_mavlink1: bool = False) -> bytes:
        """The frame bytes (MAVLink 2 only, as for every message id above 255).

        Parameters
        ----------
        mav : pymavlink.dialects.v20.common.MAVLink
            The encoder (our identity, sequence, signing).
        force_mavlink1 : bool
            Passed on to ``MAVLink_message._pack``.

        Returns
        -------
        bytes
        """
        payload = self.unpacker.pack(self.time_boot_ms, self.general_metadata_file_crc,
                                     self.peripherals_metadata_file_crc, self._general_raw, self._peripherals_raw)
        return self._pack(mav, self.crc_extra, payload, force_mavlink1=force_mavlink1)


def metadata_message(msg_id: int, files, time_boot_ms: int):
    """The answer to REQUEST_MESSAGE(395 or 397) for our metadata.

    Parameters
    ----------
    msg_id : int
        :data:`MSG_ID_COMPONENT_METADATA` or :data:`MSG_ID_COMPONENT_INFORMATION`.
    files : autopilot.metadata.MetadataFiles
        The served files (``general_uri``, ``general_crc``).
    time_boot_ms : int
        Time since boot, ms.

    Returns
    -------
    MAVLink_component_metadata_message or MAVLink_component_information_message

    Raises
    ------
    ValueError
        For any other message id.
    """
    if msg_id == MSG_ID_COMPONENT_METADATA:
        return MAVLink_component_metadata_message(time_boot_ms, files.general_crc, files.general_uri)
    if msg_id == MSG_ID_COMPONENT_INFORMATION:
        return MAVLink_component_information_message(time_boot_ms, files.general_crc, files.general_uri)
    raise ValueError(f"message {msg_id} is not a component metadata message")
