"""The flight stack: localizer -> commander/navigator -> position -> attitude -> rate -> mixer.

:class:`FlightStack` is pure: :meth:`FlightStack.step` takes the time, the sensor frame and (for
``--truth-control`` comparisons) the true state, and returns the rotor commands.  Rates: the caller
steps it at the control rate (250 Hz: rate and attitude control every step); the position controller
and navigator run every ``pos_div`` steps (125 Hz by default).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from autopilot.battery import BatteryMonitor
from autopilot.control.attitude import AttitudeControl
from autopilot.control.position import PositionControl, thrust_to_attitude
from autopilot.control.rate import RateControl
from autopilot.frames import quat_yaw, wrap_pi
from autopilot.messages import (ActuatorOutputs, AirframeGeometry, Events, SensorFrame, TrajectorySetpoint,
                                VehicleState)
from autopilot.mixer import Mixer
from autopilot.modes.commander import Commander, Inputs
from autopilot.modes.mode_table import Mode
from autopilot.modes.navigator import Navigator, NavOutput
from autopilot.params import ParamStore

NAN = float("nan")
G = 9.80665


@dataclass
class LinkState:
    """What the shell knows about the ground links (computed on wall and sim time by the shell)."""
    gcs_link_lost: bool = False


@dataclass
class OffboardSetpoint:
    t_us: int
    traj: TrajectorySetpoint | None = None
    att_q: tuple | None = None          # SET_ATTITUDE_TARGET attitude (NaN first element = ignored)
    body_rate: tuple | None = None
    thrust: float = NAN
    yaw_body_frame: bool = False


class FlightStack:
    def __init__(self, geom: AirframeGeometry, params: ParamStore, estimator=None, *, truth_control: bool = False,
                 pos_div: int = 2):
        self.geom = geom
        self.p = params
        self.mixer = Mixer(geom)
        hover = geom.mass_kg * G / self.mixer.thrust_max_n
        if "MPC_THR_HOVER" in params and abs(params["MPC_THR_HOVER"] - params.definition("MPC_THR_HOVER").default) < 1e-9:
            params.set("MPC_THR_HOVER", round(min(0.8, max(0.1, hover)), 3))
        if "CA_ROTOR_COUNT" in params:
            params.set("CA_ROTOR_COUNT", len(geom.rotors))
        if "MAV_TYPE" in params:
            params.set("MAV_TYPE", geom.mav_type)
        self.rate = RateControl(params)
        self.att = AttitudeControl(params)
        self.pos = PositionControl(params)
        self.nav = Navigator(params)
        self.commander = Commander(params, self.nav)
        self.battery = BatteryMonitor(params)
        self.estimator = estimator
        self.truth_control = truth_control or estimator is None
        self.events = Events()
        self.pos_div = max(1, int(pos_div))
        self._tick = 0
        self._param_version = params.version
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
        self.links = LinkState()
        self.crashed = False
        self._last_mode = None
        self._truth: VehicleState | None = None
        self.origin_truth = None          # (lat, lon, alt) when flying on truth (the simulator's home)
        self.reached_queue: list[int] = []
        self._att_cmd = None              # (q_sp, thrust, idle) from the last position-rate step
        self._rate_override = None        # offboard body-rate setpoint, bypassing the attitude loop
        self._posctl_hold = None          # POSCTL hold point and the mode change it belongs to
        self._posctl_mode_v = -1
        self.last_imu = None
        self.last_gps = self.last_baro = self.last_mag = None
        self.last_gps_t_us = self.last_baro_t_us = self.last_mag_t_us = -10 ** 12

    def sensor_health(self, t_us: int) -> dict:
        """Sensor present/healthy flags from the samples actually received (not constants)."""
        def fresh(t, timeout_us):
            return t_us - t < timeout_us
        imu = self.last_imu
        imu_ok = imu is not None and all(v == v and abs(v) < 1e3 for v in imu.accel_frd_m_s2 + imu.gyro_frd_rad_s)
        return {"gyro": imu_ok, "accel": imu_ok, "mag": fresh(self.last_mag_t_us, 500_000),
                "baro": fresh(self.last_baro_t_us, 500_000),
                "gps": fresh(self.last_gps_t_us, 1_000_000) and self.last_gps is not None and self.last_gps.fix_type >= 3}

    # ----------------------------------------------------------------- helpers
    def _reload(self) -> None:
        self.rate.load(self.p)
        self.att.load(self.p)
        self.pos.load(self.p)
        self._param_version = self.p.version

    def origin(self):
        if self.truth_control:
            return self.origin_truth
        return self.estimator.origin if self.estimator is not None else None

    # ----------------------------------------------------------------- the step
    def step(self, t_us: int, frame: SensorFrame, truth: VehicleState | None = None,
             voltage_v: float = NAN, current_a: float = NAN, crashed: bool = False) -> ActuatorOutputs:
        dt = 0.004 if self._last_t_us is None else (t_us - self._last_t_us) * 1e-6
        if not (0.0 < dt < 0.1):
            dt = 0.004
        self._last_t_us = t_us
        if self.p.version != self._param_version:
            self._reload()
        # -- sensor bookkeeping (health bits, GPS_RAW_INT, HIGHRES_IMU)
        self.last_imu = frame.imu
        if frame.gps is not None:
            self.last_gps = frame.gps
            self.last_gps_t_us = t_us
        if frame.baro is not None:
            self.last_baro = frame.baro
            self.last_baro_t_us = t_us
        if frame.mag is not None:
            self.last_mag = frame.mag
            self.last_mag_t_us = t_us
        # -- localizer
        if self.estimator is not None:
            self.estimator.update(frame)
        if self.truth_control and truth is not None:
            st = truth
            loc_ok = glob_ok = att_ok = conv = True
        else:
            st = self.estimator.state
            es = self.estimator.status
            loc_ok, glob_ok, att_ok, conv = es.local_position_valid, es.global_position_valid, es.attitude_valid, es.converged
        self.state = st
        self._truth = truth
        if voltage_v == voltage_v:
            self.battery.update(t_us, voltage_v, current_a, dt)
        pos, vel, q, rate = st.pos_ned_m, st.vel_ned_m_s, st.q_wxyz, st.rate_frd_rad_s
        yaw = quat_yaw(q)
        cmd = self.commander
        # -- offboard liveness (the shell refreshes offboard setpoints; loss on sim time, floor on wall time)
        # -- commander
        inp = Inputs(pos_ned_m=pos, vel_ned_m_s=vel, rate_frd_rad_s=rate, yaw_rad=yaw, thrust_norm=self.thrust_norm,
                     hover_thrust=self.p["MPC_THR_HOVER"], local_ok=loc_ok, global_ok=glob_ok, attitude_ok=att_ok,
                     estimator_converged=conv, sensors_ok=self.last_imu is not None, origin_lla=self.origin(),
                     battery_warning=self.battery.warning, gcs_link_lost=self.links.gcs_link_lost,
                     offboard_lost=self.offboard_lost, crashed=crashed, goto_active=self.nav.goto_active)
        cmd.update(t_us, inp, self.nav_out.land or self.thrust_norm < 0.2)
        for e in cmd.events.drain():
            self.events.texts.append(e)
        if cmd.mode != self._last_mode:
            self._last_mode = cmd.mode
            self.yaw_hold = yaw
            self.pos.reset()
        if not cmd.armed:
            self.rate.reset()
            self.pos.reset()
            self.thrust_norm = 0.0
            self.motors = tuple(0.0 for _ in self.geom.rotors)
            self.yaw_hold = yaw
            self._tick += 1
            return ActuatorOutputs(t_us, self.motors, False)
        # -- navigator + position control at the position rate
        landed = cmd.landed
        if self._tick % self.pos_div == 0:
            dtp = dt * self.pos_div
            mode = cmd.mode
            if mode == Mode.OFFBOARD:
                att = self._offboard_control(t_us, dtp, pos, vel, yaw)
            elif mode == Mode.POSCTL or mode == Mode.ALTCTL:
                att = self._posctl(t_us, dtp, pos, vel, yaw)
            else:
                out = self.nav.update(t_us, dtp, pos, vel, yaw, landed, cmd.home, self.origin())
                self.nav_out = out
                for text in out.texts:
                    self.events.add(t_us, 6, text)
                if out.reached:
                    self.reached_queue.extend(out.reached)
                if out.switch_to is not None:
                    cmd.enter_mode(out.switch_to, t_us)
                att = None
                if out.idle and landed:
                    att = ((1.0, 0.0, 0.0, 0.0), 0.0, True)
                else:
                    yaw_sp = out.yaw_sp if out.yaw_sp == out.yaw_sp else self.yaw_hold
                    att = self._position(dtp, pos, vel, out.pos_sp, out.vel_sp, out.acc_sp, yaw_sp, out.yaw_rate_sp)
            self._att_cmd = att
        att = self._att_cmd
        if att is None:
            att = ((1.0, 0.0, 0.0, 0.0), 0.0, True)
        q_sp, thrust, idle = att
        if idle:
            self.rate.reset()
            self.thrust_norm = 0.0
            self.motors = tuple(0.0 for _ in self.geom.rotors)
            self._tick += 1
            return ActuatorOutputs(t_us, self.motors, True)
        # -- attitude and rate control (every tick)
        if self._rate_override is not None:
            rate_sp = self._rate_override
        else:
            rate_sp = self.att.update(q, q_sp, 0.0)
        self.att_sp_q = q_sp
        self.rate_sp = rate_sp
        torque = self.rate.update(rate, rate_sp, dt, landed and cmd.mode != Mode.OFFBOARD, self.sat_pos, self.sat_neg)
        self.torque = torque
        alloc = self.mixer.allocate(torque[0], torque[1], torque[2], thrust)
        self.sat_pos = alloc.saturated_pos[:3]
        self.sat_neg = alloc.saturated_neg[:3]
        self.motors = alloc.motors
        self.thrust_norm = thrust
        self._tick += 1
        return ActuatorOutputs(t_us, self.motors, True)

    # ----------------------------------------------------------------- control helpers
    def _position(self, dt, pos, vel, pos_sp, vel_sp, acc_sp, yaw_sp, yaw_rate_sp=NAN):
        self._rate_override = None
        self.traj_sp = (pos_sp, vel_sp, acc_sp, yaw_sp)
        if yaw_rate_sp == yaw_rate_sp:
            self.yaw_hold = wrap_pi(self.yaw_hold + yaw_rate_sp * dt)
            yaw_sp = self.yaw_hold
        thr, _ = self.pos.update(pos, vel, pos_sp, vel_sp, acc_sp, dt)
        q_sp, mag = thrust_to_attitude(thr, yaw_sp)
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
        thrust = sp.thrust if sp.thrust == sp.thrust else self.p["MPC_THR_HOVER"]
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
        man = self.manual if (self.manual is not None and t_us - self.manual_t_us < 500_000) else (0.0, 0.0, 0.5, 0.0)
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
