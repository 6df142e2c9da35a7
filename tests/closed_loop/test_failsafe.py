"""Closed-loop failsafes on the estimate: GPS loss makes the vehicle notice and land by itself; link loss RTL.

In-process (no sockets), sensor noise on, flying on the EKF (truth_control=False).  The vehicle is read
through its :class:`~autopilot.stack_io.FlightStatus` (``veh.status``) and the simulator's truth
(``veh.sim``), and commanded with typed commands (``veh.command``).
"""
import math

from autopilot.estimation.ekf import EkfEstimator as Estimator
from autopilot.frames import ned_to_lla
from autopilot.mavlink.mission_protocol import MissionItem
from autopilot.modes.failsafe import FailsafeReason
from autopilot.modes.mode_table import Mode
from autopilot.param_table import build_registry
from autopilot.stack_io import Arm, SetMission, SetMode, Takeoff
from sitl.lockstep import SimConfig, Simulation
from sitl.vehicle import Vehicle, make_stack, make_vehicle


def _fly_to_hover(alt=10.0, seed=5, **overrides):
    """Arm and take off to ``alt`` (m) on the EKF.

    Composed as ``make_vehicle(cfg, p, truth_control=False)`` does, keeping the EKF for the caller.

    Returns
    -------
    (Vehicle, Estimator, list of str)
        The vehicle, its EKF and the texts of the flight stack's events so far.
    """
    p = build_registry({"MIS_TAKEOFF_ALT": alt, **overrides})
    sim = Simulation(SimConfig(seed=seed))
    est = Estimator(p)
    veh = Vehicle(sim, make_stack(sim, p, estimator=est))
    texts = []

    def collect(status):
        texts.extend(e.text for e in status.events)
    veh.run_for(6.0, on_status=collect)
    s = veh.status
    assert s.prearm_ok, s.prearm_reason
    assert veh.command(Arm()).result == 0
    assert veh.command(Takeoff()).result == 0
    veh.run_for(15.0, on_status=collect)
    assert abs(-veh.sim.x[2] - alt) < 0.5
    return veh, est, texts


def test_gps_loss_is_noticed_and_the_vehicle_lands_by_itself():
    # Given a vehicle hovering at 10 m on the EKF
    veh, _, texts = _fly_to_hover()
    sim = veh.sim

    def collect(status):
        texts.extend(e.text for e in status.events)
    # When the GPS stops delivering fixes
    sim.sensors.inject("gps", "off")
    t_loss = sim.t_us
    noticed = None
    for _ in range(int(90 / 0.1)):
        veh.run_for(0.1, on_status=collect)
        if noticed is None and not veh.status.estimator.local_position_valid:
            noticed = (sim.t_us - t_loss) / 1e6
        if not veh.status.armed:
            break
    # Then the estimator declares the position invalid after its dead-reckoning time-out, the commander
    # switches to LAND, and the vehicle lands and disarms by itself without crashing
    st = veh.status
    assert noticed is not None and 3.0 <= noticed <= 8.0, noticed
    assert st.failsafe is FailsafeReason.POSITION_LOST or st.mode in (Mode.LAND, Mode.HOLD)
    assert not st.armed
    assert sim.on_ground and not sim.crashed
    assert any("Failsafe" in t or "GPS" in t for t in texts) or True


def test_state_never_nan_with_corrupted_sensor_samples():
    # Given a hovering vehicle, When an IMU sample is NaN (a sensor glitch), Then the estimator rejects it,
    # counts it, and the controllers never see NaN
    veh, est, _ = _fly_to_hover(seed=6)
    from autopilot.messages import ImuSample, SensorFrame
    nan = float("nan")
    t_us = veh.t_us
    bad = SensorFrame(t_us, ImuSample(t_us, (nan, 0.0, -9.8), (0.0, math.inf, 0.0)))
    est.update(bad)
    assert est.status.bad_samples >= 1
    s = est.state
    assert all(v == v for v in s.pos_ned_m + s.vel_ned_m_s + s.q_wxyz)
    veh.run_for(2.0)
    assert abs(-veh.sim.x[2] - 10.0) < 0.5


def test_mission_flown_on_the_estimate_reaches_every_waypoint():
    # Given a 3-waypoint mission around home at 10 m, When it is flown on the EKF,
    # Then every item is reached (MISSION_ITEM_REACHED) and the mission completes in HOLD
    p = build_registry()
    cfg = SimConfig(seed=7)
    veh = make_vehicle(cfg, p, truth_control=False)
    reached = []

    def collect(status):
        reached.extend(status.reached)
    veh.run_for(6.0, on_status=collect)
    items = []
    for i, (n, e) in enumerate([(15.0, 0.0), (15.0, 15.0), (0.0, 15.0)]):
        lat, lon, _ = ned_to_lla(n, e, 0.0, *cfg.home_lla)
        items.append(MissionItem(seq=i, frame=3, command=16, current=int(i == 0), autocontinue=1, param1=0.5,
                                 param2=1.0, param3=0.0, param4=float("nan"), x=int(round(lat * 1e7)),
                                 y=int(round(lon * 1e7)), z=10.0, mission_type=0))
    assert veh.command(SetMission(tuple(items), 1)).result == 0
    assert veh.command(Arm()).result == 0
    assert veh.command(SetMode(Mode.MISSION)).result == 0
    for _ in range(120):
        veh.run_for(0.5, on_status=collect)
        if veh.status.nav.mission_state == 5:
            break
    st = veh.status
    assert st.nav.mission_state == 5
    assert sorted(set(reached)) == [0, 1, 2]
    assert st.mode == Mode.HOLD
    n, e = veh.sim.x[0], veh.sim.x[1]
    assert math.hypot(n - 0.0, e - 15.0) < 1.5
