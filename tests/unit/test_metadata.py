"""Component metadata (autopilot.metadata): PX4-format parameters.json and general.json from the registry.

Both files are validated against the official MAVLink JSON schemas (copies in
``tests/data/component_metadata/``, sources in its SOURCES.md).
"""
import copy
import json
import lzma
import pathlib
import zlib

import jsonschema
import pytest

from autopilot import metadata as md
from autopilot.mavlink.telemetry import FLIGHT_SW_VERSION
from autopilot.param_table import build_registry, collect_defs
from autopilot.params import FLOAT, INT32, ParamDef, ParamError
from autopilot.shell.metadata_service import serve_metadata

DATA = pathlib.Path(__file__).resolve().parents[1] / "data" / "component_metadata"


def _schema(name):
    return json.loads((DATA / name).read_text())


def _param_schema_qgc():
    """parameter.schema.json with its one rule QGC contradicts relaxed: version >= 1 (QGC accepts only 1)."""
    s = copy.deepcopy(_schema("parameter.schema.json"))
    s["properties"]["version"]["minimum"] = 1
    return s


@pytest.fixture(scope="module")
def files():
    return md.metadata_files(build_registry())


def _doc(files, path):
    return json.loads(files.files[path].decode("utf-8"))


def test_schemas_are_valid_draft7():
    for name in ("general.schema.json", "parameter.schema.json"):
        jsonschema.Draft7Validator.check_schema(_schema(name))


def test_general_json_validates_against_the_official_schema(files):
    # Given the generated general.json / When validated against the stored schema, unmodified / Then it passes
    doc = _doc(files, md.GENERAL_PATH)
    jsonschema.validate(doc, _schema("general.schema.json"))
    assert doc["version"] == 1                  # the only version QGC's CompInfoGeneral accepts
    assert doc["metadataTypes"][0]["type"] == md.COMP_METADATA_TYPE_PARAMETER


def test_parameters_json_validates_against_the_official_schema(files):
    doc = _doc(files, md.PARAMETERS_PATH)
    jsonschema.validate(doc, _param_schema_qgc())
    # the version is the only rule relaxed: with version 2 the unmodified schema accepts the same content
    jsonschema.validate(dict(doc, version=2), _schema("parameter.schema.json"))
    assert doc["version"] == 1                  # QGC's CompInfoParam rejects every other version


def test_every_registry_parameter_is_present_with_its_definition(files):
    doc = _doc(files, md.PARAMETERS_PATH)
    by_name = {p["name"]: p for p in doc["parameters"]}
    defs = {d.name: d for d in collect_defs()}
    assert set(by_name) == set(defs)
    assert [p["name"] for p in doc["parameters"]] == sorted(defs)       # the PARAM table order
    for name, d in defs.items():
        p = by_name[name]
        assert p["type"] == ("Int32" if d.type == INT32 else "Float")
        assert p["min"] == d.min and p["max"] == d.max and p["default"] == d.default
        assert p.get("units", "") == d.unit
        assert p.get("shortDesc", "") == d.description
        assert p["group"]
        if d.type == INT32:
            assert all(isinstance(p[k], int) for k in ("default", "min", "max"))
            assert "decimalPlaces" not in p
        else:
            assert p["decimalPlaces"] >= 2
            for v in (d.default, d.min, d.max):          # enough decimals to show the limits exactly
                assert float(f"{v:.{p['decimalPlaces']}f}") == pytest.approx(v, abs=1e-12)


def test_act_parameters_list_their_enum_values(files):
    # Given every failsafe action parameter (*_ACT, GF_ACTION) / Then each integer of its range has a label
    doc = _doc(files, md.PARAMETERS_PATH)
    acts = [p for p in doc["parameters"] if p["name"].endswith("_ACT") or p["name"] == "GF_ACTION"]
    assert {p["name"] for p in acts} >= {"COM_OBL_RC_ACT", "NAV_DLL_ACT", "COM_LOW_BAT_ACT", "COM_POS_FS_ACT",
                                         "GF_ACTION"}
    for p in acts:
        values = [e["value"] for e in p["values"]]
        assert values == list(range(p["min"], p["max"] + 1)), p["name"]
        assert all(e["description"] for e in p["values"])
    nav = next(p for p in acts if p["name"] == "NAV_DLL_ACT")
    assert {e["value"]: e["description"] for e in nav["values"]}[2] == "Return mode"


def test_crcs_match_the_bytes_served(files):
    general = _doc(files, md.GENERAL_PATH)
    assert files.general_crc == zlib.crc32(files.files[md.GENERAL_PATH])
    assert files.general_uri == "mftp://[;comp=1]/metadata/general.json"
    (entry,) = general["metadataTypes"]
    assert entry["uri"] == "mftp://[;comp=1]/metadata/parameters.json"
    assert entry["fileCrc"] == zlib.crc32(files.files[md.PARAMETERS_PATH])
    assert len(files.general_uri) <= md.URI_MAX_LEN


def test_files_are_deterministic():
    a, b = md.metadata_files(build_registry()), md.metadata_files(build_registry())
    assert a == b
    # current values do not change the metadata (defaults and limits only)
    assert md.metadata_files(build_registry({"RTL_RETURN_ALT": 15.0})) == a


def test_compressed_parameters_file_is_xz_of_the_plain_one(files):
    z = md.metadata_files(build_registry(), compress=True)
    assert set(z.files) == {md.GENERAL_PATH, md.PARAMETERS_XZ_PATH}
    data = z.files[md.PARAMETERS_XZ_PATH]
    assert data[:6] == b"\xfd7zXZ\x00"
    assert lzma.decompress(data) == files.files[md.PARAMETERS_PATH]
    entry = _doc(z, md.GENERAL_PATH)["metadataTypes"][0]
    assert entry["uri"].endswith("/metadata/parameters.json.xz") and entry["fileCrc"] == zlib.crc32(data)
    jsonschema.validate(_doc(z, md.GENERAL_PATH), _schema("general.schema.json"))


def test_firmware_version_is_the_one_autopilot_version_reports(files):
    major, minor, patch = ((FLIGHT_SW_VERSION >> s) & 0xFF for s in (24, 16, 8))
    assert _doc(files, md.GENERAL_PATH)["firmwareVersion"] == f"{major}.{minor}.{patch}"


def test_groups_follow_px4_and_fall_back_to_the_prefix():
    assert md.param_group("MC_ROLLRATE_P") == "Multicopter Rate Control"
    assert md.param_group("MC_ROLLRATE_MAX") == "Multicopter Attitude Control"
    assert md.param_group("NAV_DLL_ACT") == "Commander"
    assert md.param_group("NAV_ACC_RAD") == "Mission"
    assert md.param_group("ZZZ_FOO") == "ZZZ"


def test_definitions_work_as_input_too():
    defs = [ParamDef("B_X", 1.5, 0.0, 2.0, "m", "b"), ParamDef("A_Y", 1, 0, 2, "", "a", INT32, ((0, "no"), (1, "yes")))]
    doc = md.parameters_json(defs)
    assert [p["name"] for p in doc["parameters"]] == ["A_Y", "B_X"]
    assert doc["parameters"][0]["values"] == [{"value": 0, "description": "no"}, {"value": 1, "description": "yes"}]
    jsonschema.validate(doc, _param_schema_qgc())


@pytest.mark.parametrize("values", [((3, "out of range"),), ((0, "a"), (0, "b")), ((1, ""),), ((0.5, "half"),)])
def test_bad_enum_values_are_refused(values):
    with pytest.raises(ParamError):
        ParamDef("X_ACT", 0, 0, 2, "", "x", INT32, values)


def test_enum_values_need_an_int32_parameter():
    with pytest.raises(ParamError):
        ParamDef("X_F", 0.0, 0.0, 2.0, "", "x", FLOAT, ((0, "zero"),))


class _FakeVehicle:
    compid = 1
    component_metadata = None


class _FakeFtpPort:
    def __init__(self):
        self.mounted = {}

    def mount(self, path, provider):
        self.mounted[path] = provider


def test_serve_metadata_mounts_both_files_and_arms_the_answer():
    v, port, params = _FakeVehicle(), _FakeFtpPort(), build_registry()
    holder = type("Holder", (), {"ftp_port": port})()
    files = serve_metadata(v, params, holders=(holder,))
    assert v.component_metadata is files
    assert {p: f() for p, f in port.mounted.items()} == files.files


def test_serve_metadata_without_ftp_leaves_the_request_unsupported():
    v = _FakeVehicle()
    assert serve_metadata(v, build_registry(), holders=(object(),)) is None
    assert v.component_metadata is None
