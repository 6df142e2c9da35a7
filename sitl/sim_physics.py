"""The physics side of :class:`sitl.lockstep.Simulation`: :meth:`SimPhysics.advance` (wind, rigid body and rotors,
battery, obstacles).

Split out of :mod:`sitl.lockstep` (moved verbatim, with the armed compiled path written out in :meth:`SimPhysics.advance`)
to keep each file short; :class:`SimPhysics` is a base class of :class:`~sitl.lockstep.Simulation` and uses its
attributes (``x``, ``t_us``, ``dyn``, ``wind``, ``battery``, ``world``, the held commands and the crash state, and
what the state contract lets one tick carry to the next: ``_next``, ``_fast``).
"""
from __future__ import annotations


class SimPhysics:
    """Physics stepping of :class:`sitl.lockstep.Simulation` (a mixin: see the module docstring)."""

    def advance(self, duration_us: int | None = None) -> None:
        """Integrate the physics for ``duration_us`` (default: one control period) with the commands held.

        See :meth:`_advance` (the general path).  Armed, compiled, without motor faults or a calibration pose and
        over one control period (every tick in flight), the same steps are written out here: the calm wind's
        value, :meth:`sitl.dynamics.Dynamics.step_n`'s compiled call with the ESC map and
        :meth:`sitl.battery.BatteryModel.step`'s arithmetic in the same call
        (:func:`sitl.plant_step.rk4_period` with a battery), the same expressions in the same order
        (``tests/unit/test_sim_tick_paths.py`` flies both paths side by side).  Written out in one function on
        purpose (a Python call layer costs about as much as the lines it would save).  Under the simulation's
        state contract (:class:`sitl.lockstep.Simulation`) it reads its constants from ``_fast``
        (:meth:`_fast_constants`, built once, dropped by ``touch()``) and the state's tuple from ``_next``, and it
        leaves the next IMU sample the new state's tuple and specific force there (``_next``, off the ground).

        Parameters
        ----------
        duration_us : int or None
            Simulated time to advance, us (None: one control period).
        """
        f = self._fast
        if f is None or duration_us is not None or self._omega_cmd is not None:
            if duration_us is not None or self._omega_cmd is not None or self.cal_pose is not None:
                return self._advance(duration_us)
            f = self._fast = self._fast_constants()
        ep, xs, touch, last, OUT, dt, substeps, S, dur_s, t_inc_us, w_min, w_span, v_ref, w_calm, bat, fused = f
        w = self.wind_ned = w_calm if w_calm is not None else self.wind.step(dur_s)
        c = self._next                     # the state as a tuple, when this path made it (the contract)
        x = self.x
        u, v = self._cmd                   # rotor_command's ratio, idle speed and span, in its order
        ratio = v / v_ref if v > 0.0 else 1.0
        b = self.battery                   # BatteryModel.step(shaft power / 0.7, dur_s) in the same call
        ep(xs, c[1] if c is not None else tuple(x), u, 1, w_min * ratio, w_span * ratio, w[0], w[1], w[2],
           dt, substeps, S, touch, (b.soc, b.energy_wh) + bat)
        # plant_step.OUT_*: touching, specific force (3), shaft power, velocity (3), battery (voltage, current,
        # state of charge, energy)
        o = OUT.tolist()
        self.x = xn = last.tolist()
        self.dyn._sf_cache = c = (xn, tuple(xn), w, (o[1], o[2], o[3]), (o[5], o[6], o[7]))
        if o[0] == 0.0:
            self.dyn._touching = False
            self.t_us += t_inc_us
            self.on_ground = False
            self._next = c if fused else None
        else:
            self._next = None
            for contact in self.dyn._contacts(xs, x, touch, substeps):
                self.t_us += self.control_period_us // substeps
                if contact is None:
                    self.on_ground = False
                else:
                    on, speed, crashed, reason = contact
                    self.on_ground = on
                    if crashed and not self.crashed:
                        self._crash(reason)
        self.voltage_v, self.current_a, b.soc, b.energy_wh = o[8], o[9], o[10], o[11]
        if self.world is not None and not self.crashed:
            self._obstacle_check()

    def _fast_constants(self) -> tuple:
        """What :meth:`advance`'s written-out path reads that only :meth:`touch` may change (the contract): the
        compiled period's entry point and buffers, the step, the ESC map's constants, a calm wind's value (None: the
        wind is stepped), the battery's constants.

        Returns
        -------
        tuple
            ``(ep, xs, touch, last, OUT, dt_phys_s, substeps, S, dur_s, t_inc_us, w_min, w_span, v_ref, w_calm,
            battery)``: ``dur_s`` one control period, s; ``t_inc_us`` its whole sub-steps, us; ``w_min`` /
            ``w_span`` the rotor speed at command 0 and ``w_max - w_min``, rad/s; ``v_ref`` V; ``battery`` the
            tail of :func:`sitl.battery.battery_step`'s ``bat`` after ``soc`` and ``energy_wh``; ``fused`` whether
            the next IMU sample is the compiled IMU + ESC kernel's (:meth:`sitl.sim_sensing.SimSensing._imu_fused`,
            which sets its coefficients now), i.e. whether :meth:`advance` may leave it its inputs (``_next``).
        """
        dyn, wind, b, substeps = self.dyn, self.wind, self.battery, self.substeps
        bufs = dyn._steps_buf.get(substeps)
        if bufs is None:
            bufs = dyn._period_buffers(substeps)
        xs, touch, last, ep = bufs
        dur_s = self.control_period_us * 1e-6
        calm = wind._calm                  # Wind.step's constant wind (its own test, at every step otherwise)
        w_calm = calm[1] if calm is not None and calm[0] is wind.cfg else None
        return (ep, xs, touch, last, dyn._OUT, self.dt_phys_s, substeps, dyn._S, dur_s,
                self.control_period_us // substeps * substeps, dyn.w_min, dyn.w_max - dyn.w_min, dyn.v_ref, w_calm,
                (b.cells, b.r_internal_ohm_per_cell, b.avionics_current_a, b.capacity_mah, dur_s, 0.5),
                self._imu_fused())

    def _advance(self, duration_us: int | None) -> None:
        """Integrate the physics for ``duration_us`` (default: one control period) with the commands held.

        Steps the wind, the rigid body and rotors, the battery and the obstacle check.  The rigid body and
        rotors take ``substeps`` (= ``physics_hz / control_hz``) RK4 steps of ``dt_phys_s`` each, i.e. one
        control period of physics whatever ``duration_us``; vehicle time advances by ``duration_us`` rounded
        down to a multiple of ``substeps`` us, and the wind and the battery are stepped by ``duration_us``.
        (Only the default, one control period, is consistent.)  Resting on the ground, disarmed, with every
        rotor below 1 rad/s, nothing is integrated: the rotor speeds are zeroed and only time and the battery
        advance.  Contact with an obstacle closer than ``cfg.vehicle_radius_m`` is a crash.

        Parameters
        ----------
        duration_us : int or None
            Simulated time to advance, us (None: one control period).
        """
        self._next = None                  # the state changes here: no cached tuple of it
        if duration_us is None:
            duration_us = self.control_period_us
        dur_s = duration_us * 1e-6
        self.wind_ned = wind = self.wind.step(dur_s)
        substeps = self.substeps
        step_us = duration_us // substeps
        if self.cal_pose is not None:
            if not self.armed:
                return self._hold_pose(duration_us)
            self.set_calibration_pose(None)
        x = self.x
        if self.on_ground and not self.armed and max(x[13:]) < 1.0:
            # at rest on the ground with the rotors stopped: nothing moves (the ground holds the vehicle)
            for i in range(13, len(x)):
                x[i] = 0.0
            self.t_us += step_us * substeps
            self.voltage_v, self.current_a = self.battery.step(0.0, dur_s)
            return
        # the sub-steps in one kernel call (the commands and the wind are held over the control period)
        if self._omega_cmd is None:        # armed, no motor fault: the kernel maps the commands (see actuate)
            u, v = self._cmd
            self.x, contacts, shaft_w = self.dyn.step_n(x, u, wind, self.dt_phys_s, substeps, v)
        else:
            self.x, contacts, shaft_w = self.dyn.step_n(x, self._omega_cmd, wind, self.dt_phys_s, substeps)
        if contacts is None:
            self.t_us += step_us * substeps
            self.on_ground = False
        else:
            for contact in contacts:
                self.t_us += step_us
                if contact is None:
                    self.on_ground = False
                else:
                    on, speed, crashed, reason = contact
                    self.on_ground = on
                    if crashed and not self.crashed:
                        self._crash(reason)
        # battery: aerodynamic power of the rotors (sum k_m k_n Omega^3), 70 % electrical efficiency
        self.voltage_v, self.current_a = self.battery.step(shaft_w / 0.7, dur_s)
        if self.world is not None and not self.crashed:
            self._obstacle_check()

    def _obstacle_check(self) -> None:
        """Contact with an obstacle closer than ``cfg.vehicle_radius_m`` is a crash."""
        x = self.x
        e, n, u = x[1], x[0], -x[2]
        # obstacles only: the world's bounds are the planner's admissible region, not walls
        if self.world.distance((e, n, u)) < self.cfg.vehicle_radius_m:
            self._crash(f"collision with an obstacle at ENU ({e:.1f}, {n:.1f}, {u:.1f})")

    def physics(self, duration_us: int) -> None:
        """:meth:`advance` by ``duration_us`` (us): the wind, rigid body and rotors, battery and obstacles.

        Parameters
        ----------
        duration_us : int
            Simulated time to advance, us.
        """
        self.advance(duration_us)
