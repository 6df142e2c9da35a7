"""The trajectory's line-following step on its state held in one float64 array (numba-compiled when it is there).

:meth:`Trajectory.update <autopilot.control.trajectory.Trajectory.update>`'s regular step with line following
(previous waypoint given, no forced stop, not braking) without its glue: the three
:class:`~autopilot.control.velocity_smoothing.VelocitySmoothing` axes' state, the unsmoothed velocity and the last
straight-flight speed live in a state vector (:data:`SIZE` slots, layout below) that :func:`line_step` reads and
updates in place, the limits in a vector (:data:`LIMITS`) built once per ``TrajLimits`` object.  The step is
``Trajectory.update``'s emergency check and constraints, then :func:`~autopilot.control.traj_setpoint.traj_step`
itself (the same expressions, the same order), its results stored instead of returned; it returns only what the
caller needs (the reference position, velocity and acceleration).  The trajectory copies the state back to its axes
objects when anything reads them (``Trajectory.axes``).  One source serves both forms (:func:`kernel`):
``numba.njit(cache=True)`` with an explicit signature and no fastmath on a float64 array, or the function itself on
a list (``SITL_NO_NUMBA=1``, or while a cold numba cache compiles); the same doubles
(``tests/unit/test_traj_state.py``, ``bench/trace_flight.py``).

State layout: axis ``i`` (north, east, down) at ``AXIS * i``: ``j a v x vel_sp local_time direction t1 t2 t3
init_a init_v init_x max_jerk max_accel max_vel`` (the axis's attributes, ``_init`` as three slots, the direction
as a float), then the unsmoothed velocity (3 slots at :data:`S_UNSMOOTHED`) and ``_max_speed_prev``
(:data:`S_MAX_SPEED_PREV`).
"""
from __future__ import annotations

import math

from autopilot.control import exact_hypot, traj_kernel, traj_setpoint
from autopilot.control.exact_hypot import dist3, hypot
from autopilot.control.traj_setpoint import traj_step
from autopilot.numba_cache import lazy_njit

AXIS = 16                   #: slots per axis
#: the axis attributes in their slot order (``_init`` is slots 10-12)
AXIS_FIELDS = ("j", "a", "v", "x", "_vel_sp", "_local_time", "_direction", "_t1", "_t2", "_t3")
S_INIT, S_MAX_JERK, S_MAX_ACCEL, S_MAX_VEL = 10, 13, 14, 15
S_UNSMOOTHED = 3 * AXIS     #: the unsmoothed velocity setpoint, NED, m/s (3 slots)
S_MAX_SPEED_PREV = S_UNSMOOTHED + 3
SIZE = S_MAX_SPEED_PREV + 1
#: the ``TrajLimits`` fields in the limits vector's order
LIMITS = ("jerk_m_s3", "acc_xy_m_s2", "vel_max_xy_m_s", "acc_up_m_s2", "vel_up_m_s", "acc_dn_m_s2", "vel_dn_m_s",
          "acc_rad_xy_m", "acc_rad_z_m", "traj_p", "cruise_xy_m_s", "err_max_xy_m")
#: the limits vector's last slot: the exponent 2.0, read at run time (``x ** 2`` calls libm's ``pow`` as CPython does,
#: see :mod:`autopilot.control.position_kernel`)
L_TWO = len(LIMITS)
_COMPILED: dict = {}


def line_step(st, lim, p0, p1, p2, w00, w01, w02, w10, w11, w12, w20, w21, w22, dt_s):
    """One line-following :meth:`Trajectory.update` step on the state vector ``st`` (updated in place).

    Parameters
    ----------
    st : float64 array or list of float
        The trajectory's state (module docstring's layout); written unless the step brakes.
    lim : float64 array or sequence of float
        The limits in :data:`LIMITS` order (m/s^3, m/s^2, m/s, m, share, m), then 2.0 (:data:`L_TWO`).
    p0, p1, p2 : float
        Vehicle position, local NED, m (for the internal waypoints and the time stretch).
    w00, w01, w02, w10, w11, w12, w20, w21, w22 : float
        Previous waypoint, target, next waypoint, local NED, m.
    dt_s : float
        Step, s.

    Returns
    -------
    tuple
        ``code`` (0: stepped; 2: stepped, arrived and still: reset onto the target, ``Trajectory.reset(target)``;
        1: the reference would start emergency braking, nothing written: the caller runs the braking step), then the reference position (m), velocity (m/s) and acceleration (m/s^2), NED, 9 floats.
    """
    v0, v1, v2 = st[2], st[AXIS + 2], st[2 * AXIS + 2]
    # Trajectory.update's _check_emergency (the step runs only while not braking)
    if v2 > 1.3 * lim[6] or v2 < -1.3 * lim[4] or hypot(v0, v1) > 1.3 * lim[2]:
        return 1, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    # _set_constraints
    jerk, acc_xy, vmax_xy = lim[0], lim[1], lim[2]
    if st[S_UNSMOOTHED + 2] < 0.0:
        ma2, mv2 = lim[3], lim[4]
    else:
        ma2, mv2 = lim[5], lim[6]
    i0a, i0x, i1a, i1x, i2a, i2x = st[1], st[3], st[AXIS + 1], st[AXIS + 3], st[2 * AXIS + 1], st[2 * AXIS + 3]
    r = traj_step(p0, p1, p2, w00, w01, w02, w10, w11, w12, w20, w21, w22, False, lim[7], lim[8], jerk, acc_xy,
                  lim[9], lim[10], lim[11], st[S_MAX_SPEED_PREV],
                  i0a, v0, i0x, jerk, acc_xy, vmax_xy, i1a, v1, i1x, jerk, acc_xy, vmax_xy,
                  i2a, v2, i2x, jerk, ma2, mv2, dt_s)
    st[S_UNSMOOTHED], st[S_UNSMOOTHED + 1], st[S_UNSMOOTHED + 2], st[S_MAX_SPEED_PREV] = r[0], r[1], r[2], r[3]
    _store_axis(st, 0, r[4], r[5], r[6], r[7], r[8], r[9], r[10], r[11], r[12], r[13], i0a, v0, i0x,
                jerk, acc_xy, vmax_xy)
    _store_axis(st, AXIS, r[14], r[15], r[16], r[17], r[18], r[19], r[20], r[21], r[22], r[23], i1a, v1, i1x,
                jerk, acc_xy, vmax_xy)
    _store_axis(st, 2 * AXIS, r[24], r[25], r[26], r[27], r[28], r[29], r[30], r[31], r[32], r[33], i2a, v2, i2x,
                jerk, ma2, mv2)
    if w20 == w10 and w21 == w11 and w22 == w12:
        # Trajectory.update's arrival check: arrived and still, sit exactly on the target (Trajectory.reset(target))
        two = lim[L_TWO]
        if (dist3(r[7], r[17], r[27], w10, w11, w12) < 0.02
                and math.sqrt(r[6] ** two + r[16] ** two + r[26] ** two) < 0.05):
            t0, t1, t2 = float(w10), float(w11), float(w12)
            _reset_axis(st, 0, t0)
            _reset_axis(st, AXIS, t1)
            _reset_axis(st, 2 * AXIS, t2)
            st[S_UNSMOOTHED], st[S_UNSMOOTHED + 1], st[S_UNSMOOTHED + 2] = 0.0, 0.0, 0.0
            return 2, t0, t1, t2, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    return 0, r[7], r[17], r[27], r[6], r[16], r[26], r[5], r[15], r[25]


def _reset_axis(st, b, x):
    """``VelocitySmoothing.reset(0.0, 0.0, x)`` on one axis's slots from ``b``."""
    st[b], st[b + 1], st[b + 2], st[b + 3] = 0.0, 0.0, 0.0, x
    st[b + 10], st[b + 11], st[b + 12] = 0.0, 0.0, x


def _store_axis(st, b, j, a, v, x, vel_sp, local_time, direction, t1, t2, t3, ia, iv, ix, mj, ma, mv):
    """Write one axis's 16 slots from ``b``."""
    st[b], st[b + 1], st[b + 2], st[b + 3], st[b + 4], st[b + 5] = j, a, v, x, vel_sp, local_time
    st[b + 6], st[b + 7], st[b + 8], st[b + 9] = direction, t1, t2, t3
    st[b + 10], st[b + 11], st[b + 12], st[b + 13], st[b + 14], st[b + 15] = ia, iv, ix, mj, ma, mv


def kernel(compiled: bool):
    """:func:`line_step`, numba-compiled (built once per process, cached on disk) or as it is.

    Parameters
    ----------
    compiled : bool
        True: the compiled form (``st`` and ``lim`` C-contiguous float64 arrays; needs numba, ``SITL_NO_NUMBA``
        unset); False: the Python function (lists).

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
        return line_step

    def sig():
        from numba import types
        f8, arr = types.float64, types.float64[::1]
        return types.Tuple([types.int64] + [f8] * 9)(arr, arr, *([f8] * 13))
    # the compiled line_step calls traj_setpoint's compiled traj_step (its own dispatcher, compiled or loaded once)
    # instead of compiling the whole step a second time inside this kernel (a cold compile ~5 s shorter)
    return lazy_njit(_COMPILED, calling(line_step, traj_step=traj_setpoint.kernel(True)), traj_kernel.JITABLE,
                     "trajectory", sig, helpers=(_store_axis, _reset_axis), before=exact_hypot.install)


def calling(fn, **compiled):
    """A copy of ``fn`` whose global names in ``compiled`` refer to the given (compiled) functions.

    For building a kernel that calls other kernels' dispatchers (linked, not compiled again) while the Python
    function itself keeps calling the Python forms.

    Parameters
    ----------
    fn : function
        The Python kernel.
    **compiled : numba dispatcher
        Replacements of the globals ``fn`` calls, by name.

    Returns
    -------
    function
        The copy (same code, name, qualified name and module: numba's disk cache finds it as ``fn``'s).
    """
    import types
    g = dict(fn.__globals__, **compiled)
    f = types.FunctionType(fn.__code__, g, fn.__name__, fn.__defaults__, fn.__closure__)
    f.__qualname__, f.__module__, f.__doc__ = fn.__qualname__, fn.__module__, fn.__doc__
    return f


def new_state(compiled: bool):
    """A zeroed state vector of the kind ``compiled`` asks for.

    Parameters
    ----------
    compiled : bool
        True: a C-contiguous float64 array (the compiled kernel's); False: a list of floats.

    Returns
    -------
    numpy.ndarray or list of float
        :data:`SIZE` zeros.
    """
    if compiled:
        import numpy as np
        return np.zeros(SIZE)
    return [0.0] * SIZE


def limits_vector(lim, compiled: bool):
    """The limits in :data:`LIMITS` order.

    Parameters
    ----------
    lim : TrajLimits
        The trajectory's limits.
    compiled : bool
        True: a float64 array; False: a tuple of the fields themselves.

    Returns
    -------
    numpy.ndarray or tuple of float
        The limits vector (and :data:`L_TWO`).
    """
    vals = tuple(getattr(lim, f) for f in LIMITS) + (2.0,)
    if compiled:
        import numpy as np
        return np.array(vals, dtype=np.float64)
    return vals


def prepare(traj, lim, on: bool):
    """``traj``'s state vector of the kind ``on`` holding its state, and its limits vector for ``lim``.

    A new vector when the kind changed (the state copied back to the axes first), the axes loaded into it unless it
    holds the state already (``_st_live``), ``traj._lim_vec`` rebuilt for a new limits object.

    Parameters
    ----------
    traj : Trajectory
        The trajectory (``_st``, ``_st_c``, ``_lim_obj``, ``_lim_vec`` written).
    lim : TrajLimits
        This step's limits.
    on : bool
        The kernel kind (True: compiled, float64 arrays; False: lists).

    Returns
    -------
    numpy.ndarray or list of float
        The state vector.
    """
    st = traj._st
    if on is not traj._st_c:            # first step, or the kind changed: a new vector
        if traj._st_live:
            traj.axes
        st = traj._st = new_state(on)
        traj._st_c, traj._lim_obj = on, None
    if not traj._st_live:
        load(st, traj._axes, traj)
    if lim is not traj._lim_obj:
        traj._lim_obj, traj._lim_vec = lim, limits_vector(lim, on)
    return st


def load(st, axes, traj) -> None:
    """Copy the axes' state, the unsmoothed velocity and ``_max_speed_prev`` of ``traj`` into ``st``.

    Parameters
    ----------
    st : numpy.ndarray or list of float
        The state vector (written in full).
    axes : sequence of 3 VelocitySmoothing
        North, east, down.
    traj : Trajectory
        Its ``_unsmoothed`` and ``_msp``.
    """
    vals = []
    for ax in axes:
        ia, iv, ix = ax._init
        vals += (ax.j, ax.a, ax.v, ax.x, ax._vel_sp, ax._local_time, ax._direction, ax._t1, ax._t2, ax._t3,
                 ia, iv, ix, ax.max_jerk, ax.max_accel, ax.max_vel)
    u = traj._unsmoothed
    vals += (u[0], u[1], u[2], traj._msp)
    st[:] = vals


def store(st, axes, traj) -> None:
    """Copy ``st`` back to the axes' attributes, ``traj._unsmoothed`` and ``traj._msp`` (the inverse of :func:`load`).

    Parameters
    ----------
    st : numpy.ndarray or list of float
        The state vector.
    axes : sequence of 3 VelocitySmoothing
        North, east, down (written).
    traj : Trajectory
        Its ``_unsmoothed`` (a new list) and ``_msp`` (written).
    """
    vals = st.tolist() if not isinstance(st, list) else st
    for i, ax in enumerate(axes):
        b = AXIS * i
        ax.j, ax.a, ax.v, ax.x, ax._vel_sp, ax._local_time = vals[b:b + 6]
        ax._direction = int(vals[b + 6])
        ax._t1, ax._t2, ax._t3 = vals[b + 7:b + 10]
        ax._init = (vals[b + 10], vals[b + 11], vals[b + 12])
        ax.max_jerk, ax.max_accel, ax.max_vel = vals[b + 13:b + 16]
    traj._unsmoothed = [vals[S_UNSMOOTHED], vals[S_UNSMOOTHED + 1], vals[S_UNSMOOTHED + 2]]
    traj._msp = vals[S_MAX_SPEED_PREV]
