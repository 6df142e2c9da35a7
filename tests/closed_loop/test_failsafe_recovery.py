"""Closed-loop failsafes that end: data-link loss Return, geofence breach Land, battery Return; each lands,
disarms and is armable again (PX4: nothing latched after the disarm); a crash is cleared by arming upright.

In-process (no sockets) on the EKF; link liveness is handed to the stack as the shell would
(:class:`~autopilot.stack_io.LinkState`); judged on the simulator's truth.
"""
import math

from autopilot.frames import ned_to_lla
from autopilot.modes.mode_table import Mode
from autopilot.param_table import build_registry
from autopilot.stack_io import Arm, LinkState, Reposition, Takeoff
from sitl.lockstep import SimConfig
from sitl.vehicle import make_vehicle

OK = 0


def _airborne(seed=11, alt=10.0, north_m=0.0, **params):
    """Take off to ``alt`` m (a GCS link alive), then fly ``north_m`` north; returns (vehicle, texts, params)."""
    cfg = SimConfig(seed=seed)
    p = build_registry({"MIS_TAKEOFF_ALT": alt, **params})
    veh = make_vehicle(cfg, p, truth_control=False)
    texts = []
    veh.stack.set_link_state(LinkState(False, True))
    veh.run_for(6.0, on_status=lambda s: texts.extend(e.text for e in s.events))
    assert veh.command(Arm()).result == OK, veh.status.prearm_reason
    assert veh.command(Takeoff()).result == OK
    veh.run_for(12.0, on_status=lambda s: texts.extend(e.text for e in s.events))
    if north_m:
        lat, lon, _ = ned_to_lla(north_m, 0.0, 0.0, *cfg.home_lla)
        assert veh.command(Reposition(lat, lon, cfg.home_lla[2] + alt)).result == OK
        _until(veh, texts, lambda s: math.hypot(veh.sim.x[0] - north_m, veh.sim.x[1]) < 1.0, 30.0)
    return veh, texts, p


def _until(veh, texts, cond, timeout_s, step_s=0.1):
    """Fly until ``cond(status)``; returns the sim time it took, s (None: timed out)."""
    t0 = veh.t_us
    while veh.t_us - t0 < timeout_s * 1e6:
        veh.run_for(step_s, on_status=lambda s: texts.extend(e.text for e in s.events))
        if cond(veh.status):
            return (veh.t_us - t0) / 1e6
    return None


def test_data_link_loss_returns_lands_at_home_and_is_armable_again_after_the_reconnect():
    # Given NAV_DLL_ACT 2 (Return), flying 20 m north of home at 10 m
    veh, texts, _ = _airborne(north_m=20.0, NAV_DLL_ACT=2, COM_FAIL_ACT_T=1.0)
    # When the ground station's link times out
    veh.stack.set_link_state(LinkState(True, True))
    t_rtl = _until(veh, texts, lambda s: s.mode == Mode.RTL, 5.0, 0.05)
    # Then Hold for COM_FAIL_ACT_T, then Return; it lands at home and disarms by itself
    assert t_rtl is not None and 0.9 <= t_rtl <= 1.3, t_rtl
    assert "Failsafe activated: entering Hold for 1 seconds" in texts
    assert "Failsafe activated: Return (data link lost)" in texts
    assert _until(veh, texts, lambda s: not s.armed, 90.0) is not None
    assert math.hypot(veh.sim.x[0], veh.sim.x[1]) < 1.5 and veh.sim.on_ground and not veh.sim.crashed
    st = veh.status
    assert st.mode == Mode.HOLD and st.failsafe is None
    # While the link is lost arming is refused for that reason (not a latched failsafe)
    veh.run_for(0.2)
    assert veh.command(Arm()).result != OK
    assert veh.status.prearm_reason == "no connection to the ground control station"
    # When the link comes back, Then arming is accepted within 1 s (real PX4: 0.6 s)
    veh.stack.set_link_state(LinkState(False, True))
    t_arm = None
    for k in range(10):
        veh.run_for(0.1)
        if veh.command(Arm()).result == OK:
            t_arm = 0.1 * (k + 1)
            break
    assert t_arm is not None and t_arm <= 1.0
    assert veh.status.armed and veh.status.mode == Mode.HOLD


def test_geofence_breach_lands_then_the_vehicle_arms_again():
    # Given a 10 m fence cylinder with GF_ACTION 5 (Land)
    veh, texts, _ = _airborne(seed=12, GF_MAX_HOR_DIST=10.0, GF_ACTION=5, COM_FAIL_ACT_T=1.0)
    cfg_home = veh.status.home
    lat, lon, _ = ned_to_lla(25.0, 0.0, 0.0, *veh.status.origin_lla)
    assert veh.command(Reposition(lat, lon, cfg_home.alt_amsl_m + 10.0)).result == OK
    # When it flies out of the fence, Then it holds for the delay and lands outside
    assert _until(veh, texts, lambda s: s.mode == Mode.LAND, 20.0) is not None
    # the breach is predicted from the stop point (GF_PREDICT): it brakes before the 10 m cylinder, never 2 m past it
    assert 5.0 < math.hypot(veh.sim.x[0], veh.sim.x[1]) < 12.0
    assert any(t.startswith("Failsafe activated: Land (geofence)") for t in texts)
    assert _until(veh, texts, lambda s: not s.armed, 60.0) is not None
    assert veh.sim.on_ground and not veh.sim.crashed
    # Then nothing is latched: it arms again (home moves to here)
    veh.run_for(0.5)
    assert veh.status.failsafe is None
    assert veh.command(Arm()).result == OK, veh.status.prearm_reason


def test_battery_critical_returns_and_a_low_level_only_warns():
    # Given COM_LOW_BAT_ACT 3 and a vehicle 15 m from home
    veh, texts, p = _airborne(seed=13, north_m=15.0, COM_LOW_BAT_ACT=3, COM_FAIL_ACT_T=0.0)
    # When the charge drops below the low threshold (PX4's voltage-based estimate: empty/full cell voltages
    # 4.0 / 4.4 V put the simulator's full pack, 4.2 V per cell and sagging, just below half)
    p.set("BAT_LOW_THR", 0.5)
    p.set("BAT1_V_CHARGED", 4.4)
    p.set("BAT1_V_EMPTY", 4.0)
    assert _until(veh, texts, lambda s: s.battery_warning == 1, 20.0) is not None
    veh.run_for(1.0, on_status=lambda s: texts.extend(e.text for e in s.events))
    # Then a warning only
    assert "Low battery level, return advised" in texts and veh.status.mode == Mode.HOLD
    # When it drops below the critical threshold: Return, land at home
    p.set("BAT_CRIT_THR", 0.5)
    assert _until(veh, texts, lambda s: s.mode == Mode.RTL, 2.0) is not None
    assert _until(veh, texts, lambda s: not s.armed, 90.0) is not None
    assert math.hypot(veh.sim.x[0], veh.sim.x[1]) < 1.5
    # Then the mode is the user's again and the arming refusal is the battery itself
    assert veh.status.mode == Mode.HOLD and veh.status.failsafe is None
    veh.run_for(0.2)
    assert veh.status.prearm_reason == "battery critical"
