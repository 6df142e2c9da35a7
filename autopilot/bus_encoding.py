"""The zenoh bus wire format ("hexa bus encoding", version 1): schemas, encode, decode.  Pure code.

Every payload is a 4-byte header followed by one or more fixed-size little-endian records::

    offset 0  u8   magic    0x68 ('h')
    offset 1  u8   version  1 (ENCODING_VERSION; bumped on any incompatible schema change)
    offset 2  u16  topic id (little-endian; the table below)
    offset 4  records: struct.pack('<' + schema format) * n, n >= 1, n = (len - 4) / record size

Field types: ``d`` float64, ``q`` int64, ``B`` uint8 (booleans 0/1 and small enums).  No padding.
Every field name carries its unit (``_m``, ``_m_s``, ``_rad``, ``_us``, ...); frames are PX4's (NED world,
FRD body, quaternion w, x, y, z rotating FRD into NED).  Timestamps are **simulation time** in
microseconds: ``timestamp_us`` is when the record was produced, ``timestamp_sample_us`` the time of
validity of the data in it (the estimate's or the sensor sample's), so ``timestamp_us -
timestamp_sample_us`` is the age of the data when it was published.  NaN means "not set / not
controlled" (as in PX4's TrajectorySetpoint).

Why this and not CDR/JSON/pickle: the records are fixed-size structs that any language decodes with one
``struct.unpack`` (or ``numpy.frombuffer`` with the documented dtype); a topic id + version header makes
every payload self-describing and lets a consumer reject a payload it does not understand; encoding is
~1 µs in Python (CDR would need IDL and alignment rules, JSON is 5-10x larger and slower, pickle is unsafe
to decode from the network).  Several records in one payload let high-rate streams (the 250 Hz IMU) be
batched into fewer messages without a new format.

Compatibility rule: a decoder accepts exactly its own ``ENCODING_VERSION``; new topics may be added
without a version bump (unknown topic ids are rejected by old decoders, not misread); changing or
reordering a field of an existing topic bumps the version.  The table is documented in docs/zenoh.md.
"""
from __future__ import annotations

import math
import struct
from dataclasses import dataclass

MAGIC = 0x68
ENCODING_VERSION = 1
_HDR = struct.Struct("<BBH")
HEADER_SIZE = _HDR.size


class DecodeError(ValueError):
    """A payload that is not a valid hexa-bus record (bad magic, version, topic id or length)."""


@dataclass(frozen=True)
class Schema:
    """Layout of one bus topic: id, key suffix and the fixed-size record's fields.

    Attributes
    ----------
    topic_id : int
        Topic id written in the header (u16).
    name : str
        Key suffix after ``hexa/<sysid>/`` (e.g. ``"fmu/out/vehicle_attitude"``).
    fields : tuple of tuple of (str, str)
        ``(field name, struct type)`` pairs in record order; types ``d`` float64, ``q`` int64,
        ``B`` uint8.  Field names carry units and frames.
    doc : str
        One-line description for the generated table (docs/zenoh.md).

    Notes
    -----
    Derived on construction: ``struct`` (the little-endian ``struct.Struct`` of one record),
    ``names`` (the field names) and ``header`` (the 4-byte header bytes for this topic).
    """
    topic_id: int
    name: str                     # key suffix after hexa/<sysid>/
    fields: tuple                 # ((name, type), ...)
    doc: str = ""

    def __post_init__(self):
        fmt = "<" + "".join(t for _, t in self.fields)
        object.__setattr__(self, "struct", struct.Struct(fmt))
        object.__setattr__(self, "names", tuple(n for n, _ in self.fields))
        object.__setattr__(self, "header", _HDR.pack(MAGIC, ENCODING_VERSION, self.topic_id))

    @property
    def size(self) -> int:
        """Size of one record, bytes (header not included)."""
        return self.struct.size


def _v3(prefix: str, unit: str, t: str = "d"):
    return tuple((f"{prefix}_{a}_{unit}" if unit else f"{prefix}_{a}", t) for a in ("x", "y", "z"))


def _ned(prefix: str, unit: str):
    return tuple((f"{prefix}_{a}_{unit}", "d") for a in ("n", "e", "d"))


_Q = (("q_w", "d"), ("q_x", "d"), ("q_y", "d"), ("q_z", "d"))
_TS = (("timestamp_us", "q"), ("timestamp_sample_us", "q"))

SCHEMAS: tuple[Schema, ...] = (
    # ------------------------------------------------------------------ fmu/out: the autopilot's state
    Schema(1, "fmu/out/vehicle_local_position",
           _TS + (("x_m", "d"), ("y_m", "d"), ("z_m", "d"), ("vx_m_s", "d"), ("vy_m_s", "d"), ("vz_m_s", "d"),
                  ("ax_m_s2", "d"), ("ay_m_s2", "d"), ("az_m_s2", "d"), ("heading_rad", "d"),
                  ("xy_valid", "B"), ("z_valid", "B"), ("v_xy_valid", "B"), ("v_z_valid", "B"),
                  ("xy_global", "B"), ("z_global", "B"),
                  ("ref_lat_deg", "d"), ("ref_lon_deg", "d"), ("ref_alt_m", "d"), ("eph_m", "d"), ("epv_m", "d")),
           "estimate, local NED relative to the EKF origin (ref_*, AMSL); PX4 VehicleLocalPosition"),
    Schema(2, "fmu/out/vehicle_attitude", _TS + _Q, "estimated attitude, FRD->NED; PX4 VehicleAttitude"),
    Schema(3, "fmu/out/vehicle_odometry",
           _TS + (("pose_frame", "B"),) + _ned("position", "m") + _Q + (("velocity_frame", "B"),)
           + _ned("velocity", "m_s") + _v3("angular_velocity", "rad_s")
           + _ned("position_variance", "m2") + _v3("orientation_variance", "rad2")
           + _ned("velocity_variance", "m2_s2") + (("reset_counter", "B"), ("quality", "B"), ("source", "B")),
           "estimate as PX4 VehicleOdometry (pose_frame/velocity_frame 1 = NED); source 0 onboard EKF, "
           "1 ground truth (--truth-control), 2 external localizer process"),
    Schema(4, "fmu/out/estimator_status",
           _TS + (("flags", "q"), ("vel_test_ratio", "d"), ("pos_test_ratio", "d"), ("hgt_test_ratio", "d"),
                  ("mag_test_ratio", "d"), ("pos_horiz_accuracy_m", "d"), ("pos_vert_accuracy_m", "d"),
                  ("attitude_valid", "B"), ("local_position_valid", "B"), ("global_position_valid", "B"),
                  ("converged", "B"), ("diverged", "B"), ("gps_rejected_count", "q"), ("bad_samples", "q"),
                  ("source", "B")),
           "EKF health; flags = MAVLink ESTIMATOR_STATUS_FLAGS bits; ratios are PX4 squared test ratios"),
    Schema(5, "fmu/out/vehicle_status",
           (("timestamp_us", "q"), ("arming_state", "B"), ("nav_state", "B"), ("mode", "B"), ("custom_mode", "q"),
            ("failsafe", "B"), ("pre_flight_checks_pass", "B"), ("crashed", "B"), ("system_id", "B"),
            ("component_id", "B"), ("armed_time_us", "q")),
           "arming_state 1 disarmed / 2 armed (PX4); nav_state PX4 values; mode = our Mode enum; custom_mode "
           "= MAVLink HEARTBEAT custom_mode"),
    Schema(6, "fmu/out/battery_status",
           (("timestamp_us", "q"), ("voltage_v", "d"), ("current_a", "d"), ("remaining", "d"),
            ("discharged_mah", "d"), ("cell_count", "B"), ("warning", "B")),
           "remaining 0..1; warning 0 none, 1 low, 2 critical, 3 emergency"),
    Schema(7, "fmu/out/actuator_motors",
           (("timestamp_us", "q"), ("armed", "B"), ("n_motors", "B"))
           + tuple((f"control_{i}", "d") for i in range(12)),
           "normalised thrust commands 0..1 per rotor (NaN = no rotor), PX4 ActuatorMotors"),
    Schema(8, "fmu/out/vehicle_land_detected",
           (("timestamp_us", "q"), ("landed", "B"), ("maybe_landed", "B"), ("in_takeoff", "B"),
            ("took_off", "B")),
           "land detector (from the estimate, not ground truth)"),
    Schema(9, "fmu/out/mission_progress",
           (("timestamp_us", "q"), ("seq_current", "q"), ("seq_total", "q"), ("state", "B"), ("finished", "B"),
            ("mission_version", "q")),
           "state: 1 no mission, 2 not started, 3 active, 4 paused, 5 complete (navigator)"),
    Schema(10, "fmu/out/vehicle_command_ack",
           (("timestamp_us", "q"), ("command", "q"), ("result", "B"), ("target_system", "B"),
            ("target_component", "B")),
           "answer to fmu/in/vehicle_command; result = MAV_RESULT"),
    # ------------------------------------------------------------------ sim: what only the simulator knows
    Schema(20, "sim/ground_truth",
           (("timestamp_us", "q"),) + _ned("position", "m") + _ned("velocity", "m_s") + _Q
           + _v3("angular_velocity", "rad_s") + (("lat_deg", "d"), ("lon_deg", "d"), ("alt_amsl_m", "d"),
                                                  ("on_ground", "B"), ("crashed", "B")),
           "true state; NED relative to the simulator's home (--home), which all fleet vehicles share"),
    Schema(21, "sim/sensors/imu",
           (("timestamp_us", "q"),) + _v3("accel", "m_s2") + _v3("gyro", "rad_s"),
           "FRD specific force and rate; batched: several 250 Hz samples per payload"),
    Schema(22, "sim/sensors/gps",
           _TS + (("lat_deg", "d"), ("lon_deg", "d"), ("alt_amsl_m", "d")) + _ned("vel", "m_s")
           + (("eph_m", "d"), ("epv_m", "d"), ("fix_type", "B"), ("satellites", "B")),
           "GNSS fix: timestamp_us = arrival, timestamp_sample_us = receiver delivery (validity + latency)"),
    Schema(23, "sim/sensors/baro",
           (("timestamp_us", "q"), ("pressure_pa", "d"), ("alt_amsl_m", "d"), ("temperature_c", "d")),
           "barometer"),
    Schema(24, "sim/sensors/mag",
           (("timestamp_us", "q"),) + _v3("field", "gauss"), "magnetometer, FRD body frame"),
    # ------------------------------------------------------------------ fmu/in: commands to the vehicle
    Schema(40, "fmu/in/trajectory_setpoint",
           (("timestamp_us", "q"), ("x_m", "d"), ("y_m", "d"), ("z_m", "d"), ("vx_m_s", "d"), ("vy_m_s", "d"),
            ("vz_m_s", "d"), ("ax_m_s2", "d"), ("ay_m_s2", "d"), ("az_m_s2", "d"), ("jerk_x_m_s3", "d"),
            ("jerk_y_m_s3", "d"), ("jerk_z_m_s3", "d"), ("yaw_rad", "d"), ("yawspeed_rad_s", "d")),
           "offboard setpoint, local NED; NaN = not controlled; jerk is accepted and ignored"),
    Schema(41, "fmu/in/vehicle_command",
           (("timestamp_us", "q"), ("command", "q"))
           + tuple((f"param{i}", "d") for i in range(1, 8))
           + (("target_system", "B"), ("target_component", "B"), ("source_system", "B"),
              ("source_component", "B"), ("confirmation", "B")),
           "MAV_CMD as COMMAND_LONG (param5/6 lat/lon in degrees); answered on fmu/out/vehicle_command_ack"),
)

BY_ID = {s.topic_id: s for s in SCHEMAS}
BY_NAME = {s.name: s for s in SCHEMAS}
assert len(BY_ID) == len(SCHEMAS) and len(BY_NAME) == len(SCHEMAS)

NAN = math.nan


def schema(name_or_id) -> Schema:
    """The schema of a topic, by name or id.

    Parameters
    ----------
    name_or_id : str or int
        Key suffix (``"sim/sensors/imu"``) or topic id.

    Returns
    -------
    Schema

    Raises
    ------
    KeyError
        If no topic has this name or id.
    """
    s = BY_ID.get(name_or_id) if isinstance(name_or_id, int) else BY_NAME.get(name_or_id)
    if s is None:
        raise KeyError(f"unknown bus topic {name_or_id!r}")
    return s


def topic_of_key(key: str) -> Schema | None:
    """The schema for a key ``hexa/<sysid>/<topic>`` (or any prefix + a known topic suffix), or None.

    Parameters
    ----------
    key : str
        A zenoh key expression (``/``-separated).

    Returns
    -------
    Schema or None
        The first schema whose name is the key or a ``/``-bounded suffix of it.
    """
    for s in SCHEMAS:
        if key.endswith("/" + s.name) or key == s.name:
            return s
    return None


def header(topic_id: int) -> bytes:
    """The 4-byte payload header for a topic: magic, version, topic id (little-endian).

    Parameters
    ----------
    topic_id : int
        Topic id, 0..65535.

    Returns
    -------
    bytes
        ``b"h" + u8 ENCODING_VERSION + u16 topic_id``.
    """
    return _HDR.pack(MAGIC, ENCODING_VERSION, topic_id)


def encode_values(sch: Schema, *records) -> bytes:
    """Encode records given as tuples of field values in schema order (the fast path).

    Parameters
    ----------
    sch : Schema
        Topic schema.
    *records : tuple
        One or more records, each a tuple of values in ``sch.fields`` order (units as the field names).

    Returns
    -------
    bytes
        Header followed by the packed records.

    Raises
    ------
    struct.error
        If a record has the wrong length or a value does not fit its type.
    """
    pack = sch.struct.pack
    if len(records) == 1:
        return sch.header + pack(*records[0])
    return sch.header + b"".join([pack(*r) for r in records])


def encode(name_or_id, *records) -> bytes:
    """Encode one or more records given as dicts (missing float fields = NaN, missing ints = 0).

    Parameters
    ----------
    name_or_id : str or int
        Topic name (key suffix) or id.
    *records : dict or sequence
        Records as ``{field name: value}`` (units as the field names) or as value tuples in schema order.

    Returns
    -------
    bytes
        The payload.

    Raises
    ------
    KeyError
        Unknown topic or unknown field name.
    ValueError
        No records, or a value that does not pack.
    """
    sch = schema(name_or_id)
    rows = []
    for r in records:
        if isinstance(r, dict):
            unknown = set(r) - set(sch.names)
            if unknown:
                raise KeyError(f"{sch.name}: unknown fields {sorted(unknown)}")
            rows.append(tuple(r.get(n, NAN if t == "d" else 0) for n, t in sch.fields))
        else:
            rows.append(tuple(r))
    if not rows:
        raise ValueError("encode: no records")
    try:
        return encode_values(sch, *rows)
    except struct.error as e:
        raise ValueError(f"{sch.name}: {e}") from None


def peek(payload) -> tuple[int, int]:
    """(version, topic id) of a payload, without decoding it.

    Parameters
    ----------
    payload : bytes-like
        A complete bus payload (4-byte header + records).

    Returns
    -------
    version, topic_id : int

    Raises
    ------
    DecodeError
        Shorter than the header or wrong magic byte.
    """
    b = bytes(payload[:HEADER_SIZE])
    if len(b) < HEADER_SIZE:
        raise DecodeError("payload shorter than the 4-byte header")
    magic, ver, tid = _HDR.unpack(b)
    if magic != MAGIC:
        raise DecodeError(f"bad magic 0x{magic:02x} (not a hexa-bus payload)")
    return ver, tid


def decode_values(payload, expect: Schema | None = None) -> tuple[Schema, list[tuple]]:
    """(schema, [record tuples]).  Raises DecodeError on any mismatch.

    Parameters
    ----------
    payload : bytes-like
        A complete bus payload (4-byte header + records).
    expect : Schema, optional
        If given, the payload must carry this topic.

    Returns
    -------
    schema : Schema
        The payload's topic.
    records : list of tuple
        Field values in schema order, oldest record first.

    Raises
    ------
    DecodeError
        Bad magic, other encoding version, unknown or unexpected topic id, or a body that is not a
        whole number (>= 1) of records.
    """
    b = bytes(payload)
    ver, tid = peek(b)
    if ver != ENCODING_VERSION:
        raise DecodeError(f"encoding version {ver}, this decoder reads version {ENCODING_VERSION}")
    sch = BY_ID.get(tid)
    if sch is None:
        raise DecodeError(f"unknown topic id {tid}")
    if expect is not None and sch.topic_id != expect.topic_id:
        raise DecodeError(f"topic id {tid} ({sch.name}) where {expect.name} was expected")
    body = len(b) - HEADER_SIZE
    if body <= 0 or body % sch.size:
        raise DecodeError(f"{sch.name}: body of {body} bytes is not a multiple of the {sch.size}-byte record")
    return sch, [r for r in sch.struct.iter_unpack(b[HEADER_SIZE:])]


def decode(payload, expect: str | int | None = None) -> tuple[Schema, list[dict]]:
    """(schema, [record dicts with field names as keys]).

    Parameters
    ----------
    payload : bytes-like
        A complete bus payload (4-byte header + records).
    expect : str or int, optional
        Topic name or id the payload must carry.

    Returns
    -------
    schema : Schema
        The payload's topic.
    records : list of dict
        ``{field name: value}``, oldest record first.

    Raises
    ------
    DecodeError
        As :func:`decode_values`.
    KeyError
        If ``expect`` names no topic.
    """
    sch, rows = decode_values(payload, schema(expect) if expect is not None else None)
    names = sch.names
    return sch, [dict(zip(names, r)) for r in rows]


def decode_one(payload, expect: str | int | None = None) -> dict:
    """The last record of a payload as a dict (the newest sample of a batch).

    Parameters
    ----------
    payload : bytes-like
        A complete bus payload (4-byte header + records).
    expect : str or int, optional
        Topic name or id the payload must carry.

    Returns
    -------
    dict
        ``{field name: value}`` of the last record.

    Raises
    ------
    DecodeError
        As :func:`decode_values`.
    """
    return decode(payload, expect)[1][-1]


def describe_table() -> str:
    """The schema table as Markdown (docs/zenoh.md is generated from / checked against this)."""
    tn = {"d": "f64", "q": "i64", "B": "u8"}
    lines = []
    for s in SCHEMAS:
        lines.append(f"### `{s.name}` (id {s.topic_id}, {s.size} B/record)\n")
        if s.doc:
            lines.append(s.doc + "\n")
        lines.append("| # | field | type |\n|---|---|---|")
        lines += [f"| {i} | `{n}` | {tn[t]} |" for i, (n, t) in enumerate(s.fields)]
        lines.append("")
    return "\n".join(lines)
