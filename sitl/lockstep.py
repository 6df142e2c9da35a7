"""The simulated world of one vehicle: physics, sensors, environment and obstacles (no flight stack).

:class:`Simulation` owns vehicle time (``t_us``, an integer).  Whoever flies it (the in-process flight
stack through :class:`sitl.vehicle.Vehicle`, or a flight stack over PX4's simulator API through
:class:`sitl.hil_server.HilServer`) does, once per control period (4 ms at 250 Hz):
:meth:`Simulation.sample_sensors`, then :meth:`Simulation.actuate` with the rotor commands, then
:meth:`Simulation.advance`, which integrates the physics ``physics_hz / control_hz`` times with the
commands held.  Nothing here reads a clock: pacing to wall time (``--speed``) is the shell's business,
so the same seed gives the same flight bit for bit.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from autopilot.frames import euler_to_quat, ned_to_lla, quat_from_axis_angle, quat_mul, quat_normalize, quat_yaw
from autopilot.messages import GroundTruth, VehicleState

from .airframe import Airframe, load_airframe
from .battery import BatteryModel
from .dynamics import Dynamics
from .environment import Noise, Wind
from .faults import FaultKind, MotorFault
from . import sensor_imu, sensor_kernel
from .records import builder
from .sensor_offsets import make_sensor_offsets
from .sensors import PRESETS, Sensors
from .sim_config import SimConfig  # noqa: F401  (re-exported: sitl.lockstep.SimConfig)
from .sim_physics import SimPhysics
from .sim_sensing import ESC_NO_LOAD_CURRENT_A, SimSensing  # noqa: F401  (re-exported)


_vehicle_state = builder(VehicleState)
_NO_ACCEL = {f.name: f.default for f in dataclasses.fields(VehicleState)}["accel_ned_m_s2"]   # its default


class Simulation(SimSensing, SimPhysics):
    """The simulated world of one vehicle.

    **The state contract.**  Between ticks only the simulation's own methods change its state: the plant's state
    ``x``, ``on_ground``, the pack (``battery``, ``voltage_v``), the wind (``wind``, ``wind_ned``), the plant's
    and the sensors' constants (``dyn``, ``sensors.p``), ``t_us``.  Outside code that writes one of them (e.g. a
    test putting the vehicle somewhere) does so through :meth:`set_state`, or writes it and then calls
    :meth:`touch`; the next tick then takes the general path, which reads everything afresh.  In return the
    per-tick path trusts what the previous tick left (``_next``: the state as a tuple and its specific force,
    ``_fast``: the written-out physics' constants) instead of re-checking it (docs/architecture.md; a write in
    place without :meth:`touch` would go unseen by the next IMU sample and physics step).

    Parameters
    ----------
    cfg : SimConfig
        Airframe, home, seed, sensor preset, wind, rates, spawn pose.
    airframe : Airframe or None
        An already loaded airframe (default: ``load_airframe(cfg.airframe)``).
    world : World or None
        Obstacles (contact with one is a crash).
    """

    def __init__(self, cfg: SimConfig, airframe: Airframe | None = None, world=None):
        self._next = None                 # the state's tuple + specific force left by advance (see the contract)
        self._fast = None                 # advance's written-out constants (SimPhysics._fast_constants)
        self.cfg = cfg
        if cfg.physics_hz % cfg.control_hz:
            raise ValueError(f"physics rate {cfg.physics_hz} Hz is not a multiple of the control rate {cfg.control_hz} Hz")
        self.af = airframe or load_airframe(cfg.airframe)
        self.dyn = Dynamics(self.af)
        rng = np.random.default_rng(cfg.seed)
        noise = Noise(np.random.default_rng(rng.integers(2 ** 63)))
        wind_noise = Noise(np.random.default_rng(rng.integers(2 ** 63)))
        if cfg.sensor_preset not in PRESETS:
            raise ValueError(f"unknown sensor preset {cfg.sensor_preset!r} (known: {', '.join(sorted(PRESETS))})")
        self.sensors = Sensors(PRESETS[cfg.sensor_preset], noise, cfg.home_lla,
                               rotor_spins=tuple(r.spin for r in self.af.rotors),
                               rotor_speed_max_rad_s=self.af.rotor_speed_max_rad_s)
        if cfg.sensor_offsets:
            self.sensors.offsets = make_sensor_offsets(cfg.seed)
        self.cal_pose = None              # (q_wxyz, rate_frd_rad_s) held on the ground (calibration), or None
        self.wind = Wind(cfg.wind, wind_noise)
        self.world = world
        self.battery = BatteryModel()
        self.x = self.dyn.initial_state(cfg.spawn_ned_m, cfg.spawn_yaw_rad)
        self.t_us = 0
        self.control_period_us = 1_000_000 // cfg.control_hz
        self.substeps = cfg.physics_hz // cfg.control_hz
        self.on_ground = True
        self.crashed = False
        self.crash_reason = ""
        self.wind_ned = (0.0, 0.0, 0.0)
        self.omega_cmd = [0.0] * self.af.n_rotors
        self.motors = tuple(0.0 for _ in range(self.af.n_rotors))
        self.armed = False
        self.voltage_v, self.current_a = self.battery.step(0.0, 0.0)
        self.events: list[str] = []
        self.motor_faults: dict[int, MotorFault] = {}   # rotor index0 -> its plant fault (sitl.faults)
        self._stuck_w: dict[int, float] = {}            # rotor index0 -> frozen speed setpoint, rad/s
        self.fault_events: list[str] = []               # injected faults (shell log only: no STATUSTEXT)
        n = self.af.n_rotors
        esc_kmn = self.af.k_m * self.af.k_n                       # the ESC current model's constants
        esc_w_idle = max(self.af.rotor_speed_min_rad_s, 1.0)
        # (kernel, output, k_m k_n, idle speed): one attribute (an instance with more than 29 attributes reads
        # every one of them through its dict: docs/performance.md, "Simulator tick (session 9)")
        if self.dyn.compiled:
            self._esc = (sensor_kernel.compiled(sensor_kernel.esc_values), np.zeros(3 * n), esc_kmn, esc_w_idle)
        else:
            self._esc = (sensor_kernel.esc_values, [0.0] * (3 * n), esc_kmn, esc_w_idle)
        self._cmd = ((0.0,) * n, self.voltage_v)    # the commands and pack voltage actuate holds (compiled path)
        vib = self.sensors.vibration                    # the simulator's step fuses the ESC values into the IMU's
        if vib is not None and vib.compiled:            # kernel (sitl.sensor_imu); otherwise:
            sensor_imu.set_esc_constants(self.sensors, esc_kmn, ESC_NO_LOAD_CURRENT_A, esc_w_idle)
        if not (self.dyn.compiled and vib is not None and vib.compiled):
            self.esc_telemetry()                        # compile (or load) the kernel now, not at the first tick

    @property
    def noise(self) -> Noise:
        """The sensors' noise stream (``sensors.noise``; a property to keep the instance's attributes few)."""
        return self.sensors.noise

    @property
    def dt_phys_s(self) -> float:
        """The physics step, s (``1 / cfg.physics_hz``)."""
        return 1.0 / self.cfg.physics_hz

    # ----------------------------------------------------------------- the state contract
    def touch(self) -> None:
        """Say that outside code changed the simulation's state in place (see the class docstring's contract).

        Drops what the per-tick path carries from one tick to the next: the next :meth:`sample_sensors` and
        :meth:`advance` read the state, the wind, the pack and the constants afresh (the general path).
        """
        self._next = None
        self._fast = None

    def set_state(self, x, on_ground: bool | None = None) -> None:
        """Put the plant in state ``x`` (the documented way for outside code to move the vehicle).

        Parameters
        ----------
        x : sequence of 13 + n float
            Position NED (m), velocity NED (m/s), attitude quaternion body FRD -> NED, body rates FRD (rad/s),
            rotor speeds (rad/s): :meth:`sitl.dynamics.Dynamics.initial_state`'s layout (copied).
        on_ground : bool or None
            Whether the vehicle rests on the ground now (None: unchanged).
        """
        if len(x) != len(self.x):
            raise ValueError(f"a state of {len(self.x)} values expected, got {len(x)}")
        self.x = [float(v) for v in x]
        if on_ground is not None:
            self.on_ground = bool(on_ground)
        self.touch()

    def __getstate__(self) -> dict:
        """Pickle without the written-out physics' constants (entry point and buffers: rebuilt at the next tick)."""
        state = self.__dict__.copy()
        state["_fast"] = None
        return state

    def __setstate__(self, state: dict) -> None:
        """Restore a pickled simulation."""
        self.__dict__.update(state)

    # ----------------------------------------------------------------- motor faults
    def set_motor_fault(self, fault: MotorFault | None, index0: int | None = None) -> None:
        """Break (or repair) one rotor of the plant; the flight stack is not told.

        OFF: the rotor's speed setpoint is 0 (it spins down with the motor lag); STUCK: the setpoint stays
        at its value now (0 if the outputs are disarmed then); PARTIAL: the rotor speed setpoint is scaled
        by ``sqrt(value)``, i.e. its thrust at every command (and its maximum thrust) by ``value``.  A
        disarmed or crashed vehicle's rotors still stop.  Applied from the next :meth:`actuate`.

        Parameters
        ----------
        fault : MotorFault or None
            The fault (kind OK repairs ``fault.index0``); None repairs ``index0`` (every rotor if None too).
        index0 : int or None
            With ``fault=None``: the rotor to repair (0-based), None = all.
        """
        if fault is None or fault.kind is FaultKind.OK:
            i = fault.index0 if fault is not None else index0
            for k in (list(self.motor_faults) if i is None else [i]):
                self.motor_faults.pop(k, None)
                self._stuck_w.pop(k, None)
            return
        if not 0 <= fault.index0 < self.af.n_rotors:
            raise ValueError(f"motor {fault.index0 + 1}: the airframe has motors 1..{self.af.n_rotors}")
        self.motor_faults[fault.index0] = fault
        if fault.kind is FaultKind.STUCK:
            self._stuck_w[fault.index0] = self.omega_cmd[fault.index0] if self.armed else 0.0
        self.fault_events.append(f"plant fault at t={self.t_us * 1e-6:.2f} s: {fault.describe()}")

    def _apply_motor_faults(self, cmd: list) -> list:
        for i, f in self.motor_faults.items():
            if f.kind is FaultKind.OFF:
                cmd[i] = 0.0
            elif f.kind is FaultKind.STUCK:
                cmd[i] = self._stuck_w[i]
            elif f.kind is FaultKind.PARTIAL:
                cmd[i] = cmd[i] * math.sqrt(f.value)
        return cmd

    # ----------------------------------------------------------------- truth views
    def truth_state(self) -> VehicleState:
        """The true kinematic state now.

        Returns
        -------
        VehicleState
            ``t_us`` vehicle time, us; position NED about home, m; velocity NED, m/s; attitude
            quaternion body FRD -> NED; body rates FRD, rad/s.
        """
        c = self._next                     # the physics kernel's velocity at this very state (vel_ned's arithmetic)
        if c is not None:                  # (left by advance: the contract)
            X, vel = c[1], c[4]
        else:
            x = self.x
            X = tuple(x)
            c = self.dyn._sf_cache
            vel = c[4] if c is not None and c[0] is x and X == c[1] else self.dyn.vel_ned(x)
        return _vehicle_state(self.t_us, X[0:3], vel, X[6:10], X[10:13], _NO_ACCEL)

    def ground_truth(self) -> GroundTruth:
        """The true state now with its geodetic position, ground contact and crash flags (HIL_STATE_QUATERNION).

        Returns
        -------
        GroundTruth
            :meth:`truth_state`, lat/lon (WGS-84 deg) and alt AMSL (m) of that position about
            ``cfg.home_lla``, ``on_ground``, ``crashed`` and ``crash_reason``.
        """
        st = self.truth_state()
        lat, lon, alt = ned_to_lla(*st.pos_ned_m, *self.cfg.home_lla)
        return GroundTruth(st, lat, lon, alt, self.on_ground, self.crashed, self.crash_reason)

    # ----------------------------------------------------------------- stepping
    def set_calibration_pose(self, q_wxyz: tuple | None, rate_frd_rad_s: tuple = (0.0, 0.0, 0.0)) -> None:
        """Hold the vehicle on the ground in an attitude, optionally turning it, as a user calibrating it would.

        While disarmed, :meth:`physics` then integrates nothing but this attitude (``q <- q * exp(rate dt / 2)``):
        the vehicle rests at its position, velocity zero, rotors stopped, the IMU reads the ground reaction
        in that attitude and the given body rate.  None puts it back level on its feet (at its current
        heading, rates zero).  Arming releases the hold.

        Parameters
        ----------
        q_wxyz : tuple of 4 float or None
            Attitude to hold, body FRD -> NED (unit quaternion), or None to release.
        rate_frd_rad_s : tuple of 3 float
            Constant body rate to turn at, FRD, rad/s (zero: hold still).
        """
        self.touch()                       # the pose changes the physics' path (and may move the attitude)
        x = self.x
        if q_wxyz is None:
            if self.cal_pose is not None:
                x[6:10] = euler_to_quat(0.0, 0.0, quat_yaw((x[6], x[7], x[8], x[9])))
                x[10:13] = [0.0, 0.0, 0.0]
            self.cal_pose = None
            return
        self.cal_pose = (quat_normalize(q_wxyz), tuple(rate_frd_rad_s))

    def _hold_pose(self, duration_us: int) -> None:
        q, w = self.cal_pose
        rate = (w[0] * w[0] + w[1] * w[1] + w[2] * w[2]) ** 0.5
        if rate > 0.0:
            q = quat_normalize(quat_mul(q, quat_from_axis_angle((w[0] / rate, w[1] / rate, w[2] / rate),
                                                                rate * duration_us * 1e-6)))
            self.cal_pose = (q, w)
        x = self.x
        x[3:6] = [0.0, 0.0, 0.0]
        x[6:10] = list(q)
        x[10:13] = list(w)
        for i in range(13, len(x)):
            x[i] = 0.0
        self.on_ground = True
        self.t_us += duration_us // self.substeps * self.substeps
        self.voltage_v, self.current_a = self.battery.step(0.0, duration_us * 1e-6)

    def actuate(self, motors: tuple, armed: bool) -> None:
        """Hold these rotor commands until the next call.

        Parameters
        ----------
        motors : tuple of float
            Normalised rotor commands 0..1, one per rotor (the airframe's order).
        armed : bool
            Armed outputs (disarmed: rotors stop).  A crashed vehicle stays disarmed.
        """
        self.motors, self.armed = motors, armed
        if self.crashed:
            self.armed = False
        if self.armed and not self.motor_faults and self.dyn.compiled:
            # the compiled physics maps the commands itself (rotor_command's arithmetic): omega_cmd when asked
            # held as they are now, with the pack voltage now
            self._omega_cmd, self._cmd = None, (motors if type(motors) is tuple else tuple(motors), self.voltage_v)
            return
        self._omega_cmd = self.dyn.rotor_command(self.motors, self.armed, self.voltage_v)   # ESC on the sagging pack
        if self.motor_faults and self.armed:
            self._omega_cmd = self._apply_motor_faults(self._omega_cmd)

    @property
    def omega_cmd(self) -> list:
        """The rotor speed setpoints held since the last :meth:`actuate`, rad/s (rotor order; a list the
        physics reads: changing an element changes the setpoint)."""
        if self._omega_cmd is None:
            u, v = self._cmd
            self._omega_cmd = self.dyn.rotor_command(u, True, v)
        return self._omega_cmd

    @omega_cmd.setter
    def omega_cmd(self, value) -> None:
        self._omega_cmd = value

    def _crash(self, reason: str) -> None:
        self.crashed = True
        self.crash_reason = reason
        self.events.append(f"CRASH at t={self.t_us * 1e-6:.2f} s: {reason}")
        self.armed = False
        self.omega_cmd = [0.0] * self.af.n_rotors
