"""One rehearsal run, in process: the simulator and the flight stack in lockstep, the mission uploaded over MAVLink.

:func:`fly_run` is what a Dask worker executes.  It composes :func:`sitl.vehicle.make_vehicle` (the one
lockstep composition) with the vehicle's MAVLink endpoint :class:`~autopilot.mavlink.vehicle_link.MavlinkVehicle`
(no sockets): a :class:`GroundLink` packs each ground-station message to MAVLink 2 bytes, the vehicle side parses
them and answers through the same sans-I/O mission and command protocol code a UDP upload goes through, and the
answers are packed and parsed back.  The run: wait until the vehicle is ready to arm, MISSION_COUNT /
MISSION_REQUEST_INT / MISSION_ITEM_INT / MISSION_ACK, COMMAND_LONG arm, COMMAND_LONG MISSION_START, then tick until
it lands and disarms, crashes, or runs out of time.  It is judged on the simulator's true state
(:func:`~gcs_scripts.rehearsal.record.judge_track`).  Nothing here reads a clock except ``wall_s`` (reporting).
"""
from __future__ import annotations

import math
import time

import numpy as np
from pymavlink.dialects.v20 import common as M

from autopilot.mav_enums import MissionState
from autopilot.mavlink.codec import Codec, Parser
from autopilot.mavlink.vehicle_link import MavlinkVehicle
from autopilot.modes.mode_table import Mode
from autopilot.param_table import build_registry
from sitl import faults
from sitl.environment import WindConfig
from sitl.lockstep import SimConfig
from sitl.vehicle import make_vehicle

from .conditions import FaultKind, RunSpec
from .mission import RehearsalMission
from .record import Outcome, RunRecord, judge_track

__all__ = ["GroundLink", "fly_run", "RunError", "BOOT_LIMIT_S", "AFTER_FAILSAFE_S", "TRACK_EVERY_TICKS"]

GCS_ID = (245, 190)            # MAVSDK's ground-station identity
PEER = ("rehearsal", ("127.0.0.1", 0))   # opaque return address (no socket)
BOOT_LIMIT_S = 60.0            # vehicle seconds allowed to become ready to arm
AFTER_FAILSAFE_S = 60.0        # vehicle seconds flown on after a failsafe or a mode change (to see how it ends)
TRACK_EVERY_TICKS = 25         # the plotted track: one sample per 25 ticks (10 Hz)
AFTER_DISARM_US = 10_000_000   # a vehicle disarmed in the air is followed down for at most 10 s


class RunError(RuntimeError):
    """The run could not be flown (upload refused, never ready to arm, arming denied): outcome ``error``."""


class GroundLink:
    """A ground station wired to an in-process :class:`MavlinkVehicle` through MAVLink 2 bytes.

    Parameters
    ----------
    vehicle_link : MavlinkVehicle
        The vehicle's MAVLink endpoint.
    sysid, compid : int
        The vehicle's identity (target of our messages).
    """

    def __init__(self, vehicle_link: MavlinkVehicle, sysid: int = 1, compid: int = 1):
        self.v = vehicle_link
        self.target = (sysid, compid)
        self._gcs = Codec(*GCS_ID)
        self._air = Codec(sysid, compid)
        self._rx_vehicle = Parser()
        self._rx_ground = Parser()

    def send(self, t_us: int, name: str, *args) -> list:
        """Send one message at vehicle time ``t_us`` (us); returns the vehicle's decoded replies.

        Parameters
        ----------
        t_us : int
            Vehicle time, us (the wall time handed on is the same, in s).
        name : str
            Message name (``"mission_count"``).
        *args
            The message's fields after nothing (``<name>_encode`` arguments, MAVLink order and units).

        Returns
        -------
        list of pymavlink messages
        """
        replies = []
        for msg in self._rx_vehicle.feed(self._gcs.pack(name, *args)):
            for out in self.v.handle(msg, t_us, t_us * 1e-6, PEER, "api"):
                replies += self._rx_ground.feed(self._air.encode(out.msg))
        return replies

    def upload(self, t_us: int, items) -> None:
        """Upload a plan with the mission protocol (count, then each requested item, until the ACK).

        Parameters
        ----------
        t_us : int
            Vehicle time, us.
        items : sequence of WireItem
            The plan.

        Raises
        ------
        RunError
            The vehicle refused the plan (its MAV_MISSION_RESULT) or the exchange stalled.
        """
        ts, tc = self.target
        replies = self.send(t_us, "mission_count", ts, tc, len(items), 0)
        for _ in range(3 * len(items) + 3):
            req = [m for m in replies if m.get_type() in ("MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK")]
            if not req:
                break
            m = req[-1]
            if m.get_type() == "MISSION_ACK":
                if m.type != M.MAV_MISSION_ACCEPTED:
                    raise RunError(f"mission upload refused: MAV_MISSION_RESULT {m.type}")
                return
            w = items[m.seq]
            replies = self.send(t_us, "mission_item_int", ts, tc, m.seq, w.frame, w.command, w.current,
                                w.autocontinue, w.param1, w.param2, w.param3, w.param4, w.x, w.y, w.z, 0)
        raise RunError("mission upload stalled (no MISSION_ACK)")

    def command(self, t_us: int, command: int, *params) -> tuple[int, str]:
        """COMMAND_LONG; returns (MAV_RESULT, the STATUSTEXT that came with it or '').

        Parameters
        ----------
        t_us : int
            Vehicle time, us.
        command : int
            MAV_CMD.
        *params : float
            param1..param7 (missing ones 0).

        Returns
        -------
        tuple of (int, str)
        """
        ts, tc = self.target
        p = (list(params) + [0.0] * 7)[:7]
        replies = self.send(t_us, "command_long", ts, tc, command, 0, *p)
        acks = [m for m in replies if m.get_type() == "COMMAND_ACK" and m.command == command]
        text = " ".join(m.text for m in replies if m.get_type() == "STATUSTEXT")
        return (acks[0].result if acks else -1), text


def _make(mission: RehearsalMission, spec: RunSpec):
    c = spec.conditions
    params = build_registry()
    for name, value in c.params:
        params.set(name, value)
    sx, sy, _ = mission.spawn_enu
    wind = WindConfig(spec.wind_ned_m_s, spec.gust_std_m_s, spec.gust_tau_s)
    cfg = SimConfig(airframe=c.airframe, home_lla=tuple(mission.origin_lla), seed=spec.sim_seed,
                    sensor_preset=c.sensors, wind=wind, spawn_ned_m=(sy, sx, 0.0),
                    vehicle_radius_m=c.vehicle_radius_m)
    veh = make_vehicle(cfg, params, truth_control=c.truth_control, world=mission.world)
    link = MavlinkVehicle(veh.stack, params, 1, 1, veh.sim.af.mav_type)
    return veh, GroundLink(link)


def _schedule_fault(veh, spec: RunSpec, t_start_us: int) -> None:
    """Schedule the run's motor failure on the plant (:mod:`sitl.faults`), ``after_start_s`` after MissionStart."""
    if spec.fault is None:
        return
    n = veh.sim.af.n_rotors
    if not 1 <= spec.fault.motor <= n:
        raise RunError(f"--fail motor {spec.fault.motor}: the airframe has motors 1..{n}")
    kind = faults.FaultKind[spec.fault.kind.name]
    value = spec.fault.value if spec.fault.kind is FaultKind.PARTIAL else 1.0
    t_us = t_start_us + int(round(spec.fault.after_start_s * 1e6))
    veh.schedule_faults([faults.ScheduledFault(t_us, faults.MotorFault(spec.fault.motor - 1, kind, value))])


def _boot(veh, gnd: GroundLink, mission: RehearsalMission) -> None:
    """Tick until ready to arm, upload, arm, start the mission (COMMAND_LONG)."""
    limit_us = int(BOOT_LIMIT_S * 1e6)
    while True:
        veh.run_for(0.5)
        st = veh.status
        if st.prearm_ok and st.home is not None:
            break
        if veh.t_us >= limit_us:
            raise RunError(f"not ready to arm after {BOOT_LIMIT_S:g} s: {st.prearm_reason or 'no home'}")
    gnd.upload(veh.t_us, mission.items)
    r, text = gnd.command(veh.t_us, M.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)
    if r != M.MAV_RESULT_ACCEPTED:
        raise RunError(f"arming denied (MAV_RESULT {r}) {text}".strip())
    r, text = gnd.command(veh.t_us, M.MAV_CMD_MISSION_START, 0.0, 0.0)
    if r != M.MAV_RESULT_ACCEPTED:
        raise RunError(f"MISSION_START refused (MAV_RESULT {r}) {text}".strip())


def fly_run(mission: RehearsalMission, spec: RunSpec) -> RunRecord:
    """Fly one run of the campaign and judge it on the true state.

    Parameters
    ----------
    mission : RehearsalMission
        The mission (wire items, spawn, world, polyline).
    spec : RunSpec
        Wind, gusts, simulator seed, failure and time limit of this run.

    Returns
    -------
    RunRecord
        COMPLETED / CRASHED / FAILSAFE with the measures; a :class:`RunError` raised inside becomes ERROR
        with its text (an unexpected exception propagates: the campaign marks the run ERROR).
    """
    wall0, cpu0 = time.perf_counter(), time.thread_time()
    rec = RunRecord(spec.seed, Outcome.ERROR,
                    wind=f"{spec.wind_speed_m_s:.1f} m/s from {spec.wind_from_deg:.0f} deg, gusts "
                         f"{spec.gust_std_m_s:.1f} m/s",
                    fault=spec.fault.describe() if spec.fault else "")
    veh, gnd = _make(mission, spec)
    try:
        _boot(veh, gnd, mission)
        _schedule_fault(veh, spec, veh.t_us)
    except RunError as e:
        rec.reason = str(e)
    else:
        _fly(veh, mission, spec, rec)
    rec.sim_time_s, rec.wall_s, rec.cpu_s = veh.t_us * 1e-6, time.perf_counter() - wall0, time.thread_time() - cpu0
    return rec


def _fly(veh, mission: RehearsalMission, spec: RunSpec, rec: RunRecord) -> None:
    """The flight loop: tick, record the truth, watch crash / failsafe / mission end (fills ``rec``)."""
    sim = veh.sim
    dt_s = sim.control_period_us * 1e-6
    end_us = veh.t_us + int(spec.time_limit_s * 1e6)
    track, ground = [], []
    energy_j = 0.0
    complete = landed = False
    t_lift = t_touch = t_ground = None       # t_ground: start of the current ground contact after liftoff
    while sim.t_us < end_us:
        st = veh.tick()
        x = sim.x
        track.append((x[1], x[0], -x[2]))
        ground.append(sim.on_ground)
        energy_j += sim.voltage_v * sim.current_a * dt_s
        if t_lift is None and not sim.on_ground:
            t_lift = sim.t_us
        if not sim.on_ground:
            t_ground = None
        elif t_lift is not None and t_ground is None:
            t_ground = sim.t_us
        if sim.crashed:
            break
        complete = complete or st.nav.mission_state == MissionState.COMPLETE
        why = ""
        if st.failsafe:
            why = f"failsafe: {getattr(st.failsafe, 'value', st.failsafe)}"
        elif st.mode != Mode.MISSION and not complete:
            why = f"mode changed to {st.mode.name}"
        if why and not rec.reason:
            rec.reason = why
            end_us = min(end_us, sim.t_us + int(AFTER_FAILSAFE_S * 1e6))
        if t_lift is not None and not st.armed:
            if sim.on_ground or t_touch is not None and sim.t_us - t_touch > AFTER_DISARM_US:
                landed = sim.on_ground      # touchdown: the ground contact began (the disarm may come later)
                t_touch = (t_ground or sim.t_us) if landed else t_touch
                rec.disarm_delay_s = (sim.t_us - t_touch) * 1e-6 if landed else math.nan
                break
            if t_touch is None:             # disarmed in the air: follow it down (an impact is a crash)
                t_touch = sim.t_us
                rec.reason = rec.reason or "disarmed in the air"
        if complete and mission.land_enu is None and not rec.reason:
            break
    _judge(veh, mission, spec, rec, np.asarray(track, float).reshape(-1, 3), ~np.asarray(ground, bool),
           complete, landed, t_lift, t_touch)
    rec.energy_wh = energy_j / 3600.0


def _judge(veh, mission, spec, rec: RunRecord, T, air, complete: bool, landed: bool, t_lift, t_touch) -> None:
    """Measures and outcome of a flown run, on the true track ``T`` (world ENU, every tick)."""
    sim = veh.sim
    clr, xt, land = judge_track(T, air, mission.world, mission.polyline_enu, mission.land_enu, landed)
    rec.min_clearance_m, rec.max_cross_track_m, rec.landing_error_m = clr, xt, land
    rec.flight_time_s = ((t_touch or sim.t_us) - t_lift) * 1e-6 if t_lift is not None else 0.0
    rec.track_enu = T[::TRACK_EVERY_TICKS].astype(np.float32)
    if sim.crashed:
        rec.outcome, rec.reason = Outcome.CRASHED, sim.crash_reason
    elif complete and not rec.reason and (landed or mission.land_enu is None):
        rec.outcome = Outcome.COMPLETED
    else:
        rec.outcome = Outcome.FAILSAFE
        if not rec.reason:
            nav = veh.status.nav
            rec.reason = ("disarmed before the mission's end" if landed else
                          f"time limit {spec.time_limit_s:g} s reached (item {nav.mission_cur}/{nav.mission_count})")
