"""Control allocation: the notes' hexarotor moment matrix (airframe ``hexa_x_notes``), the octorotor question,
PX4's normalisation (one roll/pitch scale) and PX4-style desaturation."""
from __future__ import annotations

import math

import numpy as np
import pytest

from autopilot.control.thrust_curve import apply_thrust_curve
from autopilot.mixer import Mixer, effectiveness, moment_matrix
from sitl.airframe import load_airframe
from sitl.dynamics import Dynamics

C60, S60 = math.cos(math.radians(60)), math.sin(math.radians(60))


@pytest.fixture(scope="module")
def hexa():
    """The course notes' hexa layout (rotors numbered round the frame, spins (-1)^(i-1))."""
    return load_airframe("hexa_x_notes")


@pytest.fixture(scope="module")
def hexa_mixer(hexa):
    return Mixer(hexa.geometry())


def test_hexa_moment_matrix_is_the_notes_matrix(hexa):
    l, km = hexa.arm_length_m, hexa.k_m
    M = moment_matrix(hexa.geometry())
    notes = np.array([[l * C60, l, l * C60, -l * C60, -l, -l * C60],
                      [-l * S60, 0.0, l * S60, l * S60, 0.0, -l * S60],
                      [-km, km, -km, km, -km, km]])                          # as printed in the notes
    print("\nhexa m_b = M T, M =\n", np.array2string(M, precision=4, suppress_small=True))
    np.testing.assert_allclose(M[0], notes[0], atol=1e-15)                # roll row: exactly the notes'
    np.testing.assert_allclose(M[1], notes[1], atol=1e-15)                # pitch row: exactly the notes'
    # yaw row: M_i = (-1)^(i-1) k_m T_i in FRD is the notes' printed row times -1 (the notes print it z-up)
    np.testing.assert_allclose(M[2], -notes[2], atol=1e-15)
    np.testing.assert_allclose(M[2], [(-1) ** (i - 1) * km for i in range(1, 7)], atol=1e-15)


def test_moment_matrix_agrees_with_the_dynamics(hexa, hexa_mixer):
    """Mixer effectiveness B (per unit command) equals the moments/thrust the simulator produces."""
    d = Dynamics(hexa)
    rng = np.random.default_rng(0)
    for _ in range(5):
        u = rng.uniform(0.1, 0.9, 6)
        x = d.initial_state((0.0, 0.0, -10.0))
        x[13:] = [d.w_max * math.sqrt(v) for v in u]      # thrust fraction u (the plant's ESC is not linear in u)
        _, m, thrust = d.forces(x, (0.0, 0.0, 0.0))
        np.testing.assert_allclose(hexa_mixer.B @ u, [*m, thrust], rtol=1e-12)


def test_allocation_through_the_output_stage_reaches_the_plant(hexa, hexa_mixer):
    """Through the output stage's THR_MDL_FAC (thrust fraction -> ESC command) the plant produces the allocated
    moments and thrust within the fit's 0.35 % of a rotor's maximum thrust per rotor."""
    d = Dynamics(hexa)
    fac = dict(hexa.params)["THR_MDL_FAC"]
    bound = 0.0035 * np.abs(hexa_mixer.B).sum(axis=1)
    rng = np.random.default_rng(0)
    for _ in range(5):
        u = rng.uniform(0.1, 0.9, 6)
        x = d.initial_state((0.0, 0.0, -10.0))
        x[13:] = d.rotor_command(apply_thrust_curve(u, fac), True)
        _, m, thrust = d.forces(x, (0.0, 0.0, 0.0))
        np.testing.assert_array_less(np.abs(hexa_mixer.B @ u - [*m, thrust]), bound)


def test_hexa_normalisation_like_px4(hexa_mixer):
    """PX4 ControlAllocationPseudoInverse: roll and pitch share one scale sqrt(max|col|^2 / (n/2)), yaw is scaled
    by its largest entry, thrust so that thrust 1 = all rotors at 1."""
    mix = hexa_mixer.mix
    # a unit roll torque changes the mid motors (rotors 2 and 5, y = -l and +l) by +-1, the diagonal ones by +-0.5
    np.testing.assert_allclose(mix[:, 0], [0.5, 1.0, 0.5, -0.5, -1.0, -0.5], atol=1e-12)
    # pitch: the same scale as roll, so the diagonal rotors move by +-cos(30 deg), not by +-1
    np.testing.assert_allclose(mix[:, 1], [-S60, 0.0, S60, S60, 0.0, -S60], atol=1e-12)
    np.testing.assert_allclose([mix[:, 0] @ mix[:, 0], mix[:, 1] @ mix[:, 1]], [3.0, 3.0], atol=1e-12)  # n/2
    np.testing.assert_allclose(mix[:, 2], [1, -1, 1, -1, 1, -1], atol=1e-12)          # yaw: spin direction
    np.testing.assert_allclose(mix[:, 3], 1.0, atol=1e-12)                            # thrust 1: all rotors at 1


@pytest.mark.parametrize("name", ["quad_x", "hexa_x", "hexa_x_notes", "octo_x"])
def test_roll_and_pitch_share_one_scale(name):
    """No roll/pitch asymmetry: one unit of normalised roll and of pitch is the same torque (PX4's common scale);
    the old per-axis max-entry scale made a hexa's unit pitch 15.5 % stronger than its unit roll."""
    af = load_airframe(name)
    m = Mixer(af.geometry())
    tpu = m.torque_per_unit
    old_scale = [1.0 / np.max(np.abs(np.linalg.pinv(m.B)[:, j])) for j in range(2)]
    print(f"\n{name}: N m per unit roll/pitch/yaw {np.round(tpu, 4)}, old per-axis scale "
          f"{np.round(old_scale, 4)} (pitch/roll {old_scale[1] / old_scale[0]:.3f})")
    assert tpu[0] == pytest.approx(tpu[1], rel=1e-12)
    n = af.n_rotors
    assert m.mix[:, 0] @ m.mix[:, 0] == pytest.approx(n / 2) and m.mix[:, 1] @ m.mix[:, 1] == pytest.approx(n / 2)
    assert np.max(m.mix[:, 2]) == pytest.approx(1.0)


def test_octorotor_question_arm_0_3m():
    """'What is the control allocation matrix for an octorotor with arm length 0.3 m?'  Rotors at
    22.5 + 45 k deg, alternating spin round the frame, in PX4's octo-X motor order (octa_x: 22.5 CW,
    202.5 CW, 67.5 CCW, 157.5 CCW, 337.5 CCW, 247.5 CCW, 292.5 CW, 112.5 CW).
    m_b = M T with M_xi = -y_i, M_yi = x_i, M_zi = spin_i k_m."""
    af = load_airframe("octo_x")
    assert af.arm_length_m == 0.3
    l, km = 0.3, af.k_m
    ang = np.radians([22.5, 202.5, 67.5, 157.5, 337.5, 247.5, 292.5, 112.5])
    spin = np.array([-1, -1, 1, 1, 1, 1, -1, -1])
    M = moment_matrix(af.geometry())
    expect = np.vstack([-l * np.sin(ang), l * np.cos(ang), spin * km])
    print("\noctorotor (l = 0.3 m) M =\n", np.array2string(M, precision=4, suppress_small=True))
    np.testing.assert_allclose(M, expect, atol=1e-15)
    # with the thrust row: A T = (M_x, M_y, M_z, F); A's rows are mutually orthogonal, so the minimum-norm
    # allocation (pseudo-inverse) column j is row j over its squared norm
    A = np.vstack([M, np.ones(8)])
    P = np.linalg.pinv(A)
    print("pseudo-inverse columns (N of rotor thrust per N m roll / pitch / yaw and per N collective):\n",
          np.array2string(P, precision=3, suppress_small=True))
    np.testing.assert_allclose(A @ P, np.eye(4), atol=1e-12)
    np.testing.assert_allclose(P, (A / (A * A).sum(axis=1, keepdims=True)).T, atol=1e-12)
    np.testing.assert_allclose((A * A).sum(axis=1), [4 * l * l, 4 * l * l, 8 * km * km, 8], rtol=1e-12)
    # roll (+ = right side down): left rotors (y < 0) speed up, right ones slow down, in proportion to |y|
    assert np.all(np.sign(P[:, 0]) == -np.sign(np.sin(ang)))
    # pitch (+ = nose up): front rotors (x > 0) speed up
    assert np.all(np.sign(P[:, 1]) == np.sign(np.cos(ang)))
    # yaw (+ = nose right): counter-clockwise rotors (spin +1) speed up, clockwise ones slow down, sum unchanged
    assert np.all(np.sign(P[:, 2]) == spin) and abs(P[:, 2].sum()) < 1e-12
    # thrust: all eight equally (1/8 each); roll/pitch/yaw columns leave the collective unchanged
    np.testing.assert_allclose(P[:, 3], 1 / 8)
    np.testing.assert_allclose(P[:, :3].sum(axis=0), 0.0, atol=1e-12)
    # translation: x needs a pitch (nose down for +x), y a roll, z the collective; the mixer allocates the
    # flight stack's normalised demands the same way
    mixer = Mixer(af.geometry())
    a = mixer.allocate(0.1, -0.05, 0.05, 0.5)
    np.testing.assert_allclose(mixer.B_norm @ a.motors, (0.1, -0.05, 0.05, 0.5), atol=1e-12)


def test_desaturation_priority_yaw_gives_way(hexa_mixer):
    """Big yaw with a high thrust: yaw saturates first, roll and pitch are kept (PX4 airmode off)."""
    a = hexa_mixer.allocate(0.2, 0.1, 1.0, 0.7)
    got = hexa_mixer.B_norm @ a.motors
    print(f"\nroll 0.2 pitch 0.1 yaw 1.0 thrust 0.7 -> motors {np.round(a.motors, 3)}, got {np.round(got, 3)}")
    assert min(a.motors) >= 0.0 and max(a.motors) <= 1.0
    assert got[0] == pytest.approx(0.2, abs=1e-9) and got[1] == pytest.approx(0.1, abs=1e-9)
    assert a.saturated_pos[2] and not a.saturated_pos[0] and not a.saturated_pos[1]
    assert not any(a.saturated_neg[:3])
    assert a.unallocated[2] > 0.3                                      # yaw gave way ...
    assert a.unallocated[2] > 2 * abs(a.unallocated[3])                 # ... far more than the thrust


def test_roll_saturation_reported_and_thrust_reduced_not_increased(hexa_mixer):
    a = hexa_mixer.allocate(3.0, 0.0, 0.0, 0.5)
    assert a.saturated_pos[0] and not a.saturated_neg[0] and a.unallocated[0] > 1.0
    assert min(a.motors) >= 0.0 and max(a.motors) <= 1.0
    a = hexa_mixer.allocate(-3.0, 0.0, 0.0, 0.5)
    assert a.saturated_neg[0] and not a.saturated_pos[0]
    # low thrust: with airmode off the collective is never raised to make room for torque
    a = hexa_mixer.allocate(0.5, 0.0, 0.0, 0.1)
    got = hexa_mixer.B_norm @ a.motors
    assert got[3] <= 0.1 + 1e-12 and a.saturated_pos[0]


def test_big_roll_pitch_at_full_thrust_keeps_thrust_and_torque(hexa_mixer):
    """Issue 12: a setpoint change in fast flight asked for (0.82, 1.14, 0.54) at thrust 1.0.  The
    reduce-only thrust pass over-reduced the collective to 0 and all rotors went to 0 (free fall, 6-11 m/s
    impact).  As PX4's second, half-gain pass does, the collective is centred (never raised above demand)."""
    a = hexa_mixer.allocate(0.82, 1.141, 0.543, 1.0)
    got = hexa_mixer.B_norm @ a.motors
    print(f"\nroll 0.82 pitch 1.141 yaw 0.543 thrust 1.0 -> motors {np.round(a.motors, 3)}, got {np.round(got, 3)}")
    assert max(a.motors) > 0.5
    assert 0.3 < got[3] <= 1.0 + 1e-12                 # thrust kept (reduced, not removed, never raised)
    assert got[0] >= -1e-9 and got[1] > 0.3            # torque in the demanded direction (pitch kept first)


def test_nan_input_rejected(hexa_mixer):
    with pytest.raises(ValueError, match="not finite"):
        hexa_mixer.allocate(float("nan"), 0.0, 0.0, 0.5)


@pytest.mark.parametrize("name", ["quad_x", "hexa_x", "octo_x"])
def test_allocation_exact_when_unsaturated(name):
    af = load_airframe(name)
    mixer = Mixer(af.geometry())
    B = effectiveness(af.geometry())
    rng = np.random.default_rng(1)
    for _ in range(20):
        c = (*rng.uniform(-0.1, 0.1, 3), rng.uniform(0.35, 0.65))
        a = mixer.allocate(*c)
        assert not any(a.saturated_pos) and not any(a.saturated_neg)
        assert 0.0 <= min(a.motors) and max(a.motors) <= 1.0
        # B u = demanded wrench in physical units (N m, N m, N m, N)
        want = np.array([c[0] * mixer.torque_per_unit[0], c[1] * mixer.torque_per_unit[1],
                         c[2] * mixer.torque_per_unit[2], c[3] * mixer.thrust_max_n])
        np.testing.assert_allclose(B @ a.motors, want, rtol=1e-10, atol=1e-12)
    # normalised thrust 1 means all motors at 1
    assert mixer.thrust_max_n == pytest.approx(af.n_rotors * af.thrust_max_n)
