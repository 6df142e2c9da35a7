"""Per-tick sensor arithmetic as flat kernels: rotor vibration phasors and ESC telemetry (numba when there).

The same source serves both paths, as :mod:`sitl.plant_kernel` does: :func:`compiled` builds
``numba.njit(cache=True)`` versions (no fastmath: IEEE arithmetic in source order; numba's complex
multiply, divide and ``cmath.exp`` are CPython's algorithms), the fallback (``SITL_NO_NUMBA=1`` or no numba)
calls the functions themselves on Python lists and complex numbers.  Both give what the former
per-sample Python code gave, bit for bit (``bench/trace_flight.py``; tests/unit/test_sensor_kernel.py).
"""
from __future__ import annotations

import cmath
import math

from .plant_kernel import JITABLE, _jitable

_COMPILED: dict = {}


def _fmod(x, y):
    """``math.fmod`` (exact: every correct implementation returns the same double); numba has no
    ``math.fmod``, its compiled form is ``numpy.fmod``."""
    return math.fmod(x, y)


def _tuple_set(t, i, v):
    """``t`` with item ``i`` replaced by ``v`` (compiled: numba's ``tuple_setitem``, the same tuple type)."""
    return t[:i] + (v,) + t[i + 1:]


if JITABLE:
    import numpy as _np
    from numba.cpython.unsafe.tuple import tuple_setitem as _tuple_setitem
    from numba.extending import overload as _overload

    @_overload(_tuple_set)
    def _tuple_set_compiled(t, i, v):
        return lambda t, i, v: _tuple_setitem(t, i, v)

    @_overload(_fmod)
    def _fmod_compiled(x, y):
        return lambda x, y: _np.fmod(x, y)


def compiled(fn):
    """The numba-compiled version of one of this module's entry points (built once per process, cached on disk).

    Parameters
    ----------
    fn : callable
        :func:`vibration_sample`, :func:`imu_vib_sample`, :func:`imu_esc_sample` or :func:`esc_values`.

    Returns
    -------
    numba dispatcher

    Raises
    ------
    RuntimeError
        numba is off (``SITL_NO_NUMBA=1`` at import) or not installed.
    """
    if not JITABLE:
        raise RuntimeError("the sensor kernel was imported without numba (SITL_NO_NUMBA=1 or numba missing)")
    f = _COMPILED.get(fn.__name__)
    if f is None:
        from numba import njit
        f = _COMPILED[fn.__name__] = njit(cache=True)(fn)
    return f


@_jitable
def vibration_sample(dt_s, rotor, spins, ph, zs, oa, ob, oc, coef):
    """Advance the rotor phasors by one IMU interval; the interval-averaged vibration
    (:meth:`sitl.sensor_models.RotorVibration.sample`).

    Parameters
    ----------
    dt_s : float
        IMU sample interval, s.
    rotor : sequence of n float
        Rotor speeds over the interval, rad/s.
    spins : float array, n
        Spin direction per rotor (+1 / -1).
    ph : float array, n
        Rotor phases, rad (updated).
    zs : complex array, n
        Phasors ``e^{i ph}`` (updated).
    oa, ob, oc : complex arrays, n
        Constant phase-offset phasors of the axial accel, the roll/pitch rate and the yaw rate.
    coef : float array, 4
        In-plane accel, axial accel, roll/pitch rate and yaw rate amplitudes over ``omega_ref^2``.

    Returns
    -------
    tuple of (tuple of 3 float, tuple of 3 float)
        Acceleration (m/s^2) and angular rate (rad/s) to add, body FRD.
    """
    axy = 0j
    gxy = 0j
    az = 0.0
    gz = 0.0
    for i in range(len(spins)):
        w = rotor[i]
        if not w > 0.0:
            continue
        d = spins[i] * w * dt_s
        p1 = ph[i] + d
        if not -1e4 < p1 < 1e4:
            p1 = _fmod(p1, 2.0 * math.pi)
        ph[i] = p1
        z1 = cmath.exp(1j * p1)
        km = (w * w) * ((z1 - zs[i]) * (-1j / d) if not -1e-9 < d < 1e-9 else z1)
        zs[i] = z1
        axy += km
        az += (km * oa[i]).real
        gxy += km * ob[i]
        gz += (km * oc[i]).real
    ka, kz, kg, kgz = coef[0], coef[1], coef[2], coef[3]
    return (ka * axy.real, ka * axy.imag, kz * az), (kg * gxy.real, kg * gxy.imag, kgz * gz)


@_jitable
def imu_vib_sample(ax, ay, az, gx, gy, gz, rotor, nz, ni, C, B, spins, ph, zs, oa, ob, oc, coef, out):
    """One IMU sample with rotor vibration (:meth:`sitl.sensors.Sensors.imu`'s arithmetic, in its order).

    Parameters
    ----------
    ax, ay, az : float
        True specific force, body FRD, m/s^2.
    gx, gy, gz : float
        True body rate, FRD, rad/s.
    rotor : sequence of n float
        Rotor speeds over the interval, rad/s.
    nz : float array
        Standard-normal samples; ``nz[ni:ni + 12]`` are this sample's draws, in the stream's order.
    ni : int
        Index of the first draw in ``nz``.
    C : float array, 5
        Gyro and accel white-noise sigma (rad/s, m/s^2), gyro and accel bias walk per sample, IMU interval (s).
    B : float array, 6
        Gyro bias (rad/s) then accel bias (m/s^2), FRD (updated: the random walk).
    spins, ph, zs, oa, ob, oc, coef : arrays
        The rotor vibration's state and constants (:func:`vibration_sample`; ``ph`` and ``zs`` updated).
    out : float array, 6
        Output: specific force (m/s^2) then body rate (rad/s), FRD, with bias, noise and vibration.
    """
    sg, sa, rwg, rwa = C[0], C[1], C[2], C[3]
    B[0] += rwg * nz[ni]
    B[3] += rwa * nz[ni + 1]
    B[1] += rwg * nz[ni + 2]
    B[4] += rwa * nz[ni + 3]
    B[2] += rwg * nz[ni + 4]
    B[5] += rwa * nz[ni + 5]
    ax, ay, az = ax + B[3] + sa * nz[ni + 6], ay + B[4] + sa * nz[ni + 7], az + B[5] + sa * nz[ni + 8]
    gx, gy, gz = gx + B[0] + sg * nz[ni + 9], gy + B[1] + sg * nz[ni + 10], gz + B[2] + sg * nz[ni + 11]
    va, vg = vibration_sample(C[4], rotor, spins, ph, zs, oa, ob, oc, coef)
    out[0] = ax + va[0]
    out[1] = ay + va[1]
    out[2] = az + va[2]
    out[3] = gx + vg[0]
    out[4] = gy + vg[1]
    out[5] = gz + vg[2]


@_jitable
def _round_fast(x, scale):
    """``(round(x, ndigits), 0)`` for ``scale = 10^ndigits`` when the fast rule of
    :func:`sitl.sensor_models.round_fixed` applies, else ``(x, 1)`` (the caller rounds)."""
    y = x * scale
    if -1e9 < y < 1e9:
        k = float(round(y))
        if -0.499999 < y - k < 0.499999:
            if k != 0.0:
                return k / scale, 0
            return math.copysign(0.0, x), 0
    return x, 1


@_jitable
def esc_values(om, k, i0, w_idle, out):
    """ESC telemetry values (:meth:`sitl.lockstep.Simulation.esc_telemetry`): speeds to 0.1 rad/s, currents to
    0.01 A.

    Parameters
    ----------
    om : sequence of n float
        Rotor speeds, rad/s.
    k : float
        Current per cubed speed, ``k_m k_n / (0.7 V)``, A s^3/rad^3.
    i0 : float
        No-load current, A.
    w_idle : float
        Speed below which the no-load current fades in, rad/s.
    out : float array, 3 n
        Output: rounded speeds, rounded currents, then the unrounded currents (rad/s, A).

    Returns
    -------
    int
        Number of values the fast rounding left alone (then ``out`` holds them unrounded: round them with
        ``round``).
    """
    n = len(om)
    slow = 0
    for i in range(n):
        w = om[i]
        a = abs(w) / w_idle
        c = k * w * w * w + i0 * (a if a < 1.0 else 1.0)      # min(1.0, a)
        out[2 * n + i] = c
        r, s = _round_fast(w, 10.0)
        out[i] = r
        slow += s
        r, s = _round_fast(c, 100.0)
        out[n + i] = r
        slow += s
    return slow


#: layout of the packed float array of :func:`imu_esc_sample` (then ``spins`` and ``ph``, n each, the ESC
#: constants ``k_m k_n``, ``i0`` and ``w_idle``, and the output, 6 + 3 n)
F_C, F_B, F_COEF, F_SPINS, F_SIZE = 0, 5, 11, 15, 15


@_jitable
def imu_esc_sample(ax, ay, az, R, nz, ni, F, Z, voltage_v):
    """The IMU sample with vibration (:func:`imu_vib_sample`) and the ESC values (:func:`esc_values`) in one
    call, on packed arrays (fewer arguments: the call's cost is mostly the arguments' unboxing).

    Parameters
    ----------
    ax, ay, az : float
        True specific force, body FRD, m/s^2.
    R : tuple of 3 + n float
        True body rate, FRD, rad/s, then the rotor speeds, rad/s (the state's ``x[10:]``).
    nz : float array
        Standard-normal samples; ``nz[ni:ni + 12]`` are this sample's draws.
    ni : int
        Index of the first draw in ``nz``.
    F : float array, :data:`F_SIZE` + 5 n + 9
        ``C`` (5) and ``B`` (6, updated) of :func:`imu_vib_sample`, the vibration's ``coef`` (4), its ``spins``
        (n) and phases ``ph`` (n, updated); the ESC model's ``k_m k_n`` (the shaft power per cubed rotor speed,
        W s^3/rad^3), :func:`esc_values`' ``i0`` (A) and ``w_idle`` (rad/s); then the output (6 + 3 n): the
        IMU sample (specific force m/s^2, rate rad/s, FRD), then :func:`esc_values`' output.
    Z : complex array, 4 n
        The vibration's phasors ``zs`` (updated), then ``oa``, ``ob``, ``oc``.
    voltage_v : float
        Pack voltage, V: the ESC current per cubed speed is ``k_m k_n / (0.7 max(voltage_v, 1))``.

    Returns
    -------
    int
        :func:`esc_values`' count of values left unrounded.
    """
    n = len(Z) // 4
    rot = R[3:]
    e = F_SPINS + 2 * n
    out = F[e + 3:e + 9 + 3 * n]
    imu_vib_sample(ax, ay, az, R[0], R[1], R[2], rot, nz, ni, F[F_C:F_C + 5], F[F_B:F_B + 6],
                   F[F_SPINS:F_SPINS + n], F[F_SPINS + n:F_SPINS + 2 * n], Z[0:n], Z[n:2 * n], Z[2 * n:3 * n],
                   Z[3 * n:4 * n], F[F_COEF:F_COEF + 4], out[0:6])
    k = F[e] / (0.7 * (1.0 if 1.0 > voltage_v else voltage_v))      # Simulation._esc_k: max(v, 1.0) written out
    return esc_values(rot, k, F[e + 1], F[e + 2], out[6:])


@_jitable
def imu_esc_tuples(acc, X, nz, ni, F, Z, voltage_v):
    """:func:`imu_esc_sample` on the plant's whole state, its results as the records' tuples (a compiled call
    returns them for less than the Python code that would slice its output array into them).

    Parameters
    ----------
    acc : tuple of 3 float
        True specific force, body FRD, m/s^2.
    X : tuple of 13 + n float
        The plant's state (:mod:`sitl.dynamics`): its body rates (FRD, rad/s) and rotor speeds (rad/s) are read.
    nz, ni, F, Z, voltage_v
        As :func:`imu_esc_sample` (``F`` and ``Z`` updated, the output written into ``F`` as there).

    Returns
    -------
    accel : tuple of 3 float
        Specific force with bias, noise and vibration, body FRD, m/s^2.
    gyro : tuple of 3 float
        Body rate with bias, noise and vibration, FRD, rad/s.
    speeds : tuple of n float
        Rotor speeds to 0.1 rad/s.
    currents : tuple of n float
        ESC currents to 0.01 A.
    slow : int
        :func:`imu_esc_sample`'s count of values left unrounded (then round the output in ``F`` instead).
    """
    slow = imu_esc_sample(acc[0], acc[1], acc[2], X[10:], nz, ni, F, Z, voltage_v)
    n = len(Z) // 4
    e = F_SPINS + 2 * n + 3
    sp = cu = X[13:]
    for i in range(n):
        sp = _tuple_set(sp, i, float(F[e + 6 + i]))
        cu = _tuple_set(cu, i, float(F[e + 6 + n + i]))
    return ((float(F[e]), float(F[e + 1]), float(F[e + 2])), (float(F[e + 3]), float(F[e + 4]), float(F[e + 5])),
            sp, cu, slow)


__all__ = ["compiled", "esc_values", "imu_esc_sample", "imu_esc_tuples", "imu_vib_sample", "vibration_sample"]
