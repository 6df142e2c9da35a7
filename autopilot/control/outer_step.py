"""The trajectory's line step and position control in one kernel call (the flight stack's HOLD/goto outer step).

On HOLD's goto line the navigator leaves the trajectory step to its caller (``NavContext.defer_line_step``,
``NavOutput.line_step``); the flight stack then runs :func:`line_position`: the trajectory's state-vector line step
(:func:`~autopilot.control.traj_state.line_step`, what ``Trajectory.update`` runs on that path) and position control
with the attitude setpoint (:func:`~autopilot.control.position_kernel.position_attitude_state`, what
``PositionControl.update_attitude`` runs) in one call of :func:`line_position_kernel`, the first's reference handed
to the second inside the kernel (no Python between them: the navigator's part, yaw and mode switches, is decided
before the call).  The same two functions are called with the same arguments in the same order, so the doubles are
those of the two calls (``tests/unit/test_outer_step.py``, ``bench/trace_flight.py``).

One source serves both forms (:func:`kernel`): ``numba.njit(cache=True)`` with one explicit signature, no fastmath,
linked to the two kernels' own compiled dispatchers (not compiled a second time), or the Python function on lists
(``SITL_NO_NUMBA=1``, or while a cold numba cache compiles: :func:`~autopilot.control.inner_kernel.compiled_default`).
"""
from __future__ import annotations

from autopilot.control import inner_kernel, position_kernel, traj_kernel, traj_state
from autopilot.control.inner_kernel import _DEFAULT as _KDEFAULT, compiled_default, entry_point
from autopilot.control.position_kernel import position_attitude_state
from autopilot.control.traj_state import line_step
from autopilot.numba_cache import lazy_njit

_COMPILED: dict = {}
_KERNELS: dict = {}             # kernel(compiled)'s entry_point by the flag


def line_position_kernel(st, lim, p0, p1, p2, w00, w01, w02, w10, w11, w12, w20, w21, w22, dt_s, g, s, vel0, vel1,
                         vel2, vmax_xy, up, dn, alpha, tilt_cos, tilt_sin, hover, yaw_sp_rad):
    """:func:`~autopilot.control.traj_state.line_step`, then (unless it would brake)
    :func:`~autopilot.control.position_kernel.position_attitude_state` on its reference.

    Parameters
    ----------
    st, lim, p0, p1, p2, w00, w01, w02, w10, w11, w12, w20, w21, w22, dt_s
        As :func:`~autopilot.control.traj_state.line_step` (``p0..p2``: the vehicle position, local NED, m; ``dt_s``
        the step, s, also position control's).
    g, s
        As :func:`~autopilot.control.position_kernel.position_attitude_state` (gains, the controller's state vector,
        updated in place).
    vel0, vel1, vel2 : float
        Vehicle velocity, NED, m/s.
    vmax_xy, up, dn : float
        Horizontal, ascent and descent speed limits, m/s.
    alpha, tilt_cos, tilt_sin, hover, yaw_sp_rad : float
        As :func:`~autopilot.control.position_kernel.position_attitude_state`.

    Returns
    -------
    tuple
        ``code`` (line_step's: 0 or 2 stepped; 1: the reference would start emergency braking, nothing written,
        zeros follow), the reference position (m), velocity (m/s) and acceleration (m/s^2), NED (tuples of 3
        float), the attitude setpoint ``(w, x, y, z)`` (body FRD -> NED), the collective thrust and the vertical
        acceleration setpoint (NED, m/s^2).
    """
    r = line_step(st, lim, p0, p1, p2, w00, w01, w02, w10, w11, w12, w20, w21, w22, dt_s)
    if r[0] == 1:
        z3 = (0.0, 0.0, 0.0)
        return 1, z3, z3, z3, (0.0, 0.0, 0.0, 0.0), 0.0, 0.0
    q = position_attitude_state(g, s, r[4], r[5], r[6], r[1], r[2], r[3], p0, p1, p2, vel0, vel1, vel2, vmax_xy,
                                up, dn, dt_s, alpha, r[7], r[8], r[9], tilt_cos, tilt_sin, hover, yaw_sp_rad)
    return r[0], (r[1], r[2], r[3]), (r[4], r[5], r[6]), (r[7], r[8], r[9]), (q[0], q[1], q[2], q[3]), q[4], q[5]


def kernel(compiled: bool):
    """:func:`line_position_kernel`, numba-compiled (built once per process, cached on disk) or as it is.

    Parameters
    ----------
    compiled : bool
        True: the compiled form (``st``, ``lim``, ``g``, ``s`` C-contiguous float64 arrays); False: the Python
        function (lists).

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
        return line_position_kernel

    def sig():
        from numba import types
        f8, arr = types.float64, types.float64[::1]
        t3 = types.UniTuple(f8, 3)
        return types.Tuple([types.int64, t3, t3, t3, types.UniTuple(f8, 4), f8, f8])(arr, arr, *([f8] * 13), arr,
                                                                                       arr, *([f8] * 11))
    fn = traj_state.calling(line_position_kernel, line_step=traj_state.kernel(True),
                            position_attitude_state=position_kernel.fused_state(True))
    return lazy_njit(_COMPILED, fn, traj_kernel.JITABLE, "outer step", sig)


def line_position(traj, pc, vel, line, yaw_sp_rad: float):
    """Run a deferred trajectory line step and position control in one kernel call.

    ``traj.update(pos, waypoints, dt_s, lim, False, False)`` followed by ``pc.update_attitude(pos, vel, pos_sp,
    vel_sp, acc_sp, dt_s, yaw_sp_rad)`` on its result, when the trajectory would take its state-vector line step
    (not braking, ``fused`` and ``state_vector`` on) and both objects run the same kind of kernel.

    Parameters
    ----------
    traj : Trajectory
        The navigator's trajectory (its state vector is read and written).
    pc : PositionControl
        The position controller (its state vector and ``acc_sp_z`` are written).
    vel : sequence of 3 float
        Vehicle velocity, NED, m/s.
    line : tuple
        ``NavOutput.line_step``: ``(pos_ned_m, waypoints, dt_s, limits)`` (position local NED m, three waypoints,
        step s, ``TrajLimits``).
    yaw_sp_rad : float
        Yaw setpoint, rad.

    Returns
    -------
    tuple or None
        ``(pos_sp, vel_sp, acc_sp, q_wxyz, thrust)`` (tuples of 3 floats NED m, m/s, m/s^2; the attitude setpoint;
        the collective thrust, normalised), or None when this path does not apply or the reference would start
        emergency braking: nothing was changed (the caller runs the two steps).
    """
    if traj.emergency_braking or not traj.fused or not traj.state_vector:
        return None
    on = traj.compiled
    if on is None:              # compiled_default(), its list read here once it is set
        on = _KDEFAULT[0] if _KDEFAULT else compiled_default()
    c = pc.compiled
    if c is None:
        c = _KDEFAULT[0] if _KDEFAULT else inner_kernel.compiled_default()
    if c is not on:
        return None
    pos, wps, dt_s, lim = line
    st = traj._st
    if on is not traj._st_c or not traj._st_live or lim is not traj._lim_obj:
        st = traj_state.prepare(traj, lim, on)          # (else it would change nothing)
    g = pc._gains_arr if on else pc._gains
    if (dt_s != pc._alpha_dt_s or pc.veld_lp != pc._alpha_lp_hz or pc.tilt_max != pc._tilt_key or on is not pc._s_c
            or g is None):
        g = pc._prepare(dt_s)[1]                        # (else it would change nothing)
    k = _KERNELS.get(on)
    if k is None:
        k = _KERNELS[on] = entry_point(kernel(on))
    w0, w1, w2 = wps
    code, p_sp, v_sp, a_sp, q_sp, mag, acc_z = k(
        st, traj._lim_vec, pos[0], pos[1], pos[2], w0[0], w0[1], w0[2], w1[0], w1[1], w1[2], w2[0], w2[1], w2[2],
        dt_s, g, pc._s, vel[0], vel[1], vel[2], pc.vel_max_xy, pc.vel_max_up, pc.vel_max_dn, pc._alpha,
        pc._tilt_cos, pc._tilt_sin, pc.hover, yaw_sp_rad)
    if code == 1:
        return None
    # Trajectory._line_step's and PositionControl.update_attitude's bookkeeping after their kernel calls
    traj._st_live = True
    traj._rest_target = traj._rest_key = None
    pc.acc_sp_z = acc_z
    return p_sp, v_sp, a_sp, q_sp, mag
