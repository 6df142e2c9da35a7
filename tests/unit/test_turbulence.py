"""Dryden turbulence (sitl.turbulence) and its --wind syntax (sitl.environment.WindConfig)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from sitl.environment import Noise, Wind, WindConfig
from sitl.turbulence import SQ3, W20_M_S, Dryden, dryden_scales


def _dryden(seed=7, w20=6.0, alt=10.0, mean=(15.0, 0.0, 0.0)):
    return Dryden(w20, alt, mean, Noise(np.random.default_rng(seed)))


def test_low_altitude_scales_by_hand():
    (lu, lv, lw), (su, sv, sw) = dryden_scales(6.0, 10.0)
    h = 10.0 / 0.3048
    k = 0.177 + 0.000823 * h
    assert lw == pytest.approx(10.0, rel=1e-12)
    assert lu == lv == pytest.approx(h / k ** 1.2 * 0.3048, rel=1e-12)
    assert sw == pytest.approx(0.6, rel=1e-12) and su == sv == pytest.approx(0.6 / k ** 0.4, rel=1e-12)
    print(f"\nDryden at 10 m, W20 6 m/s: L_u {lu:.1f} m, L_w {lw:.1f} m, sigma_u {su:.3f} m/s, sigma_w {sw:.3f} m/s")


@pytest.mark.parametrize("dt", [0.001, 0.004, 0.1, 1.0])
def test_discretisation_keeps_the_exact_variance(dt):
    """Stationary covariance of the discrete filters (Lyapunov fixed point): sigma^2 at any step."""
    d = _dryden()
    d._discretise(dt)
    e, s = d._coef[0]
    assert s * s / (1 - e * e) == pytest.approx(d.sigmas_m_s[0] ** 2, rel=1e-12)
    for k in (1, 2):
        e, g, l11, l21, l22 = d._coef[k]
        F = np.array([[e, 0.0], [g, e]])
        L = np.array([[l11, 0.0], [l21, l22]])
        Q = L @ L.T
        P = np.zeros((2, 2))
        for _ in range(200000):
            Pn = F @ P @ F.T + Q
            if np.max(np.abs(Pn - P)) < 1e-16:
                break
            P = Pn
        c = np.array([SQ3, 1 - SQ3])
        assert c @ P @ c == pytest.approx(d.sigmas_m_s[k] ** 2, rel=1e-6)


def test_sampled_variance_and_correlation_match_the_spectra():
    d = _dryden()
    dt, n = 0.05, 100000
    out = np.array([d.step(dt) for _ in range(n)])[2000:]
    var = out.var(axis=0)
    su, sv, sw = d.sigmas_m_s
    Tu, Tv, Tw = (L / d.speed_m_s for L in d.lengths_m)
    print(f"\nDryden sampled sigma (u, v, w) {np.sqrt(var).round(3)} vs {np.round((su, sv, sw), 3)}")
    assert var == pytest.approx([su * su, sv * sv, sw * sw], rel=0.15)

    def corr(col, lag_s):
        k = int(round(lag_s / dt))
        a = out[:, col] - out[:, col].mean()
        return float(np.dot(a[:-k], a[k:]) / len(a[k:]) / a.var())
    # u: exp(-tau/T); w (second-order form): exp(-tau/T) (1 - tau / (2 T)), at tau = T: e^-1 and e^-1 / 2
    print(f"autocorrelation at one time constant: u {corr(0, Tu):.3f} (e^-1 = 0.368), w {corr(2, Tw):.3f} (0.184)")
    assert corr(0, Tu) == pytest.approx(math.exp(-1), abs=0.06)
    assert corr(2, Tw) == pytest.approx(0.5 * math.exp(-1), abs=0.05)


def test_deterministic_from_the_seed_and_oriented_along_the_mean_wind():
    d1, d2, d3 = _dryden(seed=1), _dryden(seed=1), _dryden(seed=2)
    s1 = [d1.step(0.004) for _ in range(500)]
    assert s1 == [d2.step(0.004) for _ in range(500)]
    assert s1 != [d3.step(0.004) for _ in range(500)]
    # a mean wind to the east: u (the long scale) along east, v along -north, w down
    de = _dryden(mean=(0.0, 15.0, 0.0))
    assert (de._c, de._s) == pytest.approx((0.0, 1.0), abs=1e-12)
    g = np.array([de.step(0.05) for _ in range(40000)])
    assert g[:, 1].var() > 1.5 * g[:, 2].var()                  # sigma_u > sigma_w near the ground


@pytest.mark.parametrize("text,w20,alt", [("5,0:dryden", 5.0, 10.0), ("6@270:dryden:moderate", W20_M_S["moderate"], 10.0),
                                          ("4,0:dryden:5:20", 5.0, 20.0), ("3,4:DRYDEN:light", W20_M_S["light"], 10.0)])
def test_wind_option_dryden_forms(text, w20, alt):
    cfg = WindConfig.parse(text)
    assert cfg.dryden_w20_m_s == pytest.approx(w20) and cfg.dryden_alt_m == alt and cfg.gust_std_m_s == 0.0
    wind = Wind(cfg, Noise(np.random.default_rng(1)))
    w = [wind.step(0.004) for _ in range(3000)]
    mean = cfg.mean_ned_m_s
    assert any(abs(v[0] - mean[0]) > 1e-3 for v in w)
    assert wind.step(0.004) == pytest.approx(tuple(m + t for m, t in zip(mean, wind.turbulence)), abs=1e-12)


@pytest.mark.parametrize("text", ["5,0:dryden:x", "0,0:dryden", "5,0:dryden:5:-1", "5,0:1:2:3", "5,0:dryden:1:2:3"])
def test_wind_option_errors_are_one_line(text):
    with pytest.raises(ValueError) as ei:
        WindConfig.parse(text)
    assert "dryden" in str(ei.value) and "\n" not in str(ei.value)


def test_gauss_markov_forms_unchanged():
    assert WindConfig.parse("3,2:1.0:2.5") == WindConfig((3.0, 2.0, 0.0), 1.0, 2.5)
    assert WindConfig.parse("5,0") == WindConfig((5.0, 0.0, 0.0))
