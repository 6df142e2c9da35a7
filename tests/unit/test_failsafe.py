"""The failsafe state machine (PX4 commander/failsafe) as tables: condition x action x mode -> mode over time.

Each case feeds :class:`~autopilot.modes.failsafe.Failsafe` a timeline of (time, user mode, armed, flags) and
compares the mode flown, the action and the texts with what PX4's framework does: the COM_FAIL_ACT_T hold
delay, user takeover by a mode switch, the most severe action winning, and the clearing conditions.
"""
import pytest

from autopilot.modes.failsafe import (Failsafe, FailsafeAction, FailsafeFlags, FailsafeReason, FailsafeState,
                                      cylinder_breach, mode_can_run)
from autopilot.modes.failsafe_actions import (ClearCondition, UserTakeover, battery_options, geofence_options,
                                              link_loss_ignored, link_loss_options, offboard_loss_fallback)
from autopilot.modes.mode_table import Mode
from autopilot.param_table import build_registry

A, R = FailsafeAction, FailsafeReason
H, RTL, LAND, MIS, OFF, POS = Mode.HOLD, Mode.RTL, Mode.LAND, Mode.MISSION, Mode.OFFBOARD, Mode.POSCTL


def _run(params, timeline):
    """Feed a timeline; returns [(mode, action, texts)] per row.

    ``timeline`` rows: (t_s, user_mode, armed, flags dict[, user_mode_updated]).
    """
    fs = Failsafe(build_registry(params))
    out = []
    for row in timeline:
        t_s, um, armed, fl = row[:4]
        upd = row[4] if len(row) > 4 else False
        r = fs.update(int(t_s * 1e6), FailsafeState(armed=armed, user_mode=um), FailsafeFlags(**fl), upd)
        out.append((r.mode, r.action, [t for _, t in r.texts]))
    return out


LOST = {"gcs_link_lost": True}
OK = {}


# ----------------------------------------------------------------------------- decoding (exhaustive)
@pytest.mark.parametrize("value, action, clear, takeover", [
    (0, A.NONE, ClearCondition.WHEN_CONDITION_CLEARS, UserTakeover.AUTO),
    (1, A.HOLD, ClearCondition.ON_MODE_CHANGE_OR_DISARM, UserTakeover.AUTO),
    (2, A.RTL, ClearCondition.ON_MODE_CHANGE_OR_DISARM, UserTakeover.AUTO),
    (3, A.LAND, ClearCondition.ON_MODE_CHANGE_OR_DISARM, UserTakeover.AUTO),
    (4, A.NONE, ClearCondition.WHEN_CONDITION_CLEARS, UserTakeover.AUTO),
    (5, A.TERMINATE, ClearCondition.NEVER, UserTakeover.NEVER),
    (6, A.DISARM, ClearCondition.WHEN_CONDITION_CLEARS, UserTakeover.NEVER)])
def test_link_loss_decoding(value, action, clear, takeover):
    o = link_loss_options(value, R.DATA_LINK_LOST)
    assert (o.action, o.clear, o.takeover, o.cause) == (action, clear, takeover, R.DATA_LINK_LOST)


@pytest.mark.parametrize("value, action", [(0, A.NONE), (1, A.WARN), (2, A.HOLD), (3, A.RTL), (4, A.TERMINATE),
                                           (5, A.LAND)])
def test_geofence_decoding(value, action):
    assert geofence_options(value).action is action


@pytest.mark.parametrize("act, levels", [(0, (A.WARN, A.WARN, A.WARN)), (1, (A.WARN, A.RTL, A.RTL)),
                                         (2, (A.WARN, A.LAND, A.LAND)), (3, (A.WARN, A.RTL, A.LAND))])
def test_battery_decoding(act, levels):
    assert battery_options(act, 0).action is A.NONE
    assert tuple(battery_options(act, w).action for w in (1, 2, 3)) == levels


@pytest.mark.parametrize("value, action, mode", [(0, A.FALLBACK_POSCTL, POS), (1, A.FALLBACK_ALTCTL, Mode.ALTCTL),
                                                 (2, A.FALLBACK_STAB, Mode.STABILIZED), (3, A.RTL, RTL),
                                                 (4, A.LAND, LAND), (5, A.HOLD, H), (6, A.TERMINATE, None),
                                                 (7, A.DISARM, None)])
def test_offboard_loss_decoding(value, action, mode):
    assert offboard_loss_fallback(value) == (action, mode)


@pytest.mark.parametrize("mode, mask, ignored", [(MIS, 1, True), (MIS, 2, False), (H, 2, True), (RTL, 2, True),
                                                 (OFF, 4, True), (OFF, 3, False), (POS, 7, False)])
def test_link_loss_exceptions(mode, mask, ignored):
    assert link_loss_ignored(mode, mask) is ignored


def test_mode_requirements_and_the_fence_cylinder():
    assert not mode_can_run(FailsafeFlags(local_position_invalid=True), H)
    assert not mode_can_run(FailsafeFlags(local_position_invalid=True), LAND)     # PX4's Land needs a position
    assert mode_can_run(FailsafeFlags(local_position_invalid=True), Mode.ALTCTL)
    assert not mode_can_run(FailsafeFlags(home_invalid=True), RTL)
    assert not mode_can_run(FailsafeFlags(offboard_lost=True), OFF)
    p = build_registry({"GF_MAX_HOR_DIST": 10.0, "GF_MAX_VER_DIST": 20.0})
    assert [cylinder_breach(pos, (0.0, 0.0, 0.0), p) for pos in ((5, 5, -5), (11, 0, -5), (0, 0, -21))] == \
        [False, True, True]
    assert not cylinder_breach((50, 0, 0), None, p)


# ----------------------------------------------------------------------------- hold delay
def test_data_link_loss_holds_for_the_delay_then_returns():
    # Given NAV_DLL_ACT 2 (Return), COM_FAIL_ACT_T 3 s, flying in MISSION
    # When the link is lost at t=1 s
    rows = _run({"NAV_DLL_ACT": 2, "COM_FAIL_ACT_T": 3.0},
                [(0, MIS, True, OK), (1, MIS, True, LOST), (2, MIS, True, LOST), (3.9, MIS, True, LOST),
                 (4.1, MIS, True, LOST), (5, MIS, True, LOST)])
    # Then Hold for 3 s with PX4's text, then Return
    assert [(m, a) for m, a, _ in rows] == [(MIS, A.NONE), (H, A.HOLD), (H, A.HOLD), (H, A.HOLD), (RTL, A.RTL),
                                            (RTL, A.RTL)]
    assert rows[1][2] == ["Connection to ground station lost", "Failsafe activated: entering Hold for 3 seconds",
                          "Data link lost: Return in 3 seconds"]
    assert rows[4][2] == ["Failsafe activated: Return (data link lost)"]


def test_without_a_delay_the_action_is_immediate():
    rows = _run({"NAV_DLL_ACT": 3, "COM_FAIL_ACT_T": 0.0}, [(0, H, True, OK), (1, H, True, LOST)])
    assert rows[1][:2] == (LAND, A.LAND)


# ----------------------------------------------------------------------------- clearing
@pytest.mark.parametrize("act, mode_after_regain", [(1, H), (2, RTL), (3, LAND)])
def test_link_loss_action_stays_after_the_regain_until_a_mode_change(act, mode_after_regain):
    # Given a data-link loss action being flown (user mode MISSION)
    rows = _run({"NAV_DLL_ACT": act, "COM_FAIL_ACT_T": 0.0},
                [(0, MIS, True, OK), (1, MIS, True, LOST), (2, MIS, True, OK), (3, MIS, True, OK),
                 (4, POS, True, OK, True)])
    # When the link comes back it stays (ON_MODE_CHANGE_OR_DISARM); the user's mode switch ends it
    assert [m for m, _, _ in rows] == [MIS, mode_after_regain, mode_after_regain, mode_after_regain, POS]
    assert rows[2][2] == ["Data link regained"]


def test_disarm_releases_everything_and_a_new_arming_starts_clean():
    # Given a Return after a link loss, the vehicle lands and disarms while the link is still lost
    rows = _run({"NAV_DLL_ACT": 2, "COM_FAIL_ACT_T": 0.0},
                [(0, H, True, OK), (1, H, True, LOST), (2, H, False, LOST), (3, H, False, OK), (4, H, True, OK),
                 (5, H, True, OK)])
    # Then disarmed nothing is selected, and after the reconnect the next arming flies the user's mode
    assert [(m, a) for m, a, _ in rows] == [(H, A.NONE), (RTL, A.RTL), (H, A.NONE), (H, A.NONE), (H, A.NONE),
                                            (H, A.NONE)]


def test_geofence_terminate_does_not_outlive_the_disarm():
    rows = _run({"GF_ACTION": 4}, [(0, H, True, {"geofence_breached": True}), (1, H, False, {}),
                                   (2, H, True, {}), (3, H, True, {})])
    assert [a for _, a, _ in rows] == [A.TERMINATE, A.NONE, A.NONE, A.NONE]


def test_offboard_loss_returns_to_offboard_when_setpoints_resume():
    # Given COM_OBL_RC_ACT 5 (Hold) in OFFBOARD: the mode fallback clears when its condition clears
    rows = _run({"COM_OBL_RC_ACT": 5}, [(0, OFF, True, {"offboard_lost": False}), (1, OFF, True, {}),
                                        (2, OFF, True, {"offboard_lost": False})])
    assert [(m, a) for m, a, _ in rows] == [(OFF, A.NONE), (H, A.HOLD), (OFF, A.NONE)]


@pytest.mark.parametrize("obl, rcl, mode", [(0, 2, RTL), (0, 3, LAND), (0, 1, H), (1, 2, RTL), (3, 0, RTL),
                                            (4, 0, LAND), (5, 2, H)])
def test_offboard_loss_without_sticks_falls_back_as_px4(obl, rcl, mode):
    # Given no manual control (no sticks ever), a Position/Altitude fallback becomes the NAV_RCL_ACT action
    rows = _run({"COM_OBL_RC_ACT": obl, "NAV_RCL_ACT": rcl},
                [(0, OFF, True, {"offboard_lost": False}), (1, OFF, True, {})])
    assert rows[1][0] == mode


def test_offboard_loss_disarm():
    rows = _run({"COM_OBL_RC_ACT": 7}, [(0, OFF, True, {"offboard_lost": False}), (1, OFF, True, {})])
    assert rows[1][1] == A.DISARM


# ----------------------------------------------------------------------------- position loss
@pytest.mark.parametrize("user_mode, pos_fs, mode, action", [
    (H, 0, LAND, A.DESCEND), (MIS, 0, LAND, A.DESCEND), (RTL, 0, LAND, A.DESCEND), (LAND, 0, LAND, A.DESCEND),
    (H, 1, H, A.TERMINATE), (POS, 0, LAND, A.DESCEND)])
def test_position_loss(user_mode, pos_fs, mode, action):
    # Given the local position becomes invalid: Hold/Return/Land cannot run, PX4 descends (or terminates);
    # POSCTL falls back to ALTCTL, which without sticks is the NAV_RCL_ACT Return: also a descent
    rows = _run({"COM_POS_FS_ACT": pos_fs, "COM_FAIL_ACT_T": 5.0},
                [(0, user_mode, True, OK), (1, user_mode, True, {"local_position_invalid": True})])
    assert rows[1][:2] == (mode, action)


def test_position_loss_in_posctl_with_sticks_falls_back_to_altctl():
    sticks = {"manual_control_lost": False}
    rows = _run({}, [(0, POS, True, sticks), (1, POS, True, {**sticks, "local_position_invalid": True})])
    assert rows[1][:2] == (Mode.ALTCTL, A.FALLBACK_ALTCTL)


def test_position_regained_returns_to_the_user_mode():
    rows = _run({}, [(0, MIS, True, {"local_position_invalid": True}), (1, MIS, True, OK)])
    assert [m for m, _, _ in rows] == [LAND, MIS]


def test_disarmed_on_the_ground_a_lost_position_says_nothing():
    # Given the vehicle boots disarmed without a position yet (PX4: no action is selected while disarmed,
    # so no "Failsafe warning" at boot); once armed, a lost position is reported
    rows = _run({}, [(0, H, False, {"local_position_invalid": True}), (1, H, False, {"local_position_invalid": True}),
                     (2, H, False, OK)])
    assert [(a, t) for _, a, t in rows] == [(A.NONE, [])] * 3
    armed = _run({}, [(0, H, True, OK), (1, H, True, {"local_position_invalid": True})])
    assert armed[1][2], "an armed position loss must be reported"


# ----------------------------------------------------------------------------- battery
def test_battery_levels_warn_then_act_and_the_most_severe_wins():
    # Given COM_LOW_BAT_ACT 3 (Return at critical, Land at emergency), no delay
    rows = _run({"COM_LOW_BAT_ACT": 3, "COM_FAIL_ACT_T": 0.0},
                [(0, MIS, True, OK), (1, MIS, True, {"battery_warning": 1}), (2, MIS, True, {"battery_warning": 2}),
                 (3, MIS, True, {"battery_warning": 3})])
    assert [(m, a) for m, a, _ in rows] == [(MIS, A.NONE), (MIS, A.WARN), (RTL, A.RTL), (LAND, A.LAND)]
    assert rows[1][2] == ["Low battery level, return advised"]
    assert rows[2][2] == ["Failsafe activated: Return (critical battery level)"]


def test_battery_level_at_arming_only_warns():
    # Given the battery was already critical at arming (PX4: no failsafe for that level)
    rows = _run({"COM_LOW_BAT_ACT": 2, "COM_FAIL_ACT_T": 0.0},
                [(0, H, False, {"battery_warning": 2}), (1, H, True, {"battery_warning": 2}),
                 (2, H, True, {"battery_warning": 3})])
    assert [a for _, a, _ in rows] == [A.NONE, A.WARN, A.LAND]


def test_priorities_link_loss_return_and_emergency_battery_land():
    rows = _run({"NAV_DLL_ACT": 2, "COM_LOW_BAT_ACT": 3, "COM_FAIL_ACT_T": 0.0},
                [(0, H, True, LOST), (1, H, True, {**LOST, "battery_warning": 3}), (2, H, True, LOST)])
    # Then Land (7) beats Return (6); when the battery action clears, the data-link Return is back
    assert [m for m, _, _ in rows] == [RTL, LAND, RTL]


# ----------------------------------------------------------------------------- user takeover
def test_user_takeover_by_mode_switch_during_the_delay_and_after():
    # Given a Return pending behind a 5 s hold delay
    rows = _run({"NAV_DLL_ACT": 2, "COM_FAIL_ACT_T": 5.0},
                [(0, MIS, True, OK), (1, MIS, True, LOST), (2, POS, True, LOST, True), (10, POS, True, LOST)])
    # When the user switches to POSCTL during the delay: the failsafe becomes a warning, POSCTL is flown
    assert [(m, a) for m, a, _ in rows] == [(MIS, A.NONE), (H, A.HOLD), (POS, A.WARN), (POS, A.WARN)]
    assert "Pilot took over" in rows[2][2]


def test_takeover_is_not_possible_from_a_disarm_or_termination():
    rows = _run({"NAV_DLL_ACT": 6}, [(0, H, True, LOST), (1, POS, True, LOST, True)])
    assert [a for _, a, _ in rows] == [A.DISARM, A.DISARM]


def test_already_returning_or_landing_a_return_is_only_a_warning():
    for um in (RTL, LAND):
        rows = _run({"GF_ACTION": 3, "COM_FAIL_ACT_T": 5.0}, [(0, um, True, {"geofence_breached": True})])
        assert rows[0][:2] == (um, A.WARN)


def test_data_link_loss_ignored_in_land_and_by_the_exceptions():
    assert _run({"NAV_DLL_ACT": 2}, [(0, LAND, True, LOST)])[0][1] == A.NONE
    assert _run({"NAV_DLL_ACT": 2, "COM_DLL_EXCEPT": 1}, [(0, MIS, True, LOST)])[0][1] == A.NONE
    assert _run({"NAV_DLL_ACT": 2, "COM_DLL_EXCEPT": 1}, [(0, H, True, LOST)])[0][1] == A.HOLD   # delay first


def test_manual_control_loss_slot():
    # Given sticks as input (COM_RC_IN_MODE 0) that were present at arming and are then lost
    p = {"COM_RC_IN_MODE": 0, "NAV_RCL_ACT": 3, "COM_FAIL_ACT_T": 0.0}
    rows = _run(p, [(0, POS, True, {"manual_control_lost": False}), (1, POS, True, {"manual_control_lost": True})])
    assert rows[1][:2] == (LAND, A.LAND)
    # Sticks missing already at arming: optional until they appear (PX4), and no check with COM_RC_IN_MODE 4
    assert _run(p, [(0, H, False, {}), (1, H, True, {})])[1][1] == A.NONE
    assert _run({"COM_RC_IN_MODE": 4}, [(0, POS, True, {"manual_control_lost": False}),
                                        (1, H, True, {})])[1][1] == A.NONE


def test_mission_failure_and_links_lost_after_the_mission():
    assert _run({"COM_FAIL_ACT_T": 0.0}, [(0, MIS, True, {"mission_failure": True})])[0][0] == RTL
    fs = Failsafe(build_registry({"COM_FAIL_ACT_T": 0.0, "COM_RC_IN_MODE": 4}))     # no RC configured
    r = fs.update(0, FailsafeState(armed=True, user_mode=MIS, mission_finished=True), FailsafeFlags(**LOST))
    assert r.mode == RTL
