"""One control tick's inner loops as one flat kernel (numba-compiled when it is there), and the control kernels'
disk-cache helpers.

:func:`inner_step` is ``FlightStack._inner_loops``' arithmetic: :func:`~autopilot.control.inner_kernel.attitude_rates`,
:func:`~autopilot.control.inner_kernel.rate_step`, the battery scale, the mixer's exact allocation and the thrust
curve, one call per control tick.  The house pattern of :mod:`autopilot.control.inner_kernel` (one source, an
explicit-signature ``numba.njit(cache=True)`` or the function itself; the same doubles, tests/unit/test_inner_kernel.py).
:func:`cache_warm` and :func:`warm_up` serve a shell that starts on a cold numba cache
(:func:`~autopilot.control.inner_kernel.compiled_default`).
"""
from __future__ import annotations

import math

from autopilot.control import inner_kernel, traj_kernel
from autopilot.numba_cache import cache_index_exists, lazy_njit

_COMPILED: dict = {}
_attitude_rates = inner_kernel.attitude_rates      # module globals: the compiled inner_step calls them compiled
_rate_step = inner_kernel.rate_step


def inner_step(w0, x0, y0, z0, dw, dx, dy, dz, yaw_rate_ff, k0, k1, k2, l0, l1, l2, yaw_w, r0, r1, r2, dt_s, landed,
               sp0, sp1, sp2, sn0, sn1, sn2, s, g, thrust, bat_scale_en, bat_scale, rows, thr_mdl_fac, out):
    """One control tick's attitude and rate control, the mixer's unsaturated allocation and the thrust curve.

    ``FlightStack._inner_loops``: :func:`~autopilot.control.inner_kernel.attitude_rates`, :func:`~autopilot.control.inner_kernel.rate_step`, the battery scale
    (``MC_BAT_SCALE_EN``), :meth:`Mixer.allocate <autopilot.mixer.Mixer.allocate>`'s exact path (every rotor's
    ``roll * r + pitch * p + thrust * t + yaw * y`` within [0, 1]) and
    :func:`~autopilot.control.thrust_curve.apply_thrust_curve`, in that order with their expressions.

    Parameters
    ----------
    w0, x0, y0, z0, dw, dx, dy, dz, yaw_rate_ff, k0, k1, k2, l0, l1, l2, yaw_w : float
        ``attitude_rates``' arguments.
    r0, r1, r2, dt_s, landed, sp0, sp1, sp2, sn0, sn1, sn2, s, g : float, bool or array
        ``rate_step``'s arguments except the setpoint (the attitude controller's output); ``s`` is updated.
    thrust : float
        Collective thrust, normalised.
    bat_scale_en : bool
        Scale torque and thrust by ``bat_scale``.
    bat_scale : float
        Battery scale (PX4 ``battery_status.scale``).
    rows : 2-D array or sequence of (float, float, float, float)
        Per rotor: roll, pitch, thrust, yaw coefficients of the allocation.
    thr_mdl_fac : float
        ``THR_MDL_FAC``.
    out : array or list of float
        Written: the motor commands, rotor order (code 0 only).

    Returns
    -------
    tuple
        ``(code, p, q, r, tq0, tq1, tq2, roll, pitch, yaw, thrust)``: the rate setpoint (rad/s), the rate
        controller's torque, and the (battery-scaled) mixer inputs.  Code 0: done; 1: nothing was computed (an
        attitude rare case: the caller runs the Python path); 2: the mixer's input is not finite or the allocation
        saturates (the rate step is done: the caller allocates the returned inputs with ``Mixer.allocate``).
    """
    code, rs0, rs1, rs2 = _attitude_rates(w0, x0, y0, z0, dw, dx, dy, dz, yaw_rate_ff, k0, k1, k2, l0, l1, l2, yaw_w)
    if code != 0:
        return 1, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    tq0, tq1, tq2 = _rate_step(s, g, r0, r1, r2, rs0, rs1, rs2, dt_s, landed, sp0, sp1, sp2, sn0, sn1, sn2)
    t0, t1, t2, thr = tq0, tq1, tq2, thrust
    if bat_scale_en:
        t0, t1, t2, thr = t0 * bat_scale, t1 * bat_scale, t2 * bat_scale, thr * bat_scale
    if not (t0 == t0 and t1 == t1 and t2 == t2 and thr == thr):
        return 2, rs0, rs1, rs2, tq0, tq1, tq2, t0, t1, t2, thr
    n = len(rows)
    lo = hi = 0.0
    for i in range(n):
        row = rows[i]
        v = t0 * row[0] + t1 * row[1] + thr * row[2] + t2 * row[3]
        out[i] = v
        if i == 0:
            lo = hi = v
        else:                       # min() and max() of the tuple: an item replaces only when < (>) the kept one
            if v < lo:
                lo = v
            if v > hi:
                hi = v
    if not (lo >= 0.0 and hi <= 1.0):
        return 2, rs0, rs1, rs2, tq0, tq1, tq2, t0, t1, t2, thr
    fac = thr_mdl_fac
    if 0.0 < fac <= 1.0:
        b = 1.0 - fac
        tmp1 = b / (2.0 * fac)
        tmp2 = b * b / (4.0 * fac * fac)
        for i in range(n):
            m = out[i]
            out[i] = -tmp1 + math.sqrt(tmp2 + m / fac) if m > 0.0 else (tmp1 - math.sqrt(tmp2 - m / fac) if m < 0.0
                                                                         else 0.0)
    return 0, rs0, rs1, rs2, tq0, tq1, tq2, t0, t1, t2, thr


def fused(compiled: bool):
    """:func:`inner_step`, numba-compiled (built once per process, cached on disk) or as it is.

    Parameters
    ----------
    compiled : bool
        True: the compiled form (float64 arrays for ``s``, ``g``, ``rows`` (C-contiguous 2-D) and ``out``);
        False: the Python function (lists and tuples).

    Returns
    -------
    callable
        The kernel.

    Raises
    ------
    RuntimeError
        ``compiled`` without numba.
    """
    if not compiled:
        return inner_step

    def sig():
        from numba import types
        f8, b1, arr = types.float64, types.boolean, types.float64[::1]
        return types.Tuple([types.int64] + [f8] * 10)(*([f8] * 20), b1, *([b1] * 6), arr, arr, f8, b1, f8,
                                                      types.float64[:, ::1], f8, arr)
    return lazy_njit(_COMPILED, inner_step, inner_kernel.JITABLE, "inner-loop", sig,
                     helpers=(inner_kernel.attitude_rates, inner_kernel.rate_step))


def _kernel_functions() -> tuple:
    from autopilot.control import hover_kernel, outer_step, position_kernel, traj_setpoint, traj_state
    return (inner_kernel.attitude_rates, inner_kernel.rate_step, inner_kernel.thrust_attitude, inner_step,
            traj_kernel.integrate_axes, traj_setpoint.traj_step, position_kernel.position_step,
            position_kernel.position_attitude, traj_state.line_step,
            position_kernel.position_attitude_state, hover_kernel.hte_step, outer_step.line_position_kernel)


def cache_warm() -> bool:
    """True when numba's on-disk index of every control kernel exists (a previous run compiled them).

    Returns
    -------
    bool
        False on a cold cache, without numba, or when this numba's cache internals are not the known ones.
    """
    if not inner_kernel.JITABLE:
        return False
    from numba import njit
    return all(cache_index_exists(njit(cache=True)(fn)) for fn in _kernel_functions())


def warm_up() -> None:
    """Compile every control kernel (or load it from numba's disk cache), filling the cache for later starts.

    Raises
    ------
    RuntimeError
        numba is not installed.
    """
    for fn in (inner_kernel.attitude_rates, inner_kernel.rate_step, inner_kernel.thrust_attitude):
        inner_kernel.compiled(fn)
    fused(True)
    traj_kernel.kernel(True)
    from autopilot.control import position_kernel, traj_setpoint, traj_state
    traj_setpoint.kernel(True)
    traj_state.kernel(True)
    position_kernel.kernel(True)
    position_kernel.fused(True)
    position_kernel.fused_state(True)
    from autopilot.control import outer_step
    outer_step.kernel(True)
    from autopilot.control import hover_kernel
    hover_kernel.kernel(True)
