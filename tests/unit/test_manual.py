"""Stick -> setpoint maps (PX4's manual modes), stick liveness and the stick-loss failsafe decision.

Pure: no simulator.  Values from PX4: ``math::expo/deadzone/superexpo``, ``mc_att_control``'s
``generate_attitude_setpoint`` and ``throttle_curve``, ``mc_rate_control``'s Acro, ``StickTiltXY``,
``FlightTaskManualAltitude``, ``rcAndDataLinkCheck`` and ``failsafe.cpp``.
"""
import math

import pytest

from autopilot.control.manual import (acro_setpoint, deadzone, expo, expo_deadzone, stabilized_setpoint, superexpo,
                                      throttle_curve)
from autopilot.control.manual_altitude import AltitudeSticks, max_tilt_acceleration, tilt_acceleration, tilt_thrust
from autopilot.control.manual_input import CENTRED, ManualControlMonitor, Sticks
from autopilot.constants import GRAVITY_M_S2 as G
from autopilot.frames import quat_to_euler
from autopilot.modes.mode_table import Mode
from autopilot.param_table import build_registry


@pytest.fixture
def p():
    return build_registry()


def _tilt_deg(q):
    w, x, y, z = q
    return math.degrees(math.acos(max(-1.0, min(1.0, 1 - 2 * (x * x + y * y)))))


# ----------------------------------------------------------------------------- shaping
def test_deadzone_expo_superexpo_match_px4():
    assert deadzone(0.05, 0.1) == 0.0 and deadzone(-0.1, 0.1) == 0.0
    assert deadzone(1.0, 0.1) == 1.0 and deadzone(-1.0, 0.1) == -1.0
    assert deadzone(0.55, 0.1) == pytest.approx(0.5)
    assert expo(0.5, 0.0) == 0.5 and expo(0.5, 1.0) == pytest.approx(0.125) and expo(1.0, 0.6) == 1.0
    assert expo_deadzone(0.55, 1.0, 0.1) == pytest.approx(0.125)
    assert superexpo(1.0, 0.3, 0.5) == pytest.approx(1.0) and superexpo(0.0, 0.3, 0.5) == 0.0
    assert superexpo(0.5, 0.0, 0.5) == pytest.approx(0.5 * 0.5 / 0.75)


def test_sticks_from_manual_control():
    s = Sticks.from_manual(0.2, -0.3, 0.75, 0.4)
    assert (s.pitch, s.roll, s.throttle, s.yaw) == (0.2, -0.3, 0.5, 0.4)
    assert s.throttle_01 == 0.75


# ----------------------------------------------------------------------------- STABILIZED
def test_throttle_curve_centres_on_hover_or_is_linear():
    assert throttle_curve(0.0, 0, 0.08, 0.4, 1.0) == pytest.approx(0.08)
    assert throttle_curve(0.5, 0, 0.08, 0.4, 1.0) == pytest.approx(0.4)
    assert throttle_curve(1.0, 0, 0.08, 0.4, 1.0) == pytest.approx(1.0)
    assert throttle_curve(0.75, 0, 0.08, 0.4, 1.0) == pytest.approx(0.7)
    assert throttle_curve(0.5, 1, 0.08, 0.4, 1.0) == pytest.approx(0.54)


def test_stabilized_centred_sticks_level_at_the_yaw_setpoint(p):
    q, thr, ff, yaw_sp = stabilized_setpoint(Sticks(0, 0, 0, 0), 0.7, 0.1, 0.01, p, reset_yaw=False)
    r, pt, y = quat_to_euler(q)
    assert abs(r) < 1e-12 and abs(pt) < 1e-12 and y == pytest.approx(0.7)
    assert thr == pytest.approx(p["MPC_THR_HOVER"]) and ff == 0.0 and yaw_sp == 0.7


@pytest.mark.parametrize("pitch, roll", [(1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (-0.7, 0.9)])
def test_stabilized_tilt_limited_to_man_tilt_max_in_the_stick_direction(p, pitch, roll):
    q, *_ = stabilized_setpoint(Sticks(pitch, roll, 0, 0), 0.0, 0.0, 0.01, p, reset_yaw=False)
    want = min(1.0, math.hypot(pitch, roll)) * p["MPC_MAN_TILT_MAX"]
    assert _tilt_deg(q) == pytest.approx(want, abs=1e-6)
    r, pt, _ = quat_to_euler(q)
    assert (pt < 0) == (pitch > 0) if pitch else abs(pt) < 1e-9       # forward stick: nose down
    assert (r > 0) == (roll > 0) if roll else abs(r) < 1e-9


def test_stabilized_yaw_integrates_only_with_throttle_above_centre(p):
    rate = math.radians(p["MPC_MAN_Y_MAX"])
    _, _, ff, yaw_sp = stabilized_setpoint(Sticks(0, 0, 0.5, 1.0), 0.0, 0.0, 0.1, p, reset_yaw=False)
    assert ff == pytest.approx(rate) and yaw_sp == pytest.approx(0.1 * rate)
    _, _, _, yaw_sp = stabilized_setpoint(Sticks(0, 0, -0.5, 1.0), 0.0, 0.0, 0.1, p, reset_yaw=False)
    assert yaw_sp == 0.0
    _, _, _, yaw_sp = stabilized_setpoint(Sticks(0, 0, -0.95, 1.0), 0.3, 1.2, 0.1, p, reset_yaw=False)
    assert yaw_sp == 1.2                 # throttle at the bottom: the setpoint follows the heading


# ----------------------------------------------------------------------------- ACRO
def test_acro_rates_and_direct_throttle(p):
    rate, thr = acro_setpoint(Sticks(1.0, -0.5, 0.2, 0.25), p)
    assert rate[0] == pytest.approx(-0.5 * math.radians(p["MC_ACRO_R_MAX"]))
    assert rate[1] == pytest.approx(-math.radians(p["MC_ACRO_P_MAX"]))        # forward stick: pitch down
    assert rate[2] == pytest.approx(0.25 * math.radians(p["MC_ACRO_Y_MAX"]))
    assert thr == pytest.approx(0.6)
    p.set("MC_ACRO_EXPO", 1.0)
    rate, _ = acro_setpoint(Sticks(0, 0.5, 0, 0), p)
    assert rate[0] == pytest.approx(0.125 * math.radians(p["MC_ACRO_R_MAX"]))


# ----------------------------------------------------------------------------- ALTCTL
def test_altitude_full_stick_accelerates_in_the_heading_frame(p):
    a_max = math.tan(math.radians(p["MPC_MAN_TILT_MAX"])) * G
    assert max_tilt_acceleration(p["MPC_MAN_TILT_MAX"]) == pytest.approx(a_max)
    an, ae = tilt_acceleration(Sticks(1.0, 0, 0, 0), math.pi / 2, p["MPC_MAN_TILT_MAX"])
    assert an == pytest.approx(0.0, abs=1e-9) and ae == pytest.approx(a_max)
    an, ae = tilt_acceleration(Sticks(1.0, 1.0, 0, 0), 0.0, p["MPC_MAN_TILT_MAX"])
    assert math.hypot(an, ae) == pytest.approx(a_max)                           # unit-length limited


def test_altitude_throttle_climb_rates_deadzone_and_lock(p):
    a = AltitudeSticks()
    sp = a.update(Sticks(0, 0, 1.0, 0), -5.0, -3.0, 0.0, p)
    assert sp.vel_z_sp_m_s == pytest.approx(-p["MPC_Z_VEL_MAX_UP"]) and sp.pos_z_sp_m != sp.pos_z_sp_m
    sp = a.update(Sticks(0, 0, -1.0, 0), -5.0, 1.0, 0.0, p)
    assert sp.vel_z_sp_m_s == pytest.approx(p["MPC_Z_VEL_MAX_DN"])
    # centred (inside MPC_HOLD_DZ) but still descending faster than MPC_HOLD_MAX_Z: brake, no lock yet
    sp = a.update(Sticks(0, 0, 0.05, 0), -4.0, 1.0, 0.0, p)
    assert sp.vel_z_sp_m_s == 0.0 and sp.pos_z_sp_m != sp.pos_z_sp_m
    # slow enough: locked where it is, and kept while centred
    sp = a.update(Sticks(0, 0, 0.0, 0), -3.8, 0.3, 0.0, p)
    assert sp.pos_z_sp_m == -3.8
    sp = a.update(Sticks(0, 0, 0.0, 0), -3.7, 0.1, 0.0, p)
    assert sp.pos_z_sp_m == -3.8
    sp = a.update(Sticks(0, 0, 0.0, 1.0), -3.7, 0.1, 0.0, p)
    assert sp.yaw_rate_sp_rad_s == pytest.approx(math.radians(p["MPC_MAN_Y_MAX"]))


def test_tilt_thrust_keeps_vertical_thrust_and_tilts_by_the_acceleration():
    a = math.tan(math.radians(35.0)) * G
    thr = tilt_thrust((a, 0.0), -0.4, 1.0)
    assert thr[2] == -0.4 and math.degrees(math.atan2(thr[0], -thr[2])) == pytest.approx(35.0)
    thr = tilt_thrust((3 * G, 0.0), -0.8, 1.0)                                 # vertical first
    assert math.hypot(*thr) == pytest.approx(1.0) and thr[2] == -0.8


# ----------------------------------------------------------------------------- stick liveness
def test_monitor_loss_regain_texts_and_lost_at_arming(p):
    m = ManualControlMonitor()
    assert m.update(0, None, -1, False, p) == [] and m.status.lost and not m.status.loss_failsafe
    # armed without sticks: the loss is not a failsafe
    m.update(100_000, None, -1, True, p)
    assert m.status.lost and not m.status.loss_failsafe and m.status.sticks == CENTRED
    # sticks arrive: present; then they stop: "Manual control lost", and now it counts
    assert m.update(200_000, (0.1, 0.0, 0.5, 0.0), 200_000, True, p) == []
    assert m.status.present and m.status.sticks.pitch == 0.1
    assert m.update(600_000, (0.1, 0.0, 0.5, 0.0), 200_000, True, p) == []            # within COM_RC_LOSS_T
    texts = m.update(800_000, (0.1, 0.0, 0.5, 0.0), 200_000, True, p)
    assert [t for _, t in texts] == ["Manual control lost"] and m.status.loss_failsafe
    texts = m.update(2_000_000, (0.0, 0.0, 0.5, 0.0), 2_000_000, True, p)
    assert [t for _, t in texts] == ["Manual control regained after 1.4 s"] and not m.status.lost


@pytest.mark.parametrize("mode, expected, present", [(0, True, False), (1, True, True), (2, True, True),
                                                     (3, True, True), (4, False, False)])
def test_com_rc_in_mode(p, mode, expected, present):
    # Given sticks arriving over MAVLink, Then only modes 1-3 take them; losing them is a failsafe unless mode 4
    p.set("COM_RC_IN_MODE", mode)
    m = ManualControlMonitor()
    m.update(0, (0.0, 0.0, 0.5, 0.0), 0, True, p)
    assert (m.status.expected, m.status.present, m.status.lost) == (expected, present, not present)
    m.update(1_000_000, (0.0, 0.0, 0.5, 0.0), 0, True, p)
    assert m.status.loss_failsafe == present      # mode 0: never present, so lost at arming: no failsafe

# The stick-loss failsafe decision (NAV_RCL_ACT, COM_RCL_EXCEPT, loss at arming) is the failsafe state
# machine's: tests/unit/test_failsafe.py.
