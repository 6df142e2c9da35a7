"""The plant's physics terms against hand-computed values, and its steady states (sitl.dynamics + kernel)."""
from __future__ import annotations

import math
import tomllib

import pytest

from autopilot.frames import euler_to_quat
from sitl.airframe import load_airframe, parse_airframe, resolve
from sitl.battery import BatteryModel
from sitl.dynamics import Dynamics

NO_WIND = (0.0, 0.0, 0.0)


def _custom(**changes) -> Dynamics:
    with open(resolve("hexa_x"), "rb") as f:
        data = tomllib.load(f)
    data.update(changes)
    return Dynamics(parse_airframe(data, "custom.toml"))


# one term at a time: everything else that could contribute switched off
QUIET = dict(drag_n_s_m=[0.0, 0.0, 0.0], drag_quad_n_s2_m2=[0.0, 0.0, 0.0], rotor_drag_coefficient=0.0,
             rolling_moment_coefficient=0.0, rotor_inertia_kg_m2=0.0, angular_drag_nm_s_rad=0.0)


def _state(d, pos=(0.0, 0.0, -50.0), vel=(0.0, 0.0, 0.0), euler=(0.0, 0.0, 0.0), rates=(0.0, 0.0, 0.0), omega=0.0):
    x = d.initial_state(pos)
    x[3:6] = vel
    x[6:10] = euler_to_quat(*euler)
    x[10:13] = rates
    x[13:] = list(omega) if isinstance(omega, (list, tuple)) else [omega] * d.n
    return x


def test_notes_thrust_and_yaw_moment_per_rotor():
    """T_i = k_n Omega_i^2 and M_i = (-1)^(i-1) k_m T_i (the notes' hexa), summed by hand."""
    d = _custom(**QUIET)
    om = [500.0, 520.0, 540.0, 560.0, 580.0, 600.0]
    _, (mx, my, mz), thrust = d.forces(_state(d, omega=om), NO_WIND)
    T = [d.k_n * w * w for w in om]
    assert thrust == pytest.approx(sum(T), rel=1e-14)
    # the notes' M_i = (-1)^(i-1) k_m T_i, rotors numbered i = 1..6 (rotor 1 counter-clockwise: + FRD yaw)
    assert mz == pytest.approx(sum((-1) ** (i - 1) * d.k_m * T[i - 1] for i in range(1, 7)), rel=1e-12)
    rot = d.af.rotors
    assert mx == pytest.approx(sum(-r.y_m * t for r, t in zip(rot, T)), rel=1e-12)
    assert my == pytest.approx(sum(r.x_m * t for r, t in zip(rot, T)), rel=1e-12)


def test_quadratic_body_drag():
    d = _custom(**{**QUIET, "drag_quad_n_s2_m2": [0.03, 0.05, 0.07]})
    f, _, _ = d.forces(_state(d, vel=(4.0, -3.0, 0.0)), NO_WIND)       # rotors stopped: no rotor drag
    mg = d.m * d.g
    # F_i = -c_i |v| v_i with |v| = 5
    assert f[0] == pytest.approx(-0.03 * 5.0 * 4.0, rel=1e-12)
    assert f[1] == pytest.approx(-0.05 * 5.0 * -3.0, rel=1e-12)
    assert f[2] == pytest.approx(mg, rel=1e-12)


def test_rotor_drag_force_and_its_yaw_moment():
    """Gazebo: F_i = -|Omega_i| c_d v_perp,i at each hub; hub velocity v + omega x r_i."""
    lam = 8.0e-5
    d = _custom(**{**QUIET, "rotor_drag_coefficient": lam})
    om, r = 600.0, 0.5
    f, (mx, my, mz), thrust = d.forces(_state(d, vel=(3.0, -2.0, 1.0), rates=(0.0, 0.0, r), omega=om), NO_WIND)
    n, L = d.n, d.af.arm_length_m
    assert f[0] == pytest.approx(-lam * n * om * 3.0, rel=1e-12)
    assert f[1] == pytest.approx(-lam * n * om * -2.0, rel=1e-12)
    assert f[2] == pytest.approx(d.m * d.g - thrust, rel=1e-12)        # nothing along the rotor axis
    # yaw: sum r_i x F_i with the hubs' omega x r_i = r (-y_i, x_i): -lam |Omega| r sum(x_i^2 + y_i^2)
    # (plus the rotors' own yaw moments, which cancel at equal speeds)
    assert mz == pytest.approx(-lam * om * r * n * L * L, rel=1e-9)
    assert mx == pytest.approx(0.0, abs=1e-12) and my == pytest.approx(0.0, abs=1e-12)


def test_rolling_moment():
    mu = 1.0e-6
    d = _custom(**{**QUIET, "rolling_moment_coefficient": mu})
    om = 700.0
    _, (mx, my, mz), _ = d.forces(_state(d, vel=(2.0, 5.0, -1.0), omega=om), NO_WIND)
    assert mx == pytest.approx(-mu * d.n * om * 2.0, rel=1e-9)
    assert my == pytest.approx(-mu * d.n * om * 5.0, rel=1e-9)
    assert mz == pytest.approx(0.0, abs=1e-12)


def test_rotor_reaction_and_gyroscopic_torques():
    jr = 3.0e-5
    d = _custom(**{**QUIET, "rotor_inertia_kg_m2": jr})
    om = [600.0, 500.0, 600.0, 500.0, 600.0, 500.0]        # spins +, -, +, ...: sum spin Omega = 300
    cmd = [700.0, 400.0, 700.0, 400.0, 700.0, 400.0]       # CCW rotors spin up, CW ones down
    p, q = 0.4, -0.7
    x = _state(d, rates=(p, q, 0.0), omega=om)
    dx = d.derivative(x, cmd, NO_WIND)
    spin = [r.spin for r in d.af.rotors]
    dom = [(c - o) / (d.tau_up if c > o else d.tau_down) for c, o in zip(cmd, om)]
    assert dx[13:] == pytest.approx(dom, rel=1e-14)
    h = sum(s * w for s, w in zip(spin, om))
    T = [d.k_n * w * w for w in om]
    m_yaw = sum(s * d.k_m * t for s, t in zip(spin, T))
    m_roll = sum(-r.y_m * t for r, t in zip(d.af.rotors, T))
    m_pitch = sum(r.x_m * t for r, t in zip(d.af.rotors, T))
    jx, jy, jz = d.af.inertia_kg_m2
    # reaction J_r sum spin dOmega/dt about z; gyroscopic -omega x h_r with h_r = (0, 0, -J_r sum spin Omega)
    assert dx[12] == pytest.approx(((jx - jy) * p * q + m_yaw + jr * sum(s * w for s, w in zip(spin, dom))) / jz, rel=1e-12)
    assert dx[10] == pytest.approx((m_roll + jr * q * h) / jx, rel=1e-12)
    assert dx[11] == pytest.approx((m_pitch - jr * p * h) / jy, rel=1e-12)
    print(f"\nreaction torque {jr * sum(s * w for s, w in zip(spin, dom)):.3f} N m vs aerodynamic yaw {m_yaw:.4f} N m")


def test_esc_linear_in_command_and_voltage_scaled():
    d = Dynamics(load_airframe("hexa_x"))
    full = d.rotor_command([0.0, 0.5, 1.0, 0.5, 0.5, 0.5], True)
    assert full[0] == d.w_min and full[2] == d.w_max
    assert full[1] == pytest.approx(0.5 * (d.w_min + d.w_max), rel=1e-14)
    sag = d.rotor_command([0.0, 0.5, 1.0, 0.5, 0.5, 0.5], True, voltage_v=0.9 * d.v_ref)
    assert sag == pytest.approx([0.9 * w for w in full], rel=1e-14)          # Kv-limited: max speed drops too
    assert d.rotor_command([1.0] * 6, False, 10.0) == [0.0] * 6


def test_battery_current_solves_power_at_terminal_voltage():
    b = BatteryModel(cells=4, r_internal_ohm_per_cell=0.01, avionics_current_a=0.0)
    v, i = b.step(300.0, 0.0)
    assert v * i == pytest.approx(300.0, rel=1e-12)                       # P drawn at the loaded voltage
    assert v == pytest.approx(4 * 4.2 - i * 0.04, rel=1e-12) and v < 4 * 4.2
    # the charge drawn lowers the state of charge and the open-circuit voltage
    for _ in range(600):
        v2, _ = b.step(300.0, 1.0)
    assert b.soc < 1.0 and v2 < v and b.energy_wh == pytest.approx(300.0 * 600 / 3600, rel=1e-3)


# ----------------------------------------------------------------------------- steady states
def test_terminal_velocity_with_quadratic_drag():
    """Free fall, rotors stopped: m g = d_z v + c_z v^2 at the terminal velocity."""
    d = _custom(rotor_drag_coefficient=0.0)
    x = _state(d, pos=(0.0, 0.0, -5000.0))
    for _ in range(40000):
        x = d.rk4(x, [0.0] * d.n, NO_WIND, 0.001)
    cz, dz = d.af.drag_quad_n_s2_m2[2], d.dz
    v_term = (-dz + math.sqrt(dz * dz + 4 * cz * d.m * d.g)) / (2 * cz)
    print(f"\nterminal velocity {x[5]:.4f} m/s, expected {v_term:.4f} m/s")
    assert x[5] == pytest.approx(v_term, rel=1e-6)


def test_spin_down_time():
    d = Dynamics(load_airframe("hexa_x"))
    x = _state(d, omega=d.w_max)
    t = 0.0
    while x[13] > 0.1 * d.w_max:
        x = d.rk4(x, [0.0] * d.n, NO_WIND, 0.001)
        t += 0.001
    print(f"\nspin-down to 10 %: {t * 1e3:.0f} ms (tau_down {d.tau_down * 1e3:.0f} ms)")
    assert t == pytest.approx(d.tau_down * math.log(10.0), abs=0.0011)


def test_rests_on_the_ground_without_drift_in_wind():
    """Armed at idle in a 6 m/s wind for 60 s: the friction anchors hold it (no creep), no jitter."""
    d = Dynamics(load_airframe("hexa_x"))
    x = _state(d, pos=(0.0, 0.0, 0.0), omega=d.w_min)
    x0 = list(x)
    peak = 0.0
    for k in range(60000):
        x, contact = d.step(x, [d.w_min] * d.n, (6.0, 0.0, 0.0), 0.001)
        assert contact is not None and not contact[2]
        if k > 1000:
            peak = max(peak, math.hypot(*x[3:6]), math.hypot(*x[10:13]))
    drift = math.hypot(x[0] - x0[0], x[1] - x0[1])
    tilt = math.degrees(2 * math.asin(math.hypot(x[7], x[8])))
    print(f"\nresting in 6 m/s wind, 60 s: drift {drift * 1e3:.3f} mm, tilt {tilt:.4f} deg, peak speed {peak:.2e}")
    assert drift < 2e-3 and tilt < 0.5 and peak < 1e-6


def test_touchdown_tilted_levels_without_teleport():
    """A touchdown at 8 degrees of roll: the legs level the vehicle over a few steps, the attitude moves
    continuously (no reset), the rates are not zeroed by hand."""
    d = Dynamics(load_airframe("hexa_x"))
    wh = math.sqrt(d.m * d.g / (d.n * d.k_n))
    x = _state(d, pos=(0.0, 0.0, -0.15), vel=(0.0, 0.0, 0.8), euler=(math.radians(8.0), 0.0, 0.0), omega=0.8 * wh)
    max_jump, max_rate, touched = 0.0, 0.0, False
    for _ in range(3000):
        xn, contact = d.step(x, [0.8 * wh if not touched else d.w_min] * d.n, NO_WIND, 0.001)
        touched = touched or contact is not None
        max_jump = max(max_jump, math.degrees(2 * math.acos(min(1.0, abs(sum(a * b for a, b in zip(x[6:10], xn[6:10])))))))
        max_rate = max(max_rate, math.hypot(*xn[10:13]))
        x = xn
        assert contact is None or not contact[2]
    tilt = math.degrees(2 * math.asin(math.hypot(x[7], x[8])))
    print(f"\ntilted touchdown: final tilt {tilt:.3f} deg, largest attitude change per 1 ms step {max_jump:.3f} deg, "
          f"peak rate {max_rate:.2f} rad/s")
    assert touched and tilt < 0.2 and max_jump < 0.5 and max_rate > 0.1


def test_same_inputs_bit_identical():
    def run():
        d = Dynamics(load_airframe("hexa_x"))
        x = _state(d, pos=(0.0, 0.0, -0.5), vel=(1.0, 0.5, 1.5), rates=(0.3, -0.2, 0.1), omega=500.0)
        for k in range(3000):
            x, _ = d.step(x, [400.0 + 50.0 * ((k // 100 + i) % 3) for i in range(d.n)], (2.0, -1.0, 0.0), 0.001)
        return x
    assert run() == run()


# ----------------------------------------------------------------------------- airframe fields
def _hexa_data():
    with open(resolve("hexa_x"), "rb") as f:
        return tomllib.load(f)


def test_plant_fields_are_optional_with_documented_defaults():
    data = _hexa_data()
    for k in ("motor_tau_up_s", "motor_tau_down_s", "rotor_inertia_kg_m2", "drag_quad_n_s2_m2", "rotor_drag_coefficient",
              "rolling_moment_coefficient", "contact_points_m", "contact_stiffness_n_m", "contact_damping_n_s_m",
              "contact_friction", "esc_voltage_ref_v"):
        data.pop(k)
    af = parse_airframe(data, "bare.toml")
    assert af.motor_tau_up_s == af.motor_tau_down_s == af.motor_tau_s
    assert af.rotor_inertia_kg_m2 == af.rotor_drag_coefficient == af.rolling_moment_coefficient == 0.0
    assert af.contact_points_m == tuple((r.x_m, r.y_m, 0.1) for r in af.rotors)
    sink = af.mass_kg * 9.80665 / (len(af.contact_points_m) * af.contact_stiffness_n_m)
    assert sink == pytest.approx(0.001)
    d = Dynamics(af)                                  # and it rests at p_d = 0
    x = d.initial_state()
    for _ in range(500):
        x, contact = d.step(x, [d.w_min] * d.n, NO_WIND, 0.001)
    assert abs(x[2]) < 1e-4 and contact is not None


@pytest.mark.parametrize("key,value,word", [("motor_tau_up_s", 0.0, "positive"), ("rotor_inertia_kg_m2", -1e-5, "negative"),
                                            ("drag_quad_n_s2_m2", [0.1, 0.1], "3 numbers"),
                                            ("contact_points_m", [[0.1, 0.1, 0.1]], "at least 3"),
                                            ("contact_friction", float("nan"), "finite"),
                                            ("esc_voltage_ref_v", 0.0, "positive")])
def test_plant_field_errors_name_the_field(key, value, word):
    from autopilot.airframe_file import AirframeError
    data = _hexa_data()
    data[key] = value
    with pytest.raises(AirframeError) as ei:
        parse_airframe(data, "bad.toml")
    msg = str(ei.value)
    assert key in msg and "bad.toml" in msg and word in msg and "\n" not in msg
