"""The sensor side of :class:`sitl.lockstep.Simulation`: :meth:`SimSensing.sample_sensors` and the ESC telemetry.

Split out of :mod:`sitl.lockstep` (moved verbatim) to keep each file short; :class:`SimSensing` is a base class of
:class:`~sitl.lockstep.Simulation` and uses its attributes (``x``, ``t_us``, ``sensors``, ``dyn``, ``wind_ned``,
``on_ground``, ``voltage_v`` and the ESC constants set in its constructor).
"""
from __future__ import annotations

from autopilot.messages import EscSample, ImuSample, SensorFrame

from . import sensor_imu
from .records import builder
from .sensor_models import round_fixed

_sensor_frame, _imu_sample, _esc_record = builder(SensorFrame), builder(ImuSample), builder(EscSample)

#: No-load current of one motor and its ESC while spinning, A (a 2212-class motor on a 4S pack).
ESC_NO_LOAD_CURRENT_A = 0.5


class SimSensing:
    """Sensor sampling of :class:`sitl.lockstep.Simulation` (a mixin: see the module docstring)."""

    def sample_sensors(self) -> SensorFrame:
        """Sample the sensors at the current vehicle time (first step of a control period).

        Returns
        -------
        SensorFrame
            ``t_us`` now, us; an IMU sample (specific force m/s^2 and rates rad/s, body FRD, with the
            preset's noise, bias and the vibration of the rotors at their current speeds); the GPS,
            barometer and magnetometer samples that are due now (None otherwise; a GPS fix is delivered
            after the receiver latency, stamped with the delivery time); the ESC telemetry
            (:meth:`esc_telemetry`).

        Notes
        -----
        Longer than the house's 60 lines on purpose: the per-tick path (the compiled IMU + ESC call, the GNSS,
        baro and mag schedule) is written out in one function, a Python call layer costing about as much as the
        lines it would save (docs/performance.md, "Simulator tick (session 7)").
        In flight the IMU's inputs (the state's tuple, its specific force) are those the physics left in ``_next``
        (the state contract of :class:`sitl.lockstep.Simulation`: nothing else changed the state since); otherwise
        :meth:`_imu_inputs` reads them afresh.
        """
        t = self.t_us
        s = self.sensors
        c = self._next                    # advance's written-out path left the state and its specific force
        if c is not None:                 # (the contract: nothing else changed the simulation since)
            X, acc, fused = c[1], c[3], True
        else:
            X, acc, fused = self._imu_inputs()
        if fused:                         # IMU + ESC in one compiled call
            # sensor_imu.imu_esc(s, t, acc, x, self.voltage_v), inlined, on sitl.sensor_kernel.imu_esc_tuples
            noise = s.noise                                  # Noise.take_array(12), inlined
            ni = noise._i
            if ni + 12 <= len(noise._buf):
                noise._i = ni + 12
                nz = noise._arr
            else:
                nz, ni = noise.take_array(12)
            accel, gyro, speeds, currents, slow = s._imu_tuples_ep(acc, X, nz, ni, s._imu_F, s._imu_Z, self.voltage_v)
            imu = _imu_sample(t, accel, gyro)
            if s.offsets is not None:
                imu = s.offsets.imu(imu)
            # a value near a rounding tie: round() decides
            esc = sensor_imu.esc_rounded(t, X[10:], s._imu_out.tolist()) if slow else _esc_record(t, speeds, currents)
        else:
            # rotor speeds: the IMU's vibration
            x = self.x
            imu, esc = s.imu(t, acc, (x[10], x[11], x[12]), x[13:]), None
        if esc is None:
            esc = self.esc_telemetry()
        if t < s._next_aux:               # no GPS, baro or mag event before the earliest of them (most ticks)
            return _sensor_frame(t, imu, None, None, None, esc)
        # the GPS, baro and mag samples: their methods' own tests of whether anything is due, inlined
        q = s._gps_queue
        if t >= s._next_gps or (q and t - q[0].t_us >= s.gps_delay_us):
            pos = X[0:3]
            gps = s.gps(t, pos, self.dyn.vel_ned(self.x) if t >= s._next_gps else None)
        else:
            pos, gps = None, None
        if t >= s._next_baro:
            baro = s.baro(t, pos or X[0:3])
        else:
            baro = None
        if t >= s._next_mag:
            mag = s.mag(t, X[6:10], pos or X[0:3])
        else:
            mag = None
        # the earliest next event: a GPS sample or delivery, a baro or a mag sample (each only moves later; a
        # sample taken outside this method only makes this bound early)
        nxt = s._next_gps
        if s._next_baro < nxt:
            nxt = s._next_baro
        if s._next_mag < nxt:
            nxt = s._next_mag
        if q:
            d = q[0].t_us + s.gps_delay_us
            if d < nxt:
                nxt = d
        s._next_aux = nxt
        return _sensor_frame(t, imu, gps, baro, mag, esc)

    def _imu_inputs(self) -> tuple:
        """The IMU sample's inputs when :meth:`sitl.sim_physics.SimPhysics.advance` left none (the general path).

        Returns
        -------
        X : tuple of 13 + n float
            The plant's state now.
        acc : tuple of 3 float
            True specific force, body FRD, m/s^2 (the physics kernel's at this state when it is still valid).
        fused : bool
            Whether the IMU + ESC kernel samples (compiled physics and vibration; its coefficients are set now).
        """
        x = self.x
        s, dyn = self.sensors, self.dyn
        X = tuple(x)
        c = dyn._sf_cache                 # specific_force_frd's cache hit (in flight), inlined
        if c is not None and c[0] is x and c[2] is self.wind_ned and not self.on_ground and X == c[1]:
            acc = c[3]
        else:
            acc = dyn.specific_force_frd(x, self.wind_ned, self.on_ground)
        return X, acc, self._imu_fused()

    def _imu_fused(self) -> bool:
        """Whether the IMU + ESC kernel samples (compiled physics and vibration); if so its coefficients are set now.

        Returns
        -------
        bool
        """
        s = self.sensors
        vib = s.vibration
        if not (self.dyn.compiled and vib is not None and vib.compiled):
            return False
        c = s._imu_coeffs
        if c[0] is not s.p or c[1] != s.dt_imu:          # Sensors.imu_coeffs' test, inlined
            c = s.imu_coeffs()
        if s._imu_key is not c:
            sensor_imu.set_coeffs(s, c)
        return True

    def esc_telemetry(self) -> EscSample:
        """ESC telemetry now: each rotor's speed and the current its ESC draws.

        The current is the rotor's aerodynamic shaft power ``k_m k_n Omega^3`` over 70 % electrical
        efficiency and the battery voltage, plus the motor's and ESC's no-load current
        (:data:`ESC_NO_LOAD_CURRENT_A`, fading in below the idle speed), reported in 0.01 A steps; the
        speed in 0.1 rad/s steps.  Both come from the rotor's actual speed, so a stopped or failed rotor
        shows in them whatever made it stop.  (Without the no-load part a rotor commanded to 0.3 would draw
        0.3 A, under PX4's default ``FD_ACT_MOT_C2T`` threshold of 0.6 A: a false motor failure.)

        Returns
        -------
        EscSample
            ``t_us`` now, us; rotor speeds, rad/s; ESC currents, A (rotor order).
        """
        k = self._esc_k()
        kernel, out, _, w_idle = self._esc
        i0 = ESC_NO_LOAD_CURRENT_A
        om = self.x[13:]
        # round(v, 1) / round(v, 2) bit for bit, without round()'s decimal-string round trip (sitl.sensor_kernel)
        slow = kernel(tuple(om) if self.dyn.compiled else om, k, i0, w_idle, out)
        return self._esc_sample(om, out.tolist() if self.dyn.compiled else out, slow)

    def _esc_k(self) -> float:
        """The ESC current model's current per cubed speed at the pack voltage now, A s^3/rad^3."""
        return self._esc[2] / (0.7 * max(self.voltage_v, 1.0))

    def _esc_sample(self, om, v, slow) -> EscSample:
        """The EscSample of :func:`sitl.sensor_kernel.esc_values`' output ``v`` for rotor speeds ``om``."""
        n = len(om)
        if slow:                                        # a value near a rounding tie
            return EscSample(self.t_us, tuple([round_fixed(w, 1, 10.0) for w in om]),
                             tuple([round_fixed(c, 2, 100.0) for c in v[2 * n:3 * n]]))
        return EscSample(self.t_us, tuple(v[:n]), tuple(v[n:2 * n]))
