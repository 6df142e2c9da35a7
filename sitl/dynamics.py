"""6-DOF rigid-body dynamics of a multirotor, as in the course notes, plus the plant details PX4's Gazebo has.

State vector ``x`` (a list of floats, sized from the rotor count n)::

    x[0:3]    p_n, p_e, p_d          position, NED (m)
    x[3:6]    u, v, w                velocity in the FRD body frame (m/s)
    x[6:10]   q_w, q_x, q_y, q_z     attitude, body -> NED
    x[10:13]  p, q, r                body rates, FRD (rad/s)
    x[13:13+n] Omega_1..Omega_n      rotor speeds (rad/s)

Equations (the notes' MAVD section, in NED/FRD):

* ``[dp_n, dp_e, dp_d] = R_b^v [u, v, w]``
* ``[du, dv, dw] = [r v - q w, p w - r u, q u - p v] + f_b / m``
* ``[dp, dq, dr] = [((J_y - J_z) q r + m_x) / J_x, ...]``
* rotor thrust ``T_i = k_n Omega_i^2`` along -z (FRD), yaw moment ``M_i = spin_i k_m T_i``
  (the notes' ``(-1)^(i-1) k_m T_i`` for the hexa), roll/pitch moments ``r_i x (0, 0, -T_i)``;
* ``f_b = (0, 0, -sum T_i) + R_v^b (0, 0, m g) + drag``: the notes write ``[0, 0, sum T] - R_v^b [0, 0, m g]``
  with the body z axis up; in FRD the signs of the z components flip (tests/unit/test_dynamics.py shows both).

Beyond the notes (PX4 Gazebo classic's ``gazebo_motor_model`` and ``gazebo_mavlink_interface``), all in the
flat kernel :mod:`sitl.plant_kernel` / :mod:`sitl.plant_step`:

* ESC: speed setpoint linear in the command (:meth:`Dynamics.rotor_command`), scaled by the pack voltage;
* rotor lag with separate spin-up / spin-down time constants, integrated exactly over a step;
* rotor inertia: reaction torque ``J_r spin_i dOmega_i/dt`` and gyroscopic torque ``-omega x h_r``;
* rotor (induced) drag and rolling moment ``-|Omega_i| c v_perp,i``; linear plus quadratic body drag;
* ground: spring-damper contact points with Coulomb friction (no attitude reset on touchdown), crash
  on a touchdown faster than ``crash_speed_m_s`` or a tip-over.

Integration: fixed-step RK4 (compiled by numba unless ``SITL_NO_NUMBA=1``: :mod:`sitl.plant_jit`).
"""
from __future__ import annotations

import math

import numpy as np

from autopilot.constants import GRAVITY_M_S2

from . import plant_kernel as K
from . import plant_step
from .airframe import Airframe
from .dynamics_views import DynamicsViews
from .plant_jit import compiled_functions, compiled_steps, numba_default

IDX_POS, IDX_VEL, IDX_Q, IDX_RATE, IDX_ROTOR = 0, 3, 6, 10, 13


class Dynamics(DynamicsViews):
    """f(t, x, u, params) for one airframe; :meth:`step` integrates it (the contact anchors are its state).

    The state helpers (:meth:`initial_state`, :meth:`rotor_command`) and the observations
    (:meth:`specific_force_frd`, :meth:`forces`, :meth:`derivative`, :meth:`rotor_power_w`, :meth:`vel_ned`)
    are in :class:`sitl.dynamics_views.DynamicsViews`.

    Parameters
    ----------
    airframe : Airframe
        Mass, inertia, rotor geometry and coefficients, motor time constants, drag, contact points.
    gravity_m_s2 : float
        Gravitational acceleration, m/s^2 (down).
    compiled : bool or None
        Use the numba-compiled kernel (None: :func:`sitl.plant_jit.numba_default`).

    Attributes
    ----------
    n : int
        Number of rotors (the state has ``13 + n`` elements).
    m, g : float
        Mass, kg; gravity, m/s^2.
    jx, jy, jz : float
        Principal moments of inertia about the FRD axes, kg m^2.
    k_n, k_m : float
        Thrust coefficient N/(rad/s)^2; yaw moment per newton of thrust, m.
    tau_up, tau_down : float
        Rotor spin-up / spin-down time constants, s.
    w_min, w_max : float
        Armed idle and maximum rotor speeds at the reference voltage, rad/s.
    dx, dy, dz : float
        Linear drag coefficients along the FRD axes, N s/m.
    kw : float
        Angular (rate) drag coefficient, N m s/rad.
    ground_d : float
        NED down coordinate of the ground plane, m (the level vehicle at rest has its centre at p_d = 0).
    n_feet : int
        Number of landing-gear contact points (the rotor hubs are contact points too, after them).
    crash_speed : float
        Touchdown speed above which a contact is a crash, m/s.
    compiled : bool
        True if the numba kernel is in use.
    """

    def __init__(self, airframe: Airframe, gravity_m_s2: float = GRAVITY_M_S2, *, compiled: bool | None = None):
        af = airframe
        self.af = af
        self.n = af.n_rotors
        self.m = af.mass_kg
        self.g = gravity_m_s2
        self.jx, self.jy, self.jz = af.inertia_kg_m2
        self.k_n, self.k_m = af.k_n, af.k_m
        self.tau_up, self.tau_down = af.motor_tau_up_s, af.motor_tau_down_s
        self.w_min, self.w_max = af.rotor_speed_min_rad_s, af.rotor_speed_max_rad_s
        self.dx, self.dy, self.dz = af.drag_n_s_m
        self.kw = af.angular_drag_nm_s_rad
        self.crash_speed = af.crash_speed_m_s
        self.v_ref = af.esc_voltage_ref_v
        feet = af.contact_points_m
        self.n_feet = len(feet)
        # ground plane: the level vehicle resting on its contact points has its centre of mass at p_d = 0
        sink = self.m * self.g / (self.n_feet * af.contact_stiffness_n_m)
        self.ground_d = max(p[2] for p in feet) - sink
        self.compiled = numba_default() if compiled is None else bool(compiled)
        P = [0.0] * K.P_SIZE
        P[K.P_G], P[K.P_INV_M] = self.g, 1.0 / self.m
        P[K.P_DX], P[K.P_DY], P[K.P_DZ] = af.drag_n_s_m
        P[K.P_CX], P[K.P_CY], P[K.P_CZ] = af.drag_quad_n_s2_m2
        P[K.P_KW], P[K.P_JX], P[K.P_JY], P[K.P_JZ] = self.kw, self.jx, self.jy, self.jz
        P[K.P_KN], P[K.P_KM] = self.k_n, self.k_m
        P[K.P_LAM], P[K.P_MU], P[K.P_JR] = af.rotor_drag_coefficient, af.rolling_moment_coefficient, af.rotor_inertia_kg_m2
        P[K.P_TAU_UP], P[K.P_TAU_DN], P[K.P_WMAX] = self.tau_up, self.tau_down, self.w_max
        P[K.P_NROT], P[K.P_NFEET], P[K.P_GROUND] = float(self.n), float(self.n_feet), self.ground_d
        P[K.P_KC], P[K.P_CC], P[K.P_MUF] = af.contact_stiffness_n_m, af.contact_damping_n_s_m, af.contact_friction
        rot = [v for r in af.rotors for v in (r.x_m, r.y_m, float(r.spin))]
        # the landing gear, then the rotor hubs level with the centre: a tipped-over vehicle lies on its arms
        flat_feet = [float(v) for p in feet for v in p] + [v for r in af.rotors for v in (r.x_m, r.y_m, 0.0)]
        P[K.P_NFEET] = float(self.n_feet + self.n)
        P[K.P_REACH] = max(math.sqrt(a * a + b * b + c * c) for a, b, c in zip(*[iter(flat_feet)] * 3))
        self._lists = (P, rot, flat_feet)
        wsize = K.W_SIZE + 6 * self.n
        if self.compiled:
            self._rk4, self._spec = compiled_functions()
            self._rk4n = compiled_steps()
            # one packed array (plant_step.rk4_period): parameters, rotors, contact points, anchors, work, output
            m = self.n_feet + self.n
            head, b = plant_step.pack_sections((len(P), len(rot), len(flat_feet), 2 * m, m, wsize,
                                                plant_step.OUT_SIZE, self.n))
            S = self._S = np.zeros(int(head[-1]))
            S[:plant_step.S_HEADER] = head
            S[b[0][0]:b[0][1]], S[b[1][0]:b[1][1]], S[b[2][0]:b[2][1]] = P, rot, flat_feet
            self._views()
            self._xn = np.zeros(13 + self.n)
        else:
            self._rk4, self._spec = plant_step.rk4_step, plant_step.specific_force
            self._rk4n = plant_step.rk4_steps
            self._P, self._ROT, self._FEET = P, rot, flat_feet
            self._W = [0.0] * wsize
            self._OUT = [0.0] * plant_step.OUT_SIZE
        self._steps_buf: dict = {}        # n_steps -> (XS, TOUCH, XS's last row, entry point): the compiled path
        self._sf_cache = None             # (x, tuple(x), wind, specific force, NED velocity) from the last step_n
        self._cmd_key = self._cmd_copy = self._cmd_arr = None
        self.reset_contacts()
        if self.compiled:
            self._warm_up()

    #: whether the construction compiles (or loads) the period kernel of :meth:`step_n`: a child process that
    #: compiles the simulator's other kernels beside a cold start leaves it out (:mod:`sitl.kernel_warm_up`)
    warm_up_period = True

    def _warm_up(self) -> None:
        """Run the compiled entry points of the simulator's step once, at construction (numba compiles or loads
        its cache now, not at the first armed step: a cold compile takes seconds, during which a lockstep vehicle
        would stall).  The single-step kernel of :meth:`step` (tests, not the simulator's step) compiles at its
        first call: a fresh install's first start does not wait for it.  The period kernel comes first: on a
        cold start a child compiles the specific force and the IMU kernels meanwhile, and this process then
        loads them from numba's cache."""
        x = self.initial_state((0.0, 0.0, -10.0))
        w = [float(self.w_min)] * self.n
        if self.warm_up_period:
            self.step_n(x, w, (0.0, 0.0, 0.0), 0.001, 4)
        self.specific_force_frd(x[:13] + w, (0.0, 0.0, 0.0), False)
        self._cmd_key = self._cmd_copy = self._cmd_arr = None
        self.reset_contacts()

    def reset_contacts(self) -> None:
        """Forget the contact anchors and the touchdown (e.g. after moving the vehicle by hand)."""
        m = self.n_feet + self.n
        if self.compiled:                  # views into the packed array: zeroed in place
            self._AN[:] = 0.0
            self._ACT[:] = 0.0
        else:
            self._AN, self._ACT = [0.0] * (2 * m), [0.0] * m
        self._sf_cache = None
        self._touching = False
        self._touchdown_speed = 0.0

    # ------------------------------------------------------------------ kernel calls
    def _arrays(self, x, cmd):
        if not self.compiled:
            return x, cmd
        return np.array(x, dtype=np.float64), self._arrays_cmd(cmd)

    def _arrays_cmd(self, cmd):
        if cmd is not self._cmd_key or list(cmd) != self._cmd_copy:     # held over a control period (or changed)
            self._cmd_key, self._cmd_copy, self._cmd_arr = cmd, list(cmd), np.array(cmd, dtype=np.float64)
        return self._cmd_arr

    def rk4(self, x, omega_cmd, wind_ned, dt: float) -> list[float]:
        """One RK4 step (rotor lag exact, contact forces and anchors included); no crash logic (see :meth:`step`).

        Parameters
        ----------
        x : sequence of float, length 13 + n
            State vector (module docstring).
        omega_cmd : sequence of n float
            Rotor speed setpoints, rad/s (from :meth:`rotor_command`), held over the step.
        wind_ned : sequence of 3 float
            Wind velocity (air motion over ground), NED, m/s.
        dt : float
            Step length, s.

        Returns
        -------
        list of float, length 13 + n
            State after the step, quaternion renormalised, rotor speeds clamped to ``[0, w_max]``.
        """
        return self._rk4_touch(x, omega_cmd, wind_ned, dt)[0]

    def _rk4_touch(self, x, omega_cmd, wind_ned, dt):
        self._sf_cache = None              # the contact anchors move
        xa, ca = self._arrays(x, omega_cmd)
        if self.compiled:
            xn = self._xn
            touch = self._rk4(xa, ca, wind_ned[0], wind_ned[1], wind_ned[2], dt, self._P, self._ROT, self._FEET,
                              self._AN, self._ACT, self._W, xn)
            return xn.tolist(), touch
        xn = [0.0] * (13 + self.n)
        touch = self._rk4(xa, ca, wind_ned[0], wind_ned[1], wind_ned[2], dt, self._P, self._ROT, self._FEET,
                          self._AN, self._ACT, self._W, xn)
        return xn, touch

    def step(self, x, omega_cmd, wind_ned, dt: float):
        """One RK4 step plus the contact bookkeeping: touchdown speed, hard-impact and tip-over crashes.

        Parameters
        ----------
        x : sequence of float, length 13 + n
            State vector (module docstring).
        omega_cmd : sequence of n float
            Rotor speed setpoints, rad/s (from :meth:`rotor_command`), held over the step.
        wind_ned : sequence of 3 float
            Wind velocity (air motion over ground), NED, m/s.
        dt : float
            Step length, s.

        Returns
        -------
        x_next : list of float
            State after the step.
        contact : tuple or None
            None when no contact point touches the ground, else ``(on_ground=True, touchdown_speed_m_s,
            crashed, reason)``: the NED down speed when this contact began (m/s, at least 0); a crash when
            it exceeds ``crash_speed`` or the vehicle on the ground is tilted more than 60 degrees.
        """
        xn, touch = self._rk4_touch(x, omega_cmd, wind_ned, dt)
        return xn, self._contact(x, xn, touch)

    def step_n(self, x, omega_cmd, wind_ned, dt: float, n_steps: int, voltage_v: float | None = None):
        """``n_steps`` calls of :meth:`step` with the commands and the wind held, in one kernel call.

        The same arithmetic as the calls one by one (the kernel runs :func:`sitl.plant_step.rk4_step` per
        sub-step); it also evaluates the accelerometer truth at the final state, which
        :meth:`specific_force_frd` then returns for that state and wind without a second kernel call.

        Parameters
        ----------
        x : sequence of float, length 13 + n
            State vector (module docstring).
        omega_cmd : sequence of n float
            Rotor speed setpoints, rad/s (from :meth:`rotor_command`), held over the steps.
        wind_ned : sequence of 3 float
            Wind velocity (air motion over ground), NED, m/s, held over the steps.
        dt : float
            Sub-step length, s.
        n_steps : int
            Number of sub-steps (at least 1).
        voltage_v : float or None
            None: ``omega_cmd`` are the setpoints.  A pack voltage (V, not None): ``omega_cmd`` are the armed
            normalised commands in [0, 1], mapped to the setpoints as ``rotor_command(omega_cmd, True,
            voltage_v)`` maps them (inside the compiled call).

        Returns
        -------
        x_next : list of float
            State after the last sub-step.
        contacts : list or None
            None when no contact point touched the ground after any sub-step; else one entry per sub-step,
            None or the contact tuple of :meth:`step`.
        rotor_power_w : float
            :meth:`rotor_power_w` of ``x_next``, W.
        """
        if self.compiled:
            bufs = self._steps_buf.get(n_steps)
            if bufs is None:
                bufs = self._period_buffers(n_steps)
            xs, touch, last, ep = bufs
            if voltage_v is None:
                ep(xs, tuple(x), tuple(omega_cmd), 0, 0.0, 0.0, wind_ned[0], wind_ned[1], wind_ned[2], dt, n_steps,
                   self._S, touch, plant_step.NO_BATTERY)
            else:                          # rotor_command's ratio, idle speed and span, in its order
                ratio = voltage_v / self.v_ref if voltage_v > 0.0 else 1.0
                ep(xs, tuple(x), tuple(omega_cmd), 1, self.w_min * ratio, (self.w_max - self.w_min) * ratio,
                   wind_ned[0], wind_ned[1], wind_ned[2], dt, n_steps, self._S, touch, plant_step.NO_BATTERY)
            o = self._OUT.tolist()
            xn = last.tolist()
            xc = tuple(xn)
        else:
            if voltage_v is not None:
                omega_cmd = self.rotor_command(omega_cmd, True, voltage_v)
            out = self._OUT
            m = 13 + self.n
            xs = [x] + [[0.0] * m for _ in range(n_steps)]
            touch = [0.0] * n_steps
            self._rk4n(xs, x, omega_cmd, wind_ned[0], wind_ned[1], wind_ned[2], dt, n_steps, self._P, self._ROT,
                       self._FEET, self._AN, self._ACT, self._W, touch, out)
            o = out
            xn = xs[n_steps]
            xc = tuple(xn)
        k, kv = plant_step.OUT_SF, plant_step.OUT_VEL
        self._sf_cache = (xn, xc, wind_ned, (o[k], o[k + 1], o[k + 2]), (o[kv], o[kv + 1], o[kv + 2]))
        if o[plant_step.OUT_TOUCH] == 0.0:
            self._touching = False
            return xn, None, o[plant_step.OUT_POWER]
        return xn, self._contacts(xs, x, touch, n_steps), o[plant_step.OUT_POWER]

    def _contacts(self, xs, x, touch, n_steps: int) -> list:
        """:meth:`step_n`'s contact list: :meth:`_contact` of each sub-step (rows ``xs``, row 0 replaced by ``x``)."""
        rows = xs.tolist() if self.compiled else xs
        rows[0] = x
        return [self._contact(rows[i], rows[i + 1], touch[i]) for i in range(n_steps)]

    def _contact(self, x, xn, touch):
        """The contact bookkeeping of one step from ``x`` to ``xn`` (:meth:`step`'s second result)."""
        if touch == 0.0:
            self._touching = False
            return None
        crashed, reason = False, ""
        if not self._touching:
            self._touching = True
            self._touchdown_speed = max(self.vel_ned(x)[2], 0.0)
            if self._touchdown_speed > self.crash_speed:
                crashed, reason = True, f"hard impact at {self._touchdown_speed:.1f} m/s"
        qx, qy = xn[7], xn[8]
        cos_tilt = 1 - 2 * (qx * qx + qy * qy)
        if cos_tilt < 0.5:
            crashed = True
            reason = f"tipped over on the ground ({math.degrees(math.acos(max(-1.0, cos_tilt))):.0f} deg)"
        return (True, self._touchdown_speed, crashed, reason)
