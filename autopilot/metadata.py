"""Component metadata for ground stations: PX4-format ``parameters.json`` and ``general.json`` (pure).

QGroundControl shows a parameter's description, unit, range and enum values from the vehicle's
*component metadata* (MAVLink component information protocol): it asks for COMPONENT_METADATA (#397,
falling back to COMPONENT_INFORMATION #395), reads the ``general.json`` URI and CRC from it, downloads
``general.json`` over MAVLink FTP, and from its ``metadataTypes`` the parameter file
(``COMP_METADATA_TYPE_PARAMETER``), which it parses as PX4's ``Tools/px4params`` JSON output.

Everything here is generated from the one parameter registry (:class:`~autopilot.params.ParamStore`,
every module's ``PARAMS``): name, type, default, min, max, unit, description, enum ``values``; the group
comes from the name (:func:`param_group`).  The bytes are deterministic (same registry, same bytes,
same CRC), so a ground station's CRC-keyed cache stays valid across boots.

The files follow mavlink/mavlink ``component_metadata/general.schema.json`` and
``parameter.schema.json`` with one exception QGroundControl forces: ``parameters.json`` carries
``"version": 1`` (every QGC release rejects any other value, and PX4 writes 1) where the schema asks for
at least 2.  ``tests/unit/test_metadata.py`` validates both files against stored copies of the schemas.
"""
from __future__ import annotations

import json
import lzma
import re
import zlib
from dataclasses import dataclass
from typing import Iterable

from autopilot.params import INT32, ParamDef, ParamStore

#: COMP_METADATA_TYPE values (MAVLink common.xml)
COMP_METADATA_TYPE_GENERAL = 0
COMP_METADATA_TYPE_PARAMETER = 1

#: where the files live on the vehicle's MAVLink FTP server (paths from its root)
METADATA_DIR = "/metadata"
GENERAL_PATH = METADATA_DIR + "/general.json"
PARAMETERS_PATH = METADATA_DIR + "/parameters.json"
PARAMETERS_XZ_PATH = PARAMETERS_PATH + ".xz"

VENDOR_NAME = "hexasim"
MODEL_NAME = "Hexarotor SITL"
#: the version AUTOPILOT_VERSION reports (telemetry.FLIGHT_SW_VERSION, "1.16.0 release")
FIRMWARE_VERSION = "1.16.0"

#: ``version`` of parameters.json that QGroundControl accepts (and PX4 writes)
PARAMETERS_JSON_VERSION = 1
#: ``version`` of general.json (the schema's and QGC's only one)
GENERAL_JSON_VERSION = 1

URI_MAX_LEN = 99          # COMPONENT_METADATA.uri is char[100], zero terminated

# name -> PX4 parameter group, first match wins (PX4's ``@group`` names)
_GROUPS = (
    (r"MC_(ROLL|PITCH|YAW)RATE_MAX$|MC_(ROLL|PITCH|YAW)_P$|MC_YAW_WEIGHT$", "Multicopter Attitude Control"),
    (r"MC_(ROLLRATE|PITCHRATE|YAWRATE|RR|PR|YR)_", "Multicopter Rate Control"),
    (r"MC_AIRMODE$|CA_", "Control Allocation"),
    (r"MPC_", "Multicopter Position Control"),
    (r"NAV_DLL_ACT$|COM_", "Commander"),
    (r"GF_", "Geofence"),
    (r"LNDMC_", "Land Detector"),
    (r"RTL_", "Return Mode"),
    (r"NAV_|MIS_", "Mission"),
    (r"EKF2_", "EKF2"),
    (r"BAT", "Battery Calibration"),
    (r"SYS_", "System"),
    (r"MAV_", "MAVLink"),
    (r"CAL_", "Sensor Calibration"),
    (r"SENS_|IMU_", "Sensors"),
)


@dataclass(frozen=True, slots=True)
class MetadataFiles:
    """The generated metadata files and what COMPONENT_METADATA announces.

    Attributes
    ----------
    files : dict of str to bytes
        FTP path (from the server's root, e.g. ``"/metadata/general.json"``) -> file content.
    general_uri : str
        ``mftp://`` URI of ``general.json`` (COMPONENT_METADATA ``uri``).
    general_crc : int
        CRC-32 (IEEE, zlib) of the ``general.json`` bytes (COMPONENT_METADATA ``file_crc``).
    """
    files: dict
    general_uri: str
    general_crc: int


def crc32(data: bytes) -> int:
    """CRC-32 of a file as the component information protocol uses it (IEEE 802.3, as zlib and PX4).

    Parameters
    ----------
    data : bytes
        The file content.

    Returns
    -------
    int
        Unsigned 32-bit CRC.
    """
    return zlib.crc32(data) & 0xFFFFFFFF


def mftp_uri(path: str, compid: int = 1) -> str:
    """MAVLink FTP URI of a file on our component (``mftp://[;comp=1]/metadata/general.json``).

    Parameters
    ----------
    path : str
        Path from the FTP server's root, starting with ``/``.
    compid : int
        Component id serving the file (1: the autopilot).

    Returns
    -------
    str
        The URI, at most :data:`URI_MAX_LEN` characters.

    Raises
    ------
    ValueError
        If the URI does not fit the 100-character MAVLink field.
    """
    uri = f"mftp://[;comp={int(compid)}]{path}"
    if len(uri) > URI_MAX_LEN:
        raise ValueError(f"URI {uri!r} longer than {URI_MAX_LEN} characters")
    return uri


def param_group(name: str) -> str:
    """PX4 parameter group of a parameter name (QGC's parameter editor lists parameters by group).

    Parameters
    ----------
    name : str
        Parameter name.

    Returns
    -------
    str
        The PX4 ``@group`` name for our prefixes; otherwise the name up to its first ``_`` (what QGC
        itself shows for a parameter without metadata).
    """
    for pattern, group in _GROUPS:
        if re.match(pattern, name):
            return group
    return name.split("_", 1)[0]


def _decimals(x: float) -> int:
    """Decimal places needed to show ``x`` exactly, at most 6."""
    text = f"{x:.6f}".rstrip("0")
    return len(text.split(".", 1)[1]) if "." in text else 0


def parameter_entry(d: ParamDef) -> dict:
    """One ``parameters`` entry of ``parameters.json`` (PX4's field names and order).

    Parameters
    ----------
    d : ParamDef
        The definition.

    Returns
    -------
    dict
        ``name``, ``type`` (``Int32``/``Float``), ``default``, ``group``, ``shortDesc``, ``units``
        (if any), ``decimalPlaces`` (FLOAT: at least 2, enough for default/min/max), ``min``, ``max``,
        ``values`` (enumerated parameters: ``[{"value", "description"}]``, ascending).
    """
    is_int = d.type == INT32
    num = int if is_int else float
    e = {"name": d.name, "type": "Int32" if is_int else "Float", "default": num(d.default),
         "group": param_group(d.name)}
    if d.description:
        e["shortDesc"] = d.description
    if d.unit:
        e["units"] = d.unit
    if not is_int:
        e["decimalPlaces"] = max(2, *(_decimals(v) for v in (d.default, d.min, d.max)))
    e["min"] = num(d.min)
    e["max"] = num(d.max)
    if d.values:
        e["values"] = [{"value": int(v), "description": label} for v, label in sorted(d.values)]
    return e


def _definitions(params) -> list[ParamDef]:
    if isinstance(params, ParamStore):
        return [params.definition(n) for n in params.names]
    return sorted(params, key=lambda d: d.name)


def parameters_json(params: ParamStore | Iterable[ParamDef]) -> dict:
    """The PX4-format parameter metadata document (``COMP_METADATA_TYPE_PARAMETER``).

    Parameters
    ----------
    params : ParamStore or iterable of ParamDef
        The registry (or its definitions); entries are sorted by name (the PARAM table order).

    Returns
    -------
    dict
        ``{"version": 1, "parameters": [...]}`` (see :func:`parameter_entry`).
    """
    return {"version": PARAMETERS_JSON_VERSION, "parameters": [parameter_entry(d) for d in _definitions(params)]}


def general_json(metadata_types: list[tuple[int, str, int]], *, vendor_name: str = VENDOR_NAME,
                 model_name: str = MODEL_NAME, firmware_version: str = FIRMWARE_VERSION) -> dict:
    """The general metadata document (``COMP_METADATA_TYPE_GENERAL``).

    Parameters
    ----------
    metadata_types : list of (int, str, int)
        ``(COMP_METADATA_TYPE, uri, file CRC-32)`` of each metadata file we serve.
    vendor_name, model_name : str
        Shown by the ground station.
    firmware_version : str
        ``major.minor.patch``.

    Returns
    -------
    dict
        ``version``, ``vendorName``, ``modelName``, ``firmwareVersion``, ``metadataTypes``
        (``[{"type", "uri", "fileCrc"}]``: QGC ignores an entry without ``fileCrc``).
    """
    return {"version": GENERAL_JSON_VERSION, "vendorName": vendor_name, "modelName": model_name,
            "firmwareVersion": firmware_version,
            "metadataTypes": [{"type": int(t), "uri": uri, "fileCrc": int(crc)} for t, uri, crc in metadata_types]}


def encode_json(doc: dict) -> bytes:
    """Deterministic UTF-8 bytes of a metadata document (2-space indent, keys in insertion order).

    Parameters
    ----------
    doc : dict
        A document from :func:`parameters_json` or :func:`general_json`.

    Returns
    -------
    bytes
    """
    return (json.dumps(doc, indent=2, ensure_ascii=False, allow_nan=False) + "\n").encode("utf-8")


def xz_compress(data: bytes) -> bytes:
    """``.xz`` container of ``data`` (CRC-32 check: XZ Embedded, which QGC uses, always supports it).

    Parameters
    ----------
    data : bytes

    Returns
    -------
    bytes
        Deterministic for a given liblzma.
    """
    return lzma.compress(data, format=lzma.FORMAT_XZ, check=lzma.CHECK_CRC32, preset=6)


def metadata_files(params: ParamStore | Iterable[ParamDef], *, compid: int = 1, compress: bool = False,
                   model_name: str = MODEL_NAME, firmware_version: str = FIRMWARE_VERSION) -> MetadataFiles:
    """Both metadata files for the FTP server, and the COMPONENT_METADATA answer.

    Parameters
    ----------
    params : ParamStore or iterable of ParamDef
        The parameter registry.
    compid : int
        Our component id (in the ``mftp://[;comp=N]`` URIs).
    compress : bool
        Serve ``parameters.json.xz`` instead of ``parameters.json`` (general.json is never compressed).
    model_name : str
        ``modelName`` in general.json (e.g. the airframe's name).
    firmware_version : str
        ``firmwareVersion`` in general.json, ``major.minor.patch``.

    Returns
    -------
    MetadataFiles
        ``files`` = {``/metadata/general.json``: ..., ``/metadata/parameters.json[.xz]``: ...}.
    """
    param_bytes = encode_json(parameters_json(params))
    param_path = PARAMETERS_PATH
    if compress:
        param_bytes, param_path = xz_compress(param_bytes), PARAMETERS_XZ_PATH
    types = [(COMP_METADATA_TYPE_PARAMETER, mftp_uri(param_path, compid), crc32(param_bytes))]
    general = encode_json(general_json(types, model_name=model_name, firmware_version=firmware_version))
    return MetadataFiles({GENERAL_PATH: general, param_path: param_bytes}, mftp_uri(GENERAL_PATH, compid),
                         crc32(general))
