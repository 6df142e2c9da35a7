"""The :class:`sitl.dynamics.Dynamics` methods that read the plant without stepping it: state helpers and
observations (accelerometer truth, forces and moments, the full derivative, rotor power, NED velocity).

Split out of :mod:`sitl.dynamics` (moved verbatim) to keep each file short; :class:`DynamicsViews` is a base
class of :class:`~sitl.dynamics.Dynamics` and uses its attributes (``n``, ``m``, ``g``, the kernel buffers).
"""
from __future__ import annotations

import math

import numpy as np

from . import plant_kernel as K
from . import plant_step
from .plant_jit import entry_point


class DynamicsViews:
    """State helpers and observations of :class:`sitl.dynamics.Dynamics` (a mixin: see the module docstring), and
    the compiled path's views of its packed array, its per-``n_steps`` buffers and its pickling."""

    # ------------------------------------------------------------------ state helpers
    def initial_state(self, pos_ned_m=(0.0, 0.0, 0.0), yaw_rad: float = 0.0) -> list[float]:
        """A state at rest: given position and yaw, level, rotors stopped.

        Parameters
        ----------
        pos_ned_m : sequence of 3 float
            Position, NED, m (``down = 0``: resting on the ground, the contact springs at their static sink).
        yaw_rad : float
            Heading, rad, clockwise from north.

        Returns
        -------
        list of float, length 13 + n
            The state vector.
        """
        x = [0.0] * (13 + self.n)
        x[0], x[1], x[2] = pos_ned_m
        x[6] = math.cos(yaw_rad / 2)
        x[9] = math.sin(yaw_rad / 2)
        return x

    def rotor_command(self, motors_norm, armed: bool, voltage_v: float | None = None) -> list[float]:
        """Normalised command in [0, 1] -> rotor speed setpoint, as PX4's Gazebo models map it (ESC model).

        Gazebo's ``gazebo_mavlink_interface``: ``omega_ref = (u + input_offset) * input_scaling +
        zero_position_armed`` with offset 0, ``zero_position_armed = Omega_min`` (the armed idle speed) and
        ``input_scaling = Omega_max - Omega_min``: the speed setpoint is linear in ``u``, so the thrust
        ``k_n Omega^2`` is about quadratic in ``u`` (the flight stack's THR_MDL_FAC compensates it).  A
        duty-cycle ESC on a Kv-limited motor: the speeds scale with the pack voltage under load,
        ``voltage_v / esc_voltage_ref_v`` (a sagging battery lowers the maximum speed and the thrust).

        Parameters
        ----------
        motors_norm : sequence of n float
            Commands in [0, 1] (NaN and <= 0 read as 0, > 1 as 1), rotor order.
        armed : bool
            False: every rotor setpoint is 0 (Gazebo's ``zero_position_disarmed``).
        voltage_v : float or None
            Pack voltage under load, V (None or not positive: the reference voltage).

        Returns
        -------
        list of n float
            Rotor speed setpoints, rad/s, in ``[Omega_min, Omega_max] * voltage_v / esc_voltage_ref_v``.
        """
        if not armed:
            return [0.0] * self.n
        ratio = voltage_v / self.v_ref if voltage_v is not None and voltage_v > 0.0 else 1.0
        w_min = self.w_min * ratio
        scale = (self.w_max - self.w_min) * ratio
        # NaN and <= 0 read as 0, > 1 as 1
        return [w_min + (0.0 if not u > 0.0 else (1.0 if u > 1.0 else u)) * scale for u in motors_norm]


    # ------------------------------------------------------------------ observations
    def specific_force_frd(self, x, wind_ned, on_ground: bool):
        """Accelerometer truth: non-gravitational force / mass in FRD (m/s^2), contact forces included.

        Parameters
        ----------
        x : sequence of float, length 13 + n
            State vector (module docstring).
        wind_ned : sequence of 3 float
            Wind velocity (air motion over ground), NED, m/s.
        on_ground : bool
            True with every rotor below 1 rad/s: the vehicle is held still by the ground (resting, or held
            in a calibration pose), the result is the static reaction ``-R^T (0, 0, g)``.

        Returns
        -------
        tuple of 3 float
            Specific force, body FRD, m/s^2 (``(0, 0, -g)`` level at rest).
        """
        qw, qx, qy, qz = x[6], x[7], x[8], x[9]
        if on_ground and max(x[13:]) < 1.0:
            g = self.g
            return (-2 * (qx * qz - qw * qy) * g, -2 * (qy * qz + qw * qx) * g, -(1 - 2 * (qx * qx + qy * qy)) * g)
        c = self._sf_cache
        if c is not None and c[0] is x and c[2] is wind_ned and tuple(x) == c[1]:
            return c[3]                    # evaluated by step_n at this very state, wind and contact anchors
        xa = np.array(x, dtype=np.float64) if self.compiled else x
        W = self._W
        self._spec(xa, wind_ned[0], wind_ned[1], wind_ned[2], self._P, self._ROT, self._FEET, self._AN, self._ACT, W)
        o = K.W_K + 13
        return (float(W[o]), float(W[o + 1]), float(W[o + 2]))

    def forces(self, x, wind_ned):
        """Body force (N) and moment (N m) at state x with the rotor speeds held: the notes' f_b and m_b.

        Parameters
        ----------
        x : sequence of float, length 13 + n
            State vector (module docstring).
        wind_ned : sequence of 3 float
            Wind velocity (air motion over ground), NED, m/s.

        Returns
        -------
        f_b : tuple of 3 float
            Total force including gravity, rotor thrust, drag and ground contact, body FRD, N.
        m_b : tuple of 3 float
            Total moment (rotor moments, drag, gyroscopic, contact), body FRD, N m.
        thrust : float
            Sum of rotor thrusts, N.
        """
        P, rot, feet = self._lists
        W = [0.0] * (K.W_SIZE + 6 * self.n)
        xl = [float(v) for v in x]
        an, act = [float(v) for v in self._AN], [float(v) for v in self._ACT]
        plant_step.specific_force(xl, wind_ned[0], wind_ned[1], wind_ned[2], P, rot, feet, an, act, W)
        o = K.W_K
        qw, qx, qy, qz = xl[6:10]
        p, q, r = xl[10:13]
        mg = self.m * self.g
        grav = (2 * (qx * qz - qw * qy) * mg, 2 * (qy * qz + qw * qx) * mg, (1 - 2 * (qx * qx + qy * qy)) * mg)
        f = tuple(self.m * W[o + 13 + i] + grav[i] for i in range(3))
        jx, jy, jz = self.jx, self.jy, self.jz
        mom = (jx * W[o + 10] - (jy - jz) * q * r, jy * W[o + 11] - (jz - jx) * p * r, jz * W[o + 12] - (jx - jy) * p * q)
        return f, mom, W[K.W_SUM]

    def derivative(self, x, omega_cmd, wind_ned) -> list[float]:
        """Full dx/dt: rigid body (rotor rates from the lag) and the first-order rotor lag.

        Parameters
        ----------
        x : sequence of float, length 13 + n
            State vector (module docstring).
        omega_cmd : sequence of n float
            Rotor speed setpoints, rad/s.
        wind_ned : sequence of 3 float
            Wind velocity (air motion over ground), NED, m/s.

        Returns
        -------
        list of float, length 13 + n
            Time derivative of ``x`` (rotor part ``(omega_cmd - Omega) / tau_up or tau_down``, rad/s^2).
        """
        P, rot, feet = self._lists
        n = self.n
        W = [0.0] * (K.W_SIZE + 6 * n)
        xl = [float(v) for v in x]
        dom = [(c - o) / (self.tau_up if c > o else self.tau_down) for c, o in zip(omega_cmd, xl[13:])]
        W[K.W_SIZE:K.W_SIZE + n] = xl[13:]
        W[K.W_SIZE + 3 * n:K.W_SIZE + 4 * n] = dom
        K.rotor_sums(W, K.W_SIZE, K.W_SIZE + 3 * n, n, P, rot, K.W_SUM)
        an, act = [float(v) for v in self._AN], [float(v) for v in self._ACT]
        K.deriv(xl, 0, W, K.W_SUM, wind_ned[0], wind_ned[1], wind_ned[2], P, feet, an, act, K.W_K)
        return W[K.W_K:K.W_K + 13] + dom

    def rotor_power_w(self, x) -> float:
        """Mechanical power the rotors absorb, ``sum k_m k_n Omega_i^3`` (drag torque times speed), W.

        Parameters
        ----------
        x : sequence of float, length 13 + n
            State vector (module docstring).

        Returns
        -------
        float
            Shaft power, W.
        """
        c = self.k_m * self.k_n
        return sum(c * w * w * w for w in x[13:])

    @staticmethod
    def vel_ned(x):
        """Velocity in NED from the state's body-frame velocity: ``R(q) (u, v, w)``.

        Parameters
        ----------
        x : sequence of float, length 13 + n
            State vector (module docstring).

        Returns
        -------
        tuple of 3 float
            Velocity, NED, m/s.
        """
        qw, qx, qy, qz = x[6], x[7], x[8], x[9]
        u, v, w = x[3], x[4], x[5]
        return ((1 - 2 * (qy * qy + qz * qz)) * u + 2 * (qx * qy - qw * qz) * v + 2 * (qx * qz + qw * qy) * w,
                2 * (qx * qy + qw * qz) * u + (1 - 2 * (qx * qx + qz * qz)) * v + 2 * (qy * qz - qw * qx) * w,
                2 * (qx * qz - qw * qy) * u + 2 * (qy * qz + qw * qx) * v + (1 - 2 * (qx * qx + qy * qy)) * w)

    # ------------------------------------------------------------------ the compiled path's packed array
    def _views(self) -> None:
        """The compiled path's arrays as views of the packed array (after construction and after unpickling)."""
        S, h = self._S, plant_step.S_HEADER
        cuts = [int(v) for v in S[:h]]
        self._P, self._ROT, self._FEET, self._AN, self._ACT, self._W, self._OUT, _ = \
            [S[a:b] for a, b in zip(cuts[:-1], cuts[1:])]

    def __getstate__(self) -> dict:
        """Pickle without the compiled step's buffers and entry points and without the views of the packed array
        (rebuilt by ``__setstate__``: a pickled view would come back as a copy)."""
        state = self.__dict__.copy()
        state["_steps_buf"] = {}
        if self.compiled:
            for k in ("_P", "_ROT", "_FEET", "_AN", "_ACT", "_W", "_OUT"):
                state.pop(k, None)
        return state

    def __setstate__(self, state: dict) -> None:
        """Restore a pickled plant; remake the views of its packed array."""
        self.__dict__.update(state)
        if self.compiled:
            self._views()

    def _period_buffers(self, n_steps: int) -> tuple:
        """The compiled step_n's buffers for ``n_steps`` sub-steps and the entry point of its kernel (also the
        simulator's armed period with the battery: :func:`sitl.plant_jit.entry_point`, every call passes these very
        types)."""
        xs, touch = np.zeros((n_steps + 1, 13 + self.n)), np.zeros(n_steps)
        x0, cmd = (0.0,) * (13 + self.n), (0.0,) * self.n
        ep = entry_point(self._rk4n, (xs, x0, cmd, 0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.001, n_steps, self._S, touch,
                                      plant_step.NO_BATTERY))
        bufs = self._steps_buf[n_steps] = (xs, touch, xs[n_steps], ep)
        return bufs
