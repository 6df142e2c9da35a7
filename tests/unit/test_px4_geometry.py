"""PX4's motor numbering and spins on every shipped multirotor, and the CA_* parameters served as PX4 does.

References: PX4 6001_hexa_x (rc.mc_hex_defaults; the CA_ROTOR table real PX4 v1.15.3 flew with in our simulator,
``tests/data/px4_v1_15_3/px4_side_hexa_x_params.txt``, and the simulator-side airframe used for those recordings,
``sim_airframe_hexa_x_px4_order.toml``), 4001_quad_x (rc.mc_quad_defaults) and the octo X geometry (legacy mixer
``octa_x.toml``, the same order as the control-allocation octo airframes' CA_ROTOR0..7).
"""
from __future__ import annotations

import math
import os
import re
import tomllib

import numpy as np
import pytest

from autopilot.effectiveness import MAX_ROTORS, geometry_from_params, rotor_params
from autopilot.flight_stack import FlightStack
from autopilot.messages import AirframeGeometry, RotorGeometry
from autopilot.mixer import Mixer, mixer_from_params
from autopilot.param_table import build_registry
from sitl.airframe import load_airframe, parse_airframe
from sitl.dynamics import Dynamics

DATA = os.path.join(os.path.dirname(__file__), "..", "data", "px4_v1_15_3")

# PX4's tables: (PX, PY, KM sign) per CA_ROTORn, n = motor - 1
PX4_QUAD_X = [(0.15, 0.15, 1), (-0.15, -0.15, 1), (0.15, -0.15, -1), (-0.15, 0.15, -1)]       # 4001_quad_x
_C, _S = 0.9238795, 0.3826834
PX4_OCTO_X = [(_C, _S, -1), (-_C, -_S, -1), (_S, _C, 1), (-_C, _S, 1),                         # octa_x.toml
              (_C, -_S, 1), (-_S, -_C, 1), (_S, -_C, -1), (-_S, _C, -1)]


def _px4_hexa_table():
    """CA_ROTORn (PX, PY, KM) from the PX4-side parameter file of the recordings."""
    vals = {}
    with open(os.path.join(DATA, "px4_side_hexa_x_params.txt")) as f:
        for line in f:
            m = re.match(r"param set-default (CA_ROTOR\d+_\w\w|CA_ROTOR_COUNT)\s+(\S+)", line)
            if m:
                vals[m.group(1)] = float(m.group(2))
    n = int(vals["CA_ROTOR_COUNT"])
    return [(vals.get(f"CA_ROTOR{i}_PX", 0.0), vals.get(f"CA_ROTOR{i}_PY", 0.0), vals[f"CA_ROTOR{i}_KM"])
            for i in range(n)]


def _check_against_table(af, table):
    assert af.n_rotors == len(table)
    for i, (r, (px, py, km)) in enumerate(zip(af.rotors, table)):
        ang_ours = math.degrees(math.atan2(r.y_m, r.x_m)) % 360.0
        ang_px4 = math.degrees(math.atan2(py, px)) % 360.0          # PX4 rounds 0.433 m to 0.43 m
        assert ang_ours == pytest.approx(ang_px4, abs=0.5), f"motor {i + 1}: at {ang_ours:.1f} deg, PX4 {ang_px4:.1f}"
        assert r.spin == (1 if km > 0 else -1), f"motor {i + 1}: spin {r.spin}, PX4 KM {km}"


def test_hexa_x_is_px4_6001_order_and_spins():
    table = _px4_hexa_table()
    print("\nPX4 6001 CA_ROTOR (PX, PY, KM):", table)
    _check_against_table(load_airframe("hexa_x"), table)


def test_hexa_x_equals_the_airframe_px4_flew_in_our_simulator():
    """The shipped hexa_x is the simulator-side airframe of the PX4 v1.15.3 recordings (all but the name)."""
    with open(os.path.join(DATA, "sim_airframe_hexa_x_px4_order.toml"), "rb") as f:
        rec = parse_airframe(tomllib.load(f), "px4_order")
    ours = load_airframe("hexa_x")
    assert rec.name == "hexa_x_px4" and ours.name == "hexa_x"
    for field in ours.__dataclass_fields__:
        if field != "name":
            assert getattr(ours, field) == getattr(rec, field), field


def test_quad_x_and_octo_x_are_px4_order():
    _check_against_table(load_airframe("quad_x"), PX4_QUAD_X)
    _check_against_table(load_airframe("octo_x"), PX4_OCTO_X)


def test_notes_layout_is_the_same_frame_renumbered_with_opposite_spins():
    px4, notes = load_airframe("hexa_x"), load_airframe("hexa_x_notes")
    pos = {(round(r.x_m, 9), round(r.y_m, 9)): r.spin for r in notes.rotors}
    for r in px4.rotors:
        assert pos[(round(r.x_m, 9), round(r.y_m, 9))] == -r.spin


@pytest.mark.parametrize("name", ["quad_x", "hexa_x", "octo_x"])
def test_simulator_rotor_i_is_px4_motor_i(name):
    """HIL_ACTUATOR_CONTROLS.controls[i] drives the simulator's rotor i: a command on rotor i alone gives the
    roll/pitch/yaw torque signs PX4's effectiveness expects from CA_ROTORi (-PY, +PX, +KM)."""
    af = load_airframe(name)
    table = {"quad_x": PX4_QUAD_X, "hexa_x": _px4_hexa_table(), "octo_x": PX4_OCTO_X}[name]
    d = Dynamics(af)
    for i, (px, py, km) in enumerate(table):
        u = np.full(af.n_rotors, 0.3)
        x0 = d.initial_state((0.0, 0.0, -10.0))
        x0[13:] = d.rotor_command(u, True)
        _, m0, _ = d.forces(x0, (0.0, 0.0, 0.0))
        u[i] = 0.6
        x1 = d.initial_state((0.0, 0.0, -10.0))
        x1[13:] = d.rotor_command(u, True)
        _, m1, _ = d.forces(x1, (0.0, 0.0, 0.0))
        dm = np.subtract(m1, m0)
        for axis, want in ((0, -py), (1, px), (2, km)):
            if abs(want) > 1e-6:
                assert np.sign(dm[axis]) == np.sign(want), f"{name} motor {i + 1} axis {axis}: {dm}"


def test_px4_parameters_give_our_allocation():
    """PX4's own CA_ROTOR table (radius 0.5 m, KM +-0.05, CT 6.5) normalises to exactly our hexa_x allocation:
    the normalisation removes size and coefficients, only numbering, directions and spins remain."""
    base = load_airframe("hexa_x").geometry()
    px4 = AirframeGeometry("px4", 13, base.mass_kg, base.inertia_kg_m2,
                           tuple(RotorGeometry(px, py, 1 if km > 0 else -1, abs(km), 6.5)
                                 for px, py, km in _px4_hexa_table()))
    ours, theirs = Mixer(base), Mixer(px4)
    print("\nhexa_x normalised mix (rows roll, pitch, yaw, thrust):\n", np.round(ours.mix.T, 4))
    np.testing.assert_allclose(ours.mix, theirs.mix, atol=1e-2)      # PX4's table rounds 0.433 m to 0.43 m


def _booted(name, **overrides):
    """The parameter store after the flight stack booted on airframe ``name`` (it sets the airframe's CA_*)."""
    params = build_registry(overrides)
    FlightStack(load_airframe(name).geometry(), params)
    return params


@pytest.mark.parametrize("name", ["quad_x", "hexa_x", "octo_x", "hexa_x_notes"])
def test_ca_parameters_served_from_the_airframe(name):
    p = _booted(name)
    geom = load_airframe(name).geometry()
    assert p["CA_AIRFRAME"] == 0 and p["CA_ROTOR_COUNT"] == len(geom.rotors)
    for k, v in rotor_params(geom).items():
        assert p[k] == v, k
    for i, r in enumerate(geom.rotors):
        assert p[f"CA_ROTOR{i}_KM"] == pytest.approx(r.spin * 0.016)       # signed: > 0 CCW
        assert p[f"CA_ROTOR{i}_CT"] == pytest.approx(r.thrust_max_n)       # N at full command
        assert p[f"CA_ROTOR{i}_AZ"] == -1.0
    for i in range(len(geom.rotors), MAX_ROTORS):                            # unused: PX4's defaults
        assert p[f"CA_ROTOR{i}_KM"] == 0.05 and p[f"CA_ROTOR{i}_CT"] == 6.5
    # round trip: the parameters describe the airframe's geometry and give the same allocation
    assert geometry_from_params(p, geom) == geom
    np.testing.assert_array_equal(mixer_from_params(p, geom).mix, Mixer(geom).mix)


def test_changing_ca_rotor_rebuilds_the_allocation():
    """As PX4: a CA_ROTORn change rebuilds the effectiveness (here: motor 1's spin flipped, then rotor count)."""
    geom = load_airframe("hexa_x").geometry()
    p = _booted("hexa_x")
    m0 = mixer_from_params(p, geom)
    p.set("CA_ROTOR0_KM", 0.016)                                            # motor 1 declared CCW
    m1 = mixer_from_params(p, geom)
    assert m1.B[2, 0] == pytest.approx(-m0.B[2, 0]) and m0.B[2, 0] < 0      # its yaw effectiveness follows
    assert np.max(np.abs(m1.mix - m0.mix)) > 0.1                            # and so does the allocation
    p.set("CA_ROTOR0_KM", -0.016)
    np.testing.assert_allclose(mixer_from_params(p, geom).mix, m0.mix, atol=1e-12)
    p.set("CA_ROTOR_COUNT", 4)                                              # motors 5 and 6 left out (PX4: no CT)
    m4 = mixer_from_params(p, geom)
    assert m4.n == 6 and np.all(m4.mix[4:] == 0.0)
    a = m4.allocate(0.0, 0.0, 0.0, 0.4)
    assert a.motors[4] == a.motors[5] == 0.0


def test_override_before_boot_wins_over_the_airframe():
    """A value set before boot (a saved parameter) wins over the airframe's default, as PX4's param set-default."""
    p = _booted("hexa_x", CA_ROTOR0_KM=0.02)
    assert p["CA_ROTOR0_KM"] == 0.02 and p["CA_ROTOR1_KM"] == 0.016


def test_tilted_rotor_axis_enters_the_effectiveness():
    """CA_ROTORn_AX/AY/AZ are the thrust direction (normalised): a tilted rotor loses vertical effectiveness."""
    geom = load_airframe("hexa_x").geometry()
    p = _booted("hexa_x")
    b0 = mixer_from_params(p, geom).B
    p.set("CA_ROTOR0_AX", math.sin(math.radians(10.0)))
    p.set("CA_ROTOR0_AZ", -math.cos(math.radians(10.0)) * 2.0)             # not unit: only the direction counts
    tilt = math.atan2(math.sin(math.radians(10.0)), math.cos(math.radians(10.0)) * 2.0)
    assert mixer_from_params(p, geom).B[3, 0] == pytest.approx(b0[3, 0] * math.cos(tilt), rel=1e-9)
