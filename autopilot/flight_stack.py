"""The flight stack: localizer -> commander/navigator -> position -> attitude -> rate -> mixer.

:class:`FlightStack` is pure: :meth:`FlightStack.step` takes the time and a typed
:class:`~autopilot.stack_io.StackInput` (sensors, battery, crash report, truth for ``--truth-control``)
and returns a frozen :class:`~autopilot.stack_io.FlightStatus` (motor outputs, mode, estimate,
setpoints, events).  Rates: the caller steps it at the control rate (250 Hz: rate and attitude control
every step); the position controller and navigator run every ``pos_div`` steps (125 Hz by default).
Commands, offboard setpoints, sticks and link state arrive through :meth:`FlightStack.command`,
:meth:`~FlightStack.set_offboard`, :meth:`~FlightStack.set_manual`, :meth:`~FlightStack.set_link_state`.
"""
from __future__ import annotations

import math

from autopilot.battery import BatteryMonitor
from autopilot.calibration.correction import SensorCorrection
from autopilot.calibration.routines import Calibrator, Tick
from autopilot.constants import GRAVITY_M_S2
from autopilot.control.attitude import AttitudeControl
from autopilot.control import inner_kernel, inner_step
from autopilot.control import outer_step
from autopilot.control.hover_thrust import HoverThrustEstimator
from autopilot.control.manual import StickHoverThrust, acro_setpoint, stabilized_setpoint
from autopilot.control.manual_altitude import AltitudeSticks, tilt_thrust
from autopilot.control.manual_input import ManualControlMonitor
from autopilot.control.position import PositionControl, thrust_to_attitude
from autopilot.control.rate import RateControl
from autopilot.effectiveness import rotor_params
from autopilot.control.thrust_curve import apply_thrust_curve
from autopilot.frames import wrap_pi
from autopilot.mav_enums import SEV_CRITICAL, SEV_INFO, MavResult
from autopilot.messages import AirframeGeometry, Events, VehicleState
from autopilot.mixer import Mixer, mixer_from_params
from autopilot.modes.commander import Commander, Inputs
from autopilot.modes.failsafe import FailsafeAction, FailsafeReason
from autopilot.modes.geofence import CLEAR as _GF_CLEAR, Geofence
from autopilot.modes.mode_table import Mode
from autopilot.modes.navigator import HoldPhase, MissionPhase, Navigator, NavOutput, OrbitRequest, OrbitYaw
from autopilot.params import ParamStore
from autopilot.stack_io import (Arm, CancelCalibration, ChangeSpeed, CommandResult, Disarm, EstimateVariance,
                                FlightStatus, Land, LinkState, ManualControl, MissionStart, NavStatus, OffboardSetpoint,
                                Reboot, Reposition, ReturnToLaunch, SensorSnapshot, SetFence, SetHome, SetMission,
                                SetMissionCurrent, SetMode, SetRally, StackInput, StartCalibration, Takeoff)
from autopilot.stack_io import FollowTarget, Orbit

ACCEPTED, DENIED, UNSUPPORTED = MavResult.ACCEPTED, MavResult.DENIED, MavResult.UNSUPPORTED
_tuple_new = tuple.__new__          # a NamedTuple from a tuple of all its fields, in order (as ``_make``, unchecked)
# enum members as module constants (a class attribute read of an Enum costs several times a global's), per tick
_TAKEOFF, _MISSION, _OFFBOARD, _POSCTL, _ALTCTL = Mode.TAKEOFF, Mode.MISSION, Mode.OFFBOARD, Mode.POSCTL, Mode.ALTCTL
_STABILIZED, _MANUAL, _ACRO = Mode.STABILIZED, Mode.MANUAL, Mode.ACRO
_NO_POSITION_CONTROL = frozenset((_STABILIZED, _MANUAL, _ACRO))     # modes PX4 flies without mc_pos_control
_PHASE_TAKEOFF = MissionPhase.TAKEOFF
_HOLD_GOTO = HoldPhase.GOTO
_FS_WARN, _FS_GEOFENCE = FailsafeAction.WARN, FailsafeReason.GEOFENCE
NAN = float("nan")
_ZERO3 = (0.0, 0.0, 0.0)
_NO_SAT3 = (False, False, False)         # Allocation.saturated_pos[:3] of an exact allocation
_KDEFAULT = inner_kernel._DEFAULT        # compiled_default()'s value once set ([bool]; empty until the first call)
_atan2, _asin, _acos = math.atan2, math.asin, math.acos     # (the commander pass's roll, pitch and tilt)


class FlightStack:
    """The composed flight stack of one vehicle (pure: values and time in, values out).

    Parameters
    ----------
    geom : AirframeGeometry
        Rotor geometry the mixer is built from, and the airframe file's parameter defaults (``params``).
    params : ParamStore
        The parameter registry (gains are rebuilt when its version changes).
    estimator : Estimator or None
        The localizer (see :mod:`autopilot.estimation`); None flies on the true state.
    truth_control : bool
        Fly on ``StackInput.truth`` instead of the estimate (control-on-truth comparisons).
    truth_origin_lla : tuple of 3 float or None
        Local-frame origin (lat deg, lon deg, alt AMSL m) when flying on truth (the simulator's home).
    pos_div : int
        The navigator and position controller run every ``pos_div`` control ticks.

    Notes
    -----
    The boundary (design rule 2): :meth:`step` once per control tick returns a frozen
    :class:`~autopilot.stack_io.FlightStatus`; :meth:`command` takes a typed command and answers a
    :class:`~autopilot.stack_io.CommandResult`; :meth:`set_offboard`, :meth:`set_manual` and
    :meth:`set_link_state` hand over the latest setpoint, sticks and link liveness; :attr:`status` is
    the current status.  Nothing outside the core reads the members.
    """

    def __init__(self, geom: AirframeGeometry, params: ParamStore, estimator=None, *, truth_control: bool = False,
                 truth_origin_lla: tuple | None = None, pos_div: int = 2):
        self.geom = geom
        self.p = params
        self.mixer = Mixer(geom)
        for name, value in getattr(geom, "params", ()):      # the airframe file's defaults (PX4 param set-default)
            if name in params and params[name] == params.definition(name).default:
                params.set(name, value)
        ca_airframe = rotor_params(geom)
        for name, value in ca_airframe.items():            # the airframe's CA_* (PX4: param set-default) ...
            if name in params and params[name] == params.definition(name).default:
                params.set(name, value)
        if any(n in params and params[n] != v for n, v in ca_airframe.items()):   # ... unless set before boot
            self.mixer = mixer_from_params(params, geom)
        self._ca_values = self._ca_snapshot()
        if "MAV_TYPE" in params:
            params.set("MAV_TYPE", geom.mav_type)
        self.rate = RateControl(params)
        self.att = AttitudeControl(params)
        self.pos = PositionControl(params)
        self.hte = HoverThrustEstimator(params)        # MPC_USE_HTE: the hover thrust is learnt in flight
        self.stick_hover = StickHoverThrust()          # ... and a centred throttle stick gives it (Stabilized)
        self._thr_mdl_fac = params.get("THR_MDL_FAC", 0.0)
        self._thrust_alloc = 0.0                       # collective thrust the mixer achieved last tick
        self.nav = Navigator(params)
        self.commander = Commander(params, self.nav)
        self.battery = BatteryMonitor(params)
        self.geofence = Geofence(params)       # fence plan, GF_MAX_* cylinder, breach prediction
        self.geofence_status = None
        self.sensor_cal = SensorCorrection(params)     # CAL_* / SENS_BOARD_* applied to raw samples
        self.calibrator = Calibrator(params)
        self.estimator = estimator
        self.truth_control = truth_control or estimator is None
        self.events = Events()
        self.pos_div = max(1, int(pos_div))
        self._tick = 0
        self._param_version = params.version
        self._tick_params = (None,)       # see _read_tick_params
        self._last_t_us = None
        self.state: VehicleState | None = None
        self.thrust_norm = 0.0
        self.att_sp_q = (1.0, 0.0, 0.0, 0.0)
        self.rate_sp = (0.0, 0.0, 0.0)
        self.torque = (0.0, 0.0, 0.0)
        self.motors = tuple(0.0 for _ in geom.rotors)
        self.sat_pos = (False, False, False)
        self.sat_neg = (False, False, False)
        self.nav_out = NavOutput()
        self.traj_sp = None             # last position-control setpoint (pos, vel, acc, yaw)
        self.yaw_hold = 0.0
        self.offboard: OffboardSetpoint | None = None
        self.offboard_lost = True
        self.manual = None               # (x, y, z, r) in [-1, 1] / [0, 1]
        self.manual_t_us = -1
        self.manual_monitor = ManualControlMonitor()     # stick liveness (COM_RC_IN_MODE, COM_RC_LOSS_T)
        self.alt_sticks = AltitudeSticks()               # ALTCTL altitude lock
        self._man_yaw_sp = 0.0            # STABILIZED / MANUAL yaw setpoint, rad
        self._man_mode_v = -1             # the mode change the manual-mode state belongs to
        self._yaw_ff = 0.0                # yaw-rate feed-forward for the attitude loop, rad/s (STABILIZED)
        self.links = LinkState()
        self.crashed = False
        self._last_mode = None
        self.origin_truth = truth_origin_lla
        self.reached_queue: list[int] = []
        self._att_cmd = None              # (q_sp, thrust, idle) from the last position-rate step
        self._rate_override = None        # offboard body-rate setpoint, bypassing the attitude loop
        self._posctl_hold = None          # POSCTL hold point and the mode change it belongs to
        self._posctl_mode_v = -1
        self.last_imu = None
        self.last_gps = self.last_baro = self.last_mag = None
        self.last_esc = None              # ESC telemetry of this tick (the motor failure detector's input)
        self.last_gps_t_us = self.last_baro_t_us = self.last_mag_t_us = -10 ** 12
        self._t_us = 0
        self._status: FlightStatus | None = None
        self._handlers = {
            Arm: lambda c, t: self.commander.arm(t, c.force, offboard_streaming=not self.offboard_lost),
            Disarm: lambda c, t: self.commander.disarm(t, c.force, c.reason),
            SetMode: lambda c, t: self.commander.set_mode(c.mode, t, offboard_streaming=not self.offboard_lost),
            Takeoff: lambda c, t: self.commander.takeoff(t, c.alt_amsl_m),
            Land: lambda c, t: self.commander.land(t),
            ReturnToLaunch: lambda c, t: self.commander.rtl(t),
            Reposition: lambda c, t: self.commander.reposition(t, c.lat_deg, c.lon_deg, c.alt_amsl_m, c.yaw_rad,
                                                              c.speed_m_s),
            ChangeSpeed: lambda c, t: self.commander.change_speed(t, c.speed_m_s),
            SetHome: lambda c, t: self.commander.set_home(t, c.use_current, c.lat_deg, c.lon_deg, c.alt_amsl_m),
            MissionStart: lambda c, t: self.commander.mission_start(t, c.first),
            SetMission: self._set_mission,
            SetFence: self._set_fence,
            SetMissionCurrent: lambda c, t: (ACCEPTED if self.nav.set_current(c.seq) else DENIED, ""),
            SetRally: self._set_rally,
            StartCalibration: self._start_calibration,
            CancelCalibration: self._cancel_calibration,
            Reboot: lambda c, t: (DENIED, "Reboot denied while armed") if self.commander.armed else (ACCEPTED, ""),
            Orbit: self._orbit,
            FollowTarget: self._follow_target,
        }

    # ----------------------------------------------------------------- typed inputs
    def command(self, cmd, t_us: int) -> CommandResult:
        """Execute a typed command (:mod:`autopilot.stack_io`) at vehicle time ``t_us`` (us).

        Parameters
        ----------
        cmd : Arm, Disarm, SetMode, Takeoff, Land, ReturnToLaunch, Reposition, ChangeSpeed, SetHome, MissionStart,
              SetMission, SetMissionCurrent, SetRally or SetFence
            The command.
        t_us : int
            Vehicle time, us.

        Returns
        -------
        CommandResult
            MAV_RESULT and a text for the pilot ('' for none).
        """
        handler = self._handlers.get(type(cmd))
        if type(cmd) is Arm and self.calibrator.active:
            return CommandResult(DENIED, "Arming denied: calibration in progress")
        if handler is None:
            return CommandResult(UNSUPPORTED, f"Unsupported command {type(cmd).__name__}")
        result, text = handler(cmd, t_us)
        self._status = None
        return CommandResult(result, text)

    def _set_mission(self, cmd: SetMission, t_us: int):
        self.nav.set_mission(cmd.items, cmd.version)
        if cmd.current_seq:
            self.nav.set_current(cmd.current_seq)
        return ACCEPTED, ""

    def _set_rally(self, cmd: SetRally, t_us: int):
        """Hand the rally points to the navigator (RTL picks from them at its next activation)."""
        self.nav.set_rally(cmd.items, cmd.version)
        return ACCEPTED, ""

    def _set_fence(self, cmd: SetFence, t_us: int):
        """A new fence plan for the geofence (always ACCEPTED: the mission protocol validated it).

        The plan is checked at once, so an arming right behind the upload (before the next tick) sees it.
        """
        self.geofence.set_plan(cmd.items, cmd.version)
        if self.geofence_status is not None and self.state is not None:
            self.geofence_status = self._check_geofence(t_us, self.state.pos_ned_m, self.state.vel_ned_m_s)
            self.commander.update_geofence(self.geofence_status)
        return ACCEPTED, ""

    def _check_geofence(self, t_us: int, pos, vel):
        """Run the geofence check (PX4 ``geofence_breach_check``); a new breach in flight gets PX4's text."""
        cmd = self.commander
        home = cmd.home
        est = self.estimator
        gf = self.geofence.check(pos, vel, home.ned_m if home is not None else None,
                                 self.origin_truth if self.truth_control else (est.origin if est is not None else None))
        if gf.rising and cmd.armed and int(self.p["GF_ACTION"]) != 0:
            self.events.add(t_us, SEV_CRITICAL, gf.text)
        return gf

    def _orbit(self, cmd: Orbit, t_us: int):
        """PX4 commander: DO_ORBIT switches to ORBIT (or re-targets it); refused on the ground."""
        c = self.commander
        if not c.armed or c.landed:
            return DENIED, "Orbit denied: not flying"
        yaw = OrbitYaw(cmd.yaw_behaviour) if cmd.yaw_behaviour in tuple(OrbitYaw) else None
        self.nav.orbit.request(OrbitRequest(cmd.radius_m, cmd.speed_m_s, yaw, cmd.lat_deg, cmd.lon_deg,
                                            cmd.alt_amsl_m))
        if c.mode == Mode.ORBIT:
            c.enter_mode(Mode.ORBIT, t_us)
            return ACCEPTED, ""
        return c.set_mode(Mode.ORBIT, t_us)

    def _follow_target(self, cmd: FollowTarget, t_us: int):
        """FOLLOW_TARGET: the target report goes to FOLLOW_ME's estimator (kept in any mode)."""
        self.nav.follow.set_target(t_us, cmd.lat_deg, cmd.lon_deg, cmd.alt_amsl_m, cmd.vel_ned_m_s, self.origin())
        return ACCEPTED, ""

    def _start_calibration(self, cmd: StartCalibration, t_us: int):
        """PX4 commander: TEMPORARILY_REJECTED while armed or while a calibration runs, else ACCEPTED and start."""
        if self.commander.armed or not self.calibrator.start(cmd.kind):
            return MavResult.TEMPORARILY_REJECTED, ""
        self._drain_cal(t_us)
        return ACCEPTED, ""

    def _cancel_calibration(self, cmd: CancelCalibration, t_us: int):
        """PX4: an all-zero MAV_CMD_PREFLIGHT_CALIBRATION cancels a running calibration; always ACCEPTED."""
        self.calibrator.cancel()
        self._drain_cal(t_us)
        return ACCEPTED, ""

    def _after_calibration(self) -> None:
        """A calibration that succeeded changed the sensor corrections: restart the onboard estimator.

        PX4's ekf2 resets its bias and magnetic states when a sensor's calibration count changes; here the
        onboard estimator (``source`` 0, built as ``cls(params)`` like every estimator) is rebuilt and
        re-aligns at rest from the corrected samples (tilt, magnetic heading, biases).  An external
        estimate is left alone.
        """
        result = self.calibrator.pop_result()
        est = self.estimator
        if result is not None and result[1] and est is not None and getattr(est, "source", 0) == 0:
            self.estimator = type(est)(self.p)

    def _drain_cal(self, t_us: int) -> None:
        for sev, text in self.calibrator.drain_texts():
            self.events.add(t_us, int(sev), text)

    def set_offboard(self, sp: OffboardSetpoint) -> None:
        """Hand over the newest offboard setpoint; the stream counts as alive from now on.

        Parameters
        ----------
        sp : OffboardSetpoint
            The setpoint (its ``t_us`` is the time of receipt).
        """
        self.offboard = sp
        self.offboard_lost = False      # a DO_SET_MODE(OFFBOARD) right behind the first setpoint must see it
        self._status = None

    def set_manual(self, man: ManualControl) -> None:
        """Hand over the newest MANUAL_CONTROL sticks.

        Parameters
        ----------
        man : ManualControl
            Normalised sticks and their time of receipt.
        """
        self.manual = (man.x, man.y, man.z, man.r)
        self.manual_t_us = man.t_us

    def set_link_state(self, links: LinkState) -> None:
        """Hand over link liveness (ground-station link, offboard stream) measured by the shell.

        Parameters
        ----------
        links : LinkState
            Liveness flags.
        """
        self.links = links
        self.offboard_lost = links.offboard_lost

    def set_truth_origin(self, origin_lla: tuple) -> None:
        """Set the local-frame origin used when flying on truth (lat deg, lon deg, alt AMSL m).

        Parameters
        ----------
        origin_lla : tuple of 3 float
            The simulator's home (split mode learns it from the first HIL_STATE_QUATERNION).
        """
        self.origin_truth = origin_lla
        self._status = None

    @property
    def status(self) -> FlightStatus:
        """The current :class:`~autopilot.stack_io.FlightStatus` (after the last step and any later command)."""
        if self._status is None:
            self._status = self._build_status(self._t_us, (), ())
        return self._status

    #: skip-when-unchanged in the per-tick glue: the estimator's ``set_in_air`` only when the landed flag changes,
    #: the ``EstimateVariance`` record reused while the estimator hands out the same three tuples, the status's
    #: commander-pass fields reused from the last status between passes (False: every tick, as before;
    #: tests/unit/test_flight_stack_glue7.py compares)
    glue_skips = True
    _source_of = None        # the estimator _source belongs to (see _build_status)
    _variance = None         # the last EstimateVariance built (reused while its three tuples are the same objects)
    _source = 0              # its ``source`` (0 onboard EKF, 2 external localizer)
    _variances_of = None     # its ``variances`` (the three variance triples in one call), None: the three getters
    _update_outputs = None   # the estimator's ``update_outputs`` (update + state, status, variances), None: none

    def _build_status(self, t_us: int, events: tuple, reached: tuple, tick: bool = False) -> FlightStatus:
        """The :class:`~autopilot.stack_io.FlightStatus` of the stack as it is now.

        Parameters
        ----------
        t_us : int
            Vehicle time of the status, us.
        events, reached : tuple
            Status texts and mission items reached since the previous step.
        tick : bool
            Called at the end of :meth:`step`: the estimator status and the calibrator's activity this step's
            :meth:`_ingest` read are still current, so they are taken from there instead of read again.

        Returns
        -------
        FlightStatus
        """
        cmd, nav, est = self.commander, self.nav, self.estimator
        truth_control = self.truth_control
        if est is None:
            origin = self.origin_truth if truth_control else None
            es = variance = None
            source = 0
        else:
            origin = self.origin_truth if truth_control else est.origin
            if est is not self._source_of:                      # (getattr(est, "source", 0), once per estimator)
                self._source_of, self._source = est, getattr(est, "source", 0)
                self._variances_of = getattr(est, "variances", None)    # the three triples in one call (EKF)
            source = self._source
            if truth_control:
                es = variance = None
            else:
                es = self._est_status if tick and self._est_status_of is est else est.status
                try:
                    vf = self._variances_of
                    if vf is not None:
                        vp, vv, va = vf()
                    else:
                        vp, vv, va = (est.position_covariance_ned(), est.velocity_covariance_ned(),
                                      est.attitude_covariance())
                except Exception:
                    variance = None
                else:               # the same record while the estimator hands out the same three tuples
                    variance = self._variance
                    if (variance is None or vp is not variance[0] or vv is not variance[1] or va is not variance[2]
                            or not self.glue_skips):
                        self._variance = variance = _tuple_new(EstimateVariance, (vp, vv, va))
        sensors = _tuple_new(SensorSnapshot, (self.last_imu, self.last_gps, self.last_baro, self.last_mag,
                                              self.last_gps_t_us, self.last_baro_t_us, self.last_mag_t_us))
        # (calibrator.status is None while no calibration runs; in a step, one that was not running at _ingest
        # cannot be running now: calibrations start by command, between steps)
        cal = self.calibrator.status if not tick or self._cal_active else None
        battery = self.battery
        prev = self._status
        if tick and prev is not None and self.glue_skips:
            # a step between two commander passes with no command, new offboard setpoint, truth origin or parameter
            # since the last status (each clears _status, as does step on a pass tick): the fields only a pass (with
            # the outer loop and the hover-thrust update of its tick) or a command changes are the last status's:
            # FlightStatus[1:14] armed .. home_version, [27] nav, [33:40] geofence_breached .. maybe_landed
            # (tests/unit/test_status_reuse.py checks the field names and compares with the full build)
            return _tuple_new(FlightStatus, (
                t_us, *prev[1:14], self.state, origin, es, variance, source, sensors, battery.status,
                battery.warning, self.thrust_norm, self.att_sp_q, self.rate_sp, self.traj_sp, self.motors, prev[27],
                events, reached, cal, self.manual, self.manual_t_us, *prev[33:40]))
        mm = nav.mission_mode          # (the navigator's mission properties read it)
        mode = cmd.mode
        navs = _tuple_new(NavStatus, (mm.mission_cur, mm.mission_state, len(mm.mission),
                                      mode == _TAKEOFF or (mode == _MISSION and nav.phase == _PHASE_TAKEOFF),
                                      self.nav_out.land, mm.mission_version))
        # _geofence_breached() written out
        gf = self.geofence_status
        gf_breached = (gf is not None and gf is not _GF_CLEAR and (gf.breached or gf.predicted)
                       and int(self.p["GF_ACTION"]) != 0)
        orbit = nav.orbit              # nav.orbit_status written out (the orbit's status only while it flies)
        orbit_st = orbit.status if nav._active is orbit else None
        # positionally, in FlightStatus's field order (no keyword handling at 250 Hz; tests/unit/test_commander_fast.py
        # checks the count)
        # cmd.failsafe (the property) written out: the cause of the failsafe flown, a geofence warning too
        armed = cmd.armed
        fs = cmd._failsafe.result
        if fs is None or not armed:
            fs = None
        else:
            action = fs.action
            fs = fs.cause if action > _FS_WARN or (action == _FS_WARN and fs.cause == _FS_GEOFENCE) else None
        return _tuple_new(FlightStatus, (
            t_us, armed, mode, cmd.mode_version, cmd.landed, cmd.in_takeoff, cmd.took_off, cmd.crashed,
            fs, cmd.prearm_ok, cmd.prearm_reason, cmd.t_armed_us, cmd.home, cmd.home_version, self.state,
            origin, es, variance, source, sensors, battery.status, battery.warning, self.thrust_norm, self.att_sp_q,
            self.rate_sp, self.traj_sp, self.motors, navs, events, reached, cal, self.manual,
            self.manual_t_us, gf_breached, self.manual_monitor.status,
            orbit_st, self.hte.status, cmd.motor_failure_mask, *cmd.land_stages))

    # ----------------------------------------------------------------- instrumentation
    def stage_points(self) -> list:
        """The stages of one :meth:`step`, for a profiler that wraps them (``bench/stage_profile.py``).

        Returns
        -------
        list of (str, object, str)
            ``(label, owner, method name)``, in the order a tick runs them, nested stages after their parent
            (labels indented by two spaces per level); wrapping ``getattr(owner, name)`` with an instance
            attribute of the same name times that stage.  Read-only: the stack keeps working unwrapped.
        """
        cmd, est = self.commander, self.estimator
        points = [("flight stack (FlightStack.step)", self, "step"),
                  ("  ingest (cal, bookkeeping, estimator, battery)", self, "_ingest")]
        if est is not None:
            points.append(("    estimator update (predict + fuse)", est, "update"))
        points += [("    battery monitor", self.battery, "update"),
                   ("  commander block (_update_commander)", self, "_update_commander"),
                   ("    geofence check", self.geofence, "check"),
                   ("    manual-control monitor", self.manual_monitor, "update"),
                   ("    Commander.update", cmd, "update"),
                   ("      failsafe (flags + state machine)", cmd, "_run_failsafe"),
                   ("      land detector", cmd._land_detector, "update"),
                   ("      failure detector (motors)", cmd._motor_fd, "update"),
                   ("      failure detector (attitude)", cmd._failure_detector, "update"),
                   ("  outer loop (navigator + position), every 2nd tick", self, "_outer_loop"),
                   ("    navigator", self.nav, "update"),
                   ("    position control", self.pos, "update_attitude"),
                   ("  inner loops", self, "_inner_loops"),
                   ("    attitude control", self.att, "update"),
                   ("    rate control", self.rate, "update"),
                   ("    mixer allocation", self.mixer, "allocate"),
                   ("  FlightStatus build", self, "_build_status")]
        return points

    # ----------------------------------------------------------------- helpers
    def _geofence_breached(self) -> bool:
        """The last geofence check triggered (breach or prediction) and GF_ACTION is not 0 (SYS_STATUS health)."""
        gf = self.geofence_status
        return gf is not None and gf.triggered and int(self.p["GF_ACTION"]) != 0

    def _ca_snapshot(self) -> tuple:
        """The CA_ROTOR_COUNT / CA_ROTORn_* values the allocation was built from."""
        return tuple(v for n, v in self.p.items() if n.startswith("CA_ROTOR"))

    def _read_tick_params(self) -> tuple:
        """(parameter version, int MC_AIRMODE, int CA_FAILURE_MODE, MC_BAT_SCALE_EN): the parameters every tick
        reads, refreshed by :meth:`_update_commander` when the registry's version moves (before the inner loops
        of the same step read them)."""
        p = self.p
        self._tick_params = tp = (p.version, int(p["MC_AIRMODE"]), int(p["CA_FAILURE_MODE"]), p["MC_BAT_SCALE_EN"])
        return tp

    def _reload(self) -> None:
        ca = self._ca_snapshot()
        if ca != self._ca_values:          # PX4 rebuilds the effectiveness when a CA_ROTOR* parameter changes
            self._ca_values = ca
            self.mixer = mixer_from_params(self.p, self.geom)
        self.rate.load(self.p)
        self.att.load(self.p)
        self.pos.load(self.p)
        self.hte.load(self.p)
        self._thr_mdl_fac = self.p.get("THR_MDL_FAC", 0.0)
        self.sensor_cal.load(self.p)
        self._param_version = self.p.version
        self._status = None             # (a new parameter: this step's status is built in full)

    def origin(self):
        """The local NED frame origin the stack flies in.

        Returns
        -------
        tuple of 3 float or None
            (lat deg, lon deg, alt AMSL m): the truth origin when flying on truth, else the estimator's
            origin; None while it is unknown.
        """
        if self.truth_control:
            return self.origin_truth
        return self.estimator.origin if self.estimator is not None else None

    # ----------------------------------------------------------------- the step
    def step(self, t_us: int, inp: StackInput) -> FlightStatus:
        """One control tick: localizer, commander, navigator/position control (every ``pos_div``), attitude, rate, mixer.

        Parameters
        ----------
        t_us : int
            Vehicle time of this tick, us (the IMU sample's time).
        inp : StackInput
            Sensors, battery reading, the simulator's crash report and (truth control only) the true state.

        Returns
        -------
        FlightStatus
            The status after this tick; ``motors`` (normalised 0..1) and ``armed`` are the actuator outputs.
        """
        dt, st, valid = self._ingest(t_us, inp)
        pos, vel, q, rate = st.pos_ned_m, st.vel_ned_m_s, st.q_wxyz, st.rate_frd_rad_s
        cmd = self.commander
        tick = self._tick
        outer = tick % self.pos_div == 0
        if outer or not cmd.armed:  # (the heading: only the pass, the outer loop and the disarmed yaw hold read it)
            w, x, y, z = q
            yaw = _atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))      # quat_yaw(q) written out
        if outer:                   # (_update_commander's own first test, without the call on the other ticks)
            self._status = None         # (the status's commander-pass fields move on this tick: see _build_status)
            self._update_commander(t_us, pos, vel, rate, yaw, valid, inp.crash_reported)
            self._hover_thrust_update(t_us, st, inp)
        if not cmd.armed:
            self.rate.reset()
            self.pos.reset()
            self.thrust_norm = self._thrust_alloc = 0.0
            self.motors = self._zero_motors()
            self.yaw_hold = yaw
        else:
            landed = cmd.landed
            if outer:
                self._att_cmd = att = self._outer_loop(t_us, dt * self.pos_div, pos, vel, yaw, landed)
                if cmd.ground_contact and att is not None and not att[2] and cmd.mode not in _NO_POSITION_CONTROL:
                    self._att_cmd = att = self._ground_contact_thrust(yaw)
            else:
                att = self._att_cmd
            if att is None:
                att = ((1.0, 0.0, 0.0, 0.0), 0.0, True)
            q_sp, thrust, idle = att
            if idle:
                self.rate.reset()
                self.thrust_norm = self._thrust_alloc = 0.0
                self.motors = self._zero_motors()
            else:
                self._inner_loops(dt, q, rate, q_sp, thrust, landed)
        # _finish written out (one exit for the three outcomes above)
        self._tick = tick + 1
        self._t_us = t_us
        ev = self.events
        events = tuple(ev.drain()) if ev.texts else ()
        rq = self.reached_queue
        if rq:
            reached = tuple(rq)
            rq.clear()
        else:
            reached = ()
        self._status = status = self._build_status(t_us, events, reached, True)
        return status

    def _ground_contact_thrust(self, yaw: float) -> tuple:
        """PX4 ``MulticopterPositionControl``'s ``flying_but_ground_contact``: the land detector saw ground contact
        in flight, so the setpoint is a high downward acceleration (thrust ``MPC_THR_MIN``, attitude level at the
        current heading) and the velocity integrator is reset; the land detector's next stage needs minimal thrust.

        Parameters
        ----------
        yaw : float
            Heading flown on, rad.

        Returns
        -------
        tuple
            ``(q_sp, thrust, idle)`` as :meth:`_outer_loop` returns it.
        """
        self.pos.reset_integral()
        self.yaw_hold = yaw
        half = 0.5 * yaw
        return (math.cos(half), 0.0, 0.0, math.sin(half)), self.p["MPC_THR_MIN"], False

    _zero_motors_of = _zero_motors_t = None      # the rotor list and its all-zero outputs (see _zero_motors)

    def _zero_motors(self) -> tuple:
        """All motor outputs 0.0, one per rotor of the airframe (the same tuple while the rotor list is)."""
        rotors = self.geom.rotors
        if rotors is not self._zero_motors_of:
            self._zero_motors_of, self._zero_motors_t = rotors, tuple(0.0 for _ in rotors)
        return self._zero_motors_t

    _hte_params = (None, None, None)    # (ParamStore.version, MPC_THR_HOVER, MPC_USE_HTE) of _hover_thrust_update

    def _hover_thrust_update(self, t_us: int, st, inp: StackInput) -> None:
        """PX4 ``mc_hover_thrust_estimator`` on this local-position update; a valid estimate goes to the
        position controller (``MPC_USE_HTE``).  The vertical acceleration is the estimator's (on truth:
        the IMU's specific force rotated with the true attitude, plus gravity)."""
        q = st.q_wxyz
        if self.truth_control:
            f = inp.sensors.imu.accel_frd_m_s2
            r20, r21, r22 = (2 * (q[1] * q[3] - q[0] * q[2]), 2 * (q[2] * q[3] + q[0] * q[1]),
                             1 - 2 * (q[1] * q[1] + q[2] * q[2]))
            acc_up = -(r20 * f[0] + r21 * f[1] + r22 * f[2] + GRAVITY_M_S2)
        else:
            acc_up = -st.accel_ned_m_s2[2]
        thrust_up = self._thrust_alloc * (1 - 2 * (q[1] * q[1] + q[2] * q[2]))
        cmd = self.commander
        hs = self.hte.update(t_us, cmd.armed, cmd.landed, st.pos_ned_m, st.vel_ned_m_s, acc_up, thrust_up)
        p = self.p
        hp = self._hte_params
        if hp[0] != p.version:          # MPC_THR_HOVER, MPC_USE_HTE read once per parameter version
            hp = self._hte_params = (p.version, p["MPC_THR_HOVER"], p["MPC_USE_HTE"])
        self.stick_hover.update(t_us, hs.valid, hs.hover_thrust, hp[1])
        if hs.valid and hp[2]:      # self.pos.update_hover_thrust(hs.hover_thrust), written out
            pc, hover_new = self.pos, hs.hover_thrust
            previous = pc.hover
            pc.hover = hover_new
            a_z = pc.acc_sp_z
            if a_z == a_z:
                pc.vel_int[2] += (a_z - GRAVITY_M_S2) * previous / hover_new + GRAVITY_M_S2 - a_z

    _VALID_ALL = (True, True, True, True)        # validity flags on truth
    _est_status = None                           # the estimator's status read by this tick's _ingest (None: not read)
    _in_air_est = None                           # the estimator _in_air_setter belongs to (see _ingest)
    _in_air_setter = False                       # it has set_in_air
    _in_air_landed = None                        # the landed flag last handed to it (None: not yet)

    _est_status_of = None                        # the estimator _est_status came from
    _cal_active = False                          # a calibration ran at this tick's _ingest

    def _ingest(self, t_us: int, inp: StackInput):
        """dt, parameter reload, sensor bookkeeping, localizer; returns (dt_s, state flown on, validity flags)."""
        last = self._last_t_us
        dt = 0.004 if last is None else (t_us - last) * 1e-6
        if not (0.0 < dt < 0.1):
            dt = 0.004
        self._last_t_us = t_us
        if self.p.version != self._param_version:
            self._reload()
        raw = inp.sensors
        sc = self.sensor_cal
        frame = raw if sc.imu_identity and sc.mag_identity else sc.apply(raw)   # (apply: the same frame then)
        self.last_esc = raw.esc
        # -- sensor bookkeeping (health bits, GPS_RAW_INT, HIGHRES_IMU)
        self.last_imu = frame.imu
        sample = frame.gps
        if sample is not None:
            self.last_gps = sample
            self.last_gps_t_us = t_us
        sample = frame.baro
        if sample is not None:
            self.last_baro = sample
            self.last_baro_t_us = t_us
        sample = frame.mag
        if sample is not None:
            self.last_mag = sample
            self.last_mag_t_us = t_us
        # -- localizer
        est = self.estimator
        est_out = None
        if est is not None:
            if est is not self._in_air_est:                     # EKF2: the land detector's in-air flag
                self._in_air_est, self._in_air_setter = est, hasattr(est, "set_in_air")
                self._in_air_landed = None
                self._update_outputs = getattr(est, "update_outputs", None)    # (EKF: update + the reads)
            if self._in_air_setter:                             # (a setter: handed over when the flag changes)
                landed = self.commander.landed
                if landed is not self._in_air_landed or not self.glue_skips:
                    self._in_air_landed = landed
                    est.set_in_air(not landed)
            uo = self._update_outputs
            if uo is not None and not self.truth_control:      # (on truth the stack reads none of the three)
                est_out = uo(frame)
            else:
                est.update(frame)
        truth = inp.truth
        if self.truth_control and truth is not None:
            st = truth
            valid = self._VALID_ALL
            self._est_status = None
        else:
            if est_out is not None:
                st, es, _ = est_out
            else:
                st = est.state
                es = est.status
            self._est_status = es                    # (this tick's: the commander and the status build read it)
            self._est_status_of = est
            valid = (es.local_position_valid, es.global_position_valid, es.attitude_valid, es.converged)
        self.state = st
        cal = self.calibrator
        self._cal_active = active = cal.active
        if active:
            raw = inp.sensors
            cal.update(Tick(t_us, raw.imu.accel_frd_m_s2, raw.imu.gyro_frd_rad_s, frame.imu.accel_frd_m_s2,
                            frame.imu.gyro_frd_rad_s, raw.mag.field_frd_gauss if raw.mag else None,
                            st.q_wxyz if st is not None and valid[2] else None))
            self._drain_cal(t_us)
            self._after_calibration()
        voltage = inp.voltage_v
        if voltage == voltage:
            self.battery.update(t_us, voltage, inp.current_a, dt, self.thrust_norm)
        return dt, st, valid

    def _update_commander(self, t_us, pos, vel, rate, yaw, valid, crashed) -> None:
        """One commander pass, on every ``pos_div``-th control tick (8 ms, 125 Hz), the outer loop's ticks.

        The pass: geofence check, manual-control monitor, :meth:`Commander.update` (pre-arm state, motor and
        attitude failure detection, land detection, auto-disarm, failsafe), the mixer's failed-motor update, the
        commander's texts and the mode-change bookkeeping.  It runs right before the outer loop of the same tick,
        so the navigator and position control always see a fresh pass; commands (arm, mode, takeoff, ...) are
        handled at once by :meth:`command`, between passes, on the last pass's inputs.  Every timer in it counts
        vehicle time (``t_us``: hysteresis, hold delays, time-outs), not passes.

        PX4 v1.15 runs its commander one pass per ``COMMANDER_MONITORING_INTERVAL`` = 10 ms (Commander.hpp:
        ``static constexpr uint64_t COMMANDER_MONITORING_INTERVAL{10_ms};``; the end of ``Commander::run()``'s
        loop: ``if (!_vehicle_command_sub.updated() && !_action_request_sub.updated()) {
        px4_usleep(COMMANDER_MONITORING_INTERVAL); }``, so a queued command wakes it at once), with the failure
        detector inside the pass; its land detector runs on ``vehicle_local_position`` updates with a 50 ms backup
        (LandDetector.cpp ``start()``/``Run()``: ``ScheduleDelayed(50_ms)``; older releases every
        ``LAND_DETECTOR_UPDATE_INTERVAL`` = 20 ms).  125 Hz is still faster than either.  (PX4-Autopilot sources
        read through the project's code index; the lines are quoted, not numbered, as the indexed commits are not
        the v1.15.3 tag.)

        Parameters
        ----------
        t_us : int
            Vehicle time of this tick, us.
        pos, vel : tuple of 3 float
            Position (m) and velocity (m/s) flown on, local NED.
        rate : tuple of 3 float
            Body rates, FRD, rad/s.
        yaw : float
            Heading flown on, rad.
        valid : tuple of 4 bool
            Local position, global position, attitude valid, estimator converged.
        crashed : bool
            The simulator's crash report (ground truth: ``Inputs.crashed``, reported only).
        """
        if self._tick % self.pos_div:
            return                  # not a commander tick (the outer loop's ticks are _tick % pos_div == 0)
        cmd = self.commander
        est = self.estimator
        p = self.p
        loc_ok, glob_ok, att_ok, conv = valid
        armed = cmd.armed
        origin = self.origin_truth if self.truth_control else (est.origin if est is not None else None)
        if loc_ok:                  # _check_geofence written out, with the origin the Inputs below carry
            gfn = self.geofence
            if gfn.idle_version == p.version and origin is gfn._origin:
                gf = _GF_CLEAR      # what check() returns there (no plan, GF_MAX_* off; Geofence.idle_version)
            else:
                home = cmd.home
                gf = gfn.check(pos, vel, home.ned_m if home is not None else None, origin)
                if gf.rising and armed and int(p["GF_ACTION"]) != 0:
                    self.events.add(t_us, SEV_CRITICAL, gf.text)
        else:
            gf = None
        self.geofence_status = gf
        mm = self.manual_monitor
        if not (self.manual is None and armed is mm._absent_armed and p.version == mm._pv_version
                and p is mm._pv_params and mm.absent_skip):     # (update's own early return, without the call)
            texts = mm.update(t_us, self.manual, self.manual_t_us, armed, p)
            if texts:
                for sev, text in texts:
                    self.events.add(t_us, sev, text)
        ms = mm.status
        # failure detector: the estimate, not the sim; quat_to_euler's roll and pitch (its yaw is not needed) and
        # the tilt (angle between body z and the vertical), the same expressions written out
        w, x, y, z = self.state.q_wxyz
        xx_yy = x * x + y * y
        roll = _atan2(2 * (w * x + y * z), 1 - 2 * xx_yy)
        sp = 2 * (w * y - z * x)
        sp = sp if sp < 1.0 else 1.0                 # max(-1.0, min(1.0, sp)) as conditionals (the same picks,
        pitch = _asin(sp if sp > -1.0 else -1.0)      # NaN included: min(1.0, nan) is 1.0)
        c = 1.0 - 2.0 * xx_yy
        c = c if c < 1.0 else 1.0
        tilt = _acos(c if c > -1.0 else -1.0)
        # Inputs, positionally (field order of commander_types.Inputs; tests/unit/test_commander_fast.py checks
        # the count): 250 Hz; origin() and GeofenceStatus.triggered written out
        thrust_norm = self.thrust_norm
        nav = self.nav
        hold = nav.hold             # (nav.goto_active written out)
        inp = _tuple_new(Inputs, (pos, vel, rate, yaw, thrust_norm, self.pos.hover, loc_ok, glob_ok, att_ok,
                                  conv, self.last_imu is not None, origin, self.battery.warning,
                                  self.links.gcs_link_lost, self.offboard_lost, crashed,
                                  nav._active is hold and hold.phase == _HOLD_GOTO, gf, tilt,
                                  ms.lost,
                                  False,                                       # sticks_moved
                                  gf is not None and gf is not _GF_CLEAR and (gf.breached or gf.predicted),
                                  False,                                       # mission_failure
                                  ms.loss_failsafe, ms.sticks.throttle_01 if ms.present else NAN, roll, pitch,
                                  (self._est_status or est.status).gps_check_fail_flags if est else 0,
                                  self.last_esc, self.motors,
                                  self.hte.status.valid and bool(self._hte_params[2])))
        cmd.update(t_us, inp, self.nav_out.land or thrust_norm < 0.2)
        tp = self._tick_params
        if p.version != tp[0]:
            tp = self._read_tick_params()
        mixer = self.mixer
        mixer.airmode = tp[1]                             # CA_FAILURE_MODE 1: drop the first failed motor
        mask = cmd.motor_failure_mask if tp[2] == 1 else 0
        if mask or mixer.failed_index is not None:       # (set_failed_motors(0) with none removed: the identity)
            mixer.set_failed_motors(mask)
        if cmd.events.texts:
            self.events.texts.extend(cmd.events.drain())
        if cmd.mode != self._last_mode:
            self._last_mode = cmd.mode
            self.yaw_hold = yaw
            self.pos.reset()

    _outer_nav_mode = None          # the last mode _outer_loop found to be none of its five own: the navigator's

    def _outer_loop(self, t_us, dtp, pos, vel, yaw, landed):
        """Navigator (auto modes), offboard or position mode, then position control: (q_sp, thrust, idle)."""
        cmd = self.commander
        mode = cmd.mode
        self._yaw_ff = 0.0
        if mode is not self._outer_nav_mode:
            if mode == _OFFBOARD:
                return self._offboard_control(t_us, dtp, pos, vel, yaw)
            if mode == _POSCTL:
                return self._posctl(t_us, dtp, pos, vel, yaw)
            if mode == _ALTCTL:
                return self._altctl(dtp, pos, vel)
            if mode == _STABILIZED or mode == _MANUAL:      # PX4: a multicopter flies MANUAL stabilized
                return self._stabilized(dtp, yaw, landed)
            if mode == _ACRO:
                return self._acro()
            self._outer_nav_mode = mode
        est = self.estimator                             # self.origin(), written out
        nav = self.nav
        if not nav.ctx.defer_line_step:     # HOLD's line step comes back in out.line_step (run below with position)
            nav.ctx.defer_line_step = True
        out = nav.update(t_us, dtp, pos, vel, yaw, landed, cmd.home,
                         self.origin_truth if self.truth_control else (est.origin if est is not None else None))
        self.nav_out = out
        if out.texts:
            for text in out.texts:
                self.events.add(t_us, SEV_INFO, text)
        if out.reached:
            self.reached_queue.extend(out.reached)
        if out.switch_to is not None:
            nav.finish_line_step(out)           # (before the mode entry resets the trajectory)
            cmd.enter_mode(out.switch_to, t_us)
        if out.idle and landed:
            nav.finish_line_step(out)
            return ((1.0, 0.0, 0.0, 0.0), 0.0, True)
        yaw_sp = out.yaw_sp if out.yaw_sp == out.yaw_sp else self.yaw_hold
        # self._position(dtp, pos, vel, out.pos_sp, out.vel_sp, out.acc_sp, yaw_sp, out.yaw_rate_sp), inline
        self._rate_override = None
        line = out.line_step
        if line is not None:        # the trajectory's line step and position control in one kernel call
            r = (outer_step.line_position(nav.ctx.traj, self.pos, vel, line, yaw_sp)
                 if out.yaw_rate_sp != out.yaw_rate_sp else None)
            if r is not None:
                out.line_step = None
                pos_sp, vel_sp, acc_sp, q_sp, mag = r
                out.pos_sp, out.vel_sp, out.acc_sp = pos_sp, vel_sp, acc_sp
                self.traj_sp = (pos_sp, vel_sp, acc_sp, yaw_sp)
                return q_sp, mag, False
            nav.finish_line_step(out)           # (braking, a yaw rate: the two steps)
        pos_sp, vel_sp, acc_sp, yaw_rate_sp = out.pos_sp, out.vel_sp, out.acc_sp, out.yaw_rate_sp
        self.traj_sp = (pos_sp, vel_sp, acc_sp, yaw_sp)
        if yaw_rate_sp == yaw_rate_sp:
            self.yaw_hold = wrap_pi(self.yaw_hold + yaw_rate_sp * dtp)
            yaw_sp = self.yaw_hold
        q_sp, mag = self.pos.update_attitude(pos, vel, pos_sp, vel_sp, acc_sp, dtp, yaw_sp)
        return q_sp, mag, False

    _inner_rows_key = None          # the mixer rows _inner_rows was built from (see _inner_loops), and for which
    _inner_rows_c = None            # kind of kernel (compiled: numpy arrays)
    _inner_rows = _inner_out = None
    # (_inner_fn: inner_step.fused(_inner_rows_c)'s entry_point, set with the rows; an instance attribute only)

    def _inner_loops(self, dt, q, rate, q_sp, thrust, landed) -> None:
        """Attitude and rate control and allocation (every tick).

        Without a rate override, one :func:`~autopilot.control.inner_step.inner_step` call (attitude, rate,
        the mixer's unsaturated allocation, the thrust curve); a saturated allocation goes to
        :meth:`Mixer.allocate`, the attitude's rare cases and rate overrides run the controllers' methods.  The
        controllers follow :func:`~autopilot.control.inner_kernel.compiled_default` (compiled, or the Python forms
        while a shell keeps them there on a cold numba cache); the same values either way
        (tests/unit/test_inner_kernel.py, tests/unit/test_control_kernels_switch.py).
        """
        rate_sp = self._rate_override
        mixer, rc = self.mixer, self.rate
        on = _KDEFAULT[0] if _KDEFAULT else inner_kernel.compiled_default()   # (compiled_default's list, read here)
        compiled = rc.compiled
        if compiled is not on:
            rc.set_compiled(on)
            self.att.set_compiled(on)
            compiled = rc.compiled
        if rate_sp is None:
            rows = mixer._rows
            if rows is not self._inner_rows_key or compiled is not self._inner_rows_c:
                fn = inner_kernel.entry_point(inner_step.fused(compiled))   # (rows, out, rc's s and g: float64)
                if compiled:
                    import numpy as np
                    self._inner_rows = np.array(rows, dtype=np.float64).reshape(len(rows), 4)
                    self._inner_out = np.zeros(len(rows))
                else:
                    self._inner_rows, self._inner_out = rows, [0.0] * len(rows)
                self._inner_rows_key, self._inner_rows_c, self._inner_fn = rows, compiled, fn
            att = self.att
            w0, x0, y0, z0 = q
            dw, dx, dy, dz = q_sp
            k0, k1, k2, l0, l1, l2, yaw_w = att._gains
            r0, r1, r2 = rate
            sp0, sp1, sp2 = self.sat_pos
            sn0, sn1, sn2 = self.sat_neg
            out = self._inner_out
            (code, rs0, rs1, rs2, tq0, tq1, tq2, m0, m1, m2, m3) = self._inner_fn(
                w0, x0, y0, z0, dw, dx, dy, dz, self._yaw_ff, k0, k1, k2, l0, l1, l2, yaw_w, r0, r1, r2, dt,
                landed and self.commander.mode != _OFFBOARD, sp0, sp1, sp2, sn0, sn1, sn2, rc._s, rc._g, thrust,
                self._tick_params[3], self.battery.scale, self._inner_rows, self._thr_mdl_fac, out)
            if code != 1:
                self.att_sp_q = q_sp
                self.rate_sp = [rs0, rs1, rs2]
                self.torque = [tq0, tq1, tq2]
                self.thrust_norm = thrust
                if code == 0:
                    self.sat_pos = self.sat_neg = _NO_SAT3
                    self._thrust_alloc = m3 - 0.0        # thrust - unallocated[3] of the exact allocation
                    self.motors = tuple(out.tolist()) if compiled else tuple(out)
                    return
                motors, sat_pos, sat_neg, unallocated = mixer.allocate(m0, m1, m2, m3)     # saturated (or raises)
                self.sat_pos = sat_pos[:3]
                self.sat_neg = sat_neg[:3]
                self._thrust_alloc = m3 - unallocated[3]
                self.motors = apply_thrust_curve(motors, self._thr_mdl_fac)
                return
        if rate_sp is None:
            rate_sp = self.att.update(q, q_sp, self._yaw_ff)
        self.att_sp_q = q_sp
        self.rate_sp = rate_sp
        self.torque = torque = self.rate.update(rate, rate_sp, dt, landed and self.commander.mode != _OFFBOARD,
                                                self.sat_pos, self.sat_neg)
        self.thrust_norm = thrust
        t0, t1, t2 = torque
        if self._tick_params[3]:               # MC_BAT_SCALE_EN (PX4 mc_rate_control: effort scaled by the voltage)
            s = self.battery.scale
            t0, t1, t2, thrust = t0 * s, t1 * s, t2 * s, thrust * s
        motors, sat_pos, sat_neg, unallocated = self.mixer.allocate(t0, t1, t2, thrust)     # an Allocation
        self.sat_pos = sat_pos[:3]
        self.sat_neg = sat_neg[:3]
        self._thrust_alloc = thrust - unallocated[3]
        self.motors = apply_thrust_curve(motors, self._thr_mdl_fac)     # THR_MDL_FAC output stage

    # ----------------------------------------------------------------- control helpers
    def _position(self, dt, pos, vel, pos_sp, vel_sp, acc_sp, yaw_sp, yaw_rate_sp=NAN):
        self._rate_override = None
        self.traj_sp = (pos_sp, vel_sp, acc_sp, yaw_sp)
        if yaw_rate_sp == yaw_rate_sp:
            self.yaw_hold = wrap_pi(self.yaw_hold + yaw_rate_sp * dt)
            yaw_sp = self.yaw_hold
        q_sp, mag = self.pos.update_attitude(pos, vel, pos_sp, vel_sp, acc_sp, dt, yaw_sp)   # update + thrust_to_attitude
        return q_sp, mag, False

    def _offboard_control(self, t_us, dt, pos, vel, yaw):
        sp = self.offboard
        if sp is None:
            return self._position(dt, pos, vel, pos, (0.0, 0.0, 0.0), (NAN, NAN, NAN), self.yaw_hold)
        if sp.traj is not None:
            tr = sp.traj
            yaw_sp = tr.yaw_rad if tr.yaw_rad == tr.yaw_rad else self.yaw_hold
            if tr.yaw_rad == tr.yaw_rad:
                self.yaw_hold = tr.yaw_rad
            return self._position(dt, pos, vel, tr.pos_ned_m, tr.vel_ned_m_s, tr.accel_ned_m_s2, yaw_sp, tr.yaw_rate_rad_s)
        thrust = sp.thrust if sp.thrust == sp.thrust else self.pos.hover
        thrust = max(0.0, min(1.0, thrust))
        if sp.att_q is not None:
            self._rate_override = None
            return sp.att_q, thrust, False
        if sp.body_rate is not None:
            self._rate_override = sp.body_rate
            return (1.0, 0.0, 0.0, 0.0), thrust, False
        return self._position(dt, pos, vel, pos, (0.0, 0.0, 0.0), (NAN, NAN, NAN), self.yaw_hold)

    def _posctl(self, t_us, dt, pos, vel, yaw):
        """Position mode: sticks (MANUAL_CONTROL) command velocity in the heading frame; centred sticks hold."""
        p = self.p
        man = self.manual if self.manual_monitor.status.present else (0.0, 0.0, 0.5, 0.0)
        x, y, z, r = man
        dz = 0.1
        def dead(v):
            return 0.0 if abs(v) < dz else (v - math.copysign(dz, v)) / (1 - dz)
        vx_b, vy_b = dead(x) * p["MPC_XY_VEL_MAX"] * 0.5, dead(y) * p["MPC_XY_VEL_MAX"] * 0.5
        vz = -dead(2 * (z - 0.5)) * (p["MPC_Z_VEL_MAX_UP"] if z > 0.5 else p["MPC_Z_VEL_MAX_DN"])
        c, s = math.cos(self.yaw_hold), math.sin(self.yaw_hold)
        vn, ve = c * vx_b - s * vy_b, s * vx_b + c * vy_b
        if self._posctl_hold is None or self._posctl_mode_v != self.commander.mode_version:
            self._posctl_hold = list(pos)
            self._posctl_mode_v = self.commander.mode_version
        hold = self._posctl_hold
        if abs(vn) + abs(ve) > 1e-3:
            hold[0], hold[1] = pos[0], pos[1]
            psp_xy = (NAN, NAN)
        else:
            psp_xy = (hold[0], hold[1])
        if abs(vz) > 1e-3:
            hold[2] = pos[2]
            psp_z = NAN
        else:
            psp_z = hold[2]
        yaw_rate = dead(r) * math.radians(p["MC_YAWRATE_MAX"]) * 0.5
        return self._position(dt, pos, vel, (psp_xy[0], psp_xy[1], psp_z), (vn, ve, vz), (NAN, NAN, NAN),
                              self.yaw_hold, yaw_rate if abs(yaw_rate) > 0 else NAN)

    # ----------------------------------------------------------------- stick-flown modes (autopilot.control.manual)
    def _manual_mode_entered(self) -> bool:
        """True on the first outer-loop step after a mode change (the manual-mode state restarts)."""
        if self._man_mode_v != self.commander.mode_version:
            self._man_mode_v = self.commander.mode_version
            return True
        return False

    def _altctl(self, dt, pos, vel):
        """Altitude mode: the tilt sticks accelerate horizontally, the throttle climbs or holds the altitude."""
        if self._manual_mode_entered():
            self.alt_sticks.reset()
        self._rate_override = None
        sp = self.alt_sticks.update(self.manual_monitor.status.sticks, pos[2], vel[2], self.yaw_hold, self.p)
        if sp.yaw_rate_sp_rad_s != 0.0:
            self.yaw_hold = wrap_pi(self.yaw_hold + sp.yaw_rate_sp_rad_s * dt)
        # horizontal velocity setpoint = the velocity itself: the position controller only holds the altitude
        thr, _ = self.pos.update(pos, vel, (NAN, NAN, sp.pos_z_sp_m), (vel[0], vel[1], sp.vel_z_sp_m_s),
                                 (NAN, NAN, NAN), dt)
        thr = tilt_thrust(sp.acc_ne_m_s2, thr[2], self.p["MPC_THR_MAX"])
        self.traj_sp = ((NAN, NAN, sp.pos_z_sp_m), (NAN, NAN, sp.vel_z_sp_m_s),
                        (sp.acc_ne_m_s2[0], sp.acc_ne_m_s2[1], NAN), self.yaw_hold)
        q_sp, mag = thrust_to_attitude(thr, self.yaw_hold)
        return q_sp, mag, False

    def _stabilized(self, dt, yaw, landed):
        """Stabilized (and MANUAL): attitude and yaw rate from the sticks, collective from the throttle curve."""
        reset = self._manual_mode_entered() or landed
        self._rate_override = None
        q_sp, thrust, yaw_ff, self._man_yaw_sp = stabilized_setpoint(self.manual_monitor.status.sticks,
                                                                      self._man_yaw_sp, yaw, dt, self.p, reset,
                                                                      self.stick_hover.value)
        self._yaw_ff = yaw_ff
        self.yaw_hold = self._man_yaw_sp
        return q_sp, thrust, False

    def _acro(self):
        """Acro: body rates from the sticks (expo), collective = throttle stick."""
        self._manual_mode_entered()
        rate_sp, thrust = acro_setpoint(self.manual_monitor.status.sticks, self.p)
        self._rate_override = rate_sp
        return (1.0, 0.0, 0.0, 0.0), thrust, False
