"""Error processes of the simulated sensors: Gauss-Markov biases and rotor vibration (pure, seeded).

All randomness comes from an injected :class:`sitl.environment.Noise` (standard normal, drawn in blocks),
nothing allocates per sample.

* :class:`GaussMarkov3` -- three independent first-order Gauss-Markov processes ``b' = -b / tau + w``
  with the **exact** discretisation ``b_k+1 = phi b_k + sigma sqrt(1 - phi^2) n``, ``phi = exp(-dt / tau)``,
  parameterised by their stationary standard deviation ``sigma`` (tau = inf: a pure random walk of
  ``sigma`` per sqrt(second)).  Used for the GNSS position error (PX4-Gazebo's "random walk with a
  correlation time", 60 s), the barometer drift, the magnetometer bias (Gazebo: 600 s) and the IMU biases.

  Note on PX4-SITL_gazebo-classic's GNSS plugin: it adds ``random_walk * sqrt(dt) * n * dt`` and
  subtracts ``bias / tau`` once per *world step* (not times dt), so its 2 (m/s)/sqrt(Hz), 60 s error is
  in effect a few millimetres; read as a continuous process the same figures would give 11 m.  Neither is
  a receiver; we keep Gazebo's 60 s correlation time and give the presets a receiver-like stationary
  error (decimetres, the metre-level CEP of a single-frequency receiver being mostly this slow part),
  sized so that PX4's pre-arm drift checks pass on the ground as they do with a real receiver
  (``EKF2_REQ_HDRIFT`` 0.1 m/s on a 10 s low-pass of the position change).
* :class:`RotorVibration` -- the once-per-revolution imbalance of each rotor: a force rotating in the
  rotor plane (body x/y) plus an axial and an angular component, amplitude proportional to the rotor
  speed squared (an imbalance ``m e Omega^2``), each rotor at its own phase; the IMU gets the average over
  its sample interval (what a delta-velocity / delta-angle IMU integrates), so a fast rotor is attenuated
  by ``sinc`` as on a real board.
"""
from __future__ import annotations

import cmath
import math

from . import sensor_kernel
from .plant_jit import numba_default
from .environment import Noise


def round_fixed(x: float, ndigits: int, scale: float) -> float:
    """``round(x, ndigits)`` bit for bit, about four times faster on ordinary values.

    CPython rounds the exact binary value of ``x`` to ``ndigits`` decimals (half to even) and returns the
    double nearest to that decimal.  With ``y = x * scale`` (rounded) within 1e-6 of no half-integer and
    ``|y| < 1e9`` (the rounding error of the product is below 1.2e-7), the exact ``x * 10^ndigits`` rounds
    to the same integer ``k`` as ``y``, and ``k / scale`` (correctly rounded) is that nearest double; every
    other value (near a tie, huge, NaN, infinite) goes to ``round`` itself.

    Parameters
    ----------
    x : float
        The value.
    ndigits : int
        Decimals to keep (0 to 22, so that ``scale`` is exact).
    scale : float
        ``10.0 ** ndigits``.

    Returns
    -------
    float
        ``round(x, ndigits)``.
    """
    y = x * scale
    if -1e9 < y < 1e9:
        k = round(y)
        if -0.499999 < y - k < 0.499999:
            return k / scale if k else math.copysign(0.0, x)
    return round(x, ndigits)


def gauss_markov_coeffs(dt_s: float, tau_s: float, sigma: float) -> tuple[float, float]:
    """State transition and driving-noise standard deviation of a discretised Gauss-Markov process.

    Parameters
    ----------
    dt_s : float
        Step, s.
    tau_s : float
        Correlation time, s (``math.inf``: random walk).
    sigma : float
        Stationary standard deviation (per sqrt(s) for a random walk), in the process's unit.

    Returns
    -------
    tuple of (float, float)
        ``phi`` and the standard deviation of the per-step increment.
    """
    if math.isinf(tau_s):
        return 1.0, sigma * math.sqrt(dt_s)
    phi = math.exp(-dt_s / tau_s)
    return phi, sigma * math.sqrt(max(0.0, 1.0 - phi * phi))


class GaussMarkov3:
    """Three independent first-order Gauss-Markov processes stepped at a fixed interval.

    Parameters
    ----------
    sigma : tuple of 3 float
        Stationary standard deviation per axis (the unit of the process; per sqrt(s) when ``tau_s`` is
        infinite).
    tau_s : float
        Correlation time, s (``math.inf``: random walk).
    dt_s : float
        Step interval, s.
    noise : Noise
        Standard-normal source.
    start : str
        ``"stationary"``: the initial value is drawn from the stationary distribution (a receiver that has
        been on for a while); ``"zero"``: starts at zero (needs a finite ``tau_s`` to matter).

    Attributes
    ----------
    value : list of 3 float
        Current value per axis.
    """

    __slots__ = ("_phi", "_q", "value", "_noise")

    def __init__(self, sigma, tau_s: float, dt_s: float, noise: Noise, start: str = "stationary"):
        self._noise = noise
        cs = [gauss_markov_coeffs(dt_s, tau_s, s) for s in sigma]
        self._phi = tuple(c[0] for c in cs)
        self._q = tuple(c[1] for c in cs)
        if start == "stationary" and not math.isinf(tau_s):
            self.value = [s * noise() for s in sigma]
        else:
            self.value = [0.0, 0.0, 0.0]

    def step(self) -> list:
        """Advance one interval (three draws from the noise stream).

        Returns
        -------
        list of 3 float
            The new value (the same list object as :attr:`value`).
        """
        n = self._noise.take(3)
        v, p, q = self.value, self._phi, self._q
        v[0] = p[0] * v[0] + q[0] * n[0]
        v[1] = p[1] * v[1] + q[1] * n[1]
        v[2] = p[2] * v[2] + q[2] * n[2]
        return v

    def step_take(self, k: int) -> tuple[list, list]:
        """:meth:`step`, then the next ``k`` samples of the same noise stream, in one draw.

        Parameters
        ----------
        k : int
            Further samples wanted (the caller's white noise), drawn right after the step's three.

        Returns
        -------
        value : list of 3 float
            The new value (the same list object as :attr:`value`).
        draws : list of float
            Three draws of the step, then the ``k`` further samples (``draws[3:]``).
        """
        n = self._noise.take(3 + k)
        v, p, q = self.value, self._phi, self._q
        v[0] = p[0] * v[0] + q[0] * n[0]
        v[1] = p[1] * v[1] + q[1] * n[1]
        v[2] = p[2] * v[2] + q[2] * n[2]
        return v, n


class RotorVibration:
    """Once-per-revolution rotor vibration seen by the IMU (accelerometer and gyro), body FRD.

    Per rotor i at speed ``w_i`` (rad/s) and phase ``p_i`` (advancing in its spin direction), with
    ``k_i = (w_i / w_ref)^2``::

        accel = k_i (A_xy cos p_i, A_xy sin p_i, A_z cos(p_i + a_i))
        gyro  = k_i (G_xy cos(p_i + b_i), G_xy sin(p_i + b_i), G_z cos(p_i + c_i))

    averaged over each sample interval, summed over the rotors.  The phase offsets ``a_i, b_i, c_i`` and
    the initial phases are drawn once from the noise stream (deterministic per seed).

    Parameters
    ----------
    spins : sequence of int
        Spin direction per rotor (+1 counter-clockwise seen from above, -1 clockwise).
    omega_ref_rad_s : float
        Rotor speed at which the amplitudes apply (the airframe's maximum), rad/s.
    accel_amp_m_s2 : tuple of 2 float
        Acceleration amplitude (in-plane, axial) per rotor at ``omega_ref_rad_s``, m/s^2.
    gyro_amp_rad_s : tuple of 2 float
        Angular-rate amplitude (roll/pitch, yaw) per rotor at ``omega_ref_rad_s``, rad/s.
    noise : Noise
        Standard-normal source (initial phases and offsets).
    compiled : bool or None
        Run :func:`sitl.sensor_kernel.vibration_sample` compiled by numba (None:
        :func:`sitl.plant_jit.numba_default`); the pure-Python path gives the same samples.
    """

    def __init__(self, spins, omega_ref_rad_s: float, accel_amp_m_s2, gyro_amp_rad_s, noise: Noise,
                 compiled: bool | None = None):
        self.spins = tuple(1.0 if s >= 0 else -1.0 for s in spins)
        self.n = len(self.spins)
        self._inv_ref2 = 1.0 / (omega_ref_rad_s * omega_ref_rad_s)
        self.axy, self.az = accel_amp_m_s2
        self.gxy, self.gz = gyro_amp_rad_s
        # uniform angles: the direction of a pair of standard normals
        self.phase = [math.atan2(noise(), noise()) for _ in range(self.n)]
        offs = [[math.atan2(noise(), noise()) for _ in range(3)] for _ in range(self.n)]
        # phasors: e^{i p} per rotor and its constant offsets e^{i a}, e^{i b}, e^{i c}
        self._z = [cmath.exp(1j * p) for p in self.phase]
        self._oa = [cmath.exp(1j * o[0]) for o in offs]
        self._ob = [cmath.exp(1j * o[1]) for o in offs]
        self._oc = [cmath.exp(1j * o[2]) for o in offs]
        s = self._inv_ref2
        coef = [self.axy * s, self.az * s, self.gxy * s, self.gz * s]
        self.compiled = numba_default() if compiled is None else bool(compiled)
        if self.compiled:
            import numpy as np
            self._kernel = sensor_kernel.compiled(sensor_kernel.vibration_sample)
            c = np.complex128
            self._args = (np.array(self.spins), np.array(self.phase), np.array(self._z, dtype=c),
                          np.array(self._oa, dtype=c), np.array(self._ob, dtype=c), np.array(self._oc, dtype=c),
                          np.array(coef))
            self.phase = self._args[1]           # the kernel's arrays are the state
            # compiled (or loaded) at its first call: the simulator's compiled step samples the vibration in
            # sitl.sensor_imu's fused kernel, so a fresh install's first start does not wait for this one
        else:
            self._kernel = sensor_kernel.vibration_sample
            self._args = (self.spins, self.phase, self._z, self._oa, self._ob, self._oc, coef)

    def sample(self, dt_s: float, rotor_rad_s) -> tuple[tuple, tuple]:
        """Advance the rotor phases by one IMU interval and return the interval-averaged vibration.

        With the phasor ``z = e^{i p}``, the mean of ``z`` over an interval in which the phase advances by
        ``d`` is ``(z1 - z0) / (i d)``: its real and imaginary parts are the means of ``cos p`` and ``sin p``.

        Parameters
        ----------
        dt_s : float
            IMU sample interval, s.
        rotor_rad_s : sequence of float
            Rotor speeds over the interval, rad/s (magnitudes, >= 0; the spin directions come from ``spins``).

        Returns
        -------
        tuple of (tuple of 3 float, tuple of 3 float)
            Acceleration (m/s^2) and angular rate (rad/s) to add, body FRD.
        """
        if self.compiled:
            return self._kernel(dt_s, tuple(rotor_rad_s), *self._args)
        return self._kernel(dt_s, rotor_rad_s, *self._args)


__all__ = ["GaussMarkov3", "RotorVibration", "gauss_markov_coeffs", "round_fixed"]
