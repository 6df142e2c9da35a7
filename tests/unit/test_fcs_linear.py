"""The notes' FCS single-axis study: linear, decoupled pitch and x dynamics under P, PD and PID.

Pitch:  d/dt [theta, theta_dot] = [[0, 1], [0, 0]] [theta, theta_dot] + [0, 1/J_y] M_y
x:      d/dt [x, x_dot]         = [[0, 1], [0, 0]] [x, x_dot]         + [0, -g] theta
with the notes' J_y = 1.2e-5 kg m^2, g = 9.806 m/s^2 (mass 1.2 kg does not enter the linearised models).

Closed-loop stability from the eigenvalues (numpy) and, for the third-order PID loop, the Routh-Hurwitz
condition.  The answers are written up in docs/control.md.
"""
from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

J_Y = 1.2e-5
G = 9.806
MASS = 1.2          # the notes' value; hover thrust m g = 11.77 N, not needed by the decoupled models

A2 = np.array([[0.0, 1.0], [0.0, 0.0]])
B_PITCH = np.array([[0.0], [1.0 / J_Y]])
B_X = np.array([[0.0], [-G]])


def _closed_loop_pid(b, kp, kd, ki):
    """Augmented state [integral of y, y, y_dot]; u = -(kp y + kd y_dot + ki int y) (regulation to 0).

    y'' = b u  ->  characteristic polynomial s^3 + b kd s^2 + b kp s + b ki."""
    return np.array([[0.0, 1.0, 0.0],
                     [0.0, 0.0, 1.0],
                     [-b * ki, -b * kp, -b * kd]])


def _closed_loop_pd(b, kp, kd):
    return A2 - np.array([[0.0], [b]]) @ np.array([[kp, kd]])


def _max_real(A):
    return float(np.max(np.linalg.eigvals(A).real))


def test_open_loop_double_integrators():
    # both models: a double pole at 0 -> not stable; a step in M_y (or theta) makes theta (or x) grow as t^2
    for B in (B_PITCH, B_X):
        assert np.allclose(np.linalg.eigvals(A2), 0.0)
        sys = signal.StateSpace(A2, B, np.eye(2), np.zeros((2, 1)))
        t = np.linspace(0.0, 1.0, 101)
        _, y, _ = signal.lsim(sys, np.ones_like(t), t)
        assert np.allclose(y[:, 0], B[1, 0] * t ** 2 / 2, rtol=1e-6, atol=1e-9)


# ----------------------------------------------------------------------------- pitch
def test_pitch_P_only_is_marginally_stable():
    """(a) P control: s^2 + Kp/J = 0 -> s = +-j sqrt(Kp/J): undamped oscillation, not asymptotically stable."""
    kp = 1e-3
    ev = np.linalg.eigvals(_closed_loop_pd(1.0 / J_Y, kp, 0.0))
    print(f"\npitch P (Kp={kp}): eigenvalues {np.round(ev, 3)}")
    assert np.allclose(ev.real, 0.0, atol=1e-9)
    assert np.allclose(sorted(abs(ev.imag)), [np.sqrt(kp / J_Y)] * 2)
    # the response to an initial pitch never decays
    A = _closed_loop_pd(1.0 / J_Y, kp, 0.0)
    sys = signal.StateSpace(A, np.zeros((2, 1)), np.eye(2), np.zeros((2, 1)))
    t = np.linspace(0.0, 2.0, 4001)
    _, y, _ = signal.lsim(sys, np.zeros_like(t), t, X0=[0.1, 0.0])
    assert np.max(np.abs(y[-1000:, 0])) == pytest.approx(0.1, rel=1e-3)      # still 0.1 rad amplitude after 2 s


@pytest.mark.parametrize("kp,kd", [(1e-3, 1e-4), (5e-3, 2e-4), (1e-4, 1e-5)])
def test_pitch_PD_is_stable(kp, kd):
    """(b) PD: s^2 + (Kd/J) s + Kp/J -> both roots in the left half plane for any Kp, Kd > 0."""
    ev = np.linalg.eigvals(_closed_loop_pd(1.0 / J_Y, kp, kd))
    print(f"\npitch PD (Kp={kp}, Kd={kd}): eigenvalues {np.round(ev, 3)}")
    assert np.all(ev.real < 0)
    assert np.allclose(np.poly(_closed_loop_pd(1.0 / J_Y, kp, kd)), [1.0, kd / J_Y, kp / J_Y])


def _routh_stable_cubic(a2, a1, a0):
    """s^3 + a2 s^2 + a1 s + a0 is Hurwitz iff a2, a1, a0 > 0 and a2 a1 > a0."""
    return a2 > 0 and a1 > 0 and a0 > 0 and a2 * a1 > a0


def test_pitch_PID_stable_for_suitable_gains_unstable_otherwise():
    """(c) PID: s^3 + (Kd/J) s^2 + (Kp/J) s + Ki/J.  Routh-Hurwitz: stable iff Ki < Kp Kd / J."""
    kp, kd = 1e-3, 1e-4
    ki_crit = kp * kd / J_Y
    for ki, stable in ((0.2 * ki_crit, True), (0.9 * ki_crit, True), (1.1 * ki_crit, False), (5 * ki_crit, False)):
        A = _closed_loop_pid(1.0 / J_Y, kp, kd, ki)
        ev = np.linalg.eigvals(A)
        print(f"\npitch PID (Kp={kp}, Kd={kd}, Ki={ki:.4g}, Ki/Ki_crit={ki / ki_crit:.1f}): eigenvalues {np.round(ev, 2)}")
        assert np.allclose(np.poly(A), [1.0, kd / J_Y, kp / J_Y, ki / J_Y])
        assert _routh_stable_cubic(kd / J_Y, kp / J_Y, ki / J_Y) == stable
        assert (np.max(ev.real) < 0) == stable
    # PI without D is never stable: s^3 + (Kp/J) s + Ki/J misses the s^2 term
    assert _max_real(_closed_loop_pid(1.0 / J_Y, kp, 0.0, 1e-4)) > 0


def test_pid_integral_removes_constant_disturbance():
    """Why I: a constant disturbance moment (e.g. an off-centre mass) leaves a PD offset d/Kp; PID drives it to 0."""
    kp, kd, ki = 1e-3, 1e-4, 2e-3
    d = 1e-5                                                       # N m
    # steady states of y'' = (u + d)/J
    assert d / kp == pytest.approx(0.01)                           # PD: 10 mrad offset
    A = _closed_loop_pid(1.0 / J_Y, kp, kd, ki)
    Bd = np.array([0.0, 0.0, 1.0 / J_Y])
    x_ss = np.linalg.solve(A, -Bd * d)
    assert abs(x_ss[1]) < 1e-12                                     # PID: zero pitch error


# ----------------------------------------------------------------------------- x axis
def test_x_P_on_absolute_position_is_only_marginally_stable():
    """'Can a P-only controller on the absolute position error stabilise the x dynamics?'  theta = Kp x
    (pitch nose-up when ahead: x'' = -g Kp x) gives s = +-j sqrt(g Kp): no damping, never converges; with the
    wrong sign a real pole is in the right half plane.  Answer: no."""
    for kp in (0.05, 0.2, 1.0):
        ev = np.linalg.eigvals(_closed_loop_pd(-G, -kp, 0.0))        # theta = -(-kp) x
        print(f"\nx P (Kp={kp} rad/m): eigenvalues {np.round(ev, 3)}")
        assert np.allclose(ev.real, 0.0, atol=1e-12)
        assert np.allclose(sorted(abs(ev.imag)), [np.sqrt(G * kp)] * 2)
        assert _max_real(_closed_loop_pd(-G, kp, 0.0)) > 0            # wrong sign: unstable
    # adding velocity feedback (PD, theta = Kp x + Kd x_dot) stabilises it
    assert _max_real(_closed_loop_pd(-G, -0.2, -0.3)) < 0


# ----------------------------------------------------------------------------- pitch rate
def test_P_on_pitch_rate_is_stable():
    """'P-only on the pitch-rate dynamics?'  q_dot = M_y / J, M_y = -Kp (q - q_sp): first order,
    pole -Kp/J < 0: yes, stable for any Kp > 0 (a steady error only against a constant disturbance)."""
    for kp in (1e-5, 1e-4, 1e-3):
        A = np.array([[-kp / J_Y]])
        ev = np.linalg.eigvals(A)
        assert ev[0].real == pytest.approx(-kp / J_Y) and ev[0].real < 0
    # step response: first-order lag reaching 63 % after J/Kp
    kp = 1e-4
    tau = J_Y / kp
    sys = signal.StateSpace([[-kp / J_Y]], [[kp / J_Y]], [[1.0]], [[0.0]])
    t = np.linspace(0.0, 10 * tau, 1001)
    _, y, _ = signal.lsim(sys, np.ones_like(t), t)
    assert y[100] == pytest.approx(1 - np.exp(-1), rel=1e-3)
    assert y[-1] == pytest.approx(1.0, abs=1e-4)


def test_cascade_rate_inside_angle_is_stable():
    """Our cascade (PX4): theta -> P -> q_sp -> P -> M_y.  theta'' = (Kq/J)(Ka (theta_sp - theta) - theta'):
    s^2 + (Kq/J) s + Kq Ka / J -- a PD on the angle in disguise, stable for any positive gains."""
    kq, ka = 1e-4, 9.0
    A = np.array([[0.0, 1.0], [-kq * ka / J_Y, -kq / J_Y]])
    assert _max_real(A) < 0
    assert np.allclose(np.poly(A), [1.0, kq / J_Y, kq * ka / J_Y])
