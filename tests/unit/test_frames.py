"""autopilot.frames against the course notes (CST section) and its own round trips."""
from __future__ import annotations

import math

import numpy as np
import pytest

from autopilot import frames as F
from autopilot.frames import SingularityError

PHI, THETA, PSI = math.pi / 6, math.pi / 4, 0.0     # the notes' indicative question: roll pi/6, pitch pi/4

# R_v^b(pi/6, pi/4, 0) worked out by hand from the notes' closed form
#   [[c_t c_p, c_t s_p, -s_t], [s_f s_t c_p - c_f s_p, s_f s_t s_p + c_f c_p, s_f c_t],
#    [c_f s_t c_p + s_f s_p, c_f s_t s_p - s_f c_p, c_f c_t]]
R_EXPECTED = np.array([
    [math.sqrt(2) / 2, 0.0, -math.sqrt(2) / 2],
    [math.sqrt(2) / 4, math.sqrt(3) / 2, math.sqrt(2) / 4],
    [math.sqrt(6) / 4, -0.5, math.sqrt(6) / 4],
])


def test_rotation_roll_pi6_pitch_pi4_closed_form():
    R = np.array(F.rot_v_to_b(PHI, THETA, PSI))
    print("\nR_v^b(pi/6, pi/4, 0) =\n", np.array2string(R, precision=4))
    np.testing.assert_allclose(R, R_EXPECTED, atol=1e-15)
    np.testing.assert_allclose(R, [[0.7071, 0.0, -0.7071], [0.3536, 0.8660, 0.3536], [0.6124, -0.5, 0.6124]],
                               atol=5e-5)


def test_rotation_is_product_of_elementary_frame_rotations():
    for phi, theta, psi in [(PHI, THETA, PSI), (0.3, -0.7, 2.1), (-2.5, 1.2, -0.4)]:
        prod = np.array(F.rot_x(phi)) @ np.array(F.rot_y(theta)) @ np.array(F.rot_z(psi))
        np.testing.assert_allclose(np.array(F.rot_v_to_b(phi, theta, psi)), prod, atol=1e-15)
        np.testing.assert_allclose(np.array(F.mat_mul(F.mat_mul(F.rot_x(phi), F.rot_y(theta)), F.rot_z(psi))), prod,
                                   atol=1e-15)


def test_rotation_orthonormal_properties():
    R = np.array(F.rot_v_to_b(PHI, THETA, 0.8))
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-15)            # (R_a^b)^-1 = (R_a^b)^T = R_b^a
    np.testing.assert_allclose(np.linalg.inv(R), np.array(F.rot_b_to_v(PHI, THETA, 0.8)), atol=1e-14)
    assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-14)
    # R_b^c R_a^b = R_a^c: two yaw rotations compose
    np.testing.assert_allclose(np.array(F.rot_z(0.3)) @ np.array(F.rot_z(0.5)), np.array(F.rot_z(0.8)), atol=1e-15)


def test_frame_rotation_maps_vector_into_body():
    # a world vector along north seen from a frame yawed 90 deg right lies along -y (to the left)
    v = F.mat_vec(F.rot_v_to_b(0.0, 0.0, math.pi / 2), (1.0, 0.0, 0.0))
    np.testing.assert_allclose(v, (0.0, -1.0, 0.0), atol=1e-15)


# ----------------------------------------------------------------------------- Euler rates
M_EXPECTED = np.array([[1.0, 0.0, -math.sqrt(2) / 2],                     # [p q r] = M [dphi dtheta dpsi]
                       [0.0, math.sqrt(3) / 2, math.sqrt(2) / 4],
                       [0.0, -0.5, math.sqrt(6) / 4]])
W_EXPECTED = np.array([[1.0, 0.5, math.sqrt(3) / 2],                      # [dphi dtheta dpsi] = W [p q r]
                       [0.0, math.sqrt(3) / 2, -0.5],
                       [0.0, math.sqrt(2) / 2, math.sqrt(6) / 2]])


def _body_rate_matrix(phi, theta):
    cols = [F.body_rates_from_euler_rates(phi, theta, *e) for e in np.eye(3)]
    return np.array(cols).T


def test_body_rates_euler_rates_at_roll_pi6_pitch_pi4():
    M = _body_rate_matrix(PHI, THETA)
    W = np.array(F.euler_rate_matrix(PHI, THETA))
    print("\nbody rates from Euler rates M =\n", np.array2string(M, precision=4),
          "\nEuler rates from body rates W =\n", np.array2string(W, precision=4))
    np.testing.assert_allclose(M, M_EXPECTED, atol=1e-15)
    np.testing.assert_allclose(W, W_EXPECTED, atol=1e-15)
    np.testing.assert_allclose(M @ W, np.eye(3), atol=1e-15)
    np.testing.assert_allclose(W @ M, np.eye(3), atol=1e-15)
    # a pure body roll rate of 1 rad/s is a pure Euler roll rate; a pure yaw rate r mixes into roll and yaw
    np.testing.assert_allclose(F.euler_rates_from_body_rates(PHI, THETA, 1.0, 0.0, 0.0), (1.0, 0.0, 0.0), atol=1e-15)
    np.testing.assert_allclose(F.euler_rates_from_body_rates(PHI, THETA, 0.0, 0.0, 1.0),
                               (math.sqrt(3) / 2, -0.5, math.sqrt(6) / 2), atol=1e-15)


def test_body_rate_map_is_notes_sum_of_rotated_euler_rates():
    # [p q r] = [dphi 0 0] + R_x(phi) [0 dtheta 0] + R_x(phi) R_y(theta) [0 0 dpsi]
    d = (0.2, -0.4, 0.7)
    Rx, Ry = np.array(F.rot_x(PHI)), np.array(F.rot_y(THETA))
    expect = np.array([d[0], 0, 0]) + Rx @ [0, d[1], 0] + Rx @ Ry @ [0, 0, d[2]]
    np.testing.assert_allclose(F.body_rates_from_euler_rates(PHI, THETA, *d), expect, atol=1e-15)


@pytest.mark.parametrize("theta", [math.pi / 2, -math.pi / 2])
def test_euler_rate_singularity_at_pitch_90(theta):
    with pytest.raises(SingularityError, match="singular"):
        F.euler_rate_matrix(0.1, theta)
    with pytest.raises(SingularityError):
        F.euler_rates_from_body_rates(0.0, theta, 0.0, 0.0, 1.0)
    # the forward map exists but loses rank: roll and yaw rates act about the same axis (gimbal lock)
    assert np.linalg.matrix_rank(_body_rate_matrix(0.1, theta), tol=1e-9) == 2


def test_euler_rate_map_grows_near_singularity():
    norms = []
    for eps in (1e-1, 1e-2, 1e-3, 1e-4):
        W = np.array(F.euler_rate_matrix(0.2, math.pi / 2 - eps))
        norms.append(np.linalg.norm(W, 2))
        # ~ 1/cos(theta): sec and tan blow up
        assert np.linalg.norm(W, 2) == pytest.approx(math.sqrt(2) / math.cos(math.pi / 2 - eps), rel=0.02)
    for a, b in zip(norms, norms[1:]):
        assert 9.0 < b / a < 11.0
    # a 1 rad/s body yaw rate at 89.99 deg pitch asks for an Euler yaw rate above 5000 rad/s
    assert abs(F.euler_rates_from_body_rates(0.0, math.radians(89.99), 0.0, 0.0, 1.0)[2]) > 5000


# ----------------------------------------------------------------------------- quaternions
ANGLES = [(PHI, THETA, PSI), (0.3, -0.7, 2.1), (-2.5, 1.2, -0.4), (1.0, 0.2, -3.0), (0.0, 0.0, 0.0)]


@pytest.mark.parametrize("e", ANGLES)
def test_quat_dcm_euler_consistency(e):
    q = F.euler_to_quat(*e)
    assert math.sqrt(sum(c * c for c in q)) == pytest.approx(1.0, abs=1e-15)
    # R_b^v = quat_to_dcm(euler_to_quat(...)) = (R_v^b)^T
    np.testing.assert_allclose(np.array(F.quat_to_dcm(q)), np.array(F.rot_b_to_v(*e)), atol=1e-15)
    np.testing.assert_allclose(F.quat_to_euler(q), e, atol=1e-12)
    assert F.quat_yaw(q) == pytest.approx(e[2], abs=1e-12)
    v = (0.3, -1.2, 2.5)
    np.testing.assert_allclose(F.quat_rotate(q, v), np.array(F.rot_b_to_v(*e)) @ v, atol=1e-14)
    np.testing.assert_allclose(F.quat_rotate_inv(q, v), np.array(F.rot_v_to_b(*e)) @ v, atol=1e-14)


def test_quat_composition_matches_dcm_product():
    a, b = F.euler_to_quat(0.3, -0.2, 1.0), F.euler_to_quat(-0.5, 0.4, 0.2)
    np.testing.assert_allclose(np.array(F.quat_to_dcm(F.quat_mul(a, b))),
                               np.array(F.quat_to_dcm(a)) @ np.array(F.quat_to_dcm(b)), atol=1e-14)
    # ZYX: yaw, then pitch, then roll about the new axes
    q = F.quat_mul(F.quat_mul(F.quat_from_axis_angle((0, 0, 1), 1.0), F.quat_from_axis_angle((0, 1, 0), -0.2)),
                   F.quat_from_axis_angle((1, 0, 0), 0.3))
    np.testing.assert_allclose(q, F.euler_to_quat(0.3, -0.2, 1.0), atol=1e-15)


def test_quat_from_two_vectors():
    u, v = (0.0, 0.0, 1.0), (math.sin(0.4), 0.0, math.cos(0.4))
    np.testing.assert_allclose(F.quat_rotate(F.quat_from_two_vectors(u, v), u), v, atol=1e-14)
    w = F.quat_rotate(F.quat_from_two_vectors(u, (0.0, 0.0, -1.0)), u)       # opposite vectors
    np.testing.assert_allclose(w, (0.0, 0.0, -1.0), atol=1e-12)


def test_quat_normalize_rejects_zero():
    with pytest.raises(ValueError):
        F.quat_normalize((0.0, 0.0, 0.0, 0.0))


# ----------------------------------------------------------------------------- geodetic
HOME = (47.397742, 8.545594, 488.0)


@pytest.mark.parametrize("ned", [(1000.0, 0.0, 0.0), (0.0, -1000.0, 0.0), (700.0, 700.0, -120.0), (-1000.0, 350.0, 30.0)])
def test_lla_ned_round_trip_below_1mm_at_1km(ned):
    lla = F.ned_to_lla(*ned, *HOME)
    back = F.lla_to_ned(*lla, *HOME)
    assert math.dist(back, ned) < 1e-3
    # the conversion is metric: 1 km north is about 0.009 deg of latitude
    if ned == (1000.0, 0.0, 0.0):
        assert lla[0] - HOME[0] == pytest.approx(1000.0 / 111_200.0, rel=0.005)
        assert lla[2] == HOME[2]


def test_origin_maps_to_zero_and_enu():
    assert F.lla_to_ned(*HOME, *HOME) == (0.0, 0.0, -0.0)
    assert F.ned_to_enu(*F.enu_to_ned(1.0, 2.0, 3.0)) == (1.0, 2.0, 3.0)
    assert F.enu_to_ned(1.0, 2.0, 3.0) == (2.0, 1.0, -3.0)


def test_pressure_altitude_round_trip():
    for alt in (0.0, 488.0, 3000.0):
        assert F.alt_from_pressure(F.pressure_from_alt(alt)) == pytest.approx(alt, abs=1e-6)
    assert F.pressure_from_alt(0.0) == pytest.approx(101325.0)
