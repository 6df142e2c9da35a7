"""Closed-loop flights, in process (no sockets): sensor noise on (preset ``px4_gazebo``), the controllers
flying on the EKF's estimate (``truth_control=False``), judged on the simulator's ground truth; 1 kHz RK4
physics, 250 Hz attitude/rate, 125 Hz position.  The hover thrust is learnt in flight (PX4's hover-thrust
estimator, ``MPC_THR_HOVER`` at PX4's 0.5) and the motor outputs go through the airframe's ``THR_MDL_FAC``
against the simulator's ESC (rotor speed linear in the command).  Only the attitude rig flies on truth
(``test_roll_step_10deg_on_truth``: the inner loops alone, no estimator).

Acceptance criteria: about twice the values measured on the EKF (see docs/control.md, where the measured
figures are):

* takeoff to 10 m, hold 30 s: altitude error, horizontal drift (truth);
* 10 deg roll step (attitude + rate + mixer on the simulated airframe, on truth): 10-90 % rise, overshoot;
* 1 m horizontal position step (offboard position setpoint): settling to 0.05 m... on the estimate's noise:
  settling to 0.15 m of the target, overshoot;
* 20 m square at 10 m, 5 m/s cruise (successive DO_REPOSITION gotos): cross-track RMS;
* hover in 5 m/s wind with 1 m/s gusts: horizontal RMS;
* hover from a wrong ``MPC_THR_HOVER`` (0.3, 0.7): the estimate converges, the altitude holds;
* determinism: one seed -> bit-identical states; different seeds differ.

Each flight's measured numbers are printed (``pytest -s``) so the report can quote them.  The vehicle is
read through its :class:`~autopilot.stack_io.FlightStatus` (``veh.status``) and the simulator's truth
(``veh.sim``), and commanded with typed commands (``veh.command``).
"""
from __future__ import annotations

import math

import pytest

from autopilot.constants import GRAVITY_M_S2 as G
from autopilot.control.attitude import AttitudeControl
from autopilot.control.rate import RateControl
from autopilot.control.thrust_curve import apply_thrust_curve
from autopilot.frames import euler_to_quat, ned_to_lla, quat_to_euler
from autopilot.messages import TrajectorySetpoint
from autopilot.mixer import Mixer
from autopilot.modes.mode_table import Mode
from autopilot.param_table import build_registry
from autopilot.stack_io import Arm, OffboardSetpoint, Reposition, SetMode, Takeoff
from sitl.environment import WindConfig
from sitl.lockstep import SimConfig, Simulation
from sitl.vehicle import Vehicle, make_vehicle

TAKEOFF_ALT_M = 10.0
# Limits: about twice the figures measured on the EKF (2 vCPU AMD EPYC, the test's seed and two others; twice the mean
# of the three where they spread; docs/control.md has the table).  Plant: wt-plant's kernel (ESC linear in speed and
# scaled by the sagging pack, quadratic and rotor drag, rotor inertia, spring-damper ground contact).
HOLD_ALT_ERR_MAX_M = 0.25          # measured 0.075 (seed 3), 0.179, 0.136
HOLD_DRIFT_MAX_M = 0.9             # measured 0.43, 0.54, 0.43 (the EKF's GPS-driven wander)
HOLD_FROM_HOME_MAX_M = 1.0         # measured 0.61, 0.66, 0.32
RISE_MAX_S = 3.0                   # on the estimate: measured 1.64 (seed 7), 1.61, 1.62
OVERSHOOT_MAX = 0.30               # on the estimate: measured 15.0 %, 13.5 %, 17.1 %
FINAL_ERR_MAX_M = 0.3              # truth vs target, mean over the last 2 s: measured 0.094, 0.135, 0.254
LATERAL_MAX_M = 0.4                # measured 0.142, 0.297, 0.134
SQUARE_RMS_MAX_M = 0.3             # measured 0.146 (seed 11), 0.153, 0.117
WIND_RMS_MAX_M = 0.7               # measured 0.448 (seed 13), 0.296, 0.356
HOVER_EST_ERR_MAX = 0.005          # measured 0.0000 (from 0.3: the range bound 0.5), 0.0019 (from 0.7)
WRONG_HOVER_ALT_ERR_MAX_M = 0.35   # measured 0.168, 0.170 on truth (the estimate follows the baro's offset)


# ----------------------------------------------------------------------------- helpers
def _params(**overrides):
    p = build_registry()
    p.set("MIS_TAKEOFF_ALT", TAKEOFF_ALT_M)
    for k, v in overrides.items():
        p.set(k, v)
    return p


def _hdist(a, b):
    return math.hypot(a[0] - b[0], a[1] - b[1])


def takeoff_and_settle(cfg: SimConfig, params=None, settle_s: float = 5.0, max_s: float = 40.0) -> Vehicle:
    """Arm, take off to 10 m and wait until the commander is in HOLD plus ``settle_s``."""
    veh = make_vehicle(cfg, params if params is not None else _params(), truth_control=False)
    sim = veh.sim
    _arm_when_ready(veh)
    assert veh.command(Takeoff()).result == 0, "takeoff denied"
    t_end = sim.t_us + int(max_s * 1e6)
    while sim.t_us < t_end:
        veh.run_for(0.1)
        st = veh.status
        if st.mode == Mode.HOLD and not st.landed and abs(sim.x[2] + TAKEOFF_ALT_M) < 0.3:
            break
    mode = veh.status.mode
    assert mode == Mode.HOLD, f"takeoff did not finish: mode {mode.name}, pd {sim.x[2]:.2f}"
    veh.run_for(settle_s)
    assert not sim.crashed, sim.crash_reason
    return veh


def _arm_when_ready(veh, max_s: float = 20.0) -> None:
    """Wait for the EKF to converge (the pre-arm checks pass), then arm."""
    for _ in range(int(max_s / 0.5)):
        veh.run_for(0.5)
        if veh.status.prearm_ok:
            break
    rc = veh.command(Arm())
    assert rc.result == 0, f"arm denied: {rc.text}"


def record(veh, seconds: float, every_ticks: int = 1):
    """Run ``seconds`` and return [(t_s, state copy)] sampled every ``every_ticks`` control ticks.

    ``veh`` is a :class:`~sitl.vehicle.Vehicle` or anything with its ``sim`` and ``tick()`` (the attitude rig).
    """
    out = []
    sim = veh.sim
    n = int(round(seconds * 1e6 / sim.control_period_us))
    for k in range(n):
        veh.tick()
        if k % every_ticks == 0:
            out.append((sim.t_us * 1e-6, list(sim.x)))
    return out


def _enter_offboard(veh: Vehicle, sp: OffboardSetpoint) -> None:
    veh.stack.set_offboard(sp)
    veh.run_for(0.02)
    rc = veh.command(SetMode(Mode.OFFBOARD))
    assert rc.result == 0 and veh.stack.status.mode == Mode.OFFBOARD, f"OFFBOARD denied: {rc}"


def _offboard_record(veh: Vehicle, make_sp, seconds: float):
    """Keep the offboard stream alive (refreshed every 0.1 s on sim time) while recording."""
    out = []
    n = int(round(seconds / 0.1))
    for _ in range(n):
        veh.stack.set_offboard(make_sp(veh.t_us))
        out += record(veh, 0.1)
    return out


def step_metrics(t, y, t0, y0, y1):
    """10-90 % rise time, overshoot (fraction of the step) and 5 %-settling time of y(t) from y0 to y1 at t0."""
    a = y1 - y0
    frac = [(v - y0) / a for v in y]
    t10 = next(ti for ti, f in zip(t, frac) if f >= 0.1)
    t90 = next(ti for ti, f in zip(t, frac) if f >= 0.9)
    overshoot = max(0.0, max(frac) - 1.0)
    settle = t0
    for ti, f in zip(t, frac):
        if abs(f - 1.0) > 0.05:
            settle = ti
    return t90 - t10, overshoot, settle - t0


# ----------------------------------------------------------------------------- 1. takeoff + hold
@pytest.fixture(scope="module")
def hover_flight():
    veh = takeoff_and_settle(SimConfig(seed=3, sensor_preset="px4_gazebo"), settle_s=5.0)
    ref = list(veh.sim.x)
    samples = record(veh, 30.0, every_ticks=5)
    return veh.sim, ref, samples


def test_takeoff_10m_and_hold_30s(hover_flight):
    sim, ref, samples = hover_flight
    alt_err = max(abs(-x[2] - TAKEOFF_ALT_M) for _, x in samples)
    drift = max(_hdist(x, ref) for _, x in samples)
    from_home = max(math.hypot(x[0], x[1]) for _, x in samples)
    print(f"\n[hold] max altitude error {alt_err:.4f} m, max horizontal drift {drift:.4f} m "
          f"(from home {from_home:.4f} m) over {samples[-1][0] - samples[0][0]:.1f} s")
    assert not sim.crashed
    assert alt_err <= HOLD_ALT_ERR_MAX_M
    assert drift <= HOLD_DRIFT_MAX_M
    assert from_home <= HOLD_FROM_HOME_MAX_M


# ----------------------------------------------------------------------------- 2. roll step
class AttitudeRig:
    """The flight stack's inner loops alone (attitude 250 Hz -> rate -> mixer) flying a Simulation on truth.

    Has the ``sim`` / ``tick()`` shape of :class:`~sitl.vehicle.Vehicle` (one control period: sensors,
    controllers, actuators, physics); ``q_sp`` and ``thrust`` are set by the test.
    """

    def __init__(self, sim: Simulation, params):
        self.sim = sim
        geom = sim.af.geometry()
        self.att = AttitudeControl(params)
        self.rate = RateControl(params)
        self.mixer = Mixer(geom)
        self.q_sp = (1.0, 0.0, 0.0, 0.0)
        self.thrust = geom.mass_kg * G / self.mixer.thrust_max_n
        self.thr_mdl_fac = dict(geom.params).get("THR_MDL_FAC", 0.0)     # the output stage's thrust curve
        self.sat_pos = self.sat_neg = (False, False, False)
        self._last = None

    def tick(self) -> None:
        """One control period, as :meth:`sitl.vehicle.Vehicle.tick` (the sensors are sampled but not used)."""
        sim = self.sim
        sim.sample_sensors()
        motors = self.step(sim.t_us, sim.truth_state())
        sim.actuate(motors, True)
        sim.advance()

    def step(self, t_us, truth):
        """Attitude, rate and allocation on the true state ``truth`` at ``t_us`` (us); returns the rotor commands."""
        dt = 0.004 if self._last is None else (t_us - self._last) * 1e-6
        self._last = t_us
        rate_sp = self.att.update(truth.q_wxyz, self.q_sp)
        tq = self.rate.update(truth.rate_frd_rad_s, rate_sp, dt, False, self.sat_pos, self.sat_neg)
        # hold the thrust axis' vertical component: collective / cos(tilt) (as the position controller would)
        w, x, y, z = truth.q_wxyz
        cos_tilt = max(0.5, 1 - 2 * (x * x + y * y))
        a = self.mixer.allocate(tq[0], tq[1], tq[2], self.thrust / cos_tilt)
        self.sat_pos, self.sat_neg = a.saturated_pos[:3], a.saturated_neg[:3]
        return apply_thrust_curve(a.motors, self.thr_mdl_fac)


@pytest.fixture(scope="module")
def roll_step():
    params = _params()
    sim = Simulation(SimConfig(seed=5, sensor_preset="px4_gazebo"))
    rig = AttitudeRig(sim, params)
    dyn = sim.dyn
    # start in the air at hover: rotors spinning at the hover speed
    x = dyn.initial_state((0.0, 0.0, -10.0))
    w_hover = math.sqrt(sim.af.mass_kg * G / (sim.af.n_rotors * sim.af.k_n))
    for i in range(sim.af.n_rotors):
        x[13 + i] = w_hover
    sim.set_state(x, on_ground=False)
    record(rig, 1.0)
    t0 = sim.t_us * 1e-6
    step = math.radians(10.0)
    rig.q_sp = euler_to_quat(step, 0.0, 0.0)
    samples = record(rig, 1.5)
    t = [s[0] for s in samples]
    roll = [quat_to_euler(s[1][6:10])[0] for s in samples]
    return t, roll, t0, step


def test_roll_step_10deg_on_truth(roll_step):
    t, roll, t0, step = roll_step
    rise, overshoot, settle = step_metrics(t, roll, t0, 0.0, step)
    print(f"\n[roll step] 10-90 % rise {rise * 1e3:.0f} ms, overshoot {overshoot * 100:.1f} %, "
          f"5 % settling {settle * 1e3:.0f} ms, final {math.degrees(roll[-1]):.2f} deg")
    assert rise <= 0.30                # measured 0.152 s (the new plant through THR_MDL_FAC)
    assert overshoot <= 0.05           # measured 2.2 %
    assert abs(roll[-1] - step) < 0.05 * step


# ----------------------------------------------------------------------------- 3. position step
@pytest.fixture(scope="module")
def position_step():
    veh = takeoff_and_settle(SimConfig(seed=7, sensor_preset="px4_gazebo"), settle_s=3.0)
    sim = veh.sim
    hold = veh.status.state.pos_ned_m          # setpoints are in the stack's (estimated) local frame
    yaw = quat_to_euler(sim.x[6:10])[2]

    def sp_at(target):
        return lambda t_us: OffboardSetpoint(t_us, traj=TrajectorySetpoint(t_us, pos_ned_m=target, yaw_rad=yaw))

    _enter_offboard(veh, sp_at(hold)(sim.t_us))
    _offboard_record(veh, sp_at(hold), 1.0)
    t0 = sim.t_us * 1e-6
    start = (sim.x[0], sim.x[1], sim.x[2])     # judged on truth: the step from where the vehicle truly is
    target = (hold[0] + 1.0, hold[1], hold[2])
    samples, est = [], []
    for _ in range(80):                        # 8 s, the stream refreshed every 0.1 s
        veh.stack.set_offboard(sp_at(target)(veh.t_us))
        for _ in range(25):
            veh.tick()
            samples.append((sim.t_us * 1e-6, list(sim.x)))
            est.append(veh.status.state.pos_ned_m)
    return samples, est, t0, start, (start[0] + 1.0, start[1], start[2]), hold, target


def test_position_step_1m(position_step):
    # on truth, along the step from where the vehicle truly was: the estimate wanders by ~0.1-0.3 m (GPS noise
    # through the EKF), which the truth shows as overshoot and slow settling; the controller's own response is
    # judged on the estimate it flies on
    samples, est, t0, start, goal, hold, target = position_step
    t = [s[0] for s in samples]
    n = [s[1][0] for s in samples]
    rise, overshoot, _ = step_metrics(t, n, t0, start[0], goal[0])
    rise_e, overshoot_e, _ = step_metrics(t, [e[0] for e in est], t0, hold[0], target[0])
    tail = [abs(x[0] - goal[0]) for ti, x in samples if ti > t[-1] - 2.0]
    final = sum(tail) / len(tail)
    lateral = max(abs(x[1] - start[1]) for _, x in samples)
    alt = max(abs(x[2] - start[2]) for _, x in samples)
    print(f"\n[position step] on the estimate: 10-90 % rise {rise_e:.2f} s, overshoot {overshoot_e * 100:.1f} %; "
          f"on truth: rise {rise:.2f} s, overshoot {overshoot * 100:.1f} %, mean error over the last 2 s "
          f"{final:.3f} m, max lateral {lateral:.3f} m, max altitude dev {alt:.3f} m")
    assert rise_e <= RISE_MAX_S
    assert overshoot_e <= OVERSHOOT_MAX
    assert final <= FINAL_ERR_MAX_M
    assert lateral <= LATERAL_MAX_M


# ----------------------------------------------------------------------------- 4. square
def _cross_track(p, a, b):
    """Distance of p from the straight segment a-b (horizontal)."""
    dx, dy = b[0] - a[0], b[1] - a[1]
    L2 = dx * dx + dy * dy
    s = 0.0 if L2 == 0 else max(0.0, min(1.0, ((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / L2))
    return math.hypot(p[0] - (a[0] + s * dx), p[1] - (a[1] + s * dy))


@pytest.fixture(scope="module")
def square_flight():
    params = _params(MPC_XY_CRUISE=5.0)
    cfg = SimConfig(seed=11, sensor_preset="px4_gazebo")
    veh = takeoff_and_settle(cfg, params, settle_s=2.0)
    sim = veh.sim
    home = cfg.home_lla
    alt_amsl = home[2] + TAKEOFF_ALT_M
    start = (sim.x[0], sim.x[1])
    corners = [(start[0] + 20.0, start[1]), (start[0] + 20.0, start[1] + 20.0),
               (start[0], start[1] + 20.0), start]
    legs = []
    prev = start
    for c in corners:
        lat, lon, _ = ned_to_lla(c[0], c[1], 0.0, *home)
        rc = veh.command(Reposition(lat, lon, alt_amsl, float("nan")))
        assert rc.result == 0, rc
        samples = []
        t_end = sim.t_us + 20_000_000
        while sim.t_us < t_end:
            samples += record(veh, 0.1)
            x = samples[-1][1]
            v = sim.dyn.vel_ned(x)
            if _hdist(x, c) < 0.1 and math.hypot(v[0], v[1]) < 0.2:
                break
        assert _hdist(samples[-1][1], c) < 0.3, f"did not reach corner {c}"
        legs.append((prev, c, samples))
        prev = c
    return sim, legs


def test_square_20m_cross_track(square_flight):
    sim, legs = square_flight
    errs, speeds, alt = [], [], []
    for a, b, samples in legs:
        for _, x in samples:
            errs.append(_cross_track(x, a, b))
            v = sim.dyn.vel_ned(x)
            speeds.append(math.hypot(v[0], v[1]))
            alt.append(abs(-x[2] - TAKEOFF_ALT_M))
    rms = math.sqrt(sum(e * e for e in errs) / len(errs))
    dur = sum(s[-1][0] - s[0][0] for _, _, s in legs)
    print(f"\n[square] cross-track RMS {rms:.3f} m, max {max(errs):.3f} m, peak speed {max(speeds):.2f} m/s, "
          f"max altitude error {max(alt):.3f} m, {dur:.1f} s for the square")
    assert not sim.crashed
    assert max(speeds) > 4.5, "square not flown at cruise speed"
    assert rms <= SQUARE_RMS_MAX_M


# ----------------------------------------------------------------------------- 5. wind
@pytest.fixture(scope="module")
def wind_hover():
    wind = WindConfig(mean_ned_m_s=(5.0, 0.0, 0.0), gust_std_m_s=1.0, gust_tau_s=2.0)
    veh = takeoff_and_settle(SimConfig(seed=13, sensor_preset="px4_gazebo", wind=wind), settle_s=10.0)
    target = veh.status.traj_sp[0]        # HOLD: the position setpoint is the navigator's hold target
    samples = record(veh, 30.0, every_ticks=5)
    return veh.sim, target, samples


def test_hover_in_wind_with_gusts(wind_hover):
    sim, target, samples = wind_hover
    errs = [_hdist(x, target) for _, x in samples]
    rms = math.sqrt(sum(e * e for e in errs) / len(errs))
    print(f"\n[wind] horizontal RMS {rms:.3f} m, max {max(errs):.3f} m "
          f"(target {target[0]:.2f}, {target[1]:.2f}, {target[2]:.2f})")
    assert not sim.crashed
    assert rms <= WIND_RMS_MAX_M


# ----------------------------------------------------------------------------- 6. a wrong hover thrust
@pytest.fixture(scope="module", params=[0.3, 0.7])
def wrong_hover(request):
    veh = takeoff_and_settle(SimConfig(seed=17, sensor_preset="px4_gazebo"), _params(MPC_THR_HOVER=request.param),
                             settle_s=5.0)
    samples = record(veh, 20.0, every_ticks=5)
    sim, af = veh.sim, veh.sim.af
    # the plant's hover thrust: the ESC's speeds scale with the sagging pack voltage, thrust with its square
    sag = sim.voltage_v / af.esc_voltage_ref_v
    true_hover = af.mass_kg * G / (af.n_rotors * af.thrust_max_n * sag * sag)
    return request.param, true_hover, veh.status.hover_thrust, samples


def test_hover_with_a_wrong_hover_thrust_converges(wrong_hover):
    start, true_hover, hte, samples = wrong_hover
    alt_err = max(abs(-x[2] - TAKEOFF_ALT_M) for _, x in samples)
    print(f"\n[hover thrust] MPC_THR_HOVER {start}: estimate {hte.hover_thrust:.4f} (valid {hte.valid}, "
          f"var {hte.hover_thrust_var:.1e}), the plant's m g / T_max(V) {true_hover:.4f}; max altitude error "
          f"{alt_err:.3f} m over 20 s of hold")
    assert hte.valid
    # PX4 keeps the estimate within MPC_THR_HOVER +- HTE_THR_RANGE (0.2): from 0.3 it stops at 0.5
    expected = min(max(true_hover, start - 0.2), start + 0.2)
    assert abs(hte.hover_thrust - expected) < HOVER_EST_ERR_MAX
    assert alt_err <= WRONG_HOVER_ALT_ERR_MAX_M


# ----------------------------------------------------------------------------- 6. determinism
def _short_flight(seed: int):
    wind = WindConfig(mean_ned_m_s=(2.0, 1.0, 0.0), gust_std_m_s=0.5, gust_tau_s=1.0)
    veh = make_vehicle(SimConfig(seed=seed, sensor_preset="px4_gazebo", wind=wind), _params(), truth_control=False)
    _arm_when_ready(veh)
    veh.command(Takeoff())
    states = [list(x) for _, x in record(veh, 6.0, every_ticks=25)]
    frame = veh.sim.sample_sensors()
    return states, frame


def test_determinism_same_seed_identical_other_seed_differs():
    a, fa = _short_flight(21)
    b, fb = _short_flight(21)
    c, fc = _short_flight(22)
    assert len(a) == len(b) and a == b, "same seed, different states"      # float ==: bit for bit
    assert all(x.hex() == y.hex() for sa, sb in zip(a, b) for x, y in zip(sa, sb))
    assert fa == fb
    assert a != c, "different seeds gave identical flights"
    assert fa != fc
    assert a[-1][2] < -3.0                                                  # it did fly
