"""Position -> velocity -> acceleration -> thrust vector -> attitude setpoint (PX4 ``PositionControl.cpp``).

1. Position P: ``vel_sp = K_pos (pos_sp - pos) + vel_ff``; horizontal speed limited with priority to the
   position-error part, vertical clamped to ``[-MPC_Z_VEL_MAX_UP, MPC_Z_VEL_MAX_DN]``.
2. Velocity PID: ``acc_sp = K_p e_v + integral - K_d dv/dt + acc_ff`` (D on the measured, low-passed
   velocity derivative, ``MPC_VELD_LP``).
3. Acceleration -> thrust: body z = ``normalize(-a_x, -a_y, g)`` tilt-limited to ``MPC_TILTMAX_AIR``;
   collective ``= a_z hover/g - hover`` over ``cos(tilt)``, at least ``MPC_THR_MIN``.
4. Anti-windup: vertical conditional integration (integrator limited to g); horizontal tracking
   anti-windup (Rundqwist 1990, gain 2/K_p) against the horizontal thrust left after vertical priority
   with an ``MPC_THR_XY_MARG`` reserve.
5. Attitude from thrust direction and yaw (``ControlMath::bodyzToAttitude``).

Setpoint fields that are NaN are not controlled (PX4 semantics): with a NaN position the velocity
setpoint is used directly, and so on.
"""
from __future__ import annotations

import math

from autopilot.constants import GRAVITY_M_S2 as G
from autopilot.control import inner_kernel, position_kernel
from autopilot.control.inner_kernel import _DEFAULT as _KDEFAULT
from autopilot.params import ParamDef

PARAMS = (
    ParamDef("MPC_XY_P", 0.95, 0.0, 5.0, "1/s", "Horizontal position P gain"),
    ParamDef("MPC_Z_P", 1.0, 0.0, 5.0, "1/s", "Vertical position P gain"),
    ParamDef("MPC_XY_VEL_P_ACC", 2.4, 0.0, 10.0, "1/s", "Horizontal velocity P gain (acceleration units)"),
    ParamDef("MPC_XY_VEL_I_ACC", 1.2, 0.0, 60.0, "1/s^2", "Horizontal velocity I gain"),
    ParamDef("MPC_XY_VEL_D_ACC", 0.2, 0.0, 2.0, "", "Horizontal velocity D gain"),
    ParamDef("MPC_Z_VEL_P_ACC", 4.0, 0.0, 15.0, "1/s", "Vertical velocity P gain"),
    ParamDef("MPC_Z_VEL_I_ACC", 2.0, 0.0, 15.0, "1/s^2", "Vertical velocity I gain"),
    ParamDef("MPC_Z_VEL_D_ACC", 0.0, 0.0, 2.0, "", "Vertical velocity D gain"),
    ParamDef("MPC_XY_VEL_MAX", 12.0, 0.0, 20.0, "m/s", "Maximum horizontal velocity"),
    ParamDef("MPC_Z_VEL_MAX_UP", 3.0, 0.5, 8.0, "m/s", "Maximum ascent velocity"),
    ParamDef("MPC_Z_VEL_MAX_DN", 1.5, 0.5, 4.0, "m/s", "Maximum descent velocity"),
    ParamDef("MPC_TILTMAX_AIR", 45.0, 20.0, 89.0, "deg", "Maximum tilt in the air"),
    ParamDef("MPC_THR_MIN", 0.12, 0.05, 0.5, "", "Minimum collective thrust in auto modes"),
    ParamDef("MPC_THR_MAX", 1.0, 0.0, 1.0, "", "Maximum collective thrust"),
    ParamDef("MPC_THR_HOVER", 0.5, 0.1, 0.8, "", "Vertical thrust required to hover (the hover-thrust "
             "estimator's start and centre of its range with MPC_USE_HTE 1; an airframe file may set it)"),
    ParamDef("MPC_THR_XY_MARG", 0.3, 0.0, 0.5, "", "Horizontal thrust margin"),
    ParamDef("MPC_VELD_LP", 5.0, 0.0, 10.0, "Hz", "Velocity derivative low-pass cutoff"),
)


_G_SQ = G ** 2
_FUSED: dict = {}              # position_kernel.fused_state(compiled)'s entry_point by the flag
_S_VI, _S_VD, _S_HAS, _S_VP = (position_kernel.S_VEL_INT, position_kernel.S_VEL_DOT, position_kernel.S_HAS_PREV,
                               position_kernel.S_VEL_PREV)


def _clamp(v, lo, hi):
    return lo if v < lo else (hi if v > hi else v)


class PositionControl:
    """Cascaded position P / velocity PID controller producing a normalised thrust vector (PX4
    ``PositionControl``; the steps are in the module docstring).

    Parameters
    ----------
    params : ParamStore or mapping of str to float
        Reads the ``MPC_*`` parameters of :data:`PARAMS`; cached by :meth:`load`.

    Attributes
    ----------
    vel_int : list of 3 float
        Velocity-loop integrator, NED, m/s^2 (vertical component clamped to +-g).
    kpos : tuple of 3 float
        Position gains (x, y, z), 1/s.
    kvp, kvi, kvd : tuple of 3 float
        Velocity P (1/s), I (1/s^2) and D (dimensionless) gains, acceleration units.
    vel_max_xy, vel_max_up, vel_max_dn : float
        Default speed limits, m/s.
    tilt_max : float
        Maximum tilt of the thrust vector, rad.
    thr_min, thr_max, hover, xy_marg : float
        Collective thrust limits, hover thrust and horizontal margin, normalised (1 = all rotors at
        maximum thrust).
    veld_lp : float
        Cut-off of the velocity-derivative low-pass, Hz (0 = no filter).
    """

    #: run :func:`~autopilot.control.position_kernel.position_step` numba-compiled (False: the same function in
    #: Python; the same doubles; None: :func:`~autopilot.control.inner_kernel.compiled_default` at each step)
    compiled = None

    def __init__(self, params):
        # vel_int, _vel_dot and _vel_prev live in one state vector (position_kernel.S_*) that the fused kernel
        # updates in place: a list for the Python kernel, a float64 array for the compiled one (see _state_kind)
        self._s = [0.0] * position_kernel.STATE_SIZE
        self._s_c = False
        self._vi_view, self._vd_view = position_kernel.views(self._s, False)
        self.acc_sp_z = float("nan")    # last vertical acceleration setpoint, NED, m/s^2
        self.hover = None
        self._alpha_dt_s = self._alpha_lp_hz = None     # the (dt, MPC_VELD_LP) _alpha was computed for
        self._alpha = 1.0
        self._tilt_key = self._tilt_cos = self._tilt_sin = None   # cos, sin of tilt_max, kept while it repeats
        self.load(params)

    @property
    def vel_int(self):
        """Velocity-loop integrator, NED, m/s^2: a mutable view of three slots of the state vector."""
        return self._vi_view

    @vel_int.setter
    def vel_int(self, v) -> None:
        self._s[_S_VI:_S_VI + 3] = [v[0], v[1], v[2]]

    @property
    def _vel_dot(self):
        """Filtered velocity derivative, NED, m/s^2 (a view, as :attr:`vel_int`)."""
        return self._vd_view

    @_vel_dot.setter
    def _vel_dot(self, v) -> None:
        self._s[_S_VD:_S_VD + 3] = [v[0], v[1], v[2]]

    @property
    def _vel_prev(self):
        """The previous step's velocity, NED, m/s (None: none yet)."""
        s = self._s
        if s[_S_HAS] == 0.0:
            return None
        return tuple(s[_S_VP:_S_VP + 3].tolist()) if self._s_c else tuple(s[_S_VP:_S_VP + 3])

    @_vel_prev.setter
    def _vel_prev(self, v) -> None:
        s = self._s
        if v is None:
            s[_S_HAS] = 0.0
        else:
            s[_S_HAS], s[_S_VP], s[_S_VP + 1], s[_S_VP + 2] = 1.0, v[0], v[1], v[2]

    def __getstate__(self) -> dict:
        """Pickle (and copy) without the views: a pickled numpy view comes back as a copy, not a view."""
        st = dict(self.__dict__)
        del st["_vi_view"], st["_vd_view"]
        return st

    def __setstate__(self, st: dict) -> None:
        """Restore a pickled controller and rebuild ``vel_int`` / ``_vel_dot`` as views of its state vector."""
        self.__dict__.update(st)
        self._vi_view, self._vd_view = position_kernel.views(self._s, self._s_c)

    def _state_kind(self, compiled: bool) -> None:
        """Hold the state vector as the kernel of ``compiled`` takes it (float64 array or list), the same values."""
        if compiled:
            import numpy as np
            s = np.array(self._s, dtype=np.float64)
        else:
            s = self._s.tolist()
        self._vi_view, self._vd_view = position_kernel.views(s, compiled)
        self._s, self._s_c = s, compiled

    def load(self, p) -> None:
        """Cache gains and limits from the parameters (call again when they change; state is kept).

        Parameters
        ----------
        p : ParamStore or mapping of str to float
            Parameter values, units as in :data:`PARAMS`.
        """
        self.kpos = (p["MPC_XY_P"], p["MPC_XY_P"], p["MPC_Z_P"])
        self.kvp = (p["MPC_XY_VEL_P_ACC"], p["MPC_XY_VEL_P_ACC"], p["MPC_Z_VEL_P_ACC"])
        self.kvi = (p["MPC_XY_VEL_I_ACC"], p["MPC_XY_VEL_I_ACC"], p["MPC_Z_VEL_I_ACC"])
        self.kvd = (p["MPC_XY_VEL_D_ACC"], p["MPC_XY_VEL_D_ACC"], p["MPC_Z_VEL_D_ACC"])
        self.vel_max_xy = p["MPC_XY_VEL_MAX"]
        self.vel_max_up = p["MPC_Z_VEL_MAX_UP"]
        self.vel_max_dn = p["MPC_Z_VEL_MAX_DN"]
        self.tilt_max = math.radians(p["MPC_TILTMAX_AIR"])
        self.thr_min = p["MPC_THR_MIN"]
        self.thr_max = p["MPC_THR_MAX"]
        if self.hover is None or not p.get("MPC_USE_HTE", 0):    # PX4: the estimator owns it once flying
            self.hover = p["MPC_THR_HOVER"]
        self.xy_marg = p["MPC_THR_XY_MARG"]
        self.veld_lp = p["MPC_VELD_LP"]
        g = [*self.kpos, *self.kvp, *self.kvd, *self.kvi, self.thr_min, self.thr_max, self.xy_marg, 2.0]
        self._gains = g                         # position_kernel.position_attitude's gains (G_* layout)
        self._gains_arr = None                  # their float64 array (compiled kernel), built at first use

    def update_hover_thrust(self, hover_thrust_new: float) -> None:
        """Take a new hover thrust without a thrust jump (PX4 ``PositionControl::updateHoverThrust``).

        The vertical integrator absorbs the change: with ``T = a_z Th / g - Th`` unchanged,
        ``vel_int_z += (a_z - g) Th_old / Th_new + g - a_z`` (``a_z`` the last vertical acceleration
        setpoint, NED).

        Parameters
        ----------
        hover_thrust_new : float
            The new hover thrust, normalised collective thrust.
        """
        previous = self.hover
        self.hover = hover_thrust_new
        a_z = self.acc_sp_z
        if a_z == a_z:
            self.vel_int[2] += (a_z - G) * previous / hover_thrust_new + G - a_z

    def reset(self, hover_integral: bool = True) -> None:
        """Clear the velocity integrator and derivative state (e.g. on arming or a mode switch).

        Parameters
        ----------
        hover_integral : bool
            Accepted for API compatibility; the integrator is always cleared to zero.
        """
        s = self._s
        s[_S_VI], s[_S_VI + 1], s[_S_VI + 2] = 0.0, 0.0, 0.0
        s[_S_VD], s[_S_VD + 1], s[_S_VD + 2] = 0.0, 0.0, 0.0
        s[_S_HAS] = 0.0

    def reset_integral(self) -> None:
        """Clear the velocity integrator only (PX4 ``PositionControl::resetIntegral``; the derivative state stays)."""
        s = self._s
        s[_S_VI], s[_S_VI + 1], s[_S_VI + 2] = 0.0, 0.0, 0.0

    def update(self, pos, vel, pos_sp, vel_sp_in, acc_ff, dt_s: float,
               vel_limit_up: float | None = None, vel_limit_dn: float | None = None, vel_limit_xy: float | None = None):
        """One control step: NED position/velocity setpoints -> normalised thrust vector (NaN: not controlled).

        Parameters
        ----------
        pos : sequence of 3 float
            Estimated position, local NED, m.
        vel : sequence of 3 float
            Estimated velocity, NED, m/s.
        pos_sp : sequence of 3 float
            Position setpoint, local NED, m; a NaN axis is velocity-controlled.
        vel_sp_in : sequence of 3 float
            Velocity setpoint (for NaN position axes) or feed-forward, NED, m/s; NaN = none (0).
        acc_ff : sequence of 3 float
            Acceleration feed-forward, NED, m/s^2; NaN = none.
        dt_s : float
            Time since the previous update, s.
        vel_limit_up, vel_limit_dn : float, optional
            Ascent / descent speed limits for this step, m/s (positive); default ``MPC_Z_VEL_MAX_UP`` /
            ``MPC_Z_VEL_MAX_DN``.
        vel_limit_xy : float, optional
            Horizontal speed limit for this step, m/s; default ``MPC_XY_VEL_MAX``.

        Returns
        -------
        thrust_ned : tuple of 3 float
            Thrust vector, NED, normalised (magnitude = collective thrust, 1 = all rotors at maximum;
            z negative = up), tilt- and thrust-limited.
        vel_sp : tuple of 3 float
            The velocity setpoint used, NED, m/s (after limits).

        Notes
        -----
        The arithmetic is :func:`~autopilot.control.position_kernel.position_step` (numba-compiled when
        :attr:`compiled` / :func:`~autopilot.control.inner_kernel.compiled_default`);
        ``tests/unit/test_position_inline.py`` keeps the stepwise formulation and compares bit for bit.
        """
        up = self.vel_max_up if vel_limit_up is None else vel_limit_up
        dn = self.vel_max_dn if vel_limit_dn is None else vel_limit_dn
        vmax_xy = self.vel_max_xy if vel_limit_xy is None else vel_limit_xy
        # the arithmetic is position_kernel.position_step; here the bookkeeping (filter coefficient, tilt, previous v)
        s = self._s
        vals = s.tolist() if self._s_c else s             # the state vector's values as Python floats
        vp = vel if vals[_S_HAS] == 0.0 else vals[_S_VP:_S_VP + 3]
        self._coefficients(dt_s)
        kp, kvp, kvd, kvi = self.kpos, self.kvp, self.kvd, self.kvi
        vi, vd = vals[_S_VI:_S_VI + 3], vals[_S_VD:_S_VD + 3]
        c = self.compiled
        (thr0, thr1, thr2, v0, v1, v2, self.acc_sp_z, vi0, vi1, vi2, vd0, vd1, vd2) = \
            position_kernel.kernel(inner_kernel.compiled_default() if c is None else c)(
                kp[0], kp[1], kp[2], vel_sp_in[0], vel_sp_in[1], vel_sp_in[2], pos_sp[0], pos_sp[1], pos_sp[2],
                pos[0], pos[1], pos[2], vel[0], vel[1], vel[2], vmax_xy, up, dn, vp[0], vp[1], vp[2],
                vd[0], vd[1], vd[2], dt_s, self._alpha, kvp[0], kvp[1], kvp[2], kvd[0], kvd[1], kvd[2],
                vi[0], vi[1], vi[2], acc_ff[0], acc_ff[1], acc_ff[2], self._tilt_cos, self._tilt_sin, self.hover,
                self.thr_min, self.thr_max, self.xy_marg, kvi[0], kvi[1], kvi[2], 2.0)
        s[_S_VI], s[_S_VI + 1], s[_S_VI + 2], s[_S_VD], s[_S_VD + 1], s[_S_VD + 2] = vi0, vi1, vi2, vd0, vd1, vd2
        s[_S_HAS], s[_S_VP], s[_S_VP + 1], s[_S_VP + 2] = 1.0, vel[0], vel[1], vel[2]
        return (thr0, thr1, thr2), (v0, v1, v2)

    def _coefficients(self, dt_s: float) -> None:
        """The derivative filter's coefficient for a step of ``dt_s`` s and the tilt limit's cos/sin, each
        recomputed only when its input changed."""
        if dt_s > 0:
            lp = self.veld_lp
            if dt_s != self._alpha_dt_s or lp != self._alpha_lp_hz:      # the same value while dt repeats
                self._alpha_dt_s, self._alpha_lp_hz = dt_s, lp
                self._alpha = dt_s / (dt_s + 1.0 / (2 * math.pi * lp)) if lp > 0 else 1.0
        tilt = self.tilt_max
        if tilt != self._tilt_key:
            self._tilt_key, self._tilt_cos, self._tilt_sin = tilt, math.cos(tilt), math.sin(tilt)

    def _prepare(self, dt_s: float):
        """(kind, gains) of a step of ``dt_s`` s: filter coefficient, tilt cos/sin, state vector kind updated."""
        self._coefficients(dt_s)
        c = self.compiled
        if c is None:               # compiled_default(), its list read here once it is set
            c = _KDEFAULT[0] if _KDEFAULT else inner_kernel.compiled_default()
        if c is not self._s_c:
            self._state_kind(c)
        if c:
            g = self._gains_arr
            if g is None:
                import numpy as np
                g = self._gains_arr = np.array(self._gains, dtype=np.float64)
            return c, g
        return c, self._gains

    def update_attitude(self, pos, vel, pos_sp, vel_sp_in, acc_ff, dt_s: float, yaw_sp_rad: float):
        """:meth:`update` then :func:`thrust_to_attitude` in one kernel call (the flight stack's outer step).

        Speed limits are the parameters' (no per-step override); the gains are those of the last :meth:`load`.

        Parameters
        ----------
        pos, vel, pos_sp, vel_sp_in, acc_ff, dt_s
            As :meth:`update`.
        yaw_sp_rad : float
            Yaw setpoint, rad, clockwise from north.

        Returns
        -------
        q_wxyz : tuple of 4 float
            Attitude setpoint, body FRD -> NED, ``w >= 0``.
        thrust : float
            Collective thrust, normalised.
        """
        c = self.compiled
        if c is None:               # compiled_default(), its list read here once it is set
            c = _KDEFAULT[0] if _KDEFAULT else inner_kernel.compiled_default()
        g = self._gains_arr if c else self._gains
        if (dt_s != self._alpha_dt_s or self.veld_lp != self._alpha_lp_hz or self.tilt_max != self._tilt_key
                or c is not self._s_c or g is None):
            c, g = self._prepare(dt_s)          # (else it would change nothing)
        k = _FUSED.get(c)
        if k is None:
            k = _FUSED[c] = inner_kernel.entry_point(position_kernel.fused_state(c))
        # (the integrator, the derivative and the previous velocity: read and written in self._s by the kernel)
        w, x, y, z, mag, self.acc_sp_z = k(
            g, self._s, vel_sp_in[0], vel_sp_in[1], vel_sp_in[2], pos_sp[0], pos_sp[1], pos_sp[2],
            pos[0], pos[1], pos[2], vel[0], vel[1], vel[2], self.vel_max_xy, self.vel_max_up, self.vel_max_dn,
            dt_s, self._alpha, acc_ff[0], acc_ff[1], acc_ff[2], self._tilt_cos, self._tilt_sin, self.hover,
            yaw_sp_rad)
        return (w, x, y, z), mag


def thrust_to_attitude(thr_ned, yaw_sp_rad: float):
    """Thrust vector (NED, normalised) and yaw -> (q_wxyz body->NED, collective thrust magnitude).

    PX4 ``ControlMath::bodyzToAttitude``: body z is opposite the thrust vector, body x is the yaw
    direction projected on the plane normal to body z.  The arithmetic is
    :func:`~autopilot.control.inner_kernel.thrust_attitude` (numba-compiled when
    :func:`~autopilot.control.inner_kernel.compiled_default`; the same doubles as the former Python body, kept by the tests).

    Parameters
    ----------
    thr_ned : sequence of 3 float
        Thrust vector, NED, normalised (as returned by :meth:`PositionControl.update`).
    yaw_sp_rad : float
        Yaw setpoint, rad, clockwise from north.

    Returns
    -------
    q_wxyz : tuple of 4 float
        Attitude setpoint ``(w, x, y, z)``, body FRD -> NED, ``w >= 0``.
    thrust : float
        Collective thrust, normalised (``|thr_ned|``).
    """
    k = (inner_kernel.compiled(inner_kernel.thrust_attitude) if inner_kernel.compiled_default()
         else inner_kernel.thrust_attitude)
    w, x, y, z, mag = k(thr_ned[0], thr_ned[1], thr_ned[2], yaw_sp_rad, 2.0)
    return (w, x, y, z), mag
