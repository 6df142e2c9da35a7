"""REQUEST_MESSAGE(COMPONENT_METADATA #397 / COMPONENT_INFORMATION #395), as QGroundControl asks it.

QGC asks #397 from component 1 first and falls back to #395 when that is refused; it then downloads the
``general.json`` the answer names over MAVLink FTP.  Without the files served (no FTP) both requests are
answered UNSUPPORTED, so QGC falls back at once instead of waiting for a download that cannot work.
The frames are decoded by hand here: pymavlink 2.4.50's dialect has neither message.
"""
import struct
import zlib

import pytest
from pymavlink.dialects.v20 import common as M
from pymavlink.generator.mavcrc import x25crc

from autopilot.mavlink.codec import Codec
from autopilot.mavlink.component_metadata import (MAVLink_component_information_message,
                                                  MAVLink_component_metadata_message)
from autopilot.mavlink.vehicle_link import MavlinkVehicle
from autopilot.metadata import GENERAL_PATH, metadata_files
from autopilot.param_table import build_registry
from sitl.lockstep import SimConfig
from sitl.vehicle import make_vehicle

NAN = float("nan")
PEER = ("gcs", ("127.0.0.1", 14550))


def _request(msg_id):
    msg = M.MAVLink_command_long_message(1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, msg_id, NAN, NAN, NAN, NAN, NAN, 0)
    msg._header = M.MAVLink_header(msg.id, 0, 0, 0, 0, 255, 190)     # QGC: sysid 255, compid 190
    return msg


@pytest.fixture()
def link():
    params = build_registry()
    veh = make_vehicle(SimConfig(seed=3), params, truth_control=True)
    v = MavlinkVehicle(veh.stack, params, 1, 1, 13)
    veh.run_for(0.1, on_status=v.on_status)
    return veh, v, params


def _ask(veh, v, msg_id):
    return v.handle(_request(msg_id), veh.t_us, 10.0, PEER, "gcs")


def _decode_v2(frame: bytes, crc_extra: int):
    """(msgid, sysid, compid, payload padded to ``size``) of one unsigned MAVLink 2 frame; checks its CRC."""
    assert frame[0] == 0xFD
    plen, sysid, compid = frame[1], frame[5], frame[6]
    msgid = frame[7] | frame[8] << 8 | frame[9] << 16
    payload = frame[10:10 + plen]
    crc = x25crc(frame[1:10 + plen])
    crc.accumulate(struct.pack("B", crc_extra))
    assert struct.unpack("<H", frame[10 + plen:12 + plen])[0] == crc.crc
    return msgid, sysid, compid, payload


def test_without_ftp_both_requests_are_unsupported(link):
    veh, v, _ = link
    for msg_id in (397, 395):
        out = _ask(veh, v, msg_id)
        assert [o.msg.get_type() for o in out] == ["COMMAND_ACK"]
        assert out[0].msg.result == M.MAV_RESULT_UNSUPPORTED and out[0].msg.target_system == 255


def test_component_metadata_answer_names_general_json_and_its_crc(link):
    # Given the metadata files served / When QGC requests COMPONENT_METADATA
    veh, v, params = link
    files = metadata_files(params)
    v.component_metadata = files
    out = _ask(veh, v, 397)
    # Then: ACCEPTED, then COMPONENT_METADATA to the requester with the URI and CRC of general.json
    assert [o.msg.get_type() for o in out] == ["COMMAND_ACK", "COMPONENT_METADATA"]
    assert out[0].msg.result == M.MAV_RESULT_ACCEPTED and out[0].msg.command == M.MAV_CMD_REQUEST_MESSAGE
    assert out[1].peer == PEER
    frame = Codec(1, 1).encode(out[1].msg)
    msgid, sysid, compid, payload = _decode_v2(frame, 182)
    assert (msgid, sysid, compid) == (397, 1, 1)
    t_ms, crc, uri = struct.unpack("<II100s", payload.ljust(108, b"\0"))
    assert t_ms == veh.t_us // 1000
    assert crc == zlib.crc32(files.files[GENERAL_PATH]) == files.general_crc
    assert uri.rstrip(b"\0").decode() == "mftp://[;comp=1]/metadata/general.json"


def test_component_information_fallback_carries_the_same(link):
    veh, v, params = link
    v.component_metadata = metadata_files(params)
    out = _ask(veh, v, 395)
    assert [o.msg.get_type() for o in out] == ["COMMAND_ACK", "COMPONENT_INFORMATION"]
    assert out[0].msg.result == M.MAV_RESULT_ACCEPTED
    _, _, _, payload = _decode_v2(Codec(1, 1).encode(out[1].msg), 0)
    t_ms, gcrc, pcrc, guri, puri = struct.unpack("<III100s100s", payload.ljust(212, b"\0"))
    assert gcrc == v.component_metadata.general_crc and pcrc == 0
    assert guri.rstrip(b"\0") == v.component_metadata.general_uri.encode() and puri.rstrip(b"\0") == b""


def _crc_extra(name, fields):
    """CRC extra of a message definition, as pymavlink's mavparse computes it."""
    crc = x25crc((name + " ").encode())
    for ftype, fname, length in fields:
        crc.accumulate_str(ftype + " ")
        crc.accumulate_str(fname + " ")
        if length:
            crc.accumulate([length])
    return (crc.crc & 0xFF) ^ (crc.crc >> 8)


def test_crc_extras_follow_from_the_field_lists():
    for cls in (MAVLink_component_metadata_message, MAVLink_component_information_message):
        types = dict(zip(cls.fieldnames, cls.fieldtypes))
        lengths = dict(zip(cls.ordered_fieldnames, cls.array_lengths))        # wire order, as generated
        fields = [(types[n], n, lengths[n]) for n in cls.ordered_fieldnames]
        assert _crc_extra(cls.msgname, fields) == cls.crc_extra
        assert cls.unpacker.size == {397: 108, 395: 212}[cls.id]


def test_a_uri_too_long_for_the_field_is_refused():
    with pytest.raises(ValueError):
        MAVLink_component_metadata_message(0, 0, "mftp://" + "x" * 100)
