"""The commander block's short paths (issue 15, speed) give exactly what the full computations give.

* :class:`MotorFailureDetector` with ``fast_path`` (the per-motor loop skipped where it is the identity) against
  ``fast_path = False``, on random ESC timelines: healthy runs, dips, dead motors, telemetry drop-outs, silent
  ESCs, NaN and negative commands, arming changes and parameter changes; masks, detection times, the motors
  reported and every hysteresis equal after every update.
* :class:`ManualControlMonitor` (parameters read once per registry version, an unchanged status kept) against
  the computation it replaced (:func:`_monitor_reference`, session-3 code kept here verbatim).
* :meth:`Geofence.check` (the projection and the ``GF_MAX_*`` reads skipped when nothing changed) against the
  session-3 check (:func:`_geofence_reference`), with plan, origin, home and parameter changes.
* The records built positionally with ``tuple.__new__`` (``Inputs``, ``LandDetectorInput``, ``FailsafeFlags``,
  ``FailsafeState``, ``FlightStatus``) carry every field of their type.
"""
import math
import random

import pytest

from autopilot.control.manual_input import (CENTRED, ManualControlMonitor, ManualControlStatus, Sticks,
                                            mavlink_sticks_accepted, sticks_expected)
from autopilot.frames import ned_to_lla
from autopilot.mavlink.mission_protocol import MissionItem
from autopilot.mav_enums import SEV_CRITICAL, SEV_INFO
from autopilot.messages import EscSample
from autopilot.modes.commander import Inputs
from autopilot.modes.commander_failsafe import CommanderFailsafe
from autopilot.modes.failsafe import Failsafe, FailsafeFlags, FailsafeState
from autopilot.modes.failure_detector import NO_FAILURE, FailureDetector
from autopilot.modes.motor_failure import MotorFailureDetector
from autopilot.modes.geofence import CLEAR, Geofence, GeofenceStatus
from autopilot.modes.land_detector import LandDetector, LandDetectorInput, LandEvent
from autopilot.param_table import build_registry
from autopilot.stack_io import FlightStatus

N = 6


# ----------------------------------------------------------------------------- motor failure detector
def _hyst(fd):
    return [(h.state, h._since_us) for h in fd._under]


@pytest.mark.parametrize("seed", range(10))
def test_motor_detector_fast_path_agrees_with_the_loop(seed):
    rng = random.Random(seed)
    p_fast, p_full = build_registry(), build_registry()
    fast, full = MotorFailureDetector(p_fast), MotorFailureDetector(p_full)
    full.fast_path = False
    calls = [0]
    loop = fast._update_motors

    def counted(*a):
        calls[0] += 1
        return loop(*a)
    fast._update_motors = counted
    t_us, armed, n_updates, steady = 0, True, 0, 0
    currents = [2.4] * N
    cmd = [0.6] * N
    for _segment in range(120):
        kind = rng.random()
        if kind < 0.15:
            armed = not armed
        elif kind < 0.3:
            currents[rng.randrange(N)] = rng.choice((0.0, 0.1, 1e-7, 2.4, 5.0))
        elif kind < 0.4:
            cmd[rng.randrange(N)] = rng.choice((0.0, 0.1, 0.19, 0.6, 1.0, -0.6, -0.0, float("nan")))
        elif kind < 0.5:
            currents = [2.4] * N
            cmd = [0.6] * N
        elif kind < 0.53:
            name, value = rng.choice((("FD_ACT_EN", 0), ("FD_ACT_EN", 1), ("FD_ACT_MOT_THR", 0.5),
                                      ("FD_ACT_MOT_C2T", 6.0), ("FD_ACT_MOT_TOUT", 40)))
            p_fast.set(name, value)
            p_full.set(name, value)
        dropout = rng.random() < 0.1             # telemetry stops for the whole run
        for _ in range(rng.choice((1, 3, 20, 120))):
            t_us += rng.choice((4000, 4000, 8000))
            esc = None if dropout or rng.random() < 0.05 else EscSample(
                t_us, (700.0,) * N, tuple(currents))
            a = fast.update(t_us, armed, esc, tuple(cmd))
            b = full.update(t_us, armed, esc, tuple(cmd))
            n_updates += 1
            assert a == b and fast.mask == full.mask, (seed, t_us)
            assert fast.detected_us == full.detected_us and _hyst(fast) == _hyst(full)
            assert fast.esc_times() == full.esc_times()
            assert full._steady_n < 0 and fast._current == full._current
            steady += fast._steady_n >= 0
            assert fast.newly_failed() == full.newly_failed()
    print(f"seed {seed}: the loop ran in {calls[0]} of {n_updates} updates, steady after {steady}")
    assert calls[0] < n_updates // 2          # the short path was taken
    assert steady > 0                         # the steady path too


@pytest.mark.parametrize("change", [("FD_ACT_MOT_C2T", 6.0), ("FD_ACT_MOT_THR", 0.9), ("FD_ACT_EN", 0)])
def test_motor_detector_steady_path_follows_a_parameter_change(change):
    """The steady path (ESC time as one scalar) is left on a parameter change: healthy at 2.4 A for 0.6 thrust,
    then a change that makes the same telemetry under-current (C2T 6 A) or not checked (THR 0.9, EN 0) while
    one motor dips; the detector agrees with ``fast_path = False`` at every update and flags what it flags."""
    name, value = change
    p_fast, p_full = build_registry({"FD_ACT_MOT_TOUT": 20}), build_registry({"FD_ACT_MOT_TOUT": 20})
    fast, full = MotorFailureDetector(p_fast), MotorFailureDetector(p_full)
    full.fast_path = False
    t_us, steady, masks = 0, 0, set()
    for k in range(200):
        t_us += 4000
        if k == 50:
            p_fast.set(name, value)
            p_full.set(name, value)
        cur = (2.4,) * N if k < 120 else (2.4,) * (N - 1) + (1.0,)
        esc = None if k % 3 == 1 else EscSample(t_us, (700.0,) * N, cur)
        a = fast.update(t_us, True, esc, (0.6,) * N)
        assert a == full.update(t_us, True, esc, (0.6,) * N) and fast.esc_times() == full.esc_times(), k
        assert _hyst(fast) == _hyst(full) and fast.detected_us == full.detected_us, k
        steady += fast._steady_n >= 0
        masks.add(a)
    assert steady > 20
    assert masks == ({0, 63} if name == "FD_ACT_MOT_C2T" else {0})


def test_the_inline_prearm_pass_agrees_with_prearm_check():
    """``Commander.update`` takes the pre-arm result (True, "") without the call when every check passes on its
    passing side; on random inputs (each check failing now and then, crashed upright or tilted, manual modes,
    the parameters that excuse a check on and off) the result equals ``prearm_check``'s."""
    from autopilot.modes.commander import Commander
    from autopilot.modes.mode_table import Mode
    from autopilot.modes.navigator import Navigator
    rng = random.Random(5)
    p = build_registry()
    cmd = Commander(p, Navigator(p))
    from autopilot.modes.geofence import Violation
    breached = GeofenceStatus(breached=True, violation=Violation.INSIDE_EXCLUSION)
    inline = 0
    for k in range(3000):
        if k % 50 == 0:
            p.set("COM_ARM_WO_GPS", rng.choice((0, 1)))
            p.set("GF_ACTION", rng.choice((0, 1)))
            p.set("NAV_DLL_ACT", rng.choice((0, 2)))
        ok = [rng.random() > 0.08 for _ in range(11)]
        inp = Inputs((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0, 0.5, 0.5, ok[0], ok[1], ok[2], ok[3],
                     ok[4], (47.0, 8.0, 500.0), battery_warning=0 if ok[5] else rng.choice((1, 2, 3)),
                     gcs_link_lost=not ok[6], geofence=rng.choice((None, CLEAR)) if ok[7] else breached,
                     tilt_rad=rng.choice((0.1, 1.5)), manual_control_lost=not ok[8],
                     gps_check_fail_flags=0 if ok[9] else 4)
        cmd.crashed = not ok[10]
        cmd.mode = rng.choice((Mode.HOLD, Mode.POSCTL, Mode.STABILIZED, Mode.MISSION))
        expect = cmd.prearm_check(inp)             # (the mode of the pass's pre-arm checks: its failsafe may fly another)
        cmd.update(k * 8000, inp, False)
        assert (cmd.prearm_ok, cmd.prearm_reason) == expect, (k, inp, cmd.crashed, cmd.mode)
        inline += expect == (True, "")
    assert 300 < inline < 2900


# ----------------------------------------------------------------------------- manual-control monitor
class _MonitorReference(ManualControlMonitor):
    """The session-3 ``ManualControlMonitor.update``, verbatim."""

    def update(self, t_us, manual, manual_t_us, armed, params):
        mode = params["COM_RC_IN_MODE"]
        expected = sticks_expected(mode)
        present = (expected and mavlink_sticks_accepted(mode) and manual is not None
                   and t_us - manual_t_us <= params["COM_RC_LOSS_T"] * 1e6)
        lost = not present
        texts = []
        if lost and expected and not self._was_lost and self._last_valid_us is not None:
            texts.append((SEV_CRITICAL, "Manual control lost"))
        elif present and self._was_lost and self._last_valid_us is not None:
            texts.append((SEV_INFO, f"Manual control regained after {(t_us - self._last_valid_us) * 1e-6:.1f} s"))
        if present:
            self._last_valid_us = t_us
        if not lost:
            self._lost_at_arming = False
        if (armed and not self._was_armed) or not armed:
            self._lost_at_arming = lost
        self._was_armed = armed
        self._was_lost = lost
        sticks = Sticks.from_manual(*manual) if present else CENTRED
        self.status = ManualControlStatus(expected, present, lost,
                                          expected and armed and lost and not self._lost_at_arming, sticks)
        return texts


@pytest.mark.parametrize("seed", range(8))
def test_manual_monitor_agrees_with_the_full_computation(seed):
    rng = random.Random(seed)
    p_fast, p_ref = build_registry(), build_registry()
    plain = {"COM_RC_IN_MODE": 1, "COM_RC_LOSS_T": 0.5}          # a mapping without a version: read each time
    fast, ref = ManualControlMonitor(), _MonitorReference()
    fast_plain, ref_plain = ManualControlMonitor(), _MonitorReference()
    t_us, armed, manual, manual_t = 0, False, None, -1
    for _segment in range(150):
        kind = rng.random()
        if kind < 0.2:
            armed = not armed
        elif kind < 0.5:
            manual = (rng.uniform(-1, 1), rng.uniform(-1, 1), rng.random(), rng.uniform(-1, 1))
            manual_t = t_us
        elif kind < 0.55:
            mode, loss = rng.choice((0, 1, 2, 3, 4)), rng.choice((0.1, 0.5, 2.0))
            for p in (p_fast, p_ref):
                p.set("COM_RC_IN_MODE", mode)
                p.set("COM_RC_LOSS_T", loss)
            plain.update(COM_RC_IN_MODE=mode, COM_RC_LOSS_T=loss)
        for _ in range(rng.choice((1, 5, 50, 300))):
            t_us += 4000
            if manual is not None and rng.random() < 0.3:      # the same sticks again, a new tuple
                manual, manual_t = tuple(manual), t_us
            assert fast.update(t_us, manual, manual_t, armed, p_fast) == ref.update(t_us, manual, manual_t, armed,
                                                                                    p_ref)
            assert fast.status == ref.status, (seed, t_us)
            assert fast_plain.update(t_us, manual, manual_t, armed, plain) == ref_plain.update(t_us, manual, manual_t,
                                                                                               armed, plain)
            assert fast_plain.status == ref_plain.status


# ----------------------------------------------------------------------------- geofence check
ORIGIN = (47.397742, 8.545594, 488.0)


def _geofence_reference(gf, pos, vel, home, origin):
    """The session-3 ``Geofence.check``, verbatim (on the fence's own state)."""
    gf._project(origin)
    p = gf.p
    if not gf.areas and home is None:
        gf._triggered = False
        return CLEAR
    if not gf.areas and not (p["GF_MAX_HOR_DIST"] > 0 or p["GF_MAX_VER_DIST"] > 0):
        gf._triggered = False
        return CLEAR
    now = gf.violation_at(pos, home)
    tp = tuple(pos)
    ahead = None
    if int(p["GF_PREDICT"]):
        tp = gf.test_point(pos, vel)
        ahead = gf.violation_at(tp, home)
    triggered = now is not None or ahead is not None
    rising = triggered and not gf._triggered
    gf._triggered = triggered
    return GeofenceStatus(now is not None, ahead is not None, now if now is not None else ahead, rising, tp)


def _circle(radius_m, n_m, inclusion=True):
    lat, lon, _ = ned_to_lla(n_m, 0.0, 0.0, *ORIGIN)
    return [MissionItem(0, 0, 5003 if inclusion else 5004, 0, 1, radius_m, 0.0, 0.0, 0.0, int(round(lat * 1e7)),
                        int(round(lon * 1e7)), 0.0, mission_type=1)]


@pytest.mark.parametrize("seed", range(6))
def test_geofence_check_agrees_with_the_full_check(seed):
    rng = random.Random(seed)
    p_fast, p_ref = build_registry(), build_registry()
    fast, ref = Geofence(p_fast), Geofence(p_ref)
    origin, home, pos = ORIGIN, None, (0.0, 0.0, 0.0)
    for _segment in range(120):
        kind = rng.random()
        if kind < 0.1:
            plan = rng.choice(([], _circle(30.0, 0.0), _circle(10.0, 40.0, inclusion=False)))
            fast.set_plan(plan, 2)
            ref.set_plan(plan, 2)
        elif kind < 0.2:
            origin = rng.choice((None, ORIGIN, tuple(ORIGIN), (47.3978, 8.5456, 490.0)))
        elif kind < 0.3:
            home = rng.choice((None, (0.0, 0.0, 0.0), (5.0, -3.0, -1.0)))
        elif kind < 0.35:
            name, value = rng.choice((("GF_MAX_HOR_DIST", 0.0), ("GF_MAX_HOR_DIST", 25.0), ("GF_MAX_VER_DIST", 0.0),
                                      ("GF_MAX_VER_DIST", 15.0), ("GF_PREDICT", 0), ("GF_PREDICT", 1)))
            p_fast.set(name, value)
            p_ref.set(name, value)
        vel = (rng.uniform(-6, 6), rng.uniform(-6, 6), rng.uniform(-3, 3))
        for _ in range(rng.choice((1, 5, 40))):
            pos = (pos[0] + vel[0] * 0.1, pos[1] + vel[1] * 0.1, max(-40.0, min(0.0, pos[2] + vel[2] * 0.1)))
            if abs(pos[0]) > 60 or abs(pos[1]) > 60:
                pos = (0.0, 0.0, pos[2])
            a = fast.check(pos, vel, home, origin)
            b = _geofence_reference(ref, pos, vel, home, origin)
            assert a == b and fast.areas == ref.areas, (seed, pos)


# ----------------------------------------------------------------------------- positional records
def test_positional_records_carry_every_field(monkeypatch):
    from autopilot.modes.commander import Commander
    from autopilot.modes.failsafe import Failsafe
    from autopilot.modes.land_detector import LandDetector
    from autopilot.stack_io import Arm
    from sitl.lockstep import SimConfig
    from sitl.vehicle import make_vehicle
    seen = {}
    spied = {Commander: Commander.update, LandDetector: LandDetector.update, Failsafe: Failsafe.update}

    def cmd_spy(self, t_us, inp, descending):
        seen["inputs"] = inp
        return spied[Commander](self, t_us, inp, descending)

    def ld_spy(self, t_us, landed, inp):
        seen["land"] = inp
        return spied[LandDetector](self, t_us, landed, inp)

    def fs_spy(self, t_us, state, flags, *a):
        seen["state"], seen["flags"] = state, flags
        return spied[Failsafe](self, t_us, state, flags, *a)
    monkeypatch.setattr(Commander, "update", cmd_spy)
    monkeypatch.setattr(LandDetector, "update", ld_spy)
    monkeypatch.setattr(Failsafe, "update", fs_spy)
    veh = make_vehicle(SimConfig(airframe="hexa_x", seed=3, sensor_preset="px4_gazebo"), build_registry())
    veh.run_for(1.0)
    while veh.command(Arm()).result != 0:
        veh.run_for(0.5)
    veh.run_for(0.5)
    st = veh.status
    assert type(st) is FlightStatus and len(st) == len(FlightStatus._fields)
    assert len(st.nav) == len(type(st.nav)._fields) and len(st.sensors) == len(type(st.sensors)._fields)
    assert st.variance is not None and len(st.variance) == len(type(st.variance)._fields)
    assert type(seen["inputs"]) is Inputs and len(seen["inputs"]) == len(Inputs._fields)
    assert type(seen["land"]) is LandDetectorInput and len(seen["land"]) == len(LandDetectorInput._fields)
    assert type(seen["flags"]) is FailsafeFlags and len(seen["flags"]) == len(FailsafeFlags._fields)
    assert type(seen["state"]) is FailsafeState and len(seen["state"]) == len(FailsafeState._fields)
    assert st.armed and math.isfinite(st.thrust_norm)


def _fd_state(fd):
    return (fd._roll.state, fd._roll._since_us, fd._pitch.state, fd._pitch._since_us, fd.flags)


@pytest.mark.parametrize("seed", range(4))
def test_an_idle_attitude_detector_within_limits_changes_nothing(seed):
    """The commander's skip of FailureDetector.update (idle, both angles within the limits) is what update does."""
    rng = random.Random(seed)
    p = build_registry()
    fd = FailureDetector(p)
    t_us, skips = 0, 0
    for _ in range(3000):
        t_us += rng.choice((4000, 8000, 200_000))
        if rng.random() < 0.01:
            p.set("FD_FAIL_R", rng.choice((0, 30, 60)))
        roll = rng.choice((0.0, 0.3, 1.2, -1.2, float("nan"))) if rng.random() < 0.2 else rng.uniform(-0.5, 0.5)
        pitch = rng.choice((0.0, 1.1, -1.3)) if rng.random() < 0.1 else rng.uniform(-0.5, 0.5)
        lim = fd._limits
        skip = (fd.idle and abs(roll) <= lim[0] and abs(pitch) <= lim[1] and fd._limits_version is not None
                and fd._limits_version == p.version)
        before = _fd_state(fd)
        flags = fd.update(t_us, roll, pitch, rng.random() > 0.05)
        if skip:
            skips += 1
            assert flags is NO_FAILURE and _fd_state(fd) == before
        assert fd.idle == (flags is NO_FAILURE and fd._roll._since_us is None and fd._pitch._since_us is None)
    assert skips > 1000


def test_the_land_detector_without_a_descent_wish_in_flight_only_clears_its_stages():
    """The commander's skip of LandDetector.update (flying, not descending, no stage active) is what update does:
    NONE and every stage off."""
    rng = random.Random(1)
    ld = LandDetector(build_registry())
    descending_low = LandDetectorInput((0.0, 0.0, -1.0), (0.0, 0.0, 0.05), (0.0, 0.0, 0.0), 0.15, 0.5, True,
                                       (0.0, 0.0, 0.0), True)
    for k in range(2000):
        ld.clear()
        for j in range(rng.choice((0, 10, 50))):                # ground contact on (or pending) before it
            ld.update(k * 1_000_000 + j * 8000, False, descending_low)
        if ld.active:
            continue                                            # (the commander calls update then)
        inp = LandDetectorInput((0.0, 0.0, rng.uniform(-0.2, 0.0)), (rng.uniform(-0.1, 0.1), 0.0,
                                rng.uniform(-0.2, 0.2)), (0.0, 0.0, 0.0), rng.uniform(0.0, 0.6), 0.5, False,
                                (0.0, 0.0, 0.0), rng.random() < 0.5, rng.random() < 0.5)
        assert ld.update(k * 1_000_000 + 600_000, False, inp) is LandEvent.NONE
        assert not ld.ground_contact and not ld.maybe_landed
        assert ld._contact._since_us is None and ld._maybe._since_us is None and ld._landed._since_us is None


def test_the_failsafe_key_slices_name_the_fields_it_watches():
    """CommanderFailsafe._run_failsafe keys its repeat on two slices of Inputs: they are these fields."""
    f = Inputs._fields
    assert f[12:15] == ("battery_warning", "gcs_link_lost", "offboard_lost")
    assert f[19:23] == ("manual_control_lost", "sticks_moved", "geofence_breached", "mission_failure")


# ----------------------------------------------------------------------------- the skips over a flight
_SKIP_FLAGS = ((CommanderFailsafe, "fast_repeat"), (Failsafe, "steady_skip"), (MotorFailureDetector, "fast_path"),
               (ManualControlMonitor, "absent_skip"), (Geofence, "idle_skip"), (FailureDetector, "idle_skip"),
               (LandDetector, "flight_skip"))


def _skips(monkeypatch, on: bool) -> None:
    """Every skip-when-unchanged of the commander block on, or off (the full computations)."""
    for cls, flag in _SKIP_FLAGS:
        monkeypatch.setattr(cls, flag, on)


def test_skips_agree_with_the_full_computations_over_a_flight_with_failsafes(monkeypatch):
    """Two vehicles, the same seed and commands: one with the skips (failsafe repeat, failsafe fixed point, motor
    detector short path, manual monitor without sticks), one without; every FlightStatus equal, tick by tick
    (``repr``: floats to the last bit, NaN included).  The flight arms, takes off, flies gotos, loses and regains
    the ground link (NAV_DLL_ACT Return), gets a GF_MAX_HOR_DIST breach (the home cylinder: no repeat), a fence plan for 3 s, has sticks
    for a while and a low battery (COM_LOW_BAT_ACT), and lands."""
    from autopilot.stack_io import Arm, Land, LinkState, ManualControl, Reposition, SetFence, SetMode, Takeoff
    from autopilot.modes.mode_table import Mode
    from sitl.lockstep import SimConfig
    from sitl.vehicle import make_vehicle
    vehicles, registries = [], []
    for _ in range(2):
        p = build_registry({"MIS_TAKEOFF_ALT": 6.0, "NAV_DLL_ACT": 2, "COM_LOW_BAT_ACT": 3})
        registries.append(p)
        vehicles.append(make_vehicle(SimConfig(seed=3), p, truth_control=True))
    fast, full = vehicles
    home = fast.sim.cfg.home_lla
    lat, lon, _ = ned_to_lla(12.0, -5.0, 0.0, *home)
    fence = (MissionItem(0, 0, 5003, 0, 1, 200.0, 0.0, 0.0, 0.0, int(round(home[0] * 1e7)), int(round(home[1] * 1e7)),
                         0.0, mission_type=1),)
    script = {1.0: lambda v, p: v.command(Arm()), 1.1: lambda v, p: v.command(Takeoff()),
              9.0: lambda v, p: v.command(Reposition(lat, lon, home[2] + 8.0, float("nan"))),
              14.0: lambda v, p: v.stack.set_link_state(LinkState(gcs_link_lost=True)),
              19.0: lambda v, p: v.stack.set_link_state(LinkState(gcs_link_lost=False)),
              19.5: lambda v, p: v.command(SetMode(Mode.HOLD)),
              21.0: lambda v, p: p.set("GF_MAX_HOR_DIST", 5.0),
              25.0: lambda v, p: p.set("GF_MAX_HOR_DIST", 0.0),
              25.5: lambda v, p: v.command(SetMode(Mode.HOLD)),
              27.0: lambda v, p: v.command(SetFence(fence, 2)),      # a plan: no idle geofence while it is up
              30.0: lambda v, p: v.command(SetFence((), 3)),
              28.0: lambda v, p: p.set("BAT_LOW_THR", 0.5),
              28.1: lambda v, p: p.set("BAT_CRIT_THR", 0.45),
              33.0: lambda v, p: v.command(Land())}
    checks = {True: 0, False: 0}                # Geofence.check calls with the skips on / off
    check = Geofence.check

    def counted_check(self, *a):
        checks[Geofence.idle_skip] += 1
        return check(self, *a)
    monkeypatch.setattr(Geofence, "check", counted_check)
    period_us = fast.sim.control_period_us
    modes, events = set(), 0
    for k in range(int(45.0 * 1e6 / period_us)):
        t_s = round(k * period_us * 1e-6, 6)
        out = []
        for v, p, skips in ((fast, registries[0], True), (full, registries[1], False)):
            _skips(monkeypatch, skips)         # (the commands too run with the vehicle's own setting)
            if t_s in script:
                script[t_s](v, p)
            if 26.0 <= t_s < 28.0:             # sticks for two seconds, then none (lost)
                v.stack.set_manual(ManualControl(v.sim.t_us, 0.0, 0.0, 0.5, 0.0))
            out.append(v.tick())
        a, b = out
        assert repr(a) == repr(b), (t_s, a, b)
        modes.add(a.mode)
        events += len(a.events)
    n_fast, n_full = checks[True], checks[False]
    print("modes flown", sorted(m.name for m in modes), "events", events, "geofence checks", n_fast, n_full)
    assert 0 < n_fast < n_full / 2
    assert {Mode.TAKEOFF, Mode.HOLD, Mode.RTL} <= modes and events > 5
