"""Motor failure end to end, in process, flown on the EKF with sensor noise (``px4_gazebo``), judged on truth.

A rotor of the simulated plant stops (:mod:`sitl.faults`; the flight stack is not told).  The flight stack
finds out from its own ESC telemetry (PX4's ``FD_ACT_*`` under-current check), drops the motor from the
allocation (``CA_FAILURE_MODE`` 1, PX4's acceptance-test setup), reports "Motor failure detected" and flies
on the other five.  Targets (issue 11): altitude loss < 1 m (goal 0.5 m), no crash, landing within 2 m of the
commanded point, for each of the six motors at a 10 m hover and during a 5 m/s mission leg, which then
completes (COM_ACT_FAIL_ACT 0) or returns (3).  A quad losing a motor is reported and crashes.

The measured numbers are printed (``pytest -s``); the limits are about twice them.
"""
from __future__ import annotations

import math

import pytest

from autopilot.frames import ned_to_lla
from autopilot.mavlink.mission_protocol import MissionItem
from autopilot.modes.mode_table import Mode
from autopilot.param_table import build_registry
from autopilot.stack_io import Arm, Land, SetMission, SetMode, Takeoff
from sitl.faults import FaultKind, MotorFault
from sitl.lockstep import SimConfig
from sitl.vehicle import make_vehicle

NAN = float("nan")
ALT_M = 10.0
#: PX4's own motor-failure test setup (test_multicopter_control_allocation.cpp), airmode left at 0: the
#: allocator switches to roll/pitch air-mode by itself after a failure
FAILURE_PARAMS = {"SYS_FAILURE_EN": 1, "FD_ACT_EN": 1, "CA_FAILURE_MODE": 1, "MIS_TAKEOFF_ALT": ALT_M}


def _tilt_deg(x) -> float:
    c = 1.0 - 2.0 * (x[7] * x[7] + x[8] * x[8])
    return math.degrees(math.acos(max(-1.0, min(1.0, c))))


def _hover(airframe="hexa_x", seed=3, **overrides):
    """(vehicle, params) hovering at 10 m on the EKF in HOLD, 3 s after the takeoff finished."""
    p = build_registry({**FAILURE_PARAMS, **overrides})
    veh = make_vehicle(SimConfig(airframe=airframe, seed=seed), p, truth_control=False)
    sim = veh.sim
    false_alarms = []

    def healthy(st):                             # no motor failure reported while every motor works
        if st.motor_failure_mask:
            false_alarms.append((st.t_us, st.motor_failure_mask))
    veh.run_for(6.0, healthy)
    assert veh.command(Arm()).result == 0 and veh.command(Takeoff()).result == 0
    for _ in range(400):
        veh.run_for(0.1, healthy)
        if veh.status.mode == Mode.HOLD and not veh.status.landed and abs(sim.x[2] + ALT_M) < 0.3:
            break
    veh.run_for(3.0, healthy)
    assert abs(sim.x[2] + ALT_M) < 0.5 and not sim.crashed
    assert false_alarms == [], f"motor failure reported on a healthy vehicle: {false_alarms[:3]}"
    return veh, p


class Watch:
    """Truth and status after a failure: altitude loss below a reference, peak tilt, detection time, texts."""

    def __init__(self, veh, ref_d_m: float):
        self.veh, self.ref_d, self.t0 = veh, ref_d_m, veh.sim.t_us
        self.alt_loss = self.tilt = self.yaw_rate = 0.0
        self.detected_s = None
        self.texts: list[str] = []
        self.track = True

    def __call__(self, st) -> None:
        x = self.veh.sim.x
        if self.track:
            self.alt_loss = max(self.alt_loss, x[2] - self.ref_d)
            self.tilt = max(self.tilt, _tilt_deg(x))
            self.yaw_rate = max(self.yaw_rate, abs(math.degrees(x[12])))
        if st.motor_failure_mask and self.detected_s is None:
            self.detected_s = (self.veh.sim.t_us - self.t0) * 1e-6
        self.texts.extend(e.text for e in st.events)


def _land_and_wait(veh, watch, max_s=40.0):
    watch.track = False
    r = veh.command(Land())
    assert r.result == 0, r
    for _ in range(int(max_s / 0.2)):
        veh.run_for(0.2, watch)
        if not veh.status.armed:
            break


# ----------------------------------------------------------------------------- hover, each motor
@pytest.mark.parametrize("motor", [1, 2] + [pytest.param(m, marks=pytest.mark.slow) for m in range(3, 7)])
def test_hexa_survives_each_motor_at_a_10m_hover_and_lands(motor):
    # Given the hexa hovering at 10 m on the EKF
    veh, _ = _hover()
    sim = veh.sim
    ref = (sim.x[0], sim.x[1], sim.x[2])
    # When motor N of the plant stops (the flight stack is not told)
    sim.set_motor_fault(MotorFault(motor - 1, FaultKind.OFF))
    w = Watch(veh, ref[2])
    veh.run_for(10.0, w)
    hold_err = math.hypot(sim.x[0] - ref[0], sim.x[1] - ref[1])
    # and it is told to land where it hovers
    _land_and_wait(veh, w)
    land_err = math.hypot(sim.x[0] - ref[0], sim.x[1] - ref[1])
    print(f"\n[motor {motor} off at 10 m hover] alt loss {w.alt_loss:.3f} m, max tilt {w.tilt:.1f} deg, "
          f"max yaw rate {w.yaw_rate:.0f} deg/s, "
          f"detection {w.detected_s * 1e3:.0f} ms, hold error {hold_err:.2f} m, land error {land_err:.2f} m, "
          f"crashed {sim.crashed}")
    # Then the flight stack detected it from its ESC telemetry within FD_ACT_MOT_TOUT + 100 ms, and said so
    assert w.detected_s is not None and w.detected_s <= 0.2
    assert "Motor failure detected" in w.texts
    # and lost little height, stayed near level and landed without a crash where it was told
    assert w.alt_loss < 0.2                      # measured 0.08 m (target < 1 m, goal 0.5 m)
    assert w.tilt < 12.0                         # measured 3.5-6.2 deg
    assert hold_err < 0.7 and land_err < 0.7     # measured 0.28-0.34 m (target: land within 2 m)
    assert not sim.crashed and not veh.status.armed and sim.on_ground


@pytest.mark.parametrize("kind, value", [(FaultKind.PARTIAL, 0.5), (FaultKind.STUCK, 1.0)])
def test_half_thrust_or_a_stuck_motor_at_a_10m_hover(kind, value):
    # Given the hexa hovering at 10 m, when motor 1 gives half its thrust, or its speed sticks at the hover value
    veh, _ = _hover()
    sim = veh.sim
    ref = (sim.x[0], sim.x[1], sim.x[2])
    sim.set_motor_fault(MotorFault(0, kind, value))
    w = Watch(veh, ref[2])
    veh.run_for(10.0, w)
    _land_and_wait(veh, w)
    land_err = math.hypot(sim.x[0] - ref[0], sim.x[1] - ref[1])
    det = "none" if w.detected_s is None else f"{w.detected_s * 1e3:.0f} ms"
    print(f"\n[motor 1 {kind.value} {value:g} at 10 m hover] alt loss {w.alt_loss:.3f} m, max tilt {w.tilt:.1f} deg, "
          f"detection {det}, land error {land_err:.2f} m")
    # Then the others compensate and it lands: half thrust draws about half the current at a raised command
    # (with the ESC's no-load current above PX4's FD_ACT_MOT_C2T line: not flagged; a motor that is flagged
    # is dropped and the other five fly); stuck at the hover speed: the current matches a plausible command,
    # PX4's check does not see it either.  No false alarm while hovering on the faulty motor.
    if kind is FaultKind.STUCK:
        assert w.detected_s is None or w.detected_s > 9.9      # nothing flagged during the 10 s hover
    assert w.alt_loss < 0.2 and w.tilt < 8.0    # measured 0.08-0.09 m, 2.8-3.6 deg
    assert not sim.crashed and land_err < 0.7 and not veh.status.armed   # measured 0.27-0.33 m


def test_the_detector_finds_a_rotor_zeroed_behind_the_simulators_back():
    # Given the hexa hovering, when its rotor 2 is zeroed directly in the plant (no fault recorded anywhere)
    veh, _ = _hover()
    sim = veh.sim
    actuate = sim.actuate

    def actuate_rotor_2_dead(motors, armed):
        actuate(motors, armed)
        sim.omega_cmd[1] = 0.0
    sim.actuate = actuate_rotor_2_dead
    w = Watch(veh, sim.x[2])
    veh.run_for(3.0, w)
    # Then the simulator knows of no fault, yet the stack flagged motor 2 from the ESC telemetry
    assert sim.motor_faults == {} and sim.fault_events == []
    assert veh.status.motor_failure_mask == 0b10
    assert w.detected_s is not None and w.detected_s <= 0.2 and "Motor failure detected" in w.texts
    assert not sim.crashed and w.alt_loss < 0.2


def test_without_ca_failure_mode_the_failure_is_reported_but_the_hexa_falls():
    # Given CA_FAILURE_MODE 0 (PX4's default: the allocator keeps the motor)
    veh, _ = _hover(CA_FAILURE_MODE=0)
    sim = veh.sim
    sim.set_motor_fault(MotorFault(0, FaultKind.OFF))
    w = Watch(veh, sim.x[2])
    veh.run_for(8.0, w)
    print(f"\n[motor 1 off, CA_FAILURE_MODE 0] detection {w.detected_s * 1e3:.0f} ms, crashed {sim.crashed}: "
          f"{sim.crash_reason}")
    # Then it is reported, and the vehicle is lost (as the issue measured: no reallocation, no flight)
    assert "Motor failure detected" in w.texts
    assert sim.crashed


# ----------------------------------------------------------------------------- quad
def test_a_quad_losing_a_motor_reports_it_and_crashes():
    veh, _ = _hover("quad_x", seed=4)
    sim = veh.sim
    sim.set_motor_fault(MotorFault(0, FaultKind.OFF))
    w = Watch(veh, sim.x[2])
    veh.run_for(8.0, w)
    print(f"\n[quad motor 1 off] detection {w.detected_s * 1e3:.0f} ms, max tilt {w.tilt:.0f} deg, "
          f"crash: {sim.crash_reason}")
    assert "Motor failure detected" in w.texts and w.detected_s <= 0.2
    assert sim.crashed                           # no magic: four rotors minus one cannot hold attitude


# ----------------------------------------------------------------------------- mission leg at 5 m/s
def _item(seq, home, n, e, alt=ALT_M):
    lat, lon, _ = ned_to_lla(n, e, 0.0, *home)
    return MissionItem(seq=seq, frame=3, command=16, current=int(seq == 0), autocontinue=1, param1=0.0,
                       param2=3.0, param3=0.0, param4=NAN, x=int(round(lat * 1e7)), y=int(round(lon * 1e7)),
                       z=alt, mission_type=0)


def _fly_mission_with_failure(com_act_fail_act: int, motor: int = 1):
    veh, p = _hover(seed=5, COM_ACT_FAIL_ACT=com_act_fail_act)
    sim, home = veh.sim, veh.sim.cfg.home_lla
    home_ne = (sim.x[0], sim.x[1])
    wps = [(80.0, 0.0), (80.0, 40.0)]
    items = tuple(_item(i, home, n, e) for i, (n, e) in enumerate(wps))
    assert veh.command(SetMission(items, 1)).result == 0
    assert veh.command(SetMode(Mode.MISSION)).result == 0
    w = None
    xtrack = speed_at_failure = 0.0
    for _ in range(int(120 / 0.1)):
        veh.run_for(0.1, w)
        x = sim.x
        v = sim.dyn.vel_ned(x)
        if w is None and x[0] > 30.0:
            speed_at_failure = math.hypot(v[0], v[1])
            sim.set_motor_fault(MotorFault(motor - 1, FaultKind.OFF))
            w = Watch(veh, x[2])
        if w is not None:
            # cross-track error from the leg being flown: north along e = 0, then east along n = 80
            xtrack = max(xtrack, abs(x[1]) if x[0] < 77.0 and x[1] < 3.0 else abs(x[0] - 80.0))
            w.track = veh.status.mode in (Mode.MISSION, Mode.HOLD)
        if veh.status.nav.mission_state == 5 or veh.status.mode == Mode.RTL or sim.crashed:
            break
    return veh, w, wps, home_ne, xtrack, speed_at_failure


def test_mission_leg_completes_after_a_motor_failure():
    veh, w, wps, _, xtrack, v0 = _fly_mission_with_failure(0)
    sim = veh.sim
    assert veh.status.nav.mission_state == 5, "mission did not complete"
    veh.run_for(3.0, w)
    last = wps[-1]
    _land_and_wait(veh, w)
    land_err = math.hypot(sim.x[0] - last[0], sim.x[1] - last[1])
    print(f"\n[motor 1 off at {v0:.1f} m/s, mission continues] alt loss {w.alt_loss:.2f} m, max tilt {w.tilt:.1f} "
          f"deg, detection {w.detected_s * 1e3:.0f} ms, cross-track {xtrack:.2f} m, land error {land_err:.2f} m")
    assert v0 > 4.0                              # the failure hit a 5 m/s leg
    assert w.detected_s <= 0.2 and "Motor failure detected" in w.texts
    assert w.alt_loss < 0.3 and w.tilt < 35.0    # measured 0.07 m, 20 deg (target < 1 m)
    assert xtrack < 5.0                          # PX4's check_tracks_mission(5 m); measured 2.9 m
    assert not sim.crashed and land_err < 2.0 and not veh.status.armed


def test_mission_leg_returns_home_with_com_act_fail_act_return():
    veh, w, _, home_ne, _, v0 = _fly_mission_with_failure(3)
    sim = veh.sim
    assert veh.status.mode == Mode.RTL, f"no Return: {veh.status.mode.name}"
    for _ in range(int(120 / 0.2)):
        veh.run_for(0.2, w)
        if not veh.status.armed:
            break
    land_err = math.hypot(sim.x[0] - home_ne[0], sim.x[1] - home_ne[1])
    print(f"\n[motor 1 off at {v0:.1f} m/s, COM_ACT_FAIL_ACT 3] alt loss {w.alt_loss:.2f} m, max tilt {w.tilt:.1f} "
          f"deg, detection {w.detected_s * 1e3:.0f} ms, landed {land_err:.2f} m from home")
    assert any("motor failure" in t.lower() for t in w.texts)
    assert w.alt_loss < 0.3 and w.tilt < 30.0    # measured 0.12 m, 13.9 deg    assert not sim.crashed and not veh.status.armed and land_err < 2.0
