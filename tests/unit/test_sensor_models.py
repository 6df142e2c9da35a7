"""Statistics of the simulator's sensor error models over long runs (sitl/sensor_models.py, sitl/sensors.py).

Gauss-Markov variance and correlation, random-walk variance growth, the GNSS error (correlation time,
reported eph/epv/sacc against the actual error), the GNSS delay buffer (exact latency, delivery stamps),
baro drift, magnetometer bias and field, rotor vibration (frequency, speed-squared scaling), seeding.
Each test prints its measured figures (``pytest -s``).
"""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from autopilot.estimation.geo_mag_table import declination_deg
from autopilot.frames import lla_to_ned
from sitl.environment import Noise
from sitl.geomag import field_elements
from sitl.sensor_models import GaussMarkov3, RotorVibration, gauss_markov_coeffs
from sitl.sensor_presets import PRESETS
from sitl.sensors import SIM_EPOCH_UTC_US, Sensors

HOME = (47.397742, 8.545594, 488.0)


def _noise(seed: int) -> Noise:
    return Noise(np.random.default_rng(seed))


def _autocorr(x: np.ndarray, lag: int) -> float:
    x = x - x.mean()
    return float(np.dot(x[:-lag], x[lag:]) / np.dot(x, x))


# ---------------------------------------------------------------------------------- Gauss-Markov
def test_gauss_markov_stationary_variance_and_correlation_time():
    dt, tau, sigma = 0.2, 60.0, 0.4
    gm = GaussMarkov3((sigma, sigma, 2 * sigma), tau, dt, _noise(1))
    n = 200_000                                              # 40 000 s = 670 correlation times
    xs = np.array([list(gm.step()) for _ in range(n)])
    std = xs.std(axis=0)
    lag = int(tau / dt)
    rho = np.mean([_autocorr(xs[:, i], lag) for i in range(3)])
    print(f"\nGM: std {std.round(3)} (expected {sigma}, {sigma}, {2 * sigma}); autocorrelation at tau {rho:.3f} "
          f"(expected {math.exp(-1):.3f})")
    assert np.allclose(std, (sigma, sigma, 2 * sigma), rtol=0.08)
    assert abs(rho - math.exp(-1)) < 0.06


def test_random_walk_variance_grows_linearly():
    dt, sigma = 0.02, 0.05                                   # 0.05 per sqrt(s)
    phi, q = gauss_markov_coeffs(dt, math.inf, sigma)
    assert phi == 1.0 and q == pytest.approx(sigma * math.sqrt(dt))
    ends = []
    for seed in range(300):
        gm = GaussMarkov3((sigma, sigma, sigma), math.inf, dt, _noise(seed))
        traj = [gm.step()[0] for _ in range(2500)]           # 50 s
        ends.append((traj[499], traj[-1]))                   # 10 s and 50 s
    v10, v50 = np.var([e[0] for e in ends]), np.var([e[1] for e in ends])
    print(f"\nrandom walk variance: 10 s {v10:.4f} (expected {sigma ** 2 * 10:.4f}), 50 s {v50:.4f} "
          f"(expected {sigma ** 2 * 50:.4f})")
    assert v10 == pytest.approx(sigma ** 2 * 10, rel=0.2)
    assert v50 == pytest.approx(sigma ** 2 * 50, rel=0.2)


# ---------------------------------------------------------------------------------- GNSS
def _gps_series(preset, seconds: float, seed: int = 3):
    """Fixes of a receiver at rest at home, polled once per fix period: errors NED (m), vel, eph, epv, sacc."""
    s = Sensors(preset, _noise(seed), HOME)
    per = s.gps_period_us
    t = 0
    errs, vels, rep = [], [], None
    while t < seconds * 1e6:
        g = s.gps(t, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
        if g is not None:
            errs.append(lla_to_ned(g.lat_deg, g.lon_deg, g.alt_amsl_m, *HOME))
            vels.append(g.vel_ned_m_s)
            rep = (g.eph_m, g.epv_m, g.sacc_m_s)
        t += per
    return np.array(errs), np.array(vels), rep


def test_gps_error_correlated_and_reported_accuracy_consistent():
    p = PRESETS["px4_gazebo"]
    errs, vels, (eph, epv, sacc) = _gps_series(p, 6 * 3600.0)
    rms = np.sqrt((errs ** 2).mean(axis=0))
    vstd = vels.std(axis=0)
    lag = int(p.gps_rw_tau_s * p.gps_rate_hz)
    rho = _autocorr(errs[:, 0], lag)
    expected_rho = math.exp(-1) * p.gps_rw_std_h_m ** 2 / (p.gps_rw_std_h_m ** 2 + p.gps_pos_std_h_m ** 2)
    print(f"\nGNSS error RMS N/E/D {rms.round(3)} m vs reported eph {eph:.3f} epv {epv:.3f}; velocity std "
          f"{vstd.round(3)} vs sacc {sacc:.3f}; autocorrelation at 60 s {rho:.3f} (expected {expected_rho:.3f})")
    assert rms[0] == pytest.approx(eph, rel=0.2) and rms[1] == pytest.approx(eph, rel=0.2)
    assert rms[2] == pytest.approx(epv, rel=0.2)
    assert vstd[0] == pytest.approx(sacc, rel=0.1) and vstd[1] == pytest.approx(sacc, rel=0.1)
    assert abs(rho - expected_rho) < 0.12
    # not white: consecutive fixes are strongly correlated (the white-only model had ~0): the correlated
    # part's share of the variance, 0.8 with 0.1 m correlated and 0.05 m white
    share = p.gps_rw_std_h_m ** 2 / (p.gps_rw_std_h_m ** 2 + p.gps_pos_std_h_m ** 2)
    assert _autocorr(errs[:, 0], 1) > 0.9 * share > 0.5


def test_gps_delay_buffer_exact_and_stamped_at_delivery():
    p = replace(PRESETS["ideal"], gps_delay_s=0.12, gps_rate_hz=5.0)
    s = Sensors(p, _noise(1), HOME)
    v = (3.0, -2.0, 0.5)
    out = []
    for k in range(2500):                                   # 10 s of 4 ms ticks
        t = k * 4000
        pos = tuple(vi * t * 1e-6 for vi in v)
        g = s.gps(t, pos, v)
        if g is not None:
            out.append((t, g))
    assert len(out) == 50                                   # valid at 0, 0.2, ... 9.8 s
    for t, g in out:
        t_valid = g.time_utc_us - SIM_EPOCH_UTC_US
        assert g.t_us == t                                   # stamped with the delivery time
        assert t - t_valid == 120_000                        # exactly the receiver latency
        n, e, d = lla_to_ned(g.lat_deg, g.lon_deg, g.alt_amsl_m, *HOME)
        truth = tuple(vi * t_valid * 1e-6 for vi in v)
        assert max(abs(n - truth[0]), abs(e - truth[1]), abs(d - truth[2])) < 1e-6
    assert out[0][0] == 120_000 and out[1][0] - out[0][0] == 200_000


# ---------------------------------------------------------------------------------- baro, mag
def test_baro_offset_drifts_and_rate_adds():
    p = replace(PRESETS["px4_gazebo"], baro_drift_m_s=0.01)
    s = Sensors(p, _noise(5), HOME)
    offs, alts = [], []
    t = 0
    while t < 4 * 3600e6:
        b = s.baro(t, (0.0, 0.0, 0.0))
        if b is not None and t % 1_000_000 == 0:
            offs.append(s.baro_offset_m - 0.01 * t * 1e-6)
            alts.append(b.alt_amsl_m - HOME[2])
        t += s.baro_period_us
    offs = np.array(offs)
    rho = _autocorr(offs, int(p.baro_rw_tau_s))
    print(f"\nbaro correlated offset std {offs.std():.3f} m (preset {p.baro_rw_std_m}), autocorrelation at tau "
          f"{rho:.3f}; drift after 4 h {alts[-1]:.1f} m (0.01 m/s)")
    assert offs.std() == pytest.approx(p.baro_rw_std_m, rel=0.25)
    assert abs(rho - math.exp(-1)) < 0.15
    assert alts[-1] == pytest.approx(144.0, abs=2.0)


def test_mag_field_is_the_locations_and_bias_turn_on_plus_random_walk():
    p = PRESETS["px4_gazebo"]
    decl, incl, f = field_elements(*HOME)
    s = Sensors(p, _noise(2), HOME)
    fn, fe, fd = s.field_ned
    assert math.degrees(math.atan2(fe, fn)) == pytest.approx(decl, abs=1e-9)
    print(f"\nfield at home: declination {decl:.2f} deg, inclination {incl:.2f} deg, {f:.4f} G; turn-on bias "
          f"{np.round(s.mag_bias, 4)} G")
    # the world's truth is near the real one (WMM 2025 at Zurich: about 3.6 deg E, 63.4 deg, 0.48 G)
    assert 2.5 < decl < 4.5 and 62.5 < incl < 64.5 and 0.47 < f < 0.49
    # level, heading north: the body reads field + bias + noise
    biases = []
    t = 0
    while t < 2 * 3600e6:
        m = s.mag(t, (1.0, 0.0, 0.0, 0.0))
        if m is not None:
            biases.append(list(s.mag_bias))
        t += s.mag_period_us
    b = np.array(biases)
    walk = b[-1] - b[0]
    sigma_stat = p.mag_bias_rw_gauss * math.sqrt(p.mag_bias_tau_s / 2)
    print(f"mag bias random walk over 2 h: {np.round(walk, 6)} G (stationary sigma {sigma_stat:.2e} G)")
    assert np.all(np.abs(b[0]) < 4 * p.mag_bias_init_std_gauss)
    assert np.all(np.abs(walk) < 5 * sigma_stat) and np.any(np.abs(walk) > 0.0)
    # far away the field is re-evaluated at the true position
    s.mag(t + s.mag_period_us, (1.0, 0.0, 0.0, 0.0), (50_000.0, 0.0, 0.0))
    assert s.field_ned != (fn, fe, fd)


def test_estimator_table_close_to_the_world_field():
    errs = []
    rng = np.random.default_rng(0)
    for lat, lon in zip(rng.uniform(-60, 60, 300), rng.uniform(-180, 180, 300)):
        errs.append(abs((declination_deg(lat, lon) - field_elements(lat, lon, 0.0)[0] + 180) % 360 - 180))
    home_err = abs(declination_deg(HOME[0], HOME[1]) - field_elements(*HOME)[0])
    print(f"\ntable vs world declination: median {np.median(errs):.2f} deg, 95 % {np.percentile(errs, 95):.2f} deg, "
          f"at home {home_err:.2f} deg")
    assert np.median(errs) < 0.3 and np.percentile(errs, 95) < 1.5 and home_err < 0.3


# ---------------------------------------------------------------------------------- vibration
def test_vibration_at_rotor_frequency_scaling_with_speed_squared():
    dt = 1.0 / 8000.0
    w = 600.0                                                # rad/s = 95.5 Hz
    amps = {}
    for speed in (w, w / 2):
        vib = RotorVibration((1,), 1000.0, (0.5, 0.3), (0.01, 0.005), _noise(4))
        ax = np.array([vib.sample(dt, (speed,))[0][0] for _ in range(16000)])
        spec = np.abs(np.fft.rfft(ax))
        freqs = np.fft.rfftfreq(len(ax), dt)
        amps[speed] = (freqs[int(np.argmax(spec))], ax.std() * math.sqrt(2))
    f_peak, a_full = amps[w]
    print(f"\nvibration: peak {f_peak:.1f} Hz (rotor {w / (2 * math.pi):.1f} Hz), amplitude {a_full:.3f} m/s^2 at "
          f"{w} rad/s, {amps[w / 2][1]:.4f} at half speed")
    assert abs(f_peak - w / (2 * math.pi)) < 1.0
    assert abs(amps[w / 2][0] - w / (4 * math.pi)) < 1.0
    assert a_full == pytest.approx(0.5 * (w / 1000.0) ** 2, rel=0.02)
    assert a_full / amps[w / 2][1] == pytest.approx(4.0, rel=0.03)
    vib = RotorVibration((1, -1), 1000.0, (0.5, 0.3), (0.01, 0.005), _noise(4))
    assert vib.sample(0.004, (0.0, 0.0)) == ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0))


def test_vibration_in_the_imu_is_interval_averaged():
    p = PRESETS["px4_gazebo"]
    s = Sensors(replace(p, gyro_noise_density=0.0, accel_noise_density=0.0, gyro_bias_rw=0.0, accel_bias_rw=0.0),
                _noise(6), HOME, rotor_spins=(1,), rotor_speed_max_rad_s=1000.0)
    w = 700.0
    a = np.array([s.imu(k * 4000, (0.0, 0.0, -9.81), (0.0, 0.0, 0.0), (w,)).accel_frd_m_s2[0] for k in range(20000)])
    a = a - a.mean()
    x = w * 0.004
    expected = 0.5 * (w / 1000.0) ** 2 * abs(math.sin(x / 2) / (x / 2))     # box average over 4 ms
    print(f"\nIMU vibration at 250 Hz: amplitude {a.std() * math.sqrt(2):.3f} m/s^2 (expected {expected:.3f}: "
          f"{0.5 * (w / 1000.0) ** 2:.3f} x sinc)")
    assert a.std() * math.sqrt(2) == pytest.approx(expected, rel=0.03)


# ---------------------------------------------------------------------------------- seeding
def test_same_seed_same_samples_other_seed_differs():
    def run(seed):
        s = Sensors(PRESETS["px4_gazebo"], _noise(seed), HOME, rotor_spins=(1, -1, 1, -1, 1, -1))
        out = []
        for k in range(1000):
            t = k * 4000
            out.append(s.imu(t, (0.0, 0.0, -9.81), (0.0, 0.0, 0.0), (700.0,) * 6))
            out.append(s.gps(t, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)))
            out.append(s.baro(t, (0.0, 0.0, 0.0)))
            out.append(s.mag(t, (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0)))
        return out
    assert run(7) == run(7)
    assert run(7) != run(8)
