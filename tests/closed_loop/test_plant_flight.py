"""The new plant in closed loop, flown on the EKF with sensor noise, judged on ground truth.

* hover at 10 m in a 5 m/s wind with Dryden turbulence (``--wind 5,0:dryden``): no crash, horizontal RMS;
* landing on the spring-damper legs: touchdown below the crash speed, the land detector disarms, the vehicle
  then rests (no jitter, no creep) and its attitude was never reset by hand;
* battery sag: the voltage the stack gets drops under load, and the sagging pack lowers the rotors' speeds.
Limits are about twice the measured values (printed).
"""
from __future__ import annotations

import math

from autopilot.modes.mode_table import Mode
from autopilot.param_table import build_registry
from autopilot.stack_io import Arm, Land, Takeoff
from sitl.environment import WindConfig
from sitl.lockstep import SimConfig
from sitl.vehicle import make_vehicle


def _airborne(cfg: SimConfig, alt: float = 10.0):
    p = build_registry()
    p.set("MIS_TAKEOFF_ALT", alt)
    veh = make_vehicle(cfg, p, truth_control=False)
    for _ in range(60):
        veh.run_for(0.5)
        if veh.command(Arm()).result == 0:
            break
    assert veh.status.armed
    veh.command(Takeoff())
    for _ in range(300):
        veh.run_for(0.1)
        if veh.status.mode == Mode.HOLD and abs(veh.sim.x[2] + alt) < 0.5:
            return veh
    raise AssertionError(f"takeoff did not finish (mode {veh.status.mode.name}, p_d {veh.sim.x[2]:.2f})")


def test_hover_in_dryden_turbulence_on_the_ekf():
    veh = _airborne(SimConfig(seed=5, wind=WindConfig.parse("5,0:dryden")))
    veh.run_for(10.0)
    target = veh.status.traj_sp[0]
    errs, gust = [], []
    for _ in range(150):
        veh.run_for(0.2)
        x = veh.sim.x
        errs.append(math.hypot(x[0] - target[0], x[1] - target[1]))
        gust.append(math.hypot(*veh.sim.wind.turbulence))
    rms = math.sqrt(sum(e * e for e in errs) / len(errs))
    print(f"\n[dryden hover] horizontal RMS {rms:.3f} m, max {max(errs):.3f} m over 30 s; "
          f"turbulence RMS {math.sqrt(sum(g * g for g in gust) / len(gust)):.2f} m/s")
    assert not veh.sim.crashed
    assert max(gust) > 0.3                       # the turbulence is on
    assert rms <= 0.7


def test_landing_on_the_legs_rests_without_jitter():
    veh = _airborne(SimConfig(seed=9), alt=5.0)
    sim = veh.sim
    veh.run_for(3.0)
    assert veh.command(Land()).result == 0
    touchdown_v, max_step_deg, prev_q = None, 0.0, list(sim.x[6:10])
    for _ in range(40 * 250):
        veh.tick()
        q = sim.x[6:10]
        dot = min(1.0, abs(sum(a * b for a, b in zip(q, prev_q))))
        max_step_deg = max(max_step_deg, math.degrees(2 * math.acos(dot)))
        prev_q = list(q)
        if touchdown_v is None and sim.on_ground:
            touchdown_v = sim.dyn.vel_ned(sim.x)[2]
        if not veh.status.armed:
            break
    assert touchdown_v is not None and not veh.status.armed, "did not land and disarm within 40 s"
    veh.run_for(0.5)                             # the rotors spin down, the legs take the whole weight
    landed_at = (sim.x[0], sim.x[1], sim.x[2])
    peak = 0.0
    for _ in range(10 * 250):                    # then 10 s on the ground
        veh.tick()
        peak = max(peak, math.hypot(*sim.dyn.vel_ned(sim.x)))
    creep = math.dist(landed_at, (sim.x[0], sim.x[1], sim.x[2]))
    tilt = math.degrees(2 * math.asin(math.hypot(sim.x[7], sim.x[8])))
    print(f"\n[landing] touchdown {touchdown_v:.2f} m/s, largest attitude change per tick {max_step_deg:.3f} deg, "
          f"after disarm: creep {creep * 1e3:.3f} mm, peak speed {peak:.2e} m/s, tilt {tilt:.3f} deg")
    assert not sim.crashed and sim.on_ground
    assert touchdown_v < 0.5 * sim.af.crash_speed_m_s
    assert max_step_deg < 1.0 and creep < 1e-4 and peak < 1e-5 and tilt < 0.5


def test_battery_sag_reaches_the_stack_and_the_rotors():
    veh = _airborne(SimConfig(seed=2), alt=5.0)
    sim = veh.sim
    at_rest_v = sim.battery.ocv(sim.battery.soc) * sim.battery.cells
    veh.run_for(2.0)
    v_load, i_load = sim.voltage_v, sim.current_a
    w_cmd = max(sim.omega_cmd)
    full = sim.dyn.rotor_command(veh.status.motors, True)          # the same commands at the reference voltage
    print(f"\n[battery] hover: {v_load:.2f} V under {i_load:.1f} A (open circuit {at_rest_v:.2f} V); "
          f"rotor setpoint {w_cmd:.1f} rad/s vs {max(full):.1f} rad/s at {sim.dyn.v_ref:.1f} V")
    assert i_load > 5.0 and v_load < at_rest_v - 0.05
    assert abs(w_cmd / max(full) - v_load / sim.dyn.v_ref) < 0.005 and w_cmd < max(full)
