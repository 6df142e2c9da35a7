"""Environment: wind (constant plus seeded Gauss-Markov gusts or Dryden turbulence) and a buffered normal-noise source."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .turbulence import W20_M_S, Dryden


class Noise:
    """Standard normal samples drawn from an injected Generator in blocks (fast, deterministic).

    ``noise()`` returns the next sample.

    Parameters
    ----------
    rng : numpy.random.Generator
        The seeded generator (design rule 8: randomness is injected).
    block : int
        Samples drawn per refill.
    """

    def __init__(self, rng: np.random.Generator, block: int = 8192):
        self._rng = rng
        self._block = block
        self._buf: list[float] = []
        self._arr = np.zeros(0)           # the current block as an array (compiled sensor kernels read it)
        self._i = 0

    def __call__(self) -> float:
        if self._i >= len(self._buf):
            self._arr = self._rng.standard_normal(self._block)
            self._buf = self._arr.tolist()
            self._i = 0
        v = self._buf[self._i]
        self._i += 1
        return v

    def take(self, k: int) -> list[float]:
        """The next k samples of the same stream (identical to k calls).

        Parameters
        ----------
        k : int
            Number of samples.

        Returns
        -------
        list of float
            k standard-normal samples.
        """
        i, buf = self._i, self._buf
        if i + k <= len(buf):
            self._i = i + k
            return buf[i:i + k]
        return [self() for _ in range(k)]

    def take_array(self, k: int) -> tuple[np.ndarray, int]:
        """The next k samples of the same stream as an array and an index (for a compiled kernel).

        Parameters
        ----------
        k : int
            Number of samples.

        Returns
        -------
        tuple of (numpy.ndarray, int)
            An array and the index of the first of the k samples in it (the current block when it holds
            them; else a new array of exactly those k samples, index 0).
        """
        i = self._i
        if i + k <= len(self._buf):
            self._i = i + k
            return self._arr, i
        return np.array(self.take(k)), 0


@dataclass(frozen=True, slots=True)
class WindConfig:
    """Mean wind (NED, m/s) plus first-order Gauss-Markov gusts and/or Dryden turbulence.

    Attributes
    ----------
    mean_ned_m_s : tuple of 3 float
        Mean wind velocity (air motion), NED, m/s.
    gust_std_m_s : float
        Stationary standard deviation of the horizontal Gauss-Markov gusts, m/s (vertical is half).
    gust_tau_s : float
        Gust correlation time constant, s.
    dryden_w20_m_s : float
        Dryden turbulence (:mod:`sitl.turbulence`, MIL-F-8785C low altitude): wind speed at 20 ft that sets
        its intensities, m/s; 0 = off.
    dryden_alt_m : float
        Height above ground the Dryden scale lengths are taken at, m.
    """
    mean_ned_m_s: tuple[float, float, float] = (0.0, 0.0, 0.0)
    gust_std_m_s: float = 0.0
    gust_tau_s: float = 2.0
    dryden_w20_m_s: float = 0.0
    dryden_alt_m: float = 10.0

    @staticmethod
    def parse(text: str) -> "WindConfig":
        """``MEAN[:GUST_STD[:TAU]]`` or ``MEAN:dryden[:W20[:ALT]]``, MEAN = ``N,E[,D]`` or ``SPEED@FROM_DEG``.

        Examples: ``5,0``, ``3,2:1.0:2.0``, ``6@270``, ``5,0:dryden`` (W20 = the mean wind speed),
        ``6@270:dryden:moderate``, ``4,0:dryden:5:20``.

        Parameters
        ----------
        text : str
            ``N,E[,D]`` wind velocity NED (m/s), or ``SPEED@FROM_DEG`` (m/s, meteorological direction
            the wind blows from, degrees clockwise from north); then either ``:GUST_STD`` (m/s) and
            ``:TAU`` (s) of Gauss-Markov gusts, or ``:dryden`` followed by the wind speed at 20 ft W20 (m/s,
            or ``light`` / ``moderate`` / ``severe``: 15 / 30 / 45 kt; default the mean wind speed) and the
            height the turbulence scales are taken at (m, default 10).

        Returns
        -------
        WindConfig

        Raises
        ------
        ValueError
            One line naming the expected forms (for the ``--wind`` option).
        """
        try:
            mean_part, _, rest = text.partition(":")
            if "@" in mean_part:
                speed, direction = (float(s) for s in mean_part.split("@"))
                # meteorological: direction the wind blows FROM, degrees clockwise from north
                rad = math.radians(direction)
                mean = (-speed * math.cos(rad), -speed * math.sin(rad), 0.0)
            else:
                vals = [float(s) for s in mean_part.split(",")]
                if len(vals) not in (2, 3):
                    raise ValueError
                mean = (vals[0], vals[1], vals[2] if len(vals) == 3 else 0.0)
            gust, tau, w20, alt = 0.0, 2.0, 0.0, 10.0
            g = rest.split(":") if rest else []
            if g and g[0].strip().lower() == "dryden":
                if len(g) > 3:
                    raise ValueError
                w20 = math.hypot(mean[0], mean[1])
                if len(g) > 1:
                    key = g[1].strip().lower()
                    w20 = W20_M_S[key] if key in W20_M_S else float(key)
                if len(g) > 2:
                    alt = float(g[2])
                if not w20 > 0 or not alt > 0:
                    raise ValueError
            elif g:
                if len(g) > 2:
                    raise ValueError
                gust = float(g[0])
                if len(g) > 1:
                    tau = float(g[1])
            if not all(math.isfinite(v) for v in (*mean, gust, tau, w20, alt)) or gust < 0 or tau <= 0:
                raise ValueError
        except ValueError:
            raise ValueError(f"--wind {text!r}: expected N,E[,D][:GUST_STD[:TAU]] or SPEED@FROM_DEG[:GUST_STD[:TAU]], "
                             "or either mean followed by :dryden[:W20|light|moderate|severe[:ALT_M]]") from None
        return WindConfig(mean, gust, tau, w20, alt)


class Wind:
    """Mean wind plus Gauss-Markov gusts ``g' = -g / tau + sqrt(2 sigma^2 / tau) w`` (discretised exactly) plus
    Dryden turbulence (:class:`sitl.turbulence.Dryden`) when configured.

    Parameters
    ----------
    cfg : WindConfig
        Mean wind and gust statistics.
    noise : Noise
        Standard-normal source (three draws per step with Gauss-Markov gusts, five with Dryden).

    Attributes
    ----------
    gust : list of 3 float
        Current Gauss-Markov gust velocity, NED, m/s.
    turbulence : tuple of 3 float
        Current Dryden gust velocity, NED, m/s.
    """

    def __init__(self, cfg: WindConfig, noise: Noise):
        self.cfg = cfg
        self.noise = noise
        self.gust = [0.0, 0.0, 0.0]
        self.turbulence = (0.0, 0.0, 0.0)
        self._dryden = Dryden(cfg.dryden_w20_m_s, cfg.dryden_alt_m, cfg.mean_ned_m_s, noise) \
            if cfg.dryden_w20_m_s > 0.0 else None
        self._calm = None                  # (cfg, wind) once the wind is constant (no gusts, no turbulence)

    def step(self, dt_s: float) -> tuple[float, float, float]:
        """Advance the gusts by one step.

        Parameters
        ----------
        dt_s : float
            Step length, s.

        Returns
        -------
        tuple of 3 float
            Wind velocity (mean + gusts + turbulence), NED, m/s.
        """
        c = self.cfg
        calm = self._calm
        if calm is not None and calm[0] is c:
            return calm[1]                 # no gusts, no turbulence: the wind of the first step, unchanged
        if c.gust_std_m_s > 0.0:
            a = math.exp(-dt_s / c.gust_tau_s)
            b = c.gust_std_m_s * math.sqrt(1.0 - a * a)
            g = self.gust
            for i in range(3):
                scale = 0.5 if i == 2 else 1.0
                g[i] = a * g[i] + b * scale * self.noise()
        m = c.mean_ned_m_s
        if self._dryden is None:
            w = (m[0] + self.gust[0], m[1] + self.gust[1], m[2] + self.gust[2])
            if not c.gust_std_m_s > 0.0:   # the gusts (only this method changes them) stay as they are
                self._calm = (c, w)
            return w
        t = self.turbulence = self._dryden.step(dt_s)
        return (m[0] + self.gust[0] + t[0], m[1] + self.gust[1] + t[1], m[2] + self.gust[2] + t[2])
