"""Airframe files: shipped ones load; a missing, negative or unknown field is a one-line AirframeError
naming the field and the file."""
from __future__ import annotations

import math
import os
import re

import pytest

from autopilot.airframe_file import AirframeError, load_airframe, resolve, shipped
from autopilot.constants import GRAVITY_M_S2


@pytest.fixture(scope="module")
def hexa_text():
    with open(resolve("hexa_x")) as f:
        return f.read()


def _write(tmp_path, text, name="broken.toml"):
    p = tmp_path / name
    p.write_text(text)
    return str(p)


def _error(path) -> str:
    with pytest.raises(AirframeError) as ei:
        load_airframe(path)
    msg = str(ei.value)
    assert "\n" not in msg, f"message is not one line: {msg!r}"
    return msg


def test_shipped_airframes_load():
    names = shipped()
    assert {"quad_x", "hexa_x", "hexa_x_notes", "octo_x"} <= set(names)
    counts = {"quad_x": 4, "hexa_x": 6, "hexa_x_notes": 6, "octo_x": 8}
    for n in names:
        af = load_airframe(n)
        assert af.n_rotors == counts.get(n, af.n_rotors)
        assert af.mass_kg > 0 and min(af.inertia_kg_m2) > 0
        for r in af.rotors:
            assert math.hypot(r.x_m, r.y_m) == pytest.approx(af.arm_length_m)
        # hover needs less than the available thrust
        assert af.mass_kg * GRAVITY_M_S2 < 0.8 * af.n_rotors * af.thrust_max_n


def test_hexa_notes_layout_is_the_notes_layout():
    af = load_airframe("hexa_x_notes")
    l = af.arm_length_m
    expect = [(-l * math.cos(math.pi / 6), -l / 2), (0.0, -l), (l * math.cos(math.pi / 6), -l / 2),
              (l * math.cos(math.pi / 6), l / 2), (0.0, l), (-l * math.cos(math.pi / 6), l / 2)]
    for r, (x, y) in zip(af.rotors, expect):
        assert r.x_m == pytest.approx(x, abs=1e-12) and r.y_m == pytest.approx(y, abs=1e-12)
    assert [r.spin for r in af.rotors] == [1, -1, 1, -1, 1, -1]      # (-1)^(i-1): rotor 1 CCW (+ FRD yaw)


@pytest.mark.parametrize("field", ["mass_kg", "k_m", "motor_tau_s", "inertia_kg_m2", "rotors", "crash_speed_m_s"])
def test_missing_field(tmp_path, hexa_text, field):
    if field == "rotors":
        text = hexa_text[:hexa_text.index("rotors = [")]          # the rotor table is last in the file
    else:
        text = re.sub(rf"(?m)^{field}\s*=.*$", "", hexa_text)
    path = _write(tmp_path, text)
    msg = _error(path)
    assert field in msg and "broken.toml" in msg and "missing" in msg


@pytest.mark.parametrize("line,field", [("mass_kg = -1.5", "mass_kg"), ("k_n = -5.0e-6", "k_n"),
                                        ("motor_tau_s = -0.03", "motor_tau_s"),
                                        ("inertia_kg_m2 = [0.029, -0.029, 0.055]", "inertia_kg_m2[1]"),
                                        ("angular_drag_nm_s_rad = -0.004", "angular_drag_nm_s_rad")])
def test_negative_field(tmp_path, hexa_text, line, field):
    key = field.split("[")[0]
    text = re.sub(rf"(?m)^{key}\s*=.*$", line, hexa_text)
    msg = _error(_write(tmp_path, text))
    assert field in msg and "broken.toml" in msg and "negative" in msg


def test_zero_mass_rejected(tmp_path, hexa_text):
    msg = _error(_write(tmp_path, re.sub(r"(?m)^mass_kg\s*=.*$", "mass_kg = 0.0", hexa_text)))
    assert "mass_kg" in msg and "positive" in msg


def test_unknown_field(tmp_path, hexa_text):
    msg = _error(_write(tmp_path, "propeller_colour = 3\n" + hexa_text))
    assert "propeller_colour" in msg and "broken.toml" in msg and "unknown" in msg


def test_unknown_and_bad_rotor_fields(tmp_path, hexa_text):
    text = hexa_text.replace("{ angle_deg = 90.0,  spin = -1 }", "{ angle_deg = 90.0, spin = -1, pitch_in = 4.5 }")
    msg = _error(_write(tmp_path, text))
    assert "rotors[0].pitch_in" in msg and "broken.toml" in msg
    text = hexa_text.replace("{ angle_deg = 270.0, spin = 1 }", "{ angle_deg = 270.0, spin = 2 }")
    msg = _error(_write(tmp_path, text))
    assert "rotors[1].spin" in msg
    text = hexa_text.replace("{ angle_deg = 270.0, spin = 1 }", "{ spin = 1 }")
    msg = _error(_write(tmp_path, text))
    assert "rotors[1].angle_deg" in msg and "missing" in msg


def test_wrong_type_and_bad_toml(tmp_path, hexa_text):
    msg = _error(_write(tmp_path, re.sub(r"(?m)^k_n\s*=.*$", 'k_n = "fast"', hexa_text)))
    assert "k_n" in msg and "broken.toml" in msg
    msg = _error(_write(tmp_path, hexa_text + "\nmass_kg = = 3\n"))
    assert "broken.toml" in msg and "TOML" in msg


def test_missing_file(tmp_path):
    msg = _error(str(tmp_path / "nope.toml"))
    assert "nope.toml" in msg and "hexa_x" in msg


def test_unreadable_file_is_one_line(tmp_path):
    # Given a path that is a directory / When it is loaded / Then one line naming it, no traceback
    d = tmp_path / "dir.toml"
    d.mkdir()
    assert "dir.toml" in _error(str(d))


def test_flight_stack_and_simulator_read_one_parser():
    # Given every shipped airframe
    from autopilot.shell.hil_client import ConfigError, load_geometry
    from sitl import airframe as sim_airframe
    # When the flight-stack process and the simulator load it / Then control allocation sees the flown geometry
    for n in shipped():
        assert load_geometry(n) == sim_airframe.load_airframe(n).geometry()
    assert sim_airframe.AirframeError is AirframeError
    # and a bad file is the same one-line message, as the flight-stack process's ConfigError
    with pytest.raises(ConfigError) as ei:
        load_geometry(os.path.join("nope", "missing.toml"))
    assert "missing.toml" in str(ei.value) and "\n" not in str(ei.value)
