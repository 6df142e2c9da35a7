"""Our flight stack flies every shipped airframe: PX4-numbered quad_x, hexa_x and octo_x and the notes' hexa_x_notes.

Closed loop in process, on the EKF with sensor noise (preset ``px4_gazebo``, ``truth_control=False``), judged on
the simulator's truth: takeoff to 10 m, then a 10 s hold.  Limits are about twice the values measured on the hexa
(printed with ``pytest -s``).
"""
from __future__ import annotations

import math

import pytest

from autopilot.modes.mode_table import Mode
from autopilot.param_table import build_registry
from autopilot.stack_io import Arm, Takeoff
from sitl.lockstep import SimConfig
from sitl.vehicle import make_vehicle

ALT_M = 10.0


def _fly(name: str, seed: int = 4):
    params = build_registry({"MIS_TAKEOFF_ALT": ALT_M})
    veh = make_vehicle(SimConfig(airframe=name, seed=seed), params, truth_control=False)
    sim = veh.sim
    veh.run_for(6.0)                          # EKF converged (GPS checks pass)
    assert veh.command(Arm()).result == 0, "arm denied"
    assert veh.command(Takeoff()).result == 0, "takeoff denied"
    t_end = sim.t_us + 30_000_000
    max_tilt = 0.0
    while sim.t_us < t_end:
        veh.run_for(0.1)
        max_tilt = max(max_tilt, _tilt_deg(sim.x))
        if veh.status.mode == Mode.HOLD and abs(sim.x[2] + ALT_M) < 0.3:
            break
    assert veh.status.mode == Mode.HOLD, f"{name}: takeoff did not finish, pd {sim.x[2]:.2f}"
    veh.run_for(3.0)
    x0, y0 = sim.x[0], sim.x[1]
    alt_err = drift = 0.0
    for _ in range(100):                      # 10 s hold
        veh.run_for(0.1)
        alt_err = max(alt_err, abs(-sim.x[2] - ALT_M))
        drift = max(drift, math.hypot(sim.x[0] - x0, sim.x[1] - y0))
        max_tilt = max(max_tilt, _tilt_deg(sim.x))
    assert not sim.crashed, sim.crash_reason
    print(f"\n{name}: hold on the EKF, truth: max altitude error {alt_err:.3f} m, horizontal drift {drift:.3f} m, "
          f"max tilt {max_tilt:.2f} deg")
    return alt_err, drift, max_tilt


def _tilt_deg(x) -> float:
    qw, qx, qy, qz = x[6:10]
    c = 1.0 - 2.0 * (qx * qx + qy * qy)
    return math.degrees(math.acos(max(-1.0, min(1.0, c))))


@pytest.mark.parametrize("name", ["hexa_x", "octo_x"] + [pytest.param(n, marks=pytest.mark.slow) for n in ("quad_x", "hexa_x_notes")])
def test_takeoff_and_hold_on_each_airframe(name):
    alt_err, drift, max_tilt = _fly(name)
    assert alt_err < 0.15             # measured 0.071 m on each airframe (seed 4)
    assert drift < 1.0                # measured 0.45-0.48 m (the EKF's GPS-driven drift)
    assert max_tilt < 7.0             # measured 3.5 deg (takeoff)


def test_ca_rotor_parameters_of_the_notes_numbering_flip_the_px4_numbered_hexa():
    """The CA_ROTOR* parameters are what the allocation is built from (as PX4's): describing the notes' numbering
    to the flight stack of the PX4-numbered simulated hexa is PX4 flying our old hexa_x: it tips over at takeoff."""
    from autopilot.effectiveness import rotor_params
    from sitl.airframe import load_airframe
    overrides = {k: v for k, v in rotor_params(load_airframe("hexa_x_notes").geometry()).items()
                 if k.startswith("CA_ROTOR") and k != "CA_ROTOR_COUNT"}
    params = build_registry({"MIS_TAKEOFF_ALT": ALT_M, **overrides})
    veh = make_vehicle(SimConfig(airframe="hexa_x", seed=4), params, truth_control=True)
    sim = veh.sim
    veh.run_for(2.0)
    assert veh.command(Arm()).result == 0 and veh.command(Takeoff()).result == 0
    max_tilt = max_alt = 0.0
    for _ in range(150):
        veh.run_for(0.1)
        max_tilt = max(max_tilt, _tilt_deg(sim.x))
        max_alt = max(max_alt, -sim.x[2])
        if sim.crashed:
            break
    print(f"\nhexa_x flown with the notes' CA_ROTOR table: max tilt {max_tilt:.0f} deg, max altitude {max_alt:.1f} m, "
          f"crashed {sim.crashed} ({sim.crash_reason})")
    assert sim.crashed or max_tilt > 45.0
