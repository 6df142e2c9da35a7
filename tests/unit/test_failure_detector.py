"""PX4's failure detector (FD_FAIL_R/P and their trigger times) and what the commander does with a critical failure."""
import math

import pytest

from autopilot.modes.failure_detector import (CBRK_FLIGHTTERM_KEY, CriticalAction, FailureDetector,
                                              critical_failure_action)

P = {"FD_FAIL_R": 60, "FD_FAIL_P": 60, "FD_FAIL_R_TTRI": 0.3, "FD_FAIL_P_TTRI": 0.3, "COM_LKDOWN_TKO": 3.0,
     "COM_SPOOLUP_TIME": 1.0, "CBRK_FLIGHTTERM": CBRK_FLIGHTTERM_KEY}


def _hold(fd, roll_deg, pitch_deg, t0_us, dur_s, dt_us=4000):
    flags = None
    for k in range(int(dur_s * 1e6 / dt_us) + 1):
        flags = fd.update(t0_us + k * dt_us, math.radians(roll_deg), math.radians(pitch_deg))
    return flags


@pytest.mark.parametrize("axis", ["roll", "pitch"])
def test_beyond_the_limit_for_the_trigger_time_flags(axis):
    # Given the detector at PX4's defaults (60 deg, 0.3 s)
    fd = FailureDetector(P)
    r, p = (61, 0) if axis == "roll" else (0, 61)
    # When the angle is 61 deg for 0.28 s, Then nothing yet
    assert not _hold(fd, r, p, 0, 0.28).critical
    # When it stays beyond for 0.3 s in all, Then the axis flags
    flags = _hold(fd, r, p, 284_000, 0.03)
    assert getattr(flags, axis) and flags.critical


def test_within_the_limit_never_flags_and_the_flag_clears_at_once():
    fd = FailureDetector(P)
    assert not _hold(fd, 59.9, -59.9, 0, 5.0).critical
    assert _hold(fd, -70, 0, 5_000_000, 0.5).roll
    # Given a flagged roll, When the roll is back within the limit, Then the flag clears on that sample
    assert not fd.update(5_504_000, math.radians(10), 0.0).critical


def test_a_short_excursion_restarts_the_timer():
    fd = FailureDetector(P)
    _hold(fd, 80, 0, 0, 0.2)
    fd.update(204_000, 0.0, 0.0)
    assert not _hold(fd, 80, 0, 208_000, 0.2).critical


def test_threshold_zero_disables_and_no_attitude_control_clears():
    fd = FailureDetector(dict(P, FD_FAIL_R=0))
    assert not _hold(fd, 170, 0, 0, 2.0).critical
    fd = FailureDetector(P)
    assert _hold(fd, 0, 90, 0, 1.0).pitch
    assert not fd.update(1_004_000, 0.0, math.radians(90), attitude_control=False).critical


def test_trigger_time_parameter_is_read_live():
    params = dict(P, FD_FAIL_P_TTRI=1.0)
    fd = FailureDetector(params)
    assert not _hold(fd, 0, 75, 0, 0.9).critical
    assert _hold(fd, 0, 75, 904_000, 0.12).pitch


@pytest.mark.parametrize("t_s, cbrk, action", [
    (0.5, CBRK_FLIGHTTERM_KEY, CriticalAction.DISARM),       # lockdown window: COM_LKDOWN_TKO + COM_SPOOLUP_TIME
    (3.9, 0, CriticalAction.DISARM),
    (4.1, 0, CriticalAction.TERMINATE),                       # termination enabled (circuit breaker not set)
    (4.1, CBRK_FLIGHTTERM_KEY, CriticalAction.WARN),          # PX4 default: termination disabled -> warning
])
def test_critical_failure_action_follows_px4_failsafe(t_s, cbrk, action):
    params = dict(P, CBRK_FLIGHTTERM=cbrk)
    assert critical_failure_action(params, int(t_s * 1e6) + 10_000_000, 10_000_000) is action


def test_commander_terminates_on_a_flip_in_flight_from_its_own_attitude():
    # Given a flight stack hovering at 5 m with flight termination enabled (CBRK_FLIGHTTERM 0)
    from autopilot.param_table import build_registry
    from autopilot.stack_io import Arm, Takeoff
    from sitl.lockstep import SimConfig
    from sitl.vehicle import make_vehicle
    params = build_registry({"CBRK_FLIGHTTERM": 0, "MIS_TAKEOFF_ALT": 5.0})
    veh = make_vehicle(SimConfig(seed=3), params, truth_control=True)
    for _ in range(250 * 6):
        veh.tick()
    assert veh.command(Arm()).result == 0 and veh.command(Takeoff()).result == 0
    for _ in range(250 * 10):
        st = veh.tick()
    assert st.armed and not st.landed
    # When the attitude it flies on is upside down for 0.4 s (the simulated vehicle flipped: truth control)
    texts = []
    for _ in range(100):
        x = list(veh.sim.x)
        x[6:10] = [0.0, 1.0, 0.0, 0.0]
        veh.sim.set_state(x)                # the documented write (Simulation's state contract)
        st = veh.tick()
        texts += [e.text for e in st.events]
    # Then the failure detector terminates the flight (disarmed) and says so
    assert not st.armed and st.crashed
    assert any("Critical failure detected: terminate flight" in t for t in texts), texts
