"""Closed-loop geofence on the EKF: the breach prediction stops the vehicle at the fence, judged on sim truth.

In-process (no sockets): the fence reaches the stack as :class:`~autopilot.stack_io.SetFence` (what the MAVLink
link sends after a fence upload), a goto is a :class:`~autopilot.stack_io.Reposition` (MAVSDK's goto_location).
"""
import math

from autopilot.frames import ned_to_lla
from autopilot.mavlink.mission_protocol import MissionItem
from autopilot.mav_enums import MavResult
from autopilot.modes.failsafe import FailsafeReason
from autopilot.modes.mode_table import Mode
from autopilot.param_table import build_registry
from autopilot.stack_io import Arm, Reposition, SetFence, Takeoff
from sitl.lockstep import SimConfig
from sitl.vehicle import make_vehicle

GF_TEXT = "Geofence violation: approaching or outside geofence"


def _item(seq, cmd, p1, n, e, home):
    lat, lon, _ = ned_to_lla(n, e, 0.0, *home)
    return MissionItem(seq, 0, cmd, 0, 1, p1, 0.0, 0.0, 0.0, int(round(lat * 1e7)), int(round(lon * 1e7)), 0.0,
                       mission_type=1)


def _airborne(fence_fn, seed=3, **params):
    """A vehicle with the fence ``fence_fn(home_lla)`` loaded, hovering at 10 m over home; and its texts."""
    p = build_registry({"MIS_TAKEOFF_ALT": 10.0, **params})
    cfg = SimConfig(seed=seed)
    veh = make_vehicle(cfg, p, truth_control=False)
    texts = []
    veh.collect = lambda s: texts.extend(e.text for e in s.events)
    assert veh.command(SetFence(fence_fn(cfg.home_lla), 1)).result == MavResult.ACCEPTED
    veh.run_for(6.0, on_status=veh.collect)
    assert veh.command(Arm()).result == MavResult.ACCEPTED, veh.status.prearm_reason
    veh.command(Takeoff())
    veh.run_for(12.0, on_status=veh.collect)
    return veh, cfg.home_lla, texts


def _goto(veh, home, n, e, sim_s, depth_fn):
    """Goto (n, e) at 10 m; fly ``sim_s``; return (depth when the action fired, deepest depth, final depth)."""
    lat, lon, _ = ned_to_lla(n, e, 0.0, *home)
    assert veh.command(Reposition(lat, lon, home[2] + 10.0)).result == MavResult.ACCEPTED
    fired, deepest = None, -math.inf
    for _ in range(int(sim_s / 0.1)):
        veh.run_for(0.1, on_status=veh.collect)
        d = depth_fn(veh.sim.x[0], veh.sim.x[1])
        deepest = max(deepest, d)
        if fired is None and veh.status.geofence_breached:
            fired = d
    return fired, deepest, depth_fn(veh.sim.x[0], veh.sim.x[1])


def test_goto_through_an_exclusion_circle_holds_before_it():
    # Given an exclusion circle of 5 m radius centred 30 m north of home, GF_ACTION = 2 (Hold)
    veh, home, texts = _airborne(lambda h: (_item(0, 5004, 5.0, 30.0, 0.0, h),), GF_ACTION=2)
    depth = lambda n, e: 5.0 - math.hypot(n - 30.0, e)            # noqa: E731  (> 0: inside the circle)
    # When a goto 60 m north would fly straight through it
    fired, deepest, final = _goto(veh, home, 60.0, 0.0, 25.0, depth)
    # Then the action fires before the boundary (predicted from the braking distance), the vehicle stops within
    # 2 m of the boundary and never enters deeper than PX4's 2 m; it holds, and the failsafe is released at rest
    assert fired is not None and fired < 0.0, fired
    assert -2.0 <= deepest <= 2.0, deepest
    assert final < 0.5, final
    st = veh.status
    # (PX4's state machine keeps the geofence action until the user takes over: the goto below)
    assert st.mode == Mode.HOLD and st.failsafe in (None, FailsafeReason.GEOFENCE)   # stopped on the boundary (final < 0.5)
    assert GF_TEXT in texts and any(t.startswith("Failsafe activated") and "geofence" in t for t in texts)
    # And a goto away from the circle is flown (the breach does not latch)
    _, _, back = _goto(veh, home, 0.0, 0.0, 15.0, lambda n, e: math.hypot(n, e))
    assert back < 1.0, back


def test_goto_out_of_an_inclusion_square_holds_at_its_edge():
    # Given an inclusion square of 40 m around home, GF_ACTION = 2 (Hold)
    square = ((-20.0, -20.0), (20.0, -20.0), (20.0, 20.0), (-20.0, 20.0))
    veh, home, texts = _airborne(lambda h: tuple(_item(i, 5001, 4.0, n, e, h) for i, (n, e) in enumerate(square)),
                                 GF_ACTION=2)
    # When a goto leads 25 m past its north edge
    fired, deepest, final = _goto(veh, home, 45.0, 0.0, 25.0, lambda n, e: n - 20.0)
    # Then the vehicle brakes in front of the edge and never ends up more than 2 m outside
    assert fired is not None and fired < 0.0, fired
    assert -2.0 <= deepest <= 2.0, deepest
    assert final < 0.5 and veh.status.mode == Mode.HOLD
    assert GF_TEXT in texts


def test_arming_inside_an_exclusion_area_is_denied():
    # Given a vehicle on the ground inside an exclusion circle (and GF_ACTION = 2)
    p = build_registry({"GF_ACTION": 2})
    cfg = SimConfig(seed=4)
    veh = make_vehicle(cfg, p, truth_control=False)
    veh.command(SetFence((_item(0, 5004, 10.0, 3.0, 0.0, cfg.home_lla),), 1))
    veh.run_for(6.0)
    # When it is asked to arm, Then it refuses and says why
    r = veh.command(Arm())
    assert r.result == MavResult.DENIED
    assert r.text == "Arming denied: inside a geofence exclusion area"
    assert veh.status.geofence_breached and not veh.status.prearm_ok
    # And once the fence is cleared it arms, even right behind the upload (before the next control tick)
    veh.command(SetFence((), 2))
    assert veh.command(Arm()).result == MavResult.ACCEPTED
