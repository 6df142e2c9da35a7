"""THR_MDL_FAC thrust-curve compensation (autopilot.control.thrust_curve) and the airframes' value against the
simulator's ESC (rotor speed linear in the command, thrust k_n Omega^2)."""
from __future__ import annotations

import pytest

from autopilot.airframe_file import load_airframe, shipped
from autopilot.control.thrust_curve import apply_thrust_curve, command_to_thrust, thrust_to_command
from sitl.dynamics import Dynamics


@pytest.mark.parametrize("fac", [0.0, 0.1, 0.3, 0.5, 0.83, 1.0])
def test_inverse_round_trip(fac):
    for i in range(-100, 101):
        t = i / 100.0
        u = thrust_to_command(t, fac)
        assert -1.0 - 1e-12 <= u <= 1.0 + 1e-12
        assert command_to_thrust(u, fac) == pytest.approx(t, abs=1e-12)
    assert thrust_to_command(0.0, fac) == 0.0
    assert thrust_to_command(1.0, fac) == pytest.approx(1.0, abs=1e-12)


def test_quadratic_model_and_pass_through():
    assert thrust_to_command(0.25, 1.0) == pytest.approx(0.5)         # thrust = u^2
    assert thrust_to_command(0.3, 0.0) == 0.3                         # 0: thrust linear in the command
    assert apply_thrust_curve((0.1, 0.49, 1.0), 0.0) == (0.1, 0.49, 1.0)
    assert apply_thrust_curve((0.49,), 0.5)[0] > 0.49                  # more command for the same thrust


def _plant_thrust_rel(dyn, af, u):
    """Relative thrust of one rotor at command u, measured on the simulator's ESC + rotor model."""
    w = dyn.rotor_command([u] * af.n_rotors, True)[0]
    return af.k_n * w * w / af.thrust_max_n


@pytest.mark.parametrize("name", shipped())
def test_airframe_thr_mdl_fac_fits_the_plant(name):
    af = load_airframe(name)
    params = dict(af.params)
    if "THR_MDL_FAC" not in params:
        pytest.skip(f"{name} sets no THR_MDL_FAC")
    fac = params["THR_MDL_FAC"]
    dyn = Dynamics(af)
    worst, worst_raw = 0.0, 0.0
    for i in range(5, 101):
        t = i / 100.0                                                  # allocated relative thrust
        got = _plant_thrust_rel(dyn, af, thrust_to_command(t, fac))
        worst = max(worst, abs(got - t))
        worst_raw = max(worst_raw, abs(_plant_thrust_rel(dyn, af, t) - t))
    print(f"\n[thrust curve] {name}: THR_MDL_FAC {fac}: worst thrust error {worst:.4f} of maximum "
          f"(without compensation {worst_raw:.4f})")
    assert worst < 0.01
    assert worst_raw > 10 * worst
