"""Home is known before the vehicle says it is armable (PX4 v1.15: the first home is set as the position
becomes valid; MAVSDK's ``telemetry.home()`` is NaN until a HOME_POSITION has arrived).

The e2e failsafe flight (``tests/e2e/test_link_loss_return_rearm_and_reboot``) waited only for
``is_armable``, armed, took off, read ``telemetry.home()`` and sent ``goto_location(home + 20 m north)``.
The stack used to set its first home 3 s after the position became valid while the pre-arm checks
passed earlier: a client that armed in that window had no HOME_POSITION yet, MAVSDK sent the goto with
NaN coordinates (COMMAND_INT x = y = INT32_MIN) and it was DENIED ("Reposition: invalid position").
In PX4's recording (``flow1_boot_params_api.tlog``) HOME_POSITION arrives 3 s before SYS_STATUS reports
the pre-arm checks passed.

Sans-I/O, in-process, on the EKF with sensor noise (``truth_control=False``), fake clocks, polled every tick.
"""
from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import common as M

from autopilot.mavlink.vehicle_link import MavlinkVehicle
from autopilot.param_table import build_registry
from sitl.lockstep import SimConfig
from sitl.vehicle import make_vehicle

PEER = ("api", ("127.0.0.1", 40000))
INT32_MIN = -2 ** 31


def _stamp(msg):
    msg._header = M.MAVLink_header(msg.id, 0, 0, 0, 0, 245, 190)      # MAVSDK's identity
    return msg


def _degE7(deg: float) -> int:
    """MAVSDK's encoding of a latitude/longitude, deg -> degE7 (NaN: INT32_MIN on x86, as observed)."""
    return INT32_MIN if deg != deg else int(round(deg * 1e7))


def _tick(veh, v, seen):
    v.on_status(veh.tick())
    for o in v.poll(veh.t_us, veh.t_us / 1e6):
        if o.peer in (None, "api"):
            seen.append(o.msg)


def _armable(msgs) -> bool:
    return any(m.get_type() == "SYS_STATUS" and m.onboard_control_sensors_health & M.MAV_SYS_STATUS_PREARM_CHECK
               for m in msgs)


@pytest.mark.parametrize("seed", [1, 5])
def test_home_position_is_sent_before_the_first_armable_sys_status(seed):
    params = build_registry()
    veh = make_vehicle(SimConfig(seed=seed), params, truth_control=False)
    v = MavlinkVehicle(veh.stack, params, 1, 1, 13)
    seen: list = []
    t_home = t_armable = None
    while veh.t_us < 20_000_000 and t_armable is None:
        n = len(seen)
        _tick(veh, v, seen)
        new = seen[n:]
        if t_home is None and any(m.get_type() == "HOME_POSITION" for m in new):
            t_home = veh.t_us
        if _armable(new):
            t_armable = veh.t_us
    print(f"\nseed {seed}: first HOME_POSITION at {t_home and t_home / 1e6} s, first armable SYS_STATUS at "
          f"{t_armable and t_armable / 1e6} s")
    assert t_armable is not None, veh.status.prearm_reason
    assert t_home is not None and t_home <= t_armable


def test_goto_from_home_right_after_armable_is_accepted():
    # Given a MAVSDK-like client that arms on the first armable SYS_STATUS, takes off and at once reads home
    params = build_registry({"MIS_TAKEOFF_ALT": 10.0})
    veh = make_vehicle(SimConfig(seed=3), params, truth_control=False)
    v = MavlinkVehicle(veh.stack, params, 1, 1, 13)
    seen: list = []
    while veh.t_us < 20_000_000 and not _armable(seen):
        _tick(veh, v, seen)
    assert _armable(seen), veh.status.prearm_reason
    wall = veh.t_us / 1e6

    def command(cmd, *p):
        p = list(p) + [math.nan] * (7 - len(p))
        out = v.handle(_stamp(M.MAVLink_command_long_message(1, 1, cmd, 0, *p)), veh.t_us, wall, PEER, "api")
        (ack,) = [o.msg for o in out if o.msg.get_type() == "COMMAND_ACK"]
        return ack.result

    assert command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
    assert command(M.MAV_CMD_NAV_TAKEOFF) == M.MAV_RESULT_ACCEPTED
    homes = [m for m in seen if m.get_type() == "HOME_POSITION"]
    lat = homes[-1].latitude * 1e-7 if homes else math.nan
    lon = homes[-1].longitude * 1e-7 if homes else math.nan
    alt = homes[-1].altitude * 1e-3 if homes else math.nan
    for _ in range(int(14.0 / 0.004)):                  # the test's 14 s of climb
        _tick(veh, v, seen)
    # When it sends goto_location(home + 20 m north, home + 10 m) as MAVSDK does (COMMAND_INT DO_REPOSITION)
    goto = _stamp(M.MAVLink_command_int_message(1, 1, M.MAV_FRAME_GLOBAL, M.MAV_CMD_DO_REPOSITION, 0, 0,
                                                math.nan, 1.0, math.nan, 0.0,
                                                _degE7(lat + 20.0 / 111_320.0), _degE7(lon), alt + 10.0))
    out = v.handle(goto, veh.t_us, veh.t_us / 1e6, PEER, "api")
    (ack,) = [o.msg for o in out if o.msg.get_type() == "COMMAND_ACK"]
    # Then it is accepted and flown: the vehicle ends within 2 m of the target (ground truth)
    texts = [o.msg.text for o in out if o.msg.get_type() == "STATUSTEXT"]
    assert ack.result == M.MAV_RESULT_ACCEPTED, (ack.result, texts, f"{len(homes)} HOME_POSITION before the goto")
    for _ in range(int(15.0 / 0.004)):
        _tick(veh, v, seen)
    truth = veh.sim.ground_truth()
    dn = (truth.lat_deg - lat) * 111_320.0
    de = (truth.lon_deg - lon) * 111_320.0 * math.cos(math.radians(lat))
    up = truth.alt_amsl_m - alt
    print(f"\nafter the goto: {dn:.2f} m north, {de:.2f} m east of home, {up:.2f} m above")
    assert abs(dn - 20.0) < 2.0 and abs(de) < 2.0 and abs(up - 10.0) < 1.0
