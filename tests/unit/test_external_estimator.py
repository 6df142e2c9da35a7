"""ExternalEstimator (``--estimator external``): the estimate of a separate localizer process, propagated.

Pure, no sockets:

* synthetic IMU with a known motion (constant body rate and specific force): an estimate fed 200 ms
  late is propagated to the frame's time (attitude from the gyro, velocity/position from the rotated
  specific force + gravity) and matches the analytic motion;
* records through the real wire encoding (bus_encoding round trip), stale/duplicate/NaN records ignored,
  origin and validity taken from vehicle_local_position / estimator_status, the estimate's age reported;
* no estimate for more than 0.5 s of sim time: local/global position invalid, not converged (events),
  the state stays finite and goes on being propagated; a fresh estimate restores it;
* never NaN: NaN / inf IMU samples and NaN fields in the records;
* closed loop: a simulated vehicle whose FlightStack flies on ExternalEstimator, fed by the localizer
  (:class:`autopilot.shell.localizer.Localizer`, the process's core) through the wire encoding with a
  40 ms transport delay, takes off to 5 m and holds within 0.5 m.
"""
from __future__ import annotations

import math
from collections import deque

import pytest

from autopilot import bus_encoding as enc
from autopilot.estimation.external import ExternalEstimator
from autopilot.frames import quat_to_euler
from autopilot.messages import ImuSample, SensorFrame

from autopilot.constants import GRAVITY_M_S2 as G  # noqa: E402
HOME = (47.397742, 8.545594, 488.0)


def _finite(*vals) -> bool:
    return all(math.isfinite(v) for v in vals)


def _state_finite(est) -> bool:
    s = est.state
    es = est.status
    return _finite(*s.pos_ned_m, *s.vel_ned_m_s, *s.q_wxyz, *s.rate_frd_rad_s, *s.accel_ned_m_s2,
                   es.pos_horiz_accuracy_m, es.pos_vert_accuracy_m, es.vel_ratio,
                   *est.position_covariance_ned(), *est.velocity_covariance_ned(), *est.attitude_covariance())


def _wire(name: str, rec: tuple) -> tuple:
    """Through the real encoding (what the bus hands the estimator)."""
    sch, rows = enc.decode_values(enc.encode_values(enc.schema(name), rec))
    assert sch.name == name
    return rows[0]


def odom(ts, pos=(0.0, 0.0, 0.0), vel=(0.0, 0.0, 0.0), q=(1.0, 0.0, 0.0, 0.0), rate=(0.0, 0.0, 0.0), t=None,
         pvar=(0.01, 0.01, 0.02), vvar=(0.001, 0.001, 0.002)):
    return _wire("fmu/out/vehicle_odometry",
                 ((ts if t is None else t), ts, 1, *pos, *q, 1, *vel, *rate, *pvar, 1e-4, 1e-4, 1e-3, *vvar, 0, 0, 2))


def lpos(ts, acc=(0.0, 0.0, 0.0), valid=True, glob=True, ref=HOME, eph=0.3, epv=0.4, pos=(0.0, 0.0, 0.0),
         vel=(0.0, 0.0, 0.0)):
    v = int(valid)
    g = int(glob)
    return _wire("fmu/out/vehicle_local_position",
                 (ts, ts, *pos, *vel, *acc, 0.0, v, v, v, v, g, g, *ref, eph, epv))


def status(ts, converged=True, att=True, loc=True):
    return _wire("fmu/out/estimator_status",
                 (ts, ts, 1 | 2 | 4 | 8 | 16 | 32, 0.1, 0.2, 0.3, 0.4, 0.3, 0.4, int(att), int(loc), int(loc),
                  int(converged), 0, 0, 0, 2))


def frame(t, accel=(0.0, 0.0, -G), gyro=(0.0, 0.0, 0.0)):
    return SensorFrame(t, ImuSample(t, tuple(accel), tuple(gyro)))


# ------------------------------------------------------------------------------------------- basics
def test_before_the_first_estimate_everything_is_invalid_and_finite():
    est = ExternalEstimator()
    for k in range(50):
        est.update(frame(4000 * k))
        assert _state_finite(est)
    es = est.status
    assert not (es.attitude_valid or es.local_position_valid or es.global_position_valid or es.converged)
    assert est.origin is None and est.age_us is None and est.lag_us is None
    assert est.state.q_wxyz == (1.0, 0.0, 0.0, 0.0)


def test_fed_estimate_is_used_with_origin_validity_and_age():
    est = ExternalEstimator()
    for k in range(1, 101):
        est.update(frame(4000 * k))
    ts = 4000 * 95                                    # the localizer's estimate of 20 ms ago
    assert est.feed("fmu/out/vehicle_odometry", odom(ts, pos=(1.0, 2.0, -3.0)), wall=12.5)
    assert est.feed("fmu/out/vehicle_local_position", lpos(ts, acc=(0.0, 0.0, 0.0)))
    assert est.feed("fmu/out/estimator_status", status(ts))
    assert est.last_rx_wall == 12.5 and est.received_sample_us == ts
    assert est.lag_us == 20_000
    est.update(frame(4000 * 101))
    s, es = est.state, est.status
    assert s.t_us == 404_000
    assert est.age_us == 404_000 - ts
    # at rest (f = -g): propagated position = the estimate's
    assert s.pos_ned_m == pytest.approx((1.0, 2.0, -3.0), abs=1e-9)
    assert s.vel_ned_m_s == pytest.approx((0.0, 0.0, 0.0), abs=1e-9)
    assert es.attitude_valid and es.local_position_valid and es.global_position_valid and es.converged
    assert est.origin == pytest.approx(HOME)
    assert es.pos_horiz_accuracy_m == pytest.approx(0.3, abs=0.01)
    # a dict (decode()) works as well; old / duplicate estimates are ignored
    d = dict(zip(enc.schema("fmu/out/vehicle_odometry").names, odom(ts)))
    assert not est.feed("fmu/out/vehicle_odometry", d)
    assert est.stale >= 1
    assert not est.feed("fmu/out/vehicle_attitude", (ts, ts, 1.0, 0.0, 0.0, 0.0))   # not used: ignored
    assert "age mean" in est.summary()


def test_the_age_in_the_air_is_kept_apart_from_the_ground():
    """A localizer that lags while it starts on the ground does not count in the flight's age statistics."""
    est = ExternalEstimator()
    for k in range(1, 101):
        est.update(frame(4000 * k))
    est.feed("fmu/out/vehicle_odometry", odom(4000 * 10))          # 90 samples = 360 ms old on the ground
    est.feed("fmu/out/vehicle_local_position", lpos(4000 * 10))
    est.feed("fmu/out/estimator_status", status(4000 * 10))
    est.update(frame(4000 * 101))
    assert est.age_max_us == 364_000 and est.air_age_n == 0
    est.set_in_air(True)
    for k in range(102, 112):
        est.feed("fmu/out/vehicle_odometry", odom(4000 * (k - 5)))   # 20 ms old in the air
        est.update(frame(4000 * k))
    assert est.air_age_n == 10 and est.air_age_max_us == 20_000 and est.air_age_sum_us == 200_000
    assert est.age_max_us == 364_000 and est.age_n == 11
    assert "in the air mean 20.0 ms, max 20.0 ms" in est.summary()
    est.set_in_air(False)
    est.update(frame(4000 * 112))
    assert est.air_age_n == 10


def test_propagation_with_the_imu_over_the_estimates_age():
    """Body rate 0.5 rad/s about z (yaw), specific force with 1 m/s^2 forward in the body: the estimate
    of 200 ms ago, propagated, matches the analytic attitude/velocity/position now."""
    est = ExternalEstimator()
    wz, fxb = 0.5, 1.0
    bg, ba = (0.01, -0.02, 0.015), (0.05, -0.03, 0.08)      # biases the localizer has estimated
    dt_us = 4000
    n0 = 50
    ts = dt_us * n0
    # before ts: at rest (the bias observation uses the IMU sample at ts)
    for k in range(1, n0 + 1):
        est.update(frame(dt_us * k, accel=(ba[0], ba[1], -G + ba[2]), gyro=bg))
    rec = odom(ts, pos=(10.0, -5.0, -2.0), vel=(1.0, 0.0, 0.0), rate=(0.0, 0.0, 0.0))
    est.feed("fmu/out/vehicle_odometry", rec)
    est.feed("fmu/out/vehicle_local_position", lpos(ts, acc=(0.0, 0.0, 0.0)))
    est.feed("fmu/out/estimator_status", status(ts))
    # 200 ms of motion after ts, the estimate arrives only now
    steps = 50
    for k in range(n0 + 1, n0 + steps + 1):
        est.update(frame(dt_us * k, accel=(fxb + ba[0], ba[1], -G + ba[2]), gyro=(bg[0], bg[1], wz + bg[2])))
        assert _state_finite(est)
    T = steps * dt_us * 1e-6
    s = est.state
    assert est.age_us == steps * dt_us
    roll, pitch, yaw = quat_to_euler(s.q_wxyz)
    assert yaw == pytest.approx(wz * T, abs=1e-3)
    assert abs(roll) < 1e-3 and abs(pitch) < 1e-3
    # a = fxb along the rotating body x: v(t) = v0 + (fxb/wz) (sin wz t, 1 - cos wz t)
    vn = 1.0 + fxb / wz * math.sin(wz * T)
    ve = fxb / wz * (1 - math.cos(wz * T))
    assert s.vel_ned_m_s == pytest.approx((vn, ve, 0.0), abs=2e-3)
    pn = 10.0 + 1.0 * T + fxb / wz * (1 - math.cos(wz * T)) / wz
    pe = -5.0 + fxb / wz * (T - math.sin(wz * T) / wz)
    assert s.pos_ned_m == pytest.approx((pn, pe, -2.0), abs=1e-3)
    # the body rate handed to the controllers is the current gyro minus the recovered bias
    assert s.rate_frd_rad_s == pytest.approx((0.0, 0.0, wz), abs=1e-9)
    assert s.accel_ned_m_s2[0] == pytest.approx(fxb * math.cos(wz * T), abs=0.01)
    # without the propagation the state would be 0.2 m and 0.1 rad off
    assert abs(s.pos_ned_m[0] - 10.0) > 0.2
    # a newer estimate rebases (and is propagated by the samples after it)
    ts2 = dt_us * (n0 + steps - 5)
    est.feed("fmu/out/vehicle_odometry", odom(ts2, pos=(0.0, 0.0, -5.0), vel=(0.0, 0.0, 0.0),
                                              rate=(0.0, 0.0, wz)))
    est.update(frame(dt_us * (n0 + steps + 1), accel=(ba[0], ba[1], -G + ba[2]), gyro=bg))
    assert est.age_us == 6 * dt_us
    assert est.applied == 2
    # 5 samples of fxb forward (about ~0.02 m/s), then one at rest
    assert abs(est.state.vel_ned_m_s[0]) + abs(est.state.vel_ned_m_s[1]) == pytest.approx(5 * dt_us * 1e-6 * fxb,
                                                                                          abs=2e-3)


def test_no_estimate_for_half_a_second_invalidates_position_and_a_new_one_restores_it():
    est = ExternalEstimator(timeout_us=500_000)
    dt_us = 4000
    est.update(frame(dt_us))
    est.feed("fmu/out/vehicle_odometry", odom(dt_us, pos=(0.0, 0.0, -5.0)))
    est.feed("fmu/out/vehicle_local_position", lpos(dt_us))
    est.feed("fmu/out/estimator_status", status(dt_us))
    t = dt_us
    valid_until = None
    for k in range(2, 400):                           # 1.6 s, no further estimate
        t = dt_us * k
        est.update(frame(t))
        assert _state_finite(est)
        if est.status.local_position_valid:
            valid_until = t
    assert valid_until == dt_us + 500_000
    es = est.status
    assert not es.local_position_valid and not es.global_position_valid and not es.converged
    assert es.attitude_valid                          # the gyro keeps the attitude for 2 s
    assert not (es.flags & 8) and (es.flags & 1)
    assert es.pos_horiz_accuracy_m > 0.3
    texts = [e.text for e in est.events.drain()]
    assert any("no estimate" in x for x in texts), texts
    assert est.state.pos_ned_m == pytest.approx((0.0, 0.0, -5.0), abs=1e-6)   # dead reckoning at rest
    for k in range(400, 520):
        est.update(frame(dt_us * k))
    assert not est.status.attitude_valid              # > 2 s
    est.feed("fmu/out/vehicle_odometry", odom(t, pos=(0.0, 0.0, -5.5)))
    est.feed("fmu/out/vehicle_local_position", lpos(t))
    est.feed("fmu/out/estimator_status", status(t))
    est.update(frame(dt_us * 520))
    es = est.status
    assert es.local_position_valid and es.converged and es.attitude_valid
    assert any("regained" in e.text for e in est.events.drain())
    assert est.timeouts == 1


def test_never_nan():
    est = ExternalEstimator()
    nan, inf = float("nan"), float("inf")
    est.update(frame(4000, accel=(nan, 0.0, -G)))               # bad IMU before any good one
    assert _state_finite(est)
    est.update(frame(8000))
    # records with NaN / inf state are rejected
    assert not est.feed("fmu/out/vehicle_odometry", odom(8000, pos=(nan, 0.0, 0.0)))
    assert not est.feed("fmu/out/vehicle_odometry", odom(8000, vel=(0.0, inf, 0.0)))
    assert not est.feed("fmu/out/vehicle_odometry", odom(8000, q=(0.0, 0.0, 0.0, 0.0)))
    assert not est.feed("fmu/out/vehicle_odometry", (1, 2, 3))                   # malformed
    assert est.rejected == 4
    # NaN in the optional fields (rate, variances, accel, ref, accuracies) is tolerated
    est.feed("fmu/out/vehicle_odometry", odom(8000, rate=(nan, nan, nan), pvar=(nan, nan, nan),
                                              vvar=(inf, nan, -1.0)))
    est.feed("fmu/out/vehicle_local_position", lpos(8000, acc=(nan, nan, nan), ref=(nan, nan, nan),
                                                    eph=nan, epv=nan, glob=False))
    for k in range(3, 120):                           # < 0.5 s: still valid
        a = (nan, inf, -G) if k % 7 == 0 else (0.1, 0.0, -G)
        g = (inf, 0.0, nan) if k % 11 == 0 else (0.0, 0.01, 0.0)
        est.update(frame(4000 * k, a, g))
        assert _state_finite(est)
    assert est.origin is None and not est.status.global_position_valid
    assert est.status.local_position_valid


# ------------------------------------------------------------------------------------------- closed loop
class _Pipe:
    """The localizer (the core of ``python -m autopilot.shell.localizer``) fed by the simulation's sensor frames,
    its output through the wire encoding to the ExternalEstimator after ``delay_us`` of sim time."""

    def __init__(self, params, est: ExternalEstimator, delay_us: int):
        from autopilot.shell.localizer import Localizer
        self.est = est
        self.delay_us = delay_us
        self.q: deque = deque()
        self.t = 0
        self.loc = Localizer(params, self._out, rate_hz=50.0)

    def _out(self, name, rec):
        self.q.append((self.t + self.delay_us, name, _wire(name, rec)))

    def on_frame(self, f):
        self.t = f.t_us
        g, b, m = f.gps, f.baro, f.mag
        if g is not None:
            self.loc.on_record("sim/sensors/gps", (f.t_us, g.t_us, g.lat_deg, g.lon_deg, g.alt_amsl_m,
                                                   *g.vel_ned_m_s, g.eph_m, g.epv_m, g.fix_type, g.satellites))
        if b is not None:
            self.loc.on_record("sim/sensors/baro", (f.t_us, b.pressure_pa, b.alt_amsl_m, b.temperature_c))
        if m is not None:
            self.loc.on_record("sim/sensors/mag", (f.t_us, *m.field_frd_gauss))
        i = f.imu
        self.loc.on_record("sim/sensors/imu", (i.t_us, *i.accel_frd_m_s2, *i.gyro_frd_rad_s))

    def deliver(self, now_us):
        while self.q and self.q[0][0] <= now_us:
            _, name, rec = self.q.popleft()
            self.est.feed(name, rec)


def _fly_external(delay_us=40_000, seed=3):
    """A simulated vehicle flying on ExternalEstimator, the localizer in the loop; converged, in HOLD at 5 m."""
    from autopilot.modes.mode_table import Mode
    from autopilot.param_table import build_registry
    from autopilot.stack_io import Arm, Takeoff
    from sitl.lockstep import SimConfig, Simulation
    from sitl.vehicle import Vehicle, make_stack

    params = build_registry({"MIS_TAKEOFF_ALT": 5.0})
    est = ExternalEstimator(params)
    pipe = _Pipe(build_registry(), est, delay_us=delay_us)

    sim = Simulation(SimConfig(seed=seed))
    veh = Vehicle(sim, make_stack(sim, params, estimator=est))
    sim.localizer_alive = True

    def on_sensors(f):
        if sim.localizer_alive:
            pipe.deliver(f.t_us)          # what the bus has received before this tick
            pipe.on_frame(f)
    veh.on_sensors = on_sensors
    for _ in range(60):                               # localizer alignment, GNSS, convergence
        veh.run_for(0.5)
        if est.status.converged and est.origin is not None:
            break
    assert est.status.converged, est.summary()
    veh.run_for(1.0)
    assert veh.command(Arm()).result == 0, "arm denied"
    assert veh.command(Takeoff()).result == 0
    for _ in range(150):
        veh.run_for(0.1)
        if veh.status.mode == Mode.HOLD and abs(sim.x[2] + 5.0) < 0.3:
            break
    assert veh.status.mode == Mode.HOLD, veh.status.mode
    veh.run_for(2.0)
    return veh, est


def test_closed_loop_hover_on_the_external_estimate():
    veh, est = _fly_external()
    sim = veh.sim
    err = 0.0
    ages = []
    for _ in range(50):                               # 10 s hold
        veh.run_for(0.2)
        err = max(err, abs(-sim.x[2] - 5.0))
        ages.append(est.age_us)
        assert est.status.local_position_valid
        assert _state_finite(est)
    assert not sim.crashed
    print(f"external estimate closed loop: max |alt - 5 m| {err:.3f} m, age {min(ages) / 1e3:.0f}.."
          f"{max(ages) / 1e3:.0f} ms; {est.summary()}")
    assert err < 0.5
    assert max(ages) <= 40_000 + 20_000 + 4000     # transport delay + publication period + one tick


def test_closed_loop_localizer_lost_in_flight_lands_and_disarms():
    """The localizer stops in a 5 m hover: after 0.5 s the position is invalid, the commander lands on the
    (leaky) dead-reckoned estimate, the land detector fires and the vehicle disarms, without a crash."""
    from autopilot.modes.mode_table import Mode
    veh, est = _fly_external()
    sim = veh.sim
    sim.localizer_alive = False
    veh.run_for(0.6)
    assert not est.status.local_position_valid
    assert veh.status.mode == Mode.LAND
    vmax = 0.0
    for _ in range(600):                              # <= 30 s
        veh.run_for(0.05)
        assert _state_finite(est)
        if not sim.on_ground:
            vmax = max(vmax, sim.dyn.vel_ned(sim.x)[2])
        if not veh.status.armed:
            break
    print(f"localizer lost at 5 m: touchdown at <= {vmax:.2f} m/s, disarmed {not veh.status.armed}")
    assert not veh.status.armed and not sim.crashed
    assert vmax < 2.0


def test_dead_reckoning_after_the_timeout_is_leaky():
    est = ExternalEstimator(timeout_us=500_000)
    est.update(frame(4000))
    est.feed("fmu/out/vehicle_odometry", odom(4000, vel=(1.0, 0.0, -0.5)))
    for k in range(2, 126):                           # 0.5 s: plain strapdown at rest, velocity kept
        est.update(frame(4000 * k))
    assert est.state.vel_ned_m_s == pytest.approx((1.0, 0.0, -0.5), abs=1e-9)
    for k in range(126, 126 + 2000):                  # 8 s more: relaxes (tau 8 s)
        est.update(frame(4000 * k))
    vn = est.state.vel_ned_m_s[0]
    assert vn == pytest.approx(math.exp(-1.0), abs=0.02)
