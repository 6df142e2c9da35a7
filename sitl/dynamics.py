"""6-DOF rigid-body dynamics of a multirotor, as in the course notes, on plain floats.

State vector ``x`` (a list of floats, sized from the rotor count n)::

    x[0:3]    p_n, p_e, p_d          position, NED (m)
    x[3:6]    u, v, w                velocity in the FRD body frame (m/s)
    x[6:10]   q_w, q_x, q_y, q_z     attitude, body -> NED
    x[10:13]  p, q, r                body rates, FRD (rad/s)
    x[13:13+n] Omega_1..Omega_n      rotor speeds (rad/s)

Equations (the notes' MAVD section, in NED/FRD):

* ``[dp_n, dp_e, dp_d] = R_b^v [u, v, w]``
* ``[du, dv, dw] = [r v - q w, p w - r u, q u - p v] + f_b / m``
* ``[dp, dq, dr] = [(J_y - J_z)/J_x q r, (J_z - J_x)/J_y p r, (J_x - J_y)/J_z p q] + m_b / J``
* rotor thrust ``T_i = k_n Omega_i^2`` along -z (FRD), yaw moment ``M_i = spin_i k_m T_i``
  (the notes' ``(-1)^(i-1) k_m T_i`` for the hexa), roll/pitch moments ``r_i x (0, 0, -T_i)``;
* ``f_b = (0, 0, -sum T_i) + R_v^b (0, 0, m g) - D (v_b - R_v^b wind_ned)``: the notes write
  ``[0, 0, sum T] - R_v^b [0, 0, m g]`` with the body z axis pointing up; in FRD the signs of the z
  components flip, which is the documented sign mapping (tests/unit/test_dynamics.py shows both);
* first-order motor lag ``dOmega_i = (Omega_cmd_i - Omega_i) / tau``.

Integration: fixed-step RK4, quaternion renormalised after each step, rotor speeds clamped to their
limits, then the ground constraint (the ground is the plane p_d = 0): the vehicle rests on it without
sinking or bouncing, and a touchdown faster than ``crash_speed_m_s`` (or a tip-over) is a crash.

Plain floats rather than numpy: for a 19-element state numpy's per-call overhead dominates (the
anchors measured 175 us per RK4 step with numpy arrays against 16 us with floats).
"""
from __future__ import annotations

import math

from autopilot.constants import GRAVITY_M_S2

from .airframe import Airframe

IDX_POS, IDX_VEL, IDX_Q, IDX_RATE, IDX_ROTOR = 0, 3, 6, 10, 13


class Dynamics:
    """f(t, x, u, params) for one airframe; :meth:`step` integrates it.

    Parameters
    ----------
    airframe : Airframe
        Mass, inertia, rotor geometry and coefficients, motor time constant, drag, crash speed.
    gravity_m_s2 : float
        Gravitational acceleration, m/s^2 (down).

    Attributes
    ----------
    af : Airframe
        The airframe.
    n : int
        Number of rotors (the state has ``13 + n`` elements).
    m : float
        Mass, kg.
    g : float
        Gravity, m/s^2.
    jx, jy, jz : float
        Principal moments of inertia about the FRD axes, kg m^2.
    k_n : float
        Thrust coefficient, N/(rad/s)^2.
    k_m : float
        Yaw-moment coefficient, N m per N of thrust (m).
    tau : float
        Motor time constant, s.
    w_min, w_max : float
        Armed idle and maximum rotor speeds, rad/s.
    dx, dy, dz : float
        Linear drag coefficients along the FRD axes, N s/m.
    kw : float
        Angular (rate) drag coefficient, N m s/rad.
    rx, ry, rz : tuple of n float
        Per rotor: roll moment per N (``-y_i``, m), pitch moment per N (``x_i``, m), yaw moment per
        N (``spin_i k_m``, m).
    crash_speed : float
        Touchdown speed above which a contact is a crash, m/s.
    """

    def __init__(self, airframe: Airframe, gravity_m_s2: float = GRAVITY_M_S2):
        af = airframe
        self.af = af
        self.n = af.n_rotors
        self.m = af.mass_kg
        self.g = gravity_m_s2
        self.jx, self.jy, self.jz = af.inertia_kg_m2
        self.k_n = af.k_n
        self.k_m = af.k_m
        self.tau = af.motor_tau_s
        self.w_min = af.rotor_speed_min_rad_s
        self.w_max = af.rotor_speed_max_rad_s
        self.dx, self.dy, self.dz = af.drag_n_s_m
        self.kw = af.angular_drag_nm_s_rad
        # per-rotor moment arms: r x (0, 0, -T) = (-y T, x T, 0); yaw spin * k_m * T
        self.rx = tuple(-r.y_m for r in af.rotors)
        self.ry = tuple(r.x_m for r in af.rotors)
        self.rz = tuple(r.spin * af.k_m for r in af.rotors)
        self.crash_speed = af.crash_speed_m_s
        jx, jy, jz = self.jx, self.jy, self.jz
        # constants of the rigid-body derivative, unpacked once per call (Euler's equations' coefficients)
        self._rb_const = (self.g, 1.0 / self.m, self.dx / self.m, self.dy / self.m, self.dz, self.kw,
                          (jy - jz) / jx, (jz - jx) / jy, (jx - jy) / jz, 1.0 / jx, 1.0 / jy, 1.0 / jz)

    # ------------------------------------------------------------------ state helpers
    def initial_state(self, pos_ned_m=(0.0, 0.0, 0.0), yaw_rad: float = 0.0) -> list[float]:
        """A state at rest: given position and yaw, level, rotors stopped.

        Parameters
        ----------
        pos_ned_m : sequence of 3 float
            Position, NED, m (``down = 0`` is on the ground).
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

    def rotor_command(self, motors_norm, armed: bool) -> list[float]:
        """Normalised command in [0, 1] -> rotor speed setpoint, as PX4's Gazebo models map it (ESC model).

        Gazebo's ``gazebo_mavlink_interface``: ``omega_ref = (u + input_offset) * input_scaling +
        zero_position_armed`` with offset 0, ``zero_position_armed = Omega_min`` (the armed idle speed) and
        ``input_scaling = Omega_max - Omega_min``: the speed setpoint is linear in ``u``, so the thrust
        ``k_n Omega^2`` is about quadratic in ``u`` (the flight stack's THR_MDL_FAC compensates it).

        Parameters
        ----------
        motors_norm : sequence of n float
            Commands in [0, 1] (NaN and <= 0 read as 0, > 1 as 1), rotor order.
        armed : bool
            False: every rotor setpoint is 0 (Gazebo's ``zero_position_disarmed``).

        Returns
        -------
        list of n float
            Rotor speed setpoints, rad/s, in ``[Omega_min, Omega_max]`` when armed.
        """
        if not armed:
            return [0.0] * self.n
        w_min = self.w_min
        scale = self.w_max - w_min
        out = []
        for u in motors_norm:
            if not u > 0.0:          # NaN or <= 0
                u = 0.0
            elif u > 1.0:
                u = 1.0
            out.append(w_min + u * scale)
        return out

    # ------------------------------------------------------------------ f(x, u)
    def forces(self, x, wind_ned):
        """Body force (N) and moment (N m) for state x: the notes' f_b and m_b.

        Parameters
        ----------
        x : sequence of float, length 13 + n
            State vector (layout in the module docstring: NED position m, FRD body velocity m/s,
            quaternion body -> NED, FRD rates rad/s, rotor speeds rad/s).
        wind_ned : sequence of 3 float
            Wind velocity (air motion over ground), NED, m/s.

        Returns
        -------
        f_b : tuple of 3 float
            Total force including gravity, rotor thrust and linear drag, body FRD, N.
        m_b : tuple of 3 float
            Rotor moments minus angular drag, body FRD, N m.
        thrust : float
            Sum of rotor thrusts, N.
        """
        qw, qx, qy, qz = x[6], x[7], x[8], x[9]
        p, q, r = x[10], x[11], x[12]
        k_n = self.k_n
        thrust = 0.0
        mx = my = mz = 0.0
        rx, ry, rz = self.rx, self.ry, self.rz
        for i in range(self.n):
            om = x[13 + i]
            t = k_n * om * om
            thrust += t
            mx += rx[i] * t
            my += ry[i] * t
            mz += rz[i] * t
        # R^T columns: gravity and wind into the body frame
        r20 = 2 * (qx * qz - qw * qy)
        r21 = 2 * (qy * qz + qw * qx)
        r22 = 1 - 2 * (qx * qx + qy * qy)
        mg = self.m * self.g
        wn, we, wd = wind_ned
        # body-frame wind = R^T wind
        r00 = 1 - 2 * (qy * qy + qz * qz)
        r01 = 2 * (qx * qy - qw * qz)
        r02 = 2 * (qx * qz + qw * qy)
        r10 = 2 * (qx * qy + qw * qz)
        r11 = 1 - 2 * (qx * qx + qz * qz)
        r12 = 2 * (qy * qz - qw * qx)
        wbu = r00 * wn + r10 * we + r20 * wd
        wbv = r01 * wn + r11 * we + r21 * wd
        wbw = r02 * wn + r12 * we + r22 * wd
        fx = r20 * mg - self.dx * (x[3] - wbu)
        fy = r21 * mg - self.dy * (x[4] - wbv)
        fz = r22 * mg - thrust - self.dz * (x[5] - wbw)
        kw = self.kw
        return (fx, fy, fz), (mx - kw * p, my - kw * q, mz - kw * r), thrust

    def wrench(self, omegas):
        """Rotor thrust sum and body moments (N, N m) for rotor speeds ``omegas``.

        Parameters
        ----------
        omegas : sequence of n float
            Rotor speeds, rad/s.

        Returns
        -------
        thrust : float
            Sum of rotor thrusts (along body -z), N.
        mx, my, mz : float
            Roll, pitch, yaw moments about the FRD axes, N m (no drag).
        """
        k_n = self.k_n
        thrust = mx = my = mz = 0.0
        for om, ax, ay, az in zip(omegas, self.rx, self.ry, self.rz):
            t = k_n * om * om
            thrust += t
            mx += ax * t
            my += ay * t
            mz += az * t
        return thrust, mx, my, mz

    def rigid_body_derivative(self, x, w, wind_ned):
        """d/dt of the 13 rigid-body states given the rotor wrench ``w = (thrust, mx, my, mz)``.

        Parameters
        ----------
        x : sequence of float, length 13 + n
            State vector (layout in the module docstring: NED position m, FRD body velocity m/s,
            quaternion body -> NED, FRD rates rad/s, rotor speeds rad/s).
            Only ``x[0:13]`` is read.
        w : tuple of 4 float
            Rotor wrench from :meth:`wrench`: thrust N, moments FRD N m.
        wind_ned : sequence of 3 float
            Wind velocity (air motion over ground), NED, m/s.

        Returns
        -------
        tuple of 13 float
            NED position rate (m/s), FRD body acceleration (m/s^2), quaternion rate (1/s), FRD angular
            acceleration (rad/s^2).
        """
        u, v, ww = x[3], x[4], x[5]
        qw, qx, qy, qz = x[6], x[7], x[8], x[9]
        p, q, r = x[10], x[11], x[12]
        thrust, mx, my, mz = w
        g, im, dxm, dym, dz, kw, cx, cy, cz, ijx, ijy, ijz = self._rb_const
        r00 = 1 - 2 * (qy * qy + qz * qz)
        r01 = 2 * (qx * qy - qw * qz)
        r02 = 2 * (qx * qz + qw * qy)
        r10 = 2 * (qx * qy + qw * qz)
        r11 = 1 - 2 * (qx * qx + qz * qz)
        r12 = 2 * (qy * qz - qw * qx)
        r20 = 2 * (qx * qz - qw * qy)
        r21 = 2 * (qy * qz + qw * qx)
        r22 = 1 - 2 * (qx * qx + qy * qy)
        wn, we, wd = wind_ned
        # f_b / m: gravity R_v^b (0, 0, g), thrust -z, linear drag on the air-relative body velocity
        fx = r20 * g - dxm * (u - (r00 * wn + r10 * we + r20 * wd))
        fy = r21 * g - dym * (v - (r01 * wn + r11 * we + r21 * wd))
        fz = r22 * g - (thrust + dz * (ww - (r02 * wn + r12 * we + r22 * wd))) * im
        return (r00 * u + r01 * v + r02 * ww,
                r10 * u + r11 * v + r12 * ww,
                r20 * u + r21 * v + r22 * ww,
                r * v - q * ww + fx,
                p * ww - r * u + fy,
                q * u - p * v + fz,
                0.5 * (-qx * p - qy * q - qz * r),
                0.5 * (qw * p + qy * r - qz * q),
                0.5 * (qw * q + qz * p - qx * r),
                0.5 * (qw * r + qx * q - qy * p),
                cx * q * r + (mx - kw * p) * ijx,
                cy * p * r + (my - kw * q) * ijy,
                cz * p * q + (mz - kw * r) * ijz)

    def derivative(self, x, omega_cmd, wind_ned) -> list[float]:
        """Full dx/dt (rigid body + first-order motor lag).

        Parameters
        ----------
        x : sequence of float, length 13 + n
            State vector (layout in the module docstring: NED position m, FRD body velocity m/s,
            quaternion body -> NED, FRD rates rad/s, rotor speeds rad/s).
        omega_cmd : sequence of n float
            Rotor speed setpoints, rad/s (from :meth:`rotor_command`), held over the step.
        wind_ned : sequence of 3 float
            Wind velocity (air motion over ground), NED, m/s.

        Returns
        -------
        list of float, length 13 + n
            Time derivative of ``x`` (rotor part ``(omega_cmd - Omega) / tau``, rad/s^2).
        """
        n = self.n
        om = x[13:13 + n]
        out = list(self.rigid_body_derivative(x, self.wrench(om), wind_ned))
        inv_tau = 1.0 / self.tau
        out += [(c - o) * inv_tau for c, o in zip(omega_cmd, om)]
        return out

    # ------------------------------------------------------------------ integration
    def rk4(self, x, omega_cmd, wind_ned, dt: float) -> list[float]:
        """Classic RK4 on the rigid body; the linear motor lag is integrated exactly.

        With the command held over the step, ``Omega(t) = c + (Omega_0 - c) exp(-t / tau)`` is the exact
        solution of the lag, so the rotor wrench at the RK4 stage times t, t + h/2 and t + h is evaluated
        from it (more accurate than RK4 on the lag, and 6 fewer states in the RK4 vector arithmetic).

        Parameters
        ----------
        x : sequence of float, length 13 + n
            State vector (layout in the module docstring: NED position m, FRD body velocity m/s,
            quaternion body -> NED, FRD rates rad/s, rotor speeds rad/s).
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
            The ground is not applied (see :meth:`step`).
        """
        n = self.n
        om0 = x[13:13 + n]
        a_h = math.exp(-0.5 * dt / self.tau)
        a_1 = a_h * a_h
        om_h = [c + (o - c) * a_h for c, o in zip(omega_cmd, om0)]
        om_1 = [c + (o - c) * a_1 for c, o in zip(omega_cmd, om0)]
        w0, wh, w1 = self.wrench(om0), self.wrench(om_h), self.wrench(om_1)
        f = self.rigid_body_derivative
        s = x[:13]
        k1 = f(s, w0, wind_ned)
        h2 = 0.5 * dt
        k2 = f([a + h2 * b for a, b in zip(s, k1)], wh, wind_ned)
        k3 = f([a + h2 * b for a, b in zip(s, k2)], wh, wind_ned)
        k4 = f([a + dt * b for a, b in zip(s, k3)], w1, wind_ned)
        h6 = dt / 6.0
        xn = [a + h6 * (b1 + 2.0 * b2 + 2.0 * b3 + b4) for a, b1, b2, b3, b4 in zip(s, k1, k2, k3, k4)]
        nq = math.sqrt(xn[6] * xn[6] + xn[7] * xn[7] + xn[8] * xn[8] + xn[9] * xn[9])
        xn[6] /= nq
        xn[7] /= nq
        xn[8] /= nq
        xn[9] /= nq
        w_max = self.w_max
        xn += [w_max if o > w_max else (0.0 if o < 0.0 else o) for o in om_1]
        return xn

    def step(self, x, omega_cmd, wind_ned, dt: float):
        """One RK4 step plus the ground constraint.

        Parameters
        ----------
        x : sequence of float, length 13 + n
            State vector (layout in the module docstring: NED position m, FRD body velocity m/s,
            quaternion body -> NED, FRD rates rad/s, rotor speeds rad/s).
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
            None in the air, else ``(on_ground, impact_speed_m_s, crashed, reason)`` from
            :meth:`ground_contact`.
        """
        xn = self.rk4(x, omega_cmd, wind_ned, dt)
        if xn[2] < 0.0:
            return xn, None
        return self.ground_contact(xn)

    def ground_contact(self, x):
        """Project a state that reached the ground plane p_d >= 0 back onto it.

        The vehicle is put on ``p_d = 0``, at rest, levelled about its yaw.  A downward speed above
        ``crash_speed`` or a tilt above 60 degrees is a crash.

        Parameters
        ----------
        x : sequence of float, length 13 + n
            State with ``x[2] >= 0`` (at or below the ground).

        Returns
        -------
        x_next : list of float
            The projected state (rotor speeds kept).
        contact : tuple of (bool, float, bool, str)
            ``(on_ground=True, impact_speed_m_s, crashed, reason)``; impact speed is the NED down
            velocity before projection, m/s, at least 0.
        """
        qw, qx, qy, qz = x[6], x[7], x[8], x[9]
        u, v, w = x[3], x[4], x[5]
        vd = 2 * (qx * qz - qw * qy) * u + 2 * (qy * qz + qw * qx) * v + (1 - 2 * (qx * qx + qy * qy)) * w
        crashed, reason = False, ""
        if vd > self.crash_speed:
            crashed, reason = True, f"hard impact at {vd:.1f} m/s"
        cos_tilt = 1 - 2 * (qx * qx + qy * qy)
        if cos_tilt < 0.5:
            crashed, reason = True, f"tipped over on the ground ({math.degrees(math.acos(max(-1.0, cos_tilt))):.0f} deg)"
        xn = list(x)
        xn[2] = 0.0
        # rest on the legs: no velocity into or along the ground, attitude levelled about the yaw
        yaw = math.atan2(2 * (qw * qz + qx * qy), 1 - 2 * (qy * qy + qz * qz))
        xn[3] = xn[4] = xn[5] = 0.0
        xn[6], xn[7], xn[8], xn[9] = math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)
        xn[10] = xn[11] = xn[12] = 0.0
        return xn, (True, max(vd, 0.0), crashed, reason)

    # ------------------------------------------------------------------ observations
    def specific_force_frd(self, x, wind_ned, on_ground: bool):
        """Accelerometer truth: non-gravitational force / mass in FRD (m/s^2).

        Parameters
        ----------
        x : sequence of float, length 13 + n
            State vector (layout in the module docstring: NED position m, FRD body velocity m/s,
            quaternion body -> NED, FRD rates rad/s, rotor speeds rad/s).
        wind_ned : sequence of 3 float
            Wind velocity (air motion over ground), NED, m/s.
        on_ground : bool
            True: the ground reaction cancels gravity, the result is ``-R^T (0, 0, g)``.

        Returns
        -------
        tuple of 3 float
            Specific force, body FRD, m/s^2 (``(0, 0, -g)`` level at rest).
        """
        if on_ground:
            qw, qx, qy, qz = x[6], x[7], x[8], x[9]
            g = self.g
            return (-2 * (qx * qz - qw * qy) * g, -2 * (qy * qz + qw * qx) * g, -(1 - 2 * (qx * qx + qy * qy)) * g)
        (fx, fy, fz), _, _ = self.forces(x, wind_ned)
        qw, qx, qy, qz = x[6], x[7], x[8], x[9]
        mg = self.m * self.g
        m = self.m
        return ((fx - 2 * (qx * qz - qw * qy) * mg) / m,
                (fy - 2 * (qy * qz + qw * qx) * mg) / m,
                (fz - (1 - 2 * (qx * qx + qy * qy)) * mg) / m)

    @staticmethod
    def vel_ned(x):
        """Velocity in NED from the state's body-frame velocity: ``R(q) (u, v, w)``.

        Parameters
        ----------
        x : sequence of float, length 13 + n
            State vector (layout in the module docstring: NED position m, FRD body velocity m/s,
            quaternion body -> NED, FRD rates rad/s, rotor speeds rad/s).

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
