"""The zenoh bus wire format (autopilot.bus_encoding): layout, round trips, rejection of bad payloads."""
from __future__ import annotations

import math
import os
import struct

import pytest

from autopilot import bus_encoding as enc

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def test_table_is_consistent():
    ids = [s.topic_id for s in enc.SCHEMAS]
    assert len(set(ids)) == len(ids)
    assert all(0 < i < 65536 for i in ids)
    for s in enc.SCHEMAS:
        assert s.names[0] == "timestamp_us" and dict(s.fields)["timestamp_us"] == "q"
        assert len(set(s.names)) == len(s.names), s.name
        assert all(t in "dqB" for _, t in s.fields)
        assert s.size == struct.calcsize("<" + "".join(t for _, t in s.fields))


def test_px4_topic_names_present():
    for name in ("vehicle_local_position", "vehicle_attitude", "vehicle_odometry", "estimator_status",
                 "vehicle_status", "battery_status", "actuator_motors", "vehicle_land_detected", "mission_progress"):
        assert f"fmu/out/{name}" in enc.BY_NAME
    for name in ("fmu/in/trajectory_setpoint", "fmu/in/vehicle_command", "sim/ground_truth",
                 "sim/sensors/imu", "sim/sensors/gps", "sim/sensors/baro", "sim/sensors/mag"):
        assert name in enc.BY_NAME


def test_header_layout_is_little_endian():
    b = enc.encode("sim/sensors/baro", {"timestamp_us": 5, "pressure_pa": 1.0, "alt_amsl_m": 2.0, "temperature_c": 3.0})
    assert b[:4] == bytes([0x68, enc.ENCODING_VERSION]) + struct.pack("<H", 23)
    assert b[4:] == struct.pack("<qddd", 5, 1.0, 2.0, 3.0)
    assert enc.peek(b) == (1, 23)


def test_round_trip_dict_and_missing_fields():
    rec = {"timestamp_us": 123, "x_m": 1.5, "yaw_rad": 0.25}
    b = enc.encode("fmu/in/trajectory_setpoint", rec)
    sch, recs = enc.decode(b)
    assert sch.name == "fmu/in/trajectory_setpoint" and len(recs) == 1
    r = recs[0]
    assert r["timestamp_us"] == 123 and r["x_m"] == 1.5 and r["yaw_rad"] == 0.25
    assert math.isnan(r["y_m"]) and math.isnan(r["yawspeed_rad_s"])


def test_batch_of_records():
    sch = enc.schema("sim/sensors/imu")
    recs = [(t, 0.1 * t, 0.0, -9.8, 0.0, 0.01, 0.0) for t in range(0, 20000, 4000)]
    b = enc.encode_values(sch, *recs)
    assert len(b) == 4 + 5 * sch.size
    _, got = enc.decode_values(b)
    assert got == recs
    assert enc.decode_one(b)["timestamp_us"] == 16000


def test_every_schema_round_trips_values():
    for s in enc.SCHEMAS:
        vals = tuple((i + 0.5) if t == "d" else (i % 200) for i, (_, t) in enumerate(s.fields))
        b = enc.encode_values(s, vals)
        s2, rows = enc.decode_values(b, expect=s)
        assert s2 is s and rows == [vals]


@pytest.mark.parametrize("payload, msg", [
    (b"", "shorter"),
    (b"\x00\x01\x17\x00" + bytes(32), "magic"),
    (b"\x68\x02\x17\x00" + bytes(32), "version"),
    (b"\x68\x01\xff\x7f" + bytes(32), "unknown topic"),
    (b"\x68\x01\x17\x00" + bytes(31), "multiple"),
    (b"\x68\x01\x17\x00", "multiple"),
])
def test_bad_payloads_rejected(payload, msg):
    with pytest.raises(enc.DecodeError, match=msg):
        enc.decode(payload)


def test_expect_mismatch_and_unknown_fields():
    b = enc.encode("sim/sensors/mag", {"timestamp_us": 1})
    with pytest.raises(enc.DecodeError, match="expected"):
        enc.decode(b, expect="sim/sensors/baro")
    with pytest.raises(KeyError):
        enc.encode("sim/sensors/mag", {"timestamp_us": 1, "nonsense": 2})
    with pytest.raises(KeyError):
        enc.schema("fmu/out/nope")


def test_out_of_range_ints_are_value_errors():
    with pytest.raises(ValueError):
        enc.encode("fmu/out/vehicle_land_detected", {"timestamp_us": 1, "landed": 300})


def test_topic_of_key():
    assert enc.topic_of_key("hexa/3/fmu/out/vehicle_status").topic_id == 5
    assert enc.topic_of_key("hexa/3/localizer/fmu/out/vehicle_odometry").topic_id == 3
    assert enc.topic_of_key("hexa/3/alive/sim") is None


def test_docs_list_every_topic_with_its_id_and_size():
    path = os.path.join(ROOT, "docs", "zenoh.md")
    text = open(path, encoding="utf-8").read()
    for s in enc.SCHEMAS:
        assert f"`{s.name}` (id {s.topic_id}, {s.size} B/record)" in text, s.name
    assert enc.describe_table() in text, "docs/zenoh.md schema table is out of date (bus_encoding.describe_table())"
