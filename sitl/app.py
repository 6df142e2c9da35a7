"""``python -m sitl``: the vehicle process (shell).  Lockstep simulation + MAVLink endpoint in one thread.

Two clocks, named so nobody mixes them (architecture rule 3):

* ``sim.t_us`` -- vehicle time.  The simulation advances it; everything the vehicle does, and every
  timestamp it sends, is in it.  ``--speed S`` paces it at S times wall time (0 = as fast as possible).
* ``wall`` -- ``time.monotonic()``, used only for link liveness: heartbeats at 1 Hz, protocol answers
  serviced at least every few milliseconds of wall time, whatever the simulation is doing.

The loop: run control ticks until the simulation has caught up with ``speed * wall`` (or for at most
``SLICE_S`` of wall time), then service the sockets (receive, handle, send telemetry), then sleep in
``select`` until the next tick is due or a datagram arrives.
"""
from __future__ import annotations

import select
import signal
import sys
import time
from dataclasses import dataclass, field

from autopilot.estimation.factory import make_estimator
from autopilot.param_table import build_registry
from autopilot.shell.flight_logger import FlightLogger
from autopilot.shell.link_service import LinkService
from autopilot.shell.metadata_service import serve_metadata

from .app_batch import lean_batch
from .calibration_poser import CalibrationPoser
from .kernel_warm_up import EkfKernelWarmUp, SimKernelPrecompile
from .lockstep import SimConfig, Simulation
from .vehicle import Vehicle, make_stack

SLICE_S = 0.004          # longest stretch of simulation between two socket services (wall s)
BEHIND_MAX_S = 0.1       # most the simulation may lag speed * wall before the pacing re-anchors (wall s) ...
BEHIND_MAX_SIM_S = 0.25  # ... and (sim s): the longest catch-up burst a ground station can see


@dataclass
class AppConfig:
    sim: SimConfig
    speed: float = 1.0
    instance: int = 0
    truth_control: bool = False
    log_dir: str | None = None
    bind_host: str = "127.0.0.1"
    remote_host: str = "127.0.0.1"
    world: object = None
    param_overrides: dict = field(default_factory=dict)
    duration_s: float | None = None
    quiet: bool = False
    zenoh: object = None
    estimator: str = "ekf"              # "ekf" (in process) or "external" (the localizer process, via the bus)
    localizer_lag_ms: float = 60.0      # external: the sim waits (bounded) while the estimate is older; 0 = never
    signing: object = None              # autopilot.shell.signing_service.SigningConfig, None = signing off
    gcs_target: tuple | None = None     # (host, port) the GCS link sends to; None = (remote_host, 14550)
    api_target: tuple | None = None     # (host, port) the API link sends to; None = (remote_host, 14540+N)
    insecure_host: str | None = None    # non-loopback bind without signing (--insecure): warned each minute
    ftp_root: str | None = None         # MAVLink FTP root; None = log_dir, else a temporary directory
    faults: list = field(default_factory=list)   # sitl.faults.ScheduledFault: motor faults of the plant (--fail)


class VehicleApp:
    _serviced = False                # the links have been serviced once (see service: the kernels' preload)

    def __init__(self, cfg: AppConfig):
        self.cfg = cfg
        n = cfg.instance
        self.sysid = n + 1
        params = build_registry(cfg.param_overrides, with_logger=cfg.log_dir is not None)
        params.set("MAV_SYS_ID", self.sysid)
        self.params = params
        if cfg.estimator == "external" and cfg.zenoh is None:
            raise ValueError("--estimator external needs the zenoh bus")
        # with --estimator external --truth-control the external estimate is fed and reported, but flown on truth
        self.sim_precompile = SimKernelPrecompile(cfg.sim)   # cold numba cache: two of its kernels in a child
        self.sim = Simulation(cfg.sim, world=cfg.world)
        est = make_estimator(cfg.estimator, params, truth_control=cfg.truth_control)
        self.kernel_warm_up = EkfKernelWarmUp(est)    # cold numba cache: the stack's kernels compile beside the flight
        stack = make_stack(self.sim, params, estimator=est, truth_control=cfg.truth_control)
        self.vehicle_core = Vehicle(self.sim, stack, truth_control=cfg.truth_control)
        self.vehicle_core.schedule_faults(cfg.faults)
        self._faults_seen = 0
        self.net = LinkService(stack, params, n, self.sim.af.mav_type, bind_host=cfg.bind_host,
                               remote_host=cfg.remote_host, log_dir=cfg.log_dir, label="sitl", signing=cfg.signing,
                               gcs_target=cfg.gcs_target, api_target=cfg.api_target, insecure_host=cfg.insecure_host,
                               ftp_root=cfg.ftp_root)
        self.net.log = self.log
        self.vehicle = self.net.vehicle
        self.vehicle.failure_hook = self.sim.sensors.inject
        self.vehicle.motor_failure_hook = self.inject_motor_failure
        # parameter metadata for QGC over MAVLink FTP (None, and COMPONENT_METADATA unsupported, without FTP)
        self.metadata = serve_metadata(self.vehicle, params, ftp_port=self.net.files, model_name=self.sim.af.name)
        self.poser = CalibrationPoser()      # turns the vehicle to the side a calibration asks for
        # ULog (--log-dir): one log per arming (SDLOG_MODE), every STATUSTEXT a logged message
        self.flight_log = None
        if cfg.log_dir is not None:
            self.flight_log = FlightLogger(cfg.log_dir, params, (self.sim.af.mav_type, self.sysid, 1),
                                           truth_origin_lla=cfg.sim.home_lla, hw="SITL", log=self.log)
            self.net.text_hook = self.flight_log.text
            self.flight_log.boot(self.sim.t_us)
        self.running = True
        self._events_seen = 0
        self.bus = cfg.zenoh
        self._bus_step_us = self.bus.rates.finest_period_us() if self.bus is not None else 0
        self.ext = est if cfg.estimator == "external" else None
        if self.bus is not None:
            self.bus.bind(link=self.vehicle, send=self.net.send, log=self.log, estimator=self.ext)
        if self.ext is not None:
            self.bus.subscribe_localizer()
        self.ext_waits = 0                # times the sim waited for the external localizer
        self.ext_wait_s = 0.0             # wall seconds spent waiting
        self._wait_since = None
        self._wait_gave_up = False
        self.pace_slips = 0               # episodes of the loop falling behind --speed (pacing re-anchored)
        self.pace_lost_s = 0.0            # wall seconds the simulation did not catch up on (slowed down)
        self._behind = False

    def inject_motor_failure(self, motor: int, kind: str, fraction: float) -> bool:
        """MAV_CMD_INJECT_FAILURE for a motor: break (or repair) the simulated rotor, not the flight stack.

        Parameters
        ----------
        motor : int
            Motor number 1..n, 0 = every motor.
        kind : str
            ``"ok"``, ``"off"``, ``"stuck"`` or ``"partial"`` (a :class:`sitl.faults.FaultKind` value).
        fraction : float
            Thrust fraction of a partial failure, 0..1.

        Returns
        -------
        bool
            False if the airframe has no such motor.
        """
        from .faults import faults_for_command
        faults = faults_for_command(self.sim.af.n_rotors, motor, kind, fraction)
        if faults is None:
            return False
        for f in faults:
            self.sim.set_motor_fault(f)
        self.log(f"failure injection: {'all motors' if motor == 0 else f'motor {motor}'} {kind}")
        return True

    def log(self, text: str) -> None:
        if not self.cfg.quiet:
            print(f"[sitl{self.cfg.instance} t={self.sim.t_us / 1e6:8.2f}] {text}", file=sys.stderr, flush=True)

    def service(self, wall: float) -> None:
        self.net.service(self.sim.t_us, wall)
        kw = self.kernel_warm_up
        if kw.preload_pending:                       # after the first service (its datagrams are out)
            if self._serviced:
                kw.preload()
            self._serviced = True
        if kw.pending:
            self.kernel_warm_up.poll()
            if self.kernel_warm_up.switched:
                self.log(f"{', '.join(self.kernel_warm_up.families)} kernels compiled (numba cache written): switched to them")
        if self.net.take_reboot_request():
            self.reboot()

    def reboot(self) -> None:
        """MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN: a fresh flight stack (and onboard estimator) on the same
        parameters, links and stored mission; the simulation keeps running."""
        cfg = self.cfg
        est = self.ext if self.ext is not None else make_estimator(cfg.estimator, self.params,
                                                                   truth_control=cfg.truth_control)
        stack = make_stack(self.sim, self.params, estimator=est, truth_control=cfg.truth_control)
        self.vehicle_core.stack = stack
        self.vehicle_core.status = stack.status
        self.net.rebind(stack)
        self.log("reboot: flight stack restarted (parameters kept)")

    # ----------------------------------------------------------------- main loop
    def run(self) -> int:
        cfg = self.cfg
        speed = cfg.speed
        period_us = self.sim.control_period_us
        wall0 = time.monotonic()
        sim0 = self.sim.t_us
        socks = self.net.sockets()
        self.log(f"vehicle {self.sysid} ({self.sim.af.name}) up: {self.net.describe()}, speed {speed:g}")
        next_service = 0.0
        lag_max_us = min(BEHIND_MAX_S * speed, BEHIND_MAX_SIM_S) * 1e6
        # looked up once per run (none of them changes while it runs; a reboot keeps vehicle_core and vehicle)
        sim, poser, ext, bus, flight_log = self.sim, self.poser, self.ext, self.bus, self.flight_log
        tick, on_status, monotonic = self.vehicle_core.tick, self.vehicle.on_status, time.monotonic
        lean = speed <= 0 and ext is None and bus is None and flight_log is None and not self._bus_step_us
        if self.bus is None:
            self.vehicle.truth_provider = self.sim.ground_truth     # computed when a message needs it
        while self.running:
            wall = time.monotonic()
            if cfg.duration_s is not None and self.sim.t_us >= cfg.duration_s * 1e6:
                break
            target_us = sim0 + int((wall - wall0) * speed * 1e6) if speed > 0 else None
            if target_us is not None and target_us - self.sim.t_us > lag_max_us:
                wall0 = self._slow_down(wall, wall0, sim0, target_us, lag_max_us)
                target_us = sim0 + int((wall - wall0) * speed * 1e6)
            elif target_us is not None and target_us - self.sim.t_us < 0.5 * lag_max_us:
                self._behind = False
            slice_end = wall + SLICE_S
            # with a bus, a batch spans at most its finest period of sim time: publish() runs once per batch, and
            # a loaded machine's coarser batches dropped the 50 Hz streams to ~30 Hz of simulation time
            batch_end_us = self.sim.t_us + self._bus_step_us if self._bus_step_us else None
            ran = 0
            waiting = False
            if lean:                            # --speed 0, no localizer, bus or ULog: the same steps, fewer checks
                ran = lean_batch(self, sim, poser, tick, on_status, monotonic, slice_end)
            while not lean and self.running:
                if target_us is not None and sim.t_us + period_us > target_us:
                    break
                if ext is not None and self._wait_for_localizer():
                    waiting = True
                    break
                status = tick()
                on_status(status)
                if status.calibration is not None or poser.target is not None or sim.cal_pose is not None:
                    poser.update(sim, status)
                if flight_log is not None:
                    flight_log.step(status, sim.truth_state)
                if bus is not None:
                    bus.record_sensors(self.vehicle_core.frame)
                ran += 1
                if batch_end_us is not None and sim.t_us >= batch_end_us:
                    break
                if ran % 4 == 0 and monotonic() > slice_end:
                    break
            self._after_ticks()
            wall = time.monotonic()
            if wall >= next_service or (ran == 0 and not waiting):
                self.service(wall)
                next_service = wall + 0.002
            if waiting:
                # the sim holds its clock for the localizer: re-anchor the pacing (no catch-up burst later)
                if speed > 0:
                    wall0 = time.monotonic() - (self.sim.t_us - sim0) / 1e6 / speed
                try:
                    r, _, _ = select.select(socks, [], [], 0.0005)
                except InterruptedError:
                    r = []
                if r:
                    self.service(time.monotonic())
                continue
            if target_us is not None:
                # sleep until the next tick is due, or a datagram arrives
                due_wall = wall0 + (self.sim.t_us + period_us - sim0) / 1e6 / speed
                timeout = max(0.0, min(due_wall - time.monotonic(), 0.02))
                if timeout > 0:
                    try:
                        r, _, _ = select.select(socks, [], [], timeout)
                    except InterruptedError:
                        r = []
                    if r:
                        self.service(time.monotonic())
        self.close()
        return 0

    def _slow_down(self, wall: float, wall0: float, sim0: int, target_us: int, lag_max_us: float) -> float:
        """The loop fell more than ``lag_max_us`` behind ``speed * wall`` (the process did not get the CPU).

        Simulated time slows down instead of catching up later in a burst (which a ground station would
        see as a time warp: its wall-clock streams, setpoints and heartbeats thinned out in sim time).

        Parameters
        ----------
        wall : float
            Now, monotonic wall clock, s.
        wall0 : float
            Current pacing anchor, monotonic wall clock, s (sim time ``sim0`` is due at ``wall0``).
        sim0 : int
            Sim time of the anchor, us.
        target_us : int
            Sim time the pacing asks for now, us.
        lag_max_us : float
            The most the simulation may lag its schedule, sim us (BEHIND_MAX_S of wall time, at most
            BEHIND_MAX_SIM_S).

        Returns
        -------
        float
            The new anchor, monotonic wall clock, s: the simulation is then ``lag_max_us`` behind.
        """
        speed = self.cfg.speed
        if not self._behind:
            self._behind = True
            self.pace_slips += 1
        self.pace_lost_s += (target_us - self.sim.t_us - lag_max_us) / 1e6 / speed
        return wall - (self.sim.t_us + lag_max_us - sim0) / 1e6 / speed

    # lockstep with the external localizer (bounded): wait while its newest estimate is older than
    # localizer_lag_ms of sim time, as long as it is alive (an estimate within LOC_ALIVE_S of wall time)
    # and for at most LOC_WAIT_MAX_S per episode; then run on and let the estimate time out (failsafe).
    LOC_ALIVE_S = 0.5
    LOC_WAIT_MAX_S = 0.5

    def _wait_for_localizer(self) -> bool:
        ext, lag_ms = self.ext, self.cfg.localizer_lag_ms
        if lag_ms <= 0 or ext.received_sample_us is None:
            return False
        lag = self.sim.t_us - ext.received_sample_us
        now = time.monotonic()
        if lag <= lag_ms * 1e3:
            if self._wait_since is not None:
                self.ext_wait_s += now - self._wait_since
            self._wait_since = None
            self._wait_gave_up = False
            return False
        if self._wait_gave_up or ext.last_rx_wall is None or now - ext.last_rx_wall > self.LOC_ALIVE_S:
            return False
        if self._wait_since is None:
            self._wait_since = now
            self.ext_waits += 1
        elif now - self._wait_since > self.LOC_WAIT_MAX_S:
            self.ext_wait_s += now - self._wait_since
            self._wait_since = None
            self._wait_gave_up = True
            self.log(f"external localizer {lag / 1e3:.0f} ms behind for {self.LOC_WAIT_MAX_S:g} s: not waiting")
            return False
        return True

    def _after_ticks(self) -> None:
        sim = self.sim
        if self.bus is not None:       # (without a bus the link asks sim.ground_truth when it builds a message)
            truth = self.vehicle.truth = sim.ground_truth()
        if len(sim.events) > self._events_seen:
            for e in sim.events[self._events_seen:]:
                self.log(e)
                self.net.statustext(2, e, time.monotonic())
            self._events_seen = len(sim.events)
        if len(sim.fault_events) > self._faults_seen:
            for e in sim.fault_events[self._faults_seen:]:
                self.log(e)                         # the simulator's own log: the flight stack must detect it
            self._faults_seen = len(sim.fault_events)
        if self.ext is not None and self.ext.events.texts:
            for e in self.ext.events.drain():       # the external estimate's own events -> log + STATUSTEXT
                self.log(e.text)
                self.net.statustext(e.severity, e.text, time.monotonic())
        if self.bus is not None:
            self.bus.publish(sim.t_us, self.vehicle_core.status, truth)

    def close(self) -> None:
        self.kernel_warm_up.stop()
        self.sim_precompile.stop()
        if self.ext is not None:
            self.log(f"{self.ext.summary()}; sim waited {self.ext_waits}x, {self.ext_wait_s:.2f} s wall")
        if self.pace_slips:
            self.log(f"fell behind --speed {self.pace_slips}x; simulated time slowed by {self.pace_lost_s:.2f} s wall")
        if self.flight_log is not None:
            self.flight_log.close()
        self.net.close()
        if self.bus is not None:
            self.bus.close()
        self.log("stopped")


def install_signal_handlers(app: VehicleApp) -> None:
    def stop(signum, frame):
        app.running = False
    signal.signal(signal.SIGINT, stop)
    signal.signal(signal.SIGTERM, stop)
