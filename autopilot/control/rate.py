"""Body-rate PID (PX4 ``rate_control.cpp``): derivative on the measurement, integrator limits,
anti-windup from the allocator's saturation flags.

``torque = P e + I - D d(omega_filtered)/dt + FF omega_sp``, normalised (1 = the mixer's unit torque).
The integrator is frozen in the direction the allocator reports saturated, its gain is reduced for
large errors (``i_factor = max(0, 1 - (e / 400 deg/s)^2)``), it is clamped to ``MC_*R_INT_LIM`` and only
runs in the air.
"""
from __future__ import annotations

import math

from autopilot.control import inner_kernel
from autopilot.control.inner_kernel import S_DF, S_HAS_PREV, S_INT, S_PREV, rate_state_init
from autopilot.params import ParamDef

PARAMS = (
    ParamDef("MC_ROLLRATE_P", 0.30, 0.01, 1.0, "", "Roll rate P gain"),
    ParamDef("MC_ROLLRATE_I", 0.20, 0.0, 2.0, "", "Roll rate I gain"),
    ParamDef("MC_ROLLRATE_D", 0.006, 0.0, 0.05, "", "Roll rate D gain"),
    ParamDef("MC_ROLLRATE_FF", 0.0, 0.0, 1.0, "", "Roll rate feed-forward"),
    ParamDef("MC_ROLLRATE_K", 1.0, 0.01, 5.0, "", "Roll rate controller gain"),
    ParamDef("MC_RR_INT_LIM", 0.30, 0.0, 1.0, "", "Roll rate integrator limit"),
    ParamDef("MC_PITCHRATE_P", 0.30, 0.01, 1.0, "", "Pitch rate P gain"),
    ParamDef("MC_PITCHRATE_I", 0.20, 0.0, 2.0, "", "Pitch rate I gain"),
    ParamDef("MC_PITCHRATE_D", 0.006, 0.0, 0.05, "", "Pitch rate D gain"),
    ParamDef("MC_PITCHRATE_FF", 0.0, 0.0, 1.0, "", "Pitch rate feed-forward"),
    ParamDef("MC_PITCHRATE_K", 1.0, 0.01, 5.0, "", "Pitch rate controller gain"),
    ParamDef("MC_PR_INT_LIM", 0.30, 0.0, 1.0, "", "Pitch rate integrator limit"),
    ParamDef("MC_YAWRATE_P", 0.30, 0.0, 1.0, "", "Yaw rate P gain"),
    ParamDef("MC_YAWRATE_I", 0.10, 0.0, 2.0, "", "Yaw rate I gain"),
    ParamDef("MC_YAWRATE_D", 0.0, 0.0, 0.05, "", "Yaw rate D gain"),
    ParamDef("MC_YAWRATE_FF", 0.0, 0.0, 1.0, "", "Yaw rate feed-forward"),
    ParamDef("MC_YAWRATE_K", 1.0, 0.01, 5.0, "", "Yaw rate controller gain"),
    ParamDef("MC_YR_INT_LIM", 0.30, 0.0, 1.0, "", "Yaw rate integrator limit"),
    ParamDef("IMU_DGYRO_CUTOFF", 30.0, 0.0, 1000.0, "Hz", "Cutoff of the D-term gyro derivative low-pass"),
)

_I_FACTOR_RATE = math.radians(400.0)


class RateControl:
    """Body-rate PID with D on the measurement and saturation-aware integrator (PX4 ``RateControl``).

    Parameters
    ----------
    params : ParamStore or mapping of str to float
        Reads ``MC_*RATE_{P,I,D,FF,K}``, ``MC_*R_INT_LIM`` and ``IMU_DGYRO_CUTOFF`` (Hz); cached by
        :meth:`load`.
    compiled : bool or None
        :meth:`update` runs the numba-compiled :func:`~autopilot.control.inner_kernel.rate_step` on a numpy
        state (else the same function in Python on a list); both give the same doubles.  Default:
        :func:`~autopilot.control.inner_kernel.compiled_default`.

    Attributes
    ----------
    integral : list of 3 float
        Integrator state, normalised torque (roll, pitch, yaw).
    kp, ki, kd, kff : tuple of 3 float
        Effective gains (P, I, D already multiplied by ``MC_*RATE_K``), normalised torque per rad/s
        (``ki`` per rad, ``kd`` per rad/s^2).
    ilim : tuple of 3 float
        Integrator limits, normalised torque.
    d_cutoff_hz : float
        Cut-off of the first-order low-pass on the rate derivative, Hz (0 = no filter).

    Notes
    -----
    The gains are read by :meth:`update` as :meth:`load` left them (call it again after changing them).
    """
    def __init__(self, params, compiled: bool | None = None):
        self.compiled = False
        self._s = rate_state_init()
        self.set_compiled(inner_kernel.compiled_default() if compiled is None else compiled)
        self.load(params)

    def set_compiled(self, on: bool) -> None:
        """Run the compiled kernel on a numpy state (True) or its Python form on a list (False); the state is kept.

        Parameters
        ----------
        on : bool
            Compiled (requires numba).
        """
        self._kernel = None                    # looked up at the first update (a cold numba cache compiles it then)
        s, g = [float(v) for v in self._s], getattr(self, "_g", None)
        self.compiled = bool(on)
        self._s = self._array(s)
        if g is not None:
            self._g = self._array([float(v) for v in g])

    def _array(self, values):
        """The kernel's container of ``values``: a float64 numpy array (compiled) or a list."""
        if self.compiled:
            import numpy as np
            return np.array(values, dtype=np.float64)
        return list(values)

    def __getstate__(self) -> dict:
        """Pickle without the kernel (rebuilt by ``__setstate__``)."""
        state = self.__dict__.copy()
        state.pop("_kernel", None)
        return state

    def __setstate__(self, state: dict) -> None:
        """Restore a pickled controller and look its kernel up again."""
        self.__dict__.update(state)
        self._kernel = None

    @property
    def integral(self) -> list:
        """Integrator state, normalised torque (roll, pitch, yaw): a copy."""
        return [float(v) for v in self._s[S_INT:S_INT + 3]]

    @property
    def _d_filt(self) -> list:
        """The derivative filter's state, rad/s^2 (a copy)."""
        return [float(v) for v in self._s[S_DF:S_DF + 3]]

    @property
    def _prev_rate(self):
        """The previous measured rate, rad/s (None before the first update; a copy)."""
        s = self._s
        return tuple(float(v) for v in s[S_PREV:S_PREV + 3]) if s[S_HAS_PREV] != 0.0 else None

    def load(self, p) -> None:
        """Cache gains and limits from the parameters (call again when they change; state is kept).

        Parameters
        ----------
        p : ParamStore or mapping of str to float
            Parameter values, units as in :data:`PARAMS`.
        """
        self.kp = (p["MC_ROLLRATE_P"] * p["MC_ROLLRATE_K"], p["MC_PITCHRATE_P"] * p["MC_PITCHRATE_K"],
                   p["MC_YAWRATE_P"] * p["MC_YAWRATE_K"])
        self.ki = (p["MC_ROLLRATE_I"] * p["MC_ROLLRATE_K"], p["MC_PITCHRATE_I"] * p["MC_PITCHRATE_K"],
                   p["MC_YAWRATE_I"] * p["MC_YAWRATE_K"])
        self.kd = (p["MC_ROLLRATE_D"] * p["MC_ROLLRATE_K"], p["MC_PITCHRATE_D"] * p["MC_PITCHRATE_K"],
                   p["MC_YAWRATE_D"] * p["MC_YAWRATE_K"])
        self.kff = (p["MC_ROLLRATE_FF"], p["MC_PITCHRATE_FF"], p["MC_YAWRATE_FF"])
        self.ilim = (p["MC_RR_INT_LIM"], p["MC_PR_INT_LIM"], p["MC_YR_INT_LIM"])
        self.d_cutoff_hz = p["IMU_DGYRO_CUTOFF"]
        g = self.kp + self.ki + self.kd + self.kff + self.ilim + (self.d_cutoff_hz, 2.0)   # layout G_*, G_TWO last
        self._g = self._array(g)

    def reset(self) -> None:
        """Clear the integrator, the derivative filter and the previous rate (e.g. on arming)."""
        s = self._s
        for i in range(9):                     # integrator, filter, previous rate (the coefficient cache stays)
            s[i] = 0.0
        s[S_HAS_PREV] = 0.0

    def update(self, rate_frd_rad_s, rate_sp_frd_rad_s, dt_s: float, landed: bool,
               sat_pos=(False, False, False), sat_neg=(False, False, False)):
        """One PID step: body-rate error -> normalised torque (roll, pitch, yaw).

        Parameters
        ----------
        rate_frd_rad_s : sequence of 3 float
            Measured body rate, FRD, rad/s.
        rate_sp_frd_rad_s : sequence of 3 float
            Body-rate setpoint, FRD, rad/s.
        dt_s : float
            Time since the previous update, s (> 0; 0 disables the derivative this step).
        landed : bool
            True on the ground: the integrator does not run.
        sat_pos, sat_neg : tuple of 3 bool
            Per axis, the allocator could not increase / decrease the torque last step
            (:attr:`autopilot.mixer.Allocation.saturated_pos` / ``saturated_neg``): the integrator is
            frozen in that direction.

        Returns
        -------
        list of 3 float
            Torque demand ``(roll, pitch, yaw)``, normalised (1 = the mixer's unit torque), not clamped.

        Notes
        -----
        The arithmetic is :func:`~autopilot.control.inner_kernel.rate_step` (the former Python body).
        """
        r0, r1, r2 = rate_frd_rad_s
        s0, s1, s2 = rate_sp_frd_rad_s
        p0, p1, p2 = sat_pos
        n0, n1, n2 = sat_neg
        k = self._kernel
        if k is None:
            k = self._kernel = inner_kernel.compiled(inner_kernel.rate_step) if self.compiled else inner_kernel.rate_step
        return list(k(self._s, self._g, r0, r1, r2, s0, s1, s2, dt_s, landed, p0, p1, p2, n0, n1, n2))
