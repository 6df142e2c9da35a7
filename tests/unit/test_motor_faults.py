"""Motor faults of the plant: the ``--fail`` spec, the schedule, and what each fault does to the rotor."""
import math

import pytest

from sitl.faults import FaultKind, FaultSchedule, MotorFault, ScheduledFault, parse_fault_spec
from sitl.lockstep import SimConfig, Simulation


def test_parse_fault_spec():
    assert parse_fault_spec("motor3:off@20") == [ScheduledFault(20_000_000, MotorFault(2, FaultKind.OFF))]
    assert parse_fault_spec("motor2:partial=0.5@12.5") == [
        ScheduledFault(12_500_000, MotorFault(1, FaultKind.PARTIAL, 0.5))]
    assert parse_fault_spec("motor1:stuck@5, motor1:ok@7") == [
        ScheduledFault(5_000_000, MotorFault(0, FaultKind.STUCK)), ScheduledFault(7_000_000, MotorFault(0, FaultKind.OK))]


@pytest.mark.parametrize("bad", ["motor0:off@1", "motor3:off", "motor3:broken@2", "motor2:partial=1.5@1",
                                 "motor2:partial=x@1", "motor1:off@-1", "rotor1:off@1", "motor1:off@nan"])
def test_parse_fault_spec_bad_token(bad):
    with pytest.raises(ValueError) as e:
        parse_fault_spec(f"motor1:off@1,{bad}")
    msg = str(e.value)
    assert bad in msg and "\n" not in msg


def test_schedule_hands_out_each_fault_once_in_time_order():
    s = FaultSchedule(parse_fault_spec("motor2:off@2,motor1:stuck@1"))
    assert s.due(999_999) == []
    assert s.due(1_000_000) == [MotorFault(0, FaultKind.STUCK)]
    assert s.due(1_500_000) == []
    assert s.due(5_000_000) == [MotorFault(1, FaultKind.OFF)]
    assert s.due(9_000_000) == [] and s.pending == []


def _spun_up(seconds=0.5, u=0.5):
    sim = Simulation(SimConfig(sensor_preset="ideal"))
    cmd = tuple([u] * sim.af.n_rotors)
    for _ in range(int(seconds * sim.cfg.control_hz)):
        sim.actuate(cmd, True)
        sim.advance()
    return sim, cmd


def test_off_spins_the_rotor_down_with_the_motor_lag():
    sim, cmd = _spun_up()
    w0 = sim.x[13 + 2]
    sim.set_motor_fault(MotorFault(2, FaultKind.OFF))
    tau = sim.af.motor_tau_down_s            # the plant spins down with its own time constant
    n = int(round(tau * sim.cfg.control_hz))
    for _ in range(n):
        sim.actuate(cmd, True)
        sim.advance()
    t = n / sim.cfg.control_hz
    assert sim.x[13 + 2] == pytest.approx(w0 * math.exp(-t / tau), rel=0.02)   # first-order spin-down
    # the others untouched but for the pack: less current, less sag, their ESCs a little faster (0.08 %)
    assert sim.x[13 + 1] == pytest.approx(w0, rel=2e-3)
    assert sim.fault_events and "motor3 off" in sim.fault_events[-1]
    sim.set_motor_fault(None, 2)                                               # repaired
    sim.actuate(cmd, True)
    assert sim.omega_cmd[2] == pytest.approx(sim.omega_cmd[1])


def test_stuck_freezes_the_setpoint_and_partial_scales_thrust():
    sim, cmd = _spun_up()
    w_stuck = sim.omega_cmd[0]
    sim.set_motor_fault(MotorFault(0, FaultKind.STUCK))
    sim.set_motor_fault(MotorFault(1, FaultKind.PARTIAL, 0.25))
    sim.actuate(tuple([0.9] * sim.af.n_rotors), True)
    assert sim.omega_cmd[0] == w_stuck
    assert sim.af.k_n * sim.omega_cmd[1] ** 2 == pytest.approx(0.25 * sim.af.k_n * sim.omega_cmd[2] ** 2)
    sim.actuate(cmd, False)                    # disarmed: every rotor stops, the stuck one too
    assert sim.omega_cmd == [0.0] * sim.af.n_rotors


def test_fault_on_a_missing_motor_is_refused():
    sim = Simulation(SimConfig(sensor_preset="ideal"))
    with pytest.raises(ValueError):
        sim.set_motor_fault(MotorFault(6, FaultKind.OFF))


def test_vehicle_applies_the_schedule_at_its_tick():
    from sitl.vehicle import make_vehicle
    v = make_vehicle(SimConfig(sensor_preset="ideal"))
    v.schedule_faults(parse_fault_spec("motor4:off@0.1"))
    v.run_until(100_000)                     # ticks up to t = 0.1 s (the last one starts at 0.096 s)
    assert v.sim.motor_faults == {}
    v.tick()                                 # the tick starting at t = 0.1 s
    assert v.sim.motor_faults == {3: MotorFault(3, FaultKind.OFF)}


def test_cli_fail_option():
    import argparse

    from sitl.__main__ import build_parser, parse_fail
    args = build_parser().parse_args(["--fail", "motor3:off@20", "--fail", "motor1:stuck@5,motor2:partial=0.5@1"])
    assert [f for spec in args.fail for f in spec][0] == ScheduledFault(20_000_000, MotorFault(2, FaultKind.OFF))
    assert sum(len(s) for s in args.fail) == 3
    with pytest.raises(argparse.ArgumentTypeError):
        parse_fail("motor3:of@20")
