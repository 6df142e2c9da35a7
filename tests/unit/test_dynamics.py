"""sitl.dynamics against the course notes' MAVD equations (in NED/FRD) and basic integrator properties."""
from __future__ import annotations

import math

import numpy as np
import pytest

from autopilot.frames import euler_to_quat, quat_to_dcm, rot_v_to_b
from sitl.airframe import load_airframe, parse_airframe
from sitl.dynamics import Dynamics

import tomllib
from sitl.airframe import resolve

NO_WIND = (0.0, 0.0, 0.0)
S = np.diag([1.0, -1.0, -1.0])       # FRD/NED <-> the notes' z-up (x forward) frames


@pytest.fixture(scope="module")
def dyn():
    return Dynamics(load_airframe("hexa_x"))


def _custom(**changes):
    """hexa_x with some fields changed (e.g. an asymmetric inertia for gyroscopic coupling)."""
    with open(resolve("hexa_x"), "rb") as f:
        data = tomllib.load(f)
    data.update(changes)
    return Dynamics(parse_airframe(data, "custom.toml"))


def _hover_speed(d: Dynamics) -> float:
    return math.sqrt(d.m * d.g / (d.n * d.k_n))


def _state(d, pos=(0.0, 0.0, -50.0), vel=(0.0, 0.0, 0.0), euler=(0.0, 0.0, 0.0), rates=(0.0, 0.0, 0.0), omega=None):
    x = d.initial_state(pos)
    x[3:6] = vel
    x[6:10] = euler_to_quat(*euler)
    x[10:13] = rates
    x[13:] = [omega if omega is not None else 0.0] * d.n
    return x


# ----------------------------------------------------------------------------- hover and f_b
def test_hover_equilibrium(dyn):
    wh = _hover_speed(dyn)
    x = _state(dyn, omega=wh)
    (fx, fy, fz), m, thrust = dyn.forces(x, NO_WIND)
    assert thrust == pytest.approx(dyn.m * dyn.g, rel=1e-12)             # sum T_i = k_n sum Omega_i^2 = m g
    print(f"\nhover: Omega = {wh:.1f} rad/s per rotor, sum T = {thrust:.4f} N = m g = {dyn.m * dyn.g:.4f} N")
    dx = dyn.derivative(x, [wh] * dyn.n, NO_WIND)
    assert max(abs(v) for v in dx) < 1e-12
    np.testing.assert_allclose((fx, fy, fz), 0.0, atol=1e-12)
    np.testing.assert_allclose(m, 0.0, atol=1e-12)
    # the accelerometer reads the thrust: -g along body z
    np.testing.assert_allclose(dyn.specific_force_frd(x, NO_WIND, False), (0.0, 0.0, -dyn.g), atol=1e-12)


@pytest.mark.parametrize("euler", [(0.2, 0.0, 0.0), (0.0, -0.3, 1.0), (0.25, 0.35, -2.0)])
def test_thrust_to_compensate_weight_at_any_attitude(dyn, euler):
    """The notes' question: with roll phi and pitch theta the weight is compensated by T = m g / (c_phi c_theta)."""
    phi, theta, _ = euler
    T = dyn.m * dyn.g / (math.cos(phi) * math.cos(theta))
    x = _state(dyn, euler=euler, omega=math.sqrt(T / (dyn.n * dyn.k_n)))
    f, _, _ = dyn.forces(x, NO_WIND)
    a_ned = np.array(quat_to_dcm(x[6:10])) @ np.array(f) / dyn.m          # f_b includes the weight
    assert a_ned[2] == pytest.approx(0.0, abs=1e-12)                     # no vertical acceleration
    assert math.hypot(a_ned[0], a_ned[1]) == pytest.approx(dyn.g * math.sqrt(1 / (math.cos(phi) * math.cos(theta)) ** 2 - 1), rel=1e-9)


@pytest.mark.parametrize("euler", [(0.0, 0.0, 0.0), (math.pi / 6, math.pi / 4, 0.0), (-0.4, 0.2, 1.3)])
def test_body_force_matches_notes_with_sign_mapping(dyn, euler):
    """Notes: f_b = [0, 0, sum T] - R_v^b [0, 0, m g] (thrust along +z, z up).  FRD: thrust along -z, gravity
    along +z of NED, so f_FRD = [0, 0, -sum T] + R_v^b [0, 0, m g] = -(notes' expression with the same R_v^b);
    equivalently f_FRD = S f_notes with S = diag(1, -1, -1) and the notes' rotation S R_v^b S."""
    omega = 0.9 * _hover_speed(dyn)
    x = _state(dyn, euler=euler, omega=omega)                  # no velocity and no wind: no drag
    f, _, thrust = dyn.forces(x, NO_WIND)
    R = np.array(rot_v_to_b(*euler))
    mg = dyn.m * dyn.g
    f_frd = np.array([0.0, 0.0, -thrust]) + R @ [0.0, 0.0, mg]
    f_notes_same_R = np.array([0.0, 0.0, thrust]) - R @ [0.0, 0.0, mg]
    f_notes_zup = np.array([0.0, 0.0, thrust]) - (S @ R @ S) @ [0.0, 0.0, mg]
    np.testing.assert_allclose(f, f_frd, atol=1e-12)
    np.testing.assert_allclose(f, -f_notes_same_R, atol=1e-12)
    np.testing.assert_allclose(f, S @ f_notes_zup, atol=1e-12)
    # du/dt = f/m at rest
    np.testing.assert_allclose(dyn.derivative(x, x[13:], NO_WIND)[3:6], f_frd / dyn.m, atol=1e-12)


def test_position_kinematics_use_R_b_v(dyn):
    euler = (math.pi / 6, math.pi / 4, 0.5)
    x = _state(dyn, vel=(3.0, -1.0, 0.5), euler=euler)
    dx = dyn.derivative(x, x[13:], NO_WIND)
    np.testing.assert_allclose(dx[0:3], np.array(rot_v_to_b(*euler)).T @ [3.0, -1.0, 0.5], atol=1e-14)
    np.testing.assert_allclose(Dynamics.vel_ned(x), dx[0:3], atol=1e-14)


# ----------------------------------------------------------------------------- Coriolis and Euler's equations
def test_coriolis_terms_in_translational_dynamics(dyn):
    vel, rates = (3.0, -1.0, 2.0), (0.5, -0.3, 0.8)
    x = _state(dyn, vel=vel, euler=(0.1, -0.2, 0.3), rates=rates, omega=_hover_speed(dyn))
    f, _, _ = dyn.forces(x, NO_WIND)                     # includes the drag on the body velocity
    u, v, w = vel
    p, q, r = rates
    coriolis = np.array([r * v - q * w, p * w - r * u, q * u - p * v])
    dx = dyn.derivative(x, x[13:], NO_WIND)
    np.testing.assert_allclose(np.array(dx[3:6]) - np.array(f) / dyn.m, coriolis, atol=1e-12)
    assert np.linalg.norm(coriolis) > 1.0
    # the same velocity without rotation: no Coriolis part
    x0 = _state(dyn, vel=vel, euler=(0.1, -0.2, 0.3), omega=_hover_speed(dyn))
    f0, _, _ = dyn.forces(x0, NO_WIND)
    np.testing.assert_allclose(dyn.derivative(x0, x0[13:], NO_WIND)[3:6], np.array(f0) / dyn.m, atol=1e-12)


def test_euler_equations_with_gyroscopic_coupling():
    d = _custom(inertia_kg_m2=[0.02, 0.03, 0.05], angular_drag_nm_s_rad=0.0)
    jx, jy, jz = 0.02, 0.03, 0.05
    rates = (1.0, -0.5, 2.0)
    x = _state(d, rates=rates, omega=300.0)
    x[13:] = [300.0, 320.0, 310.0, 290.0, 305.0, 315.0]             # unequal rotors: some moment
    _, (mx, my, mz), _ = d.forces(x, NO_WIND)
    p, q, r = rates
    expect = [(jy - jz) / jx * q * r + mx / jx, (jz - jx) / jy * p * r + my / jy, (jx - jy) / jz * p * q + mz / jz]
    np.testing.assert_allclose(d.derivative(x, x[13:], NO_WIND)[10:13], expect, rtol=1e-12)
    # gyroscopic coupling alone: no moment, rates about x and z make a pitch acceleration
    x = _state(d, rates=(1.0, 0.0, 1.0))
    dq = d.derivative(x, x[13:], NO_WIND)[11]
    assert dq == pytest.approx((jz - jx) / jy, rel=1e-12) and dq > 1.0


def test_torque_free_rotation_conserves_momentum_and_energy():
    J = np.array([0.02, 0.03, 0.05])
    d = _custom(inertia_kg_m2=list(J), angular_drag_nm_s_rad=0.0)
    x = _state(d, rates=(0.3, 2.0, 0.4))                            # near the unstable intermediate axis
    w0 = np.array(x[10:13])
    R0 = np.array(quat_to_dcm(x[6:10]))
    H0, E0 = R0 @ (J * w0), 0.5 * np.dot(J * w0, w0)
    for _ in range(2000):
        x = d.rk4(x, x[13:], NO_WIND, 0.001)
    w = np.array(x[10:13])
    H, E = np.array(quat_to_dcm(x[6:10])) @ (J * w), 0.5 * np.dot(J * w, w)
    np.testing.assert_allclose(H, H0, atol=1e-7)                    # angular momentum, world frame
    assert E == pytest.approx(E0, rel=1e-8)
    assert np.linalg.norm(w - w0) > 0.1                            # it did tumble


# ----------------------------------------------------------------------------- motors
def test_motor_lag_first_order_up_and_down(dyn):
    """Separate spin-up and spin-down time constants (Gazebo's timeConstantUp / timeConstantDown)."""
    assert dyn.tau_up == pytest.approx(0.0125) and dyn.tau_down == pytest.approx(0.025)
    for start, target, tau in ((300.0, 800.0, dyn.tau_up), (800.0, 300.0, dyn.tau_down)):
        x = _state(dyn, omega=start)
        cmd = [target] * dyn.n
        steps = int(round(tau / 0.0005))
        for _ in range(steps):
            x = dyn.rk4(x, cmd, NO_WIND, 0.0005)
        frac = (x[13] - start) / (target - start)
        print(f"\nmotor lag {start:.0f} -> {target:.0f} rad/s: {frac * 100:.2f} % after tau = {tau * 1e3:.1f} ms")
        assert frac == pytest.approx(1 - math.exp(-1), abs=1e-9)          # 63.2 %, exact solution
        for _ in range(4 * steps):
            x = dyn.rk4(x, cmd, NO_WIND, 0.0005)
        assert x[13] == pytest.approx(start + (target - start) * (1 - math.exp(-5)), rel=1e-9)


def test_rotor_speed_saturation(dyn):
    armed = dyn.rotor_command([1.5, 1.0, 0.25, 0.0, -0.3, float("nan")], True)
    assert armed[0] == armed[1] == dyn.w_max
    # Gazebo's ESC: Omega = Omega_min + u (Omega_max - Omega_min), linear in u (thrust ~ u^2)
    assert armed[2] == pytest.approx(dyn.w_min + 0.25 * (dyn.w_max - dyn.w_min))
    assert armed[3] == armed[4] == armed[5] == dyn.w_min              # armed idle, NaN treated as 0
    assert dyn.rotor_command([0.5] * 6, False) == [0.0] * 6
    # even a command above the limit never spins a rotor past Omega_max
    x = _state(dyn, omega=900.0)
    for _ in range(300):
        x = dyn.rk4(x, [5000.0] * dyn.n, NO_WIND, 0.001)
        assert max(x[13:]) <= dyn.w_max
    assert x[13] == dyn.w_max


# ----------------------------------------------------------------------------- ground
def test_resting_vehicle_does_not_sink(dyn):
    """Armed at idle on the ground: the contact springs hold it at p_d = 0 (their static sink is built into
    the ground plane), no drift, no jitter."""
    x = _state(dyn, pos=(0.0, 0.0, 0.0), omega=dyn.w_min)
    for _ in range(2000):
        x, contact = dyn.step(x, [dyn.w_min] * dyn.n, NO_WIND, 0.001)
        assert contact is not None and contact[0] and not contact[2]
    print(f"\nresting at idle: p_d {x[2] * 1e3:.4f} mm, speed {math.hypot(*x[3:6]):.2e} m/s")
    assert abs(x[2]) < 1e-4 and math.hypot(*x[3:6]) < 1e-9 and math.hypot(*x[10:13]) < 1e-9


def _drop(dyn, speed, omega, euler=(0.0, 0.0, 0.0)):
    x = _state(dyn, pos=(0.0, 0.0, -0.2), vel=(0.0, 0.0, speed), omega=omega, euler=euler)
    for _ in range(2000):
        x, contact = dyn.step(x, [omega] * dyn.n, NO_WIND, 0.001)
        if contact is not None:
            return x, contact
    raise AssertionError("never touched down")


def test_landing_at_1m_s_does_not_bounce(dyn):
    wh = _hover_speed(dyn)
    x, (on, speed, crashed, reason) = _drop(dyn, 1.0, wh)
    assert on and not crashed and 0.9 < speed <= 1.0
    # stays on the ground with 90 % of hover thrust held (no rebound) and after the motors spin down
    top = 0.0
    for omega in (0.9 * wh, dyn.w_min):
        for _ in range(1000):
            x, contact = dyn.step(x, [omega] * dyn.n, NO_WIND, 0.001)
            top = min(top, x[2])
        # the springs carry what the rotors do not: 19 % of the weight at 0.9 hover speed, all of it at idle
        sink = dyn.m * dyn.g / (dyn.n_feet * dyn.af.contact_stiffness_n_m)
        rest = -sink * (dyn.k_n * dyn.n * omega * omega) / (dyn.m * dyn.g)
        assert x[2] == pytest.approx(rest, abs=2e-5) and abs(Dynamics.vel_ned(x)[2]) < 1e-4
    print(f"\nlanding at 1 m/s: highest rebound {-top * 1e3:.2f} mm above rest")
    assert top > -0.005


def test_impact_at_5m_s_is_a_crash(dyn):
    x, (on, speed, crashed, reason) = _drop(dyn, 5.0, dyn.w_min)
    assert crashed and speed > 4.9 and "impact" in reason


def test_tip_over_on_ground_is_a_crash(dyn):
    x = _state(dyn, pos=(0.0, 0.0, 0.001), euler=(1.3, 0.0, 0.0))
    _, (on, speed, crashed, reason) = dyn.step(x, [0.0] * dyn.n, NO_WIND, 0.001)
    assert crashed and "tipped" in reason


# ----------------------------------------------------------------------------- integrator
def test_quaternion_stays_unit(dyn):
    x = _state(dyn, rates=(2.0, -1.0, 3.0), omega=_hover_speed(dyn))
    cmd = [_hover_speed(dyn) * (1 + 0.05 * (-1) ** i) for i in range(dyn.n)]
    for _ in range(5000):
        x = dyn.rk4(x, cmd, NO_WIND, 0.001)
        assert abs(math.sqrt(sum(c * c for c in x[6:10])) - 1.0) < 1e-14


def test_rk4_fourth_order_convergence():
    """Smooth free rotation (asymmetric inertia, tumbling) plus ballistic translation: halving dt divides the
    error by ~2^4 = 16."""
    d = _custom(inertia_kg_m2=[0.02, 0.03, 0.05], angular_drag_nm_s_rad=0.0)
    x0 = _state(d, vel=(2.0, 0.5, -1.0), rates=(1.0, 1.5, 2.0))

    def run(dt, T=1.0):
        x = list(x0)
        for _ in range(int(round(T / dt))):
            x = d.rk4(x, x0[13:], NO_WIND, dt)
        return np.array(x[:13])

    ref = run(0.02 / 64)
    e1 = np.max(np.abs(run(0.02) - ref))
    e2 = np.max(np.abs(run(0.01) - ref))
    e3 = np.max(np.abs(run(0.005) - ref))
    print(f"\nRK4 errors: dt 20 ms {e1:.3e}, 10 ms {e2:.3e}, 5 ms {e3:.3e}; ratios {e1 / e2:.1f}, {e2 / e3:.1f}")
    assert 12.0 < e1 / e2 < 20.0
    assert 12.0 < e2 / e3 < 20.0


def test_wind_drag_pushes_downwind(dyn):
    """Body drag (linear + quadratic) and rotor drag on the air-relative velocity (hover, 5 m/s wind from the south)."""
    wh = _hover_speed(dyn)
    x = _state(dyn, omega=wh)
    f, _, _ = dyn.forces(x, (5.0, 0.0, 0.0))
    af = dyn.af
    expect = dyn.dx * 5.0 + af.drag_quad_n_s2_m2[0] * 5.0 * 5.0 + af.rotor_drag_coefficient * dyn.n * wh * 5.0
    print(f"\ndrag at 5 m/s air speed: {f[0]:.3f} N (linear {dyn.dx * 5:.3f}, quadratic "
          f"{af.drag_quad_n_s2_m2[0] * 25:.3f}, rotor {af.rotor_drag_coefficient * dyn.n * wh * 5:.3f})")
    assert f[0] == pytest.approx(expect, rel=1e-12)
