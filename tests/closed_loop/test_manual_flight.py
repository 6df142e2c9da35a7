"""Closed-loop manual flight in process: sticks (MANUAL_CONTROL values at 20 Hz) -> flight stack -> simulator.

Flown on the EKF (sensor noise on), judged on the simulator's truth.  ALTCTL: full forward stick tilts to ``MPC_MAN_TILT_MAX`` while the altitude
holds within 0.5 m; STABILIZED: centred sticks keep the vehicle level (it drifts: nothing holds position or
altitude); ACRO: a roll stick gives the commanded body rate; arming rules of the stick-flown modes; the
stick-loss failsafe.
"""
import math

from autopilot.modes.failsafe import FailsafeReason
from autopilot.modes.mode_table import Mode
from autopilot.param_table import build_registry
from autopilot.stack_io import Arm, ManualControl, SetMode
from sitl.lockstep import SimConfig
from sitl.vehicle import make_vehicle

STICK_PERIOD_US = 50_000


class Pilot:
    """Flies a vehicle with sticks sent every 50 ms of vehicle time; collects the status texts."""

    def __init__(self, seed=3, **overrides):
        self.veh = make_vehicle(SimConfig(seed=seed), build_registry(overrides), truth_control=False)
        self.sticks = (0.0, 0.0, 0.0, 0.0)      # x, y, z, r as MANUAL_CONTROL (z 0..1)
        self.sending = True
        self.texts = []
        self._next_us = 0

    def run(self, seconds, each=None):
        veh = self.veh
        end = veh.t_us + int(seconds * 1e6)
        while veh.t_us < end:
            if self.sending and veh.t_us >= self._next_us:
                veh.stack.set_manual(ManualControl(veh.t_us, *self.sticks))
                self._next_us = veh.t_us + STICK_PERIOD_US
            st = veh.tick()
            self.texts.extend(e.text for e in st.events)
            if each is not None:
                each(veh)

    def truth(self):
        return self.veh.sim.truth_state()


def _tilt_deg(q):
    w, x, y, z = q
    return math.degrees(math.acos(max(-1.0, min(1.0, 1 - 2 * (x * x + y * y)))))


def _airborne(mode, alt=8.0, **overrides):
    """Arm in ``mode`` with the throttle low and climb to about ``alt`` m with the throttle up."""
    pl = Pilot(**overrides)
    pl.run(6.0)                 # the EKF converges (pre-arm checks)
    assert pl.veh.command(SetMode(mode)).result == 0
    assert pl.veh.command(Arm()).result == 0, pl.veh.status.prearm_reason
    pl.sticks = (0.0, 0.0, 0.75 if mode == Mode.ALTCTL else 0.65, 0.0)
    for _ in range(200):
        pl.run(0.1)
        if -pl.truth().pos_ned_m[2] > alt:
            break
    assert -pl.truth().pos_ned_m[2] > alt
    return pl


def test_altctl_full_forward_stick_tilts_to_the_limit_and_holds_altitude():
    # Given ALTCTL at about 8 m with centred sticks (the altitude locks)
    pl = _airborne(Mode.ALTCTL)
    pl.sticks = (0.0, 0.0, 0.5, 0.0)
    pl.run(4.0)
    z0 = pl.truth().pos_ned_m[2]
    assert abs(pl.truth().vel_ned_m_s[2]) < 0.3
    # When the pitch stick is held fully forward for 3 s
    pl.sticks = (1.0, 0.0, 0.5, 0.0)
    tilts, dz = [], []
    t_start = pl.veh.t_us

    def sample(veh):
        s = veh.sim.truth_state()
        dz.append(abs(s.pos_ned_m[2] - z0))
        if veh.t_us - t_start > 1_000_000:
            tilts.append(_tilt_deg(s.q_wxyz))
    pl.run(3.0, sample)
    # Then it tilts to MPC_MAN_TILT_MAX (35 deg) nose down, flies forward, and the altitude stays within 0.5 m
    s = pl.truth()
    assert abs(min(tilts) - 35.0) < 3.0 and abs(max(tilts) - 35.0) < 3.0, (min(tilts), max(tilts))
    assert max(dz) < 0.5, max(dz)
    assert s.vel_ned_m_s[0] > 8.0                  # heading north: forward is north (9.5 m/s with quadratic drag)
    assert pl.veh.status.mode == Mode.ALTCTL


def test_stabilized_centred_sticks_stay_level_without_holding_position():
    # Given STABILIZED in the air, When the sticks are centred (throttle at the hover point) for 5 s
    pl = _airborne(Mode.STABILIZED)
    pl.sticks = (0.0, 0.0, 0.5, 0.0)
    tilts = []
    pl.run(5.0, lambda veh: tilts.append(_tilt_deg(veh.sim.truth_state().q_wxyz)))
    # Then it stays level, in the air, not crashed (vertical speed free: no altitude hold)
    assert max(tilts[250:]) < 2.0, max(tilts[250:])
    s = pl.truth()
    assert -s.pos_ned_m[2] > 2.0 and not pl.veh.sim.crashed
    # And a pitch stick tilts it by the stick times MPC_MAN_TILT_MAX
    pl.sticks = (-0.5, 0.0, 0.55, 0.0)
    pl.run(1.5)
    assert abs(_tilt_deg(pl.truth().q_wxyz) - 17.5) < 2.0


def test_acro_roll_stick_gives_the_body_rate():
    # Given STABILIZED in the air, switched to ACRO with the throttle at hover thrust
    pl = _airborne(Mode.STABILIZED, alt=15.0)
    hover = pl.veh.stack.status.thrust_norm
    pl.sticks = (0.0, 0.0, hover, 0.0)
    pl.run(1.0)
    assert pl.veh.command(SetMode(Mode.ACRO)).result == 0
    # When the roll stick is at half for 0.4 s
    pl.sticks = (0.0, 0.5, hover, 0.0)
    rates = []
    pl.run(0.4, lambda veh: rates.append(veh.sim.truth_state().rate_frd_rad_s[0]))
    # Then the roll rate settles at 0.5 MC_ACRO_R_MAX (50 deg/s) within 10 %, and stops with the stick
    tail = [math.degrees(r) for r in rates[50:]]
    assert all(abs(r - 50.0) < 5.0 for r in tail), (min(tail), max(tail))
    pl.sticks = (0.0, 0.0, hover, 0.0)
    pl.run(0.3)
    assert abs(math.degrees(pl.truth().rate_frd_rad_s[0])) < 3.0


def test_arming_in_stick_flown_modes_needs_sticks_and_a_low_throttle():
    pl = Pilot()
    pl.sending = False
    pl.run(6.0)                 # the EKF converges (pre-arm checks)
    # no sticks: POSCTL cannot be entered (COM_RC_IN_MODE 1 expects a joystick)
    r = pl.veh.command(SetMode(Mode.POSCTL))
    assert r.result != 0 and "no manual control input" in r.text
    pl.sending = True
    pl.sticks = (0.0, 0.0, 0.8, 0.0)
    pl.run(0.2)
    assert pl.veh.command(SetMode(Mode.POSCTL)).result == 0
    assert pl.veh.command(Arm()).text == "Arming denied: throttle above center"
    assert pl.veh.command(SetMode(Mode.STABILIZED)).result == 0
    pl.sticks = (0.0, 0.0, 0.5, 0.0)
    pl.run(0.2)
    assert pl.veh.command(Arm()).text == "Arming denied: high throttle"
    pl.sticks = (0.0, 0.0, 0.0, 0.0)
    pl.run(0.2)
    assert pl.veh.command(Arm()).result == 0
    # and with the sticks gone, arming in a stick-flown mode is denied
    pl2 = Pilot()
    pl2.run(6.0)
    assert pl2.veh.command(SetMode(Mode.ALTCTL)).result == 0
    pl2.sending = False
    pl2.run(1.0)
    assert pl2.veh.command(Arm()).text == "Arming denied: no manual control input"


def test_stick_loss_in_altctl_returns_after_com_rc_loss_t():
    # Given ALTCTL in the air with sticks
    pl = _airborne(Mode.ALTCTL)
    pl.sticks = (0.0, 0.0, 0.5, 0.0)
    pl.run(2.0)
    # When the sticks stop
    pl.sending = False
    t_stop = pl.veh.t_us
    t_rtl = []
    t_hold = []

    def watch(veh):
        if not t_hold and veh.status.mode == Mode.HOLD:
            t_hold.append(veh.t_us)
        if not t_rtl and veh.status.mode == Mode.RTL:
            t_rtl.append(veh.t_us)
    pl.run(3.0, watch)
    # Then after COM_RC_LOSS_T (0.5 s) the loss is announced and NAV_RCL_ACT (2: Return) takes over, preceded
    # by COM_FAIL_ACT_T of Hold as in PX4: the RC-loss action is delayable (takeover Auto), and PX4's modeCanRun
    # leaves mode_req_manual_control out ("handled separately": by this very check), so ALTCTL without sticks
    # is no mode fallback that would skip the delay (PX4 failsafe_test.cpp "General": manual control lost in
    # POSCTL -> Hold, then RTL after the delay).
    delay_s = build_registry({})["COM_FAIL_ACT_T"]
    assert t_hold and 0.45 <= (t_hold[0] - t_stop) / 1e6 <= 0.7, t_hold
    assert t_rtl and 0.45 + delay_s <= (t_rtl[0] - t_stop) / 1e6 <= 0.7 + delay_s, (t_rtl, delay_s)
    assert "Manual control lost" in pl.texts
    assert f"Failsafe activated: entering Hold for {delay_s:.0f} seconds" in pl.texts, pl.texts
    assert "Failsafe activated: Return (manual control lost)" in pl.texts, pl.texts
    assert pl.veh.status.failsafe is FailsafeReason.MANUAL_CONTROL_LOST


def test_no_sticks_at_arming_is_no_stick_loss():
    # Given a vehicle armed in HOLD without any stick input (COM_RC_IN_MODE 1), taking off
    from autopilot.stack_io import Takeoff
    pl = Pilot()
    pl.sending = False
    pl.run(6.0)
    assert pl.veh.command(Arm()).result == 0
    assert pl.veh.command(Takeoff()).result == 0
    pl.run(10.0)
    # Then no manual-control failsafe fires
    assert pl.veh.status.failsafe is None and not [t for t in pl.texts if "anual control lost" in t], pl.texts
    assert pl.veh.status.mode in (Mode.TAKEOFF, Mode.HOLD)


def test_stick_input_disabled_ignores_manual_control():
    # Given COM_RC_IN_MODE 4 (stick input disabled) and a joystick sending anyway
    pl = Pilot(COM_RC_IN_MODE=4)
    pl.run(6.0)                 # the EKF converges (pre-arm checks)
    # Then the stick-flown modes are not available, and the rest is unaffected
    r = pl.veh.command(SetMode(Mode.ALTCTL))
    assert r.result != 0 and "no manual control input" in r.text
    assert pl.veh.status.manual.expected is False and pl.veh.status.manual.lost
    assert pl.veh.command(Arm()).result == 0
