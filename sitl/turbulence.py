"""Dryden turbulence (MIL-F-8785C, low altitude), discretised exactly for a fixed step.

Forming filters on unit white noise (``u`` along the mean wind, ``v`` across it, ``w`` vertical), with
``T = L / V`` for scale length ``L`` and convection speed ``V``::

    H_u(s) = sigma_u sqrt(2 T / pi) / (1 + T s)
    H_v(s) = sigma_v sqrt(T / pi) (1 + sqrt(3) T s) / (1 + T s)^2        (H_w the same with w's L, sigma)

i.e. one-sided spectra ``Phi_u(omega) = sigma_u^2 (2 L / (pi V)) / (1 + (L omega / V)^2)`` and
``Phi_v(omega) = sigma_v^2 (L / (pi V)) (1 + 3 (L omega / V)^2) / (1 + (L omega / V)^2)^2``, each of
variance sigma^2.  Low-altitude scales (h in ft, W20 the wind speed at 20 ft): ``L_w = h``,
``L_u = L_v = h / (0.177 + 0.000823 h)^1.2``, ``sigma_w = 0.1 W20``,
``sigma_u = sigma_v = sigma_w / (0.177 + 0.000823 h)^0.4``.

Taylor's frozen field: the turbulence is carried past the vehicle by the mean wind, so ``V`` is the mean
wind speed (at least 1 m/s).  The first-order ``u`` filter is an Ornstein-Uhlenbeck process; the
second-order ``v``/``w`` filters are the cascade ``a' = (eta - a) / T``, ``b' = (a - b) / T``,
``y = sqrt(3) a + (1 - sqrt(3)) b``, whose transition matrix and process-noise covariance over the step are
computed in closed form (no Euler error; the variance is exact at any step).
"""
from __future__ import annotations

import math

FT_M = 0.3048
KNOT_M_S = 0.514444
#: MIL-F-8785C low-altitude intensities: wind speed at 20 ft, m/s (15, 30, 45 kt).
W20_M_S = {"light": 15 * KNOT_M_S, "moderate": 30 * KNOT_M_S, "severe": 45 * KNOT_M_S}
SQ3 = math.sqrt(3.0)


def dryden_scales(w20_m_s: float, alt_m: float) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    """Low-altitude Dryden scale lengths and intensities.

    Parameters
    ----------
    w20_m_s : float
        Wind speed at 20 ft (6.1 m) above ground, m/s.
    alt_m : float
        Height above ground, m (at least 10 ft is used).

    Returns
    -------
    lengths_m : tuple of 3 float
        ``L_u, L_v, L_w``, m.
    sigmas_m_s : tuple of 3 float
        ``sigma_u, sigma_v, sigma_w``, m/s.
    """
    h = max(alt_m / FT_M, 10.0)
    k = 0.177 + 0.000823 * h
    l_uv = h / k ** 1.2 * FT_M
    s_w = 0.1 * w20_m_s
    s_uv = s_w / k ** 0.4
    return (l_uv, l_uv, h * FT_M), (s_uv, s_uv, s_w)


def _lower_gamma(n: int, x: float) -> float:
    """int_0^x t^(n-1) e^-t dt for n = 1, 2, 3 (series for small x, closed form otherwise)."""
    if x < 0.5:
        total, term, k = 0.0, 1.0, 0
        while k < 30:
            total += term * x ** (n + k) / (n + k)
            k += 1
            term *= -1.0 / k
        return total
    e = math.exp(-x)
    if n == 1:
        return 1.0 - e
    if n == 2:
        return 1.0 - e * (1.0 + x)
    return 2.0 - e * (x * x + 2.0 * x + 2.0)


class Dryden:
    """Dryden gusts along the mean wind, across it and vertical, stepped with a fixed step.

    Parameters
    ----------
    w20_m_s : float
        Wind speed at 20 ft, m/s (sets the intensities).
    alt_m : float
        Height above ground the scales are taken at, m.
    mean_ned_m_s : tuple of 3 float
        Mean wind, NED, m/s: its horizontal direction orients ``u``; its speed is the convection speed.
    noise : callable
        Standard-normal source (five draws per step).

    Attributes
    ----------
    lengths_m, sigmas_m_s : tuple of 3 float
        Scale lengths (m) and standard deviations (m/s) of ``u, v, w``.
    speed_m_s : float
        Convection speed, m/s.
    """

    def __init__(self, w20_m_s: float, alt_m: float, mean_ned_m_s, noise):
        self.lengths_m, self.sigmas_m_s = dryden_scales(w20_m_s, alt_m)
        mn, me, md = mean_ned_m_s
        self.speed_m_s = max(math.sqrt(mn * mn + me * me + md * md), 1.0)
        psi = math.atan2(me, mn) if (mn or me) else 0.0
        self._c, self._s = math.cos(psi), math.sin(psi)
        self.noise = noise
        self._u = 0.0
        self._ab = [0.0, 0.0, 0.0, 0.0]           # (a, b) of v, then of w
        self._dt = None
        self._coef = None

    def _discretise(self, dt: float) -> None:
        coef = []
        for i in range(3):
            T = self.lengths_m[i] / self.speed_m_s
            sig = self.sigmas_m_s[i]
            e = math.exp(-dt / T)
            if i == 0:
                coef.append((e, sig * math.sqrt(-math.expm1(-2.0 * dt / T))))
                continue
            beta = 2.0 / T
            x = beta * dt
            S = sig * sig * T                       # white-noise intensity
            q11 = S / (T * T) * _lower_gamma(1, x) / beta
            q12 = S / T ** 3 * _lower_gamma(2, x) / beta ** 2
            q22 = S / T ** 4 * _lower_gamma(3, x) / beta ** 3
            l11 = math.sqrt(q11)
            l21 = q12 / l11
            l22 = math.sqrt(max(q22 - l21 * l21, 0.0))
            coef.append((e, e * dt / T, l11, l21, l22))
        self._coef = coef
        self._dt = dt

    def step(self, dt_s: float) -> tuple[float, float, float]:
        """Advance the gusts by ``dt_s``.

        Parameters
        ----------
        dt_s : float
            Step length, s (the filters are re-discretised when it changes).

        Returns
        -------
        tuple of 3 float
            Gust velocity, NED, m/s.
        """
        if dt_s != self._dt:
            self._discretise(dt_s)
        cu, cv, cw = self._coef
        nz = self.noise
        self._u = cu[0] * self._u + cu[1] * nz()
        ab = self._ab
        out = []
        for k, c in ((0, cv), (2, cw)):
            e, g, l11, l21, l22 = c
            a, b = ab[k], ab[k + 1]
            n1, n2 = nz(), nz()
            a, b = e * a + l11 * n1, g * a + e * b + l21 * n1 + l22 * n2
            ab[k], ab[k + 1] = a, b
            out.append(SQ3 * a + (1.0 - SQ3) * b)
        u, v = self._u, out[0]
        return (self._c * u - self._s * v, self._s * u + self._c * v, out[1])
