"""The compiled path of :meth:`sitl.sensors.Sensors.imu` when the IMU has rotor vibration: one call of
:func:`sitl.sensor_kernel.imu_vib_sample` per sample (or of :func:`sitl.sensor_kernel.imu_esc_sample`, which
also computes the ESC telemetry values) instead of the per-axis Python arithmetic and separate kernel calls.
The same draws from the noise stream in the same order and the same arithmetic in the same order: the samples
are bit for bit those of the Python path (tests/unit/test_sensor_kernel.py, tests/unit/test_sim_compiled.py).

The IMU biases and the vibration's state live in two packed arrays (``F`` float, ``Z`` complex; layout
:data:`sitl.sensor_kernel.F_SIZE`); ``Sensors.gyro_bias`` / ``accel_bias`` and the vibration's arrays
(``RotorVibration.phase`` and its kernel arguments) are views of them, so every path reads one state.
"""
from __future__ import annotations

import numpy as np

from autopilot.messages import EscSample, ImuSample

from . import sensor_kernel as SK
from .plant_jit import entry_point
from .records import builder
from .sensor_models import round_fixed

_imu_sample, _esc_sample = builder(ImuSample), builder(EscSample)


def setup(sensors) -> None:
    """Pack the IMU biases and the vibration's state into the kernel arrays, and compile (or load) the fused
    IMU + ESC kernel of the simulator's step now, not at the first sample (one call on scratch arrays, rotors at
    rest: no draw, no state change); the IMU-only kernel (:meth:`sitl.sensors.Sensors.imu`) compiles at its first
    call.

    Parameters
    ----------
    sensors : Sensors
        A sensor set whose ``vibration`` is compiled (:class:`sitl.sensor_models.RotorVibration`).
    """
    s, v = sensors, sensors.vibration
    n = v.n
    spins, ph, zs, oa, ob, oc, coef = v._args
    F = np.zeros(SK.F_SIZE + 5 * n + 9)      # ... spins, phases, the ESC constants (set_esc_constants), the output
    F[SK.F_B:SK.F_B + 6] = list(s.gyro_bias) + list(s.accel_bias)
    F[SK.F_COEF:SK.F_COEF + 4] = coef
    F[SK.F_SPINS:SK.F_SPINS + n] = spins
    F[SK.F_SPINS + n:SK.F_SPINS + 2 * n] = ph
    Z = np.concatenate((zs, oa, ob, oc))
    s._imu_F, s._imu_Z = F, Z
    views(s)


def views(sensors) -> None:
    """(Re)make the views of the packed arrays (the biases, the vibration's state, the kernel's slices) and the
    fused kernel's entry point: after :func:`setup`, and after unpickling (a pickled view becomes a copy).

    Parameters
    ----------
    sensors : Sensors
        A sensor set with ``_imu_F`` and ``_imu_Z`` (:func:`setup`).
    """
    s, v = sensors, sensors.vibration
    n = v.n
    F, Z = s._imu_F, s._imu_Z
    v._args = (F[SK.F_SPINS:SK.F_SPINS + n], F[SK.F_SPINS + n:SK.F_SPINS + 2 * n], Z[0:n], Z[n:2 * n],
               Z[2 * n:3 * n], Z[3 * n:4 * n], F[SK.F_COEF:SK.F_COEF + 4])
    v.phase = v._args[1]
    s.gyro_bias, s.accel_bias = F[SK.F_B:SK.F_B + 3], F[SK.F_B + 3:SK.F_B + 6]
    s._imu_C = F[SK.F_C:SK.F_C + 5]
    s._imu_B = F[SK.F_B:SK.F_B + 6]
    s._imu_out = F[SK.F_SPINS + 2 * n + 3:]
    s._imu_out6 = s._imu_out[0:6]
    s._imu_kernel = SK.compiled(SK.imu_vib_sample)
    s._imu_key = None
    # the fused kernel of the simulator's step (sensor_kernel.imu_esc_tuples: imu_esc_sample on the whole state,
    # returning the records' tuples), compiled (or loaded) now, called through its entry point (every call passes
    # these types: sitl.plant_jit.entry_point); the IMU-only kernel compiles at its first call
    s._imu_tuples_ep = entry_point(SK.compiled(SK.imu_esc_tuples), ((0.0,) * 3, (0.0,) * (13 + n), np.zeros(12), 0,
                                                                    F, Z, 0.0))


def set_esc_constants(sensors, kmn: float, i0: float, w_idle: float) -> None:
    """Give the fused IMU + ESC kernel the ESC current model's constants (:func:`sitl.sensor_kernel.esc_values`).

    Parameters
    ----------
    sensors : Sensors
        A sensor set packed by :func:`setup`.
    kmn : float
        ``k_m k_n``: the rotors' shaft power per cubed speed, W s^3/rad^3.
    i0 : float
        No-load current of one motor and its ESC, A.
    w_idle : float
        Speed below which the no-load current fades in, rad/s.
    """
    e = SK.F_SPINS + 2 * sensors.vibration.n
    sensors._imu_F[e:e + 3] = (kmn, i0, w_idle)


def set_coeffs(sensors, c) -> None:
    """Copy the IMU's noise coefficients into the kernels' packed array (once per preset and interval).

    Parameters
    ----------
    sensors : Sensors
        A sensor set packed by :func:`setup`.
    c : tuple
        ``Sensors.imu_coeffs()``: (preset, dt s, gyro sigma rad/s, accel sigma m/s^2, gyro and accel bias walk
        per sample).
    """
    sensors._imu_C[:] = (c[2], c[3], c[4], c[5], c[1])
    sensors._imu_key = c


_coeffs = set_coeffs


def esc_rounded(t_us: int, R, v) -> EscSample:
    """The ESC sample of :func:`sitl.sensor_kernel.imu_esc_sample`'s output when a value is near a rounding tie.

    Parameters
    ----------
    t_us : int
        Sample time, us.
    R : tuple of 3 + n float
        The kernel's ``R`` argument: body rates (FRD, rad/s), then the rotor speeds (rad/s).
    v : list of float
        The kernel's output (``Sensors._imu_out``): IMU (6), rounded speeds and currents, unrounded currents (A).

    Returns
    -------
    EscSample
        The rotor speeds to 0.1 rad/s and the currents to 0.01 A, as ``round`` rounds them.
    """
    n = len(R) - 3
    return _esc_sample(t_us, tuple([round_fixed(w, 1, 10.0) for w in R[3:]]),
                       tuple([round_fixed(c, 2, 100.0) for c in v[6 + 2 * n:6 + 3 * n]]))


def imu_compiled(sensors, t_us: int, accel_frd, gyro_frd, rotor_rad_s, c) -> ImuSample:
    """:meth:`sitl.sensors.Sensors.imu` with its vibration, in one compiled call.

    Parameters
    ----------
    sensors : Sensors
        The sensor set (its preset, noise stream, packed state from :func:`setup`, offsets).
    t_us : int
        Current simulation time, us.
    accel_frd : sequence of 3 float
        True specific force, body FRD, m/s^2.
    gyro_frd : sequence of 3 float
        True body rate, FRD, rad/s.
    rotor_rad_s : sequence of float
        Rotor speeds over the last sample interval, rad/s.
    c : tuple
        ``Sensors._imu_coeffs``: (preset, dt s, gyro sigma rad/s, accel sigma m/s^2, gyro and accel bias walk
        per sample).

    Returns
    -------
    ImuSample
    """
    s = sensors
    if s._imu_key is not c:
        _coeffs(s, c)
    nz, ni = s.noise.take_array(12)
    out = s._imu_out6
    s._imu_kernel(accel_frd[0], accel_frd[1], accel_frd[2], gyro_frd[0], gyro_frd[1], gyro_frd[2],
                  tuple(rotor_rad_s), nz, ni, s._imu_C, s._imu_B, *s.vibration._args, out)
    v = out.tolist()
    sample = ImuSample(t_us, (v[0], v[1], v[2]), (v[3], v[4], v[5]))
    return sample if s.offsets is None else s.offsets.imu(sample)


def imu_esc(sensors, t_us: int, accel_frd, x, voltage_v: float):
    """The IMU sample (as :func:`imu_compiled`) and the ESC telemetry in one compiled call.

    Parameters
    ----------
    sensors : Sensors
        As :func:`imu_compiled`.
    t_us : int
        Current simulation time, us.
    accel_frd : sequence of 3 float
        True specific force, body FRD, m/s^2.
    x : list of 13 + n float
        The plant's state (:mod:`sitl.dynamics`): its body rates (FRD, rad/s) and rotor speeds (rad/s) are read.
    voltage_v : float
        Pack voltage, V (the ESC current model's other constants: :func:`set_esc_constants`).

    Returns
    -------
    imu : ImuSample
    esc : EscSample
        ``t_us``; the rotor speeds to 0.1 rad/s and the ESC currents to 0.01 A (as ``round`` rounds them).
    """
    s = sensors
    c = s._imu_coeffs
    if c[0] is not s.p or c[1] != s.dt_imu:          # Sensors.imu_coeffs' test, inlined
        c = s.imu_coeffs()
    if s._imu_key is not c:
        _coeffs(s, c)
    noise = s.noise                                  # Noise.take_array(12), inlined
    ni = noise._i
    if ni + 12 <= len(noise._buf):
        noise._i = ni + 12
        nz = noise._arr
    else:
        nz, ni = noise.take_array(12)
    X = tuple(x)
    accel, gyro, speeds, currents, slow = s._imu_tuples_ep((accel_frd[0], accel_frd[1], accel_frd[2]), X, nz, ni,
                                                          s._imu_F, s._imu_Z, voltage_v)
    sample = _imu_sample(t_us, accel, gyro)
    if s.offsets is not None:
        sample = s.offsets.imu(sample)
    if slow:                                         # a value near a rounding tie: round() decides
        return sample, esc_rounded(t_us, X[10:], s._imu_out.tolist())
    return sample, _esc_sample(t_us, speeds, currents)


__all__ = ["esc_rounded", "imu_compiled", "imu_esc", "set_coeffs", "set_esc_constants", "setup", "views"]
