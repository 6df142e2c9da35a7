"""Unit tests of autopilot.modes: the mode table, the land detector, and each navigator mode class on
activation (the failsafe state machine: tests/unit/test_failsafe.py)."""
import math

import pytest

from autopilot.mav_enums import MissionState
from autopilot.modes.home import Home
from autopilot.modes.land_detector import LandDetector, LandDetectorInput, LandEvent
from autopilot.modes.mission_geometry import item_to_local_ned
from autopilot.modes.mode_table import (AUTO_MODES, MODE_TABLE, PX4_MODES, SUPPORTED, Mode, custom_mode,
                                        display_name, mode_from_custom, mode_from_main_sub, nav_state)
from autopilot.modes.navigator import (GotoTarget, HoldPhase, LandPhase, MissionPhase, Navigator, RtlPhase,
                                       TakeoffPhase)
from autopilot.param_table import build_registry

NAN = float("nan")


# ----------------------------------------------------------------------------- mode table
@pytest.mark.parametrize("mode", list(Mode))
def test_every_mode_round_trips_through_its_custom_mode(mode):
    # Given any mode, When it is encoded as a PX4 custom mode and decoded, Then it is the same mode
    assert mode_from_custom(custom_mode(mode)) is mode
    main, sub = PX4_MODES[mode]
    assert mode_from_main_sub(main, sub) is mode
    assert custom_mode(mode) == (main << 16) | (sub << 24)


def test_mode_table_is_complete_and_encodings_unique():
    # Given the table, Then every mode has one row, encodings are distinct, and names are set
    assert set(MODE_TABLE) == set(Mode)
    assert len({custom_mode(m) for m in Mode}) == len(Mode)
    assert all(display_name(m) for m in Mode)
    assert nav_state(Mode.OFFBOARD) == 14 and nav_state(Mode.LAND) == 18


def test_auto_without_sub_mode_is_hold_and_unknown_encodings_are_none():
    assert mode_from_main_sub(4, 0) is Mode.HOLD
    assert mode_from_main_sub(3, 7) is Mode.POSCTL          # sub ignored outside AUTO
    assert mode_from_main_sub(9, 0) is None
    assert mode_from_main_sub(4, 42) is None


def test_supported_and_auto_sets():
    assert SUPPORTED == {Mode.POSCTL, Mode.ALTCTL, Mode.TAKEOFF, Mode.HOLD, Mode.MISSION, Mode.RTL, Mode.LAND,
                         Mode.OFFBOARD, Mode.MANUAL, Mode.STABILIZED, Mode.ACRO} | {Mode.ORBIT, Mode.FOLLOW_ME}
    assert AUTO_MODES == {m for m in Mode if PX4_MODES[m][0] == 4}


# ----------------------------------------------------------------------------- land detector
def _ld_input(**kw):
    base = dict(pos_ned_m=(0.0, 0.0, -0.05), vel_ned_m_s=(0.0, 0.0, 0.1), rate_frd_rad_s=(0.01, -0.01, 0.0),
                thrust_norm=0.15, hover_thrust=0.5, descending=True, home_ned_m=(0.0, 0.0, 0.0),
                takeoff_allowed=True)
    base.update(kw)
    return LandDetectorInput(**base)


#: PX4 v1.15 with LNDMC_TRIG_TIME 1 s: each stage 333 333 us; at the commander's 8 ms ticks a stage turns on at the
#: first tick 333 333 us after its condition began, and each stage reads the previous tick's state of the one before
_STAGE_US = 333_333


def _stages(ld, inputs, t0_us=0, period_us=8_000):
    """Feed ``inputs`` (one per tick) while flying; returns [(t_us, event, ground_contact, maybe_landed), ...]."""
    out = []
    for k, inp in enumerate(inputs):
        t = t0_us + k * period_us
        ev = ld.update(t, False, inp)
        out.append((t, ev, ld.ground_contact, ld.maybe_landed))
    return out


def _first(rows, index):
    return next((r[0] for r in rows if r[index]), None)


def test_slow_descent_at_minimal_thrust_goes_through_three_stages_in_one_second():
    # Given a vehicle descending slowly (0.1 m/s) at minimal thrust (0.15 <= 0.12 + 10 % of 0.5 - 0.12)
    ld = LandDetector(build_registry())
    rows = _stages(ld, [_ld_input()] * 200)
    # Then ground contact comes on after a third of LNDMC_TRIG_TIME, maybe landed a third later (it starts from
    # the tick after ground contact), landed a third after that: 1.024 s at 8 ms ticks, as PX4's 0.336 s stages
    assert _first(rows, 2) == 336_000
    assert _first(rows, 3) == 344_000 + 336_000
    landed = [r[0] for r in rows if r[1] is LandEvent.LANDED]
    assert landed == [688_000 + 336_000]
    assert all(r[1] is LandEvent.NONE for r in rows if r[0] != landed[0])


def test_lndmc_trig_time_sets_the_three_stages():
    p = build_registry()
    p.set("LNDMC_TRIG_TIME", 3.0)
    ld = LandDetector(p)
    rows = _stages(ld, [_ld_input()] * 500)
    assert _first(rows, 2) == 1_000_000                       # (3 s / 3, on the 8 ms grid)
    assert [r[0] for r in rows if r[1] is LandEvent.LANDED] == [1_000_000 + 2 * 1_008_000]


def test_low_thrust_is_not_minimal_thrust_ground_contact_without_landing():
    # 0.3 is low thrust with a valid hover-thrust estimate (<= 0.12 + 0.6 * 0.38 = 0.348) but not minimal
    # (> 0.12 + 0.1 * 0.38 = 0.158): ground contact (the stack then cuts the thrust), never maybe landed
    ld = LandDetector(build_registry())
    rows = _stages(ld, [_ld_input(thrust_norm=0.3, hover_thrust_valid=True)] * 250)
    assert _first(rows, 2) == 336_000 and _first(rows, 3) is None
    assert all(r[1] is LandEvent.NONE for r in rows)
    # without a valid estimate the low-thrust limit is 30 % of the range (0.234): no ground contact at 0.3
    ld = LandDetector(build_registry())
    rows = _stages(ld, [_ld_input(thrust_norm=0.3, hover_thrust_valid=False)] * 250)
    assert _first(rows, 2) is None
    # and 0.2 is low without it
    ld = LandDetector(build_registry())
    assert _first(_stages(ld, [_ld_input(thrust_norm=0.2)] * 100), 2) == 336_000


def test_an_estimate_that_turns_invalid_during_the_descent_still_counts():
    ld = LandDetector(build_registry())
    _stages(ld, [_ld_input(thrust_norm=0.3, hover_thrust_valid=True, descending=False)] * 2)
    rows = _stages(ld, [_ld_input(thrust_norm=0.3, hover_thrust_valid=False)] * 60, t0_us=16_000)
    assert _first(rows, 2) is not None


def test_ground_contact_interrupted_restarts_the_stages():
    ld = LandDetector(build_registry())
    rows = _stages(ld, [_ld_input()] * 60)                                  # 0.48 s: ground contact on
    assert rows[-1][2] and not rows[-1][3]
    assert ld.update(480_000, False, _ld_input(vel_ned_m_s=(0.0, 0.0, 0.4))) is LandEvent.NONE   # moving again
    assert not ld.ground_contact and not ld.maybe_landed
    rows = _stages(ld, [_ld_input()] * 200, t0_us=488_000)
    assert _first(rows, 2) == 488_000 + 336_000
    assert [r[0] for r in rows if r[1] is LandEvent.LANDED] == [488_000 + 1_024_000]


def test_maybe_landed_widens_the_vertical_speed_and_rotation_limits():
    ld = LandDetector(build_registry())
    rows = _stages(ld, [_ld_input()] * 90)                                  # 0.72 s: maybe landed
    assert rows[-1][3]
    # a 0.5 m/s vertical speed estimate (< 2.5 * 0.25) and a 40 deg/s roll rate (< 2.5 * 20) keep it
    bumped = _ld_input(vel_ned_m_s=(0.0, 0.0, 0.5), rate_frd_rad_s=(0.7, 0.0, 3.0))
    assert ld.update(720_000, False, bumped) is LandEvent.NONE and ld.maybe_landed
    # on the way down they do not: the same sample from flight gives no ground contact
    fresh = LandDetector(build_registry())
    assert _first(_stages(fresh, [bumped] * 60), 2) is None


def test_takeoff_detected_when_climbing_and_allowed():
    ld = LandDetector(build_registry())
    climbing = _ld_input(vel_ned_m_s=(0.0, 0.0, -0.5), pos_ned_m=(0.0, 0.0, -0.4))
    assert ld.update(0, True, climbing) is LandEvent.TAKEOFF
    assert ld.update(0, True, _ld_input(vel_ned_m_s=(0.0, 0.0, -0.5), takeoff_allowed=False)) is LandEvent.NONE


# ----------------------------------------------------------------------------- navigator modes
HOME = Home(47.0, 8.0, 500.0, (0.0, 0.0, 0.0), 0.0)


def _nav(**params):
    return Navigator(build_registry(params))


def test_takeoff_activation_targets_the_takeoff_altitude_above_home():
    nav = _nav(MIS_TAKEOFF_ALT=7.0)
    nav.enter(Mode.TAKEOFF, (1.0, 2.0, -0.1), (0.0, 0.0, 0.0), 0.5, True, 10, HOME)
    assert nav.target == (1.0, 2.0, -7.0)
    assert nav.phase is TakeoffPhase.CLIMB and nav.takeoff.timer_start_us == 10 and nav.yaw_sp == 0.5
    nav.enter(Mode.TAKEOFF, (1.0, 2.0, -0.1), (0.0, 0.0, 0.0), 0.5, True, 20, HOME, takeoff_alt_rel=3.0)
    assert nav.target == (1.0, 2.0, -3.0)


def test_hold_activation_brakes_and_a_goto_flies_to_its_target():
    nav = _nav(MPC_ACC_HOR=2.0)
    nav.set_cruise_speed(8.0)
    # moving north at 4 m/s: stop at PX4's braking stop, v (v / 2a + 0.6 j / j) = 6.4 m further
    nav.enter(Mode.HOLD, (0.0, 0.0, -5.0), (4.0, 0.0, 0.0), 0.0, False, 0, HOME)
    assert nav.target == pytest.approx((6.4, 0.0, -5.0)) and nav.phase is HoldPhase.HOLD
    assert nav.cruise_override is None and not nav.goto_active
    nav.enter(Mode.HOLD, (0.0, 0.0, -5.0), (0.0, 0.0, 0.0), 0.0, False, 0, HOME,
              goto=GotoTarget((10.0, 5.0, -8.0), 1.0))
    assert nav.target == (10.0, 5.0, -8.0) and nav.yaw_sp == 1.0
    assert nav.phase is HoldPhase.GOTO and nav.goto_active


def test_hold_after_takeoff_keeps_the_takeoff_target():
    nav = _nav(MIS_TAKEOFF_ALT=5.0)
    nav.enter(Mode.TAKEOFF, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0, True, 0, HOME)
    nav.enter(Mode.HOLD, (0.1, 0.0, -4.9), (0.0, 0.0, -0.1), 0.0, False, 1, HOME)
    assert nav.target == (0.0, 0.0, -5.0)
    assert nav.ctx.traj.pos == [0.0, 0.0, -5.0]


def test_land_activation_targets_here_and_descends():
    nav = _nav()
    nav.enter(Mode.LAND, (3.0, 4.0, -20.0), (0.0, 0.0, 0.0), 0.0, False, 0, HOME)
    assert nav.target == (3.0, 4.0, -20.0) and nav.phase is LandPhase.DESCEND
    out = nav.update(8000, 0.008, (3.0, 4.0, -20.0), (0.0, 0.0, 0.0), 0.0, False, HOME, None)
    assert out.land and out.pos_sp[:2] == (3.0, 4.0) and math.isnan(out.pos_sp[2])
    assert out.vel_sp == (0.0, 0.0, nav.p["MPC_Z_VEL_MAX_DN"])          # 20 m > MPC_LAND_ALT1: fast


def test_rtl_activation_starts_climbing_far_from_home():
    nav = _nav(RTL_RETURN_ALT=30.0, RTL_MIN_DIST=10.0)
    nav.enter(Mode.RTL, (50.0, 0.0, -10.0), (0.0, 0.0, 0.0), 0.0, False, 0, HOME)
    assert nav.phase is RtlPhase.CLIMB and nav.target is None
    nav.update(8000, 0.008, (50.0, 0.0, -10.0), (0.0, 0.0, 0.0), 0.0, False, HOME, None)
    assert nav.phase is RtlPhase.CLIMB_GO and nav.target == (50.0, 0.0, -30.0)
    assert nav.rtl.rtl_alt == 30.0


def test_rtl_without_home_asks_for_land():
    nav = _nav()
    nav.enter(Mode.RTL, (5.0, 0.0, -10.0), (0.0, 0.0, 0.0), 0.0, False, 0, None)
    out = nav.update(8000, 0.008, (5.0, 0.0, -10.0), (0.0, 0.0, 0.0), 0.0, False, None, None)
    assert out.switch_to is Mode.LAND


class _Item:
    def __init__(self, seq, command, x=0, y=0, z=10.0, frame=1, p1=0.0, p2=NAN, p4=NAN):
        self.seq, self.command, self.x, self.y, self.z, self.frame = seq, command, x, y, z, frame
        self.param1, self.param2, self.param3, self.param4 = p1, p2, 0.0, p4


def test_mission_activation_on_the_ground_starts_with_a_takeoff_to_the_first_item():
    # Given a local-frame mission whose first waypoint is 12 m up
    nav = _nav(MIS_TAKEOFF_ALT=2.5)
    nav.set_mission([_Item(0, 16, 10, 0, -12.0), _Item(1, 16, 10, 10, -12.0)], 3)
    assert nav.mission_state is MissionState.NOT_STARTED and nav.has_mission
    # When MISSION is entered on the ground
    nav.enter(Mode.MISSION, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0, True, 0, HOME)
    # Then the mission is active, in its takeoff phase, and the first step targets the waypoint's altitude
    assert nav.mission_state is MissionState.ACTIVE and nav.phase is MissionPhase.TAKEOFF and nav.target is None
    nav.update(8000, 0.008, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0, True, HOME, (47.0, 8.0, 500.0))
    assert nav.target == (0.0, 0.0, -12.0)
    nav.leave_mission()
    assert nav.mission_state is MissionState.PAUSED


def test_mission_in_the_air_flies_to_the_current_item():
    nav = _nav()
    nav.set_mission([_Item(0, 16, 10, 0, -12.0)], 1)
    nav.enter(Mode.MISSION, (0.0, 0.0, -12.0), (0.0, 0.0, 0.0), 0.0, False, 0, HOME)
    assert nav.phase is MissionPhase.ITEM
    nav.update(8000, 0.008, (0.0, 0.0, -12.0), (0.0, 0.0, 0.0), 0.0, False, HOME, (47.0, 8.0, 500.0))
    assert nav.target == (10.0, 0.0, -12.0)


# ----------------------------------------------------------------------------- mission geometry
def test_item_to_local_ned_frames():
    origin = (47.0, 8.0, 500.0)
    home = Home(47.0, 8.0, 510.0, (0.0, 0.0, -10.0))
    assert item_to_local_ned(_Item(0, 16, 1, 2, -3.0, frame=1), origin, home) == (1.0, 2.0, -3.0)
    assert item_to_local_ned(_Item(0, 16, 1, 2, 3.0, frame=2), origin, home) is None       # MAV_FRAME_MISSION
    assert item_to_local_ned(_Item(0, 21, 0, 0, 3.0, frame=3), origin, home) is None       # no position
    assert item_to_local_ned(_Item(0, 16, 1, 2, 3.0, frame=1), None, home) is None         # no origin
    n, e, d = item_to_local_ned(_Item(0, 16, 470000000, 80000000, 5.0, frame=3), origin, home)
    assert abs(n) < 1e-6 and abs(e) < 1e-6 and abs(d - -15.0) < 1e-6                       # 5 m above home
    n, e, d = item_to_local_ned(_Item(0, 16, 470000000, 80000000, 505.0, frame=0), origin, home)
    assert abs(d - -5.0) < 1e-6                                                            # AMSL


def test_no_takeoff_detected_on_the_ground_after_landing_away_from_home():
    # Given a vehicle that landed where its estimate reads 0.6 m above home (another landing site, or the
    # altitude estimate drifted during the flight: bug-trap rehearsal seed 3 sat armed for 67 s after touchdown)
    ld = LandDetector(build_registry())
    on_ground = dict(pos_ned_m=(30.0, 40.0, -0.6), home_ned_m=(0.0, 0.0, 0.0))
    events = [ld.update(t_us, False, _ld_input(**on_ground, vel_ned_m_s=(0.0, 0.0, 0.02)))
              for t_us in range(0, 1_024_000 + 8_000, 8_000)]
    assert events[-1] is LandEvent.LANDED
    # When it sits there, landed, motors at idle, still armed in an auto mode
    sitting = _ld_input(**on_ground, vel_ned_m_s=(0.0, 0.0, 0.01), thrust_norm=0.0)
    # Then no takeoff is detected (before the fix: at once, alt 0.6 m above home)
    assert all(ld.update(1_000_000 + k * 8_000, True, sitting) is LandEvent.NONE for k in range(250))
    # and a real climb from there (0.4 m up at 0.5 m/s) is a takeoff
    climbing = _ld_input(pos_ned_m=(30.0, 40.0, -1.0), home_ned_m=(0.0, 0.0, 0.0), vel_ned_m_s=(0.0, 0.0, -0.5))
    assert ld.update(3_000_000, True, climbing) is LandEvent.TAKEOFF
