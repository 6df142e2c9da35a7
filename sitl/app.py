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

import math
import os
import select
import signal
import sys
import time
from dataclasses import dataclass, field

from autopilot.flight_stack import FlightStack
from autopilot.mavlink.codec import Codec
from autopilot.mavlink.vehicle_link import MavlinkVehicle
from autopilot.modes.modes import Mode
from autopilot.params import build_registry
from autopilot.shell.endpoint import TlogWriter, UdpLink

from .lockstep import SimConfig, Simulation
from .vehicle import estimator_factory

SLICE_S = 0.004          # longest stretch of simulation between two socket services (wall s)
OFFBOARD_WALL_FLOOR_S = 0.3
DLL_WALL_FLOOR_S = 1.2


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


class VehicleApp:
    def __init__(self, cfg: AppConfig):
        self.cfg = cfg
        n = cfg.instance
        self.sysid = n + 1
        params = build_registry(cfg.param_overrides)
        params.set("MAV_SYS_ID", self.sysid)
        self.params = params
        est_cls = None if cfg.truth_control else estimator_factory("ekf")

        def factory(sim: Simulation) -> FlightStack:
            est = est_cls(params) if est_cls is not None else None
            st = FlightStack(sim.af.geometry(), params, est, truth_control=cfg.truth_control)
            st.origin_truth = sim.cfg.home_lla
            return st

        self.sim = Simulation(cfg.sim, factory, world=cfg.world)
        self.stack = self.sim.stack
        self.vehicle = MavlinkVehicle(self.stack, params, self.sysid, 1, self.sim.af.mav_type)
        self.vehicle.failure_hook = self.sim.sensors.inject
        self.codec = Codec(self.sysid, 1)
        self.links = {
            "gcs": UdpLink("gcs", (cfg.bind_host, 18570 + n), (cfg.remote_host, 14550)),
            "api": UdpLink("api", (cfg.bind_host, 14580 + n), (cfg.remote_host, 14540 + n)),
        }
        self.tlog = None
        if cfg.log_dir:
            os.makedirs(cfg.log_dir, exist_ok=True)
            stamp = time.strftime("%Y-%m-%d_%H-%M-%S")
            self.tlog_path = os.path.join(cfg.log_dir, f"sitl{n}_{stamp}.tlog")
            self.tlog = TlogWriter(self.tlog_path)
        self.running = True
        self.rx_messages = 0
        self._events_seen = 0
        self.bus = cfg.zenoh

    # ----------------------------------------------------------------- sockets
    def send(self, outs, wall: float) -> None:
        for o in outs:
            try:
                frame = self.codec.encode(o.msg)
            except Exception:
                continue
            if self.tlog is not None:
                self.tlog.write(frame)
            peer = o.peer
            if peer is None:
                for link in self.links.values():
                    for addr in link.targets(wall):
                        link.send(frame, addr)
            elif isinstance(peer, str):
                link = self.links[peer]
                for addr in link.targets(wall):
                    link.send(frame, addr)
            else:
                name, addr = peer
                self.links[name].send(frame, addr)

    def service(self, wall: float) -> None:
        v = self.vehicle
        t_us = self.sim.t_us
        for name, link in self.links.items():
            for addr, msg, _raw in link.receive(wall):
                self.rx_messages += 1
                if self.tlog is not None:
                    try:
                        self.tlog.write(bytes(msg.get_msgbuf()))
                    except Exception:
                        pass
                try:
                    outs = v.handle(msg, t_us, wall, (name, addr), name)
                except Exception as e:     # never let one message take the receive loop down
                    self.log(f"error handling {msg.get_type()}: {type(e).__name__}: {e}")
                    continue
                if outs:
                    self.send(outs, wall)
        # link liveness for the commander (sim time, with a wall-time floor)
        self.update_liveness(wall)
        self.send(v.poll(self.sim.t_us, wall), wall)

    def update_liveness(self, wall: float) -> None:
        v, st, p = self.vehicle, self.stack, self.params
        t_us = self.sim.t_us
        of_t = p["COM_OF_LOSS_T"]
        st.offboard_lost = (t_us - v.offboard_rx_sim_us > of_t * 1e6) and (wall - v.offboard_rx_wall > OFFBOARD_WALL_FLOOR_S)
        if v.gcs_heartbeat_wall is None:
            st.links.gcs_link_lost = False
        else:
            dl = p["COM_DL_LOSS_T"]
            st.links.gcs_link_lost = (t_us - v.gcs_heartbeat_sim_us > dl * 1e6) and (wall - v.gcs_heartbeat_wall > DLL_WALL_FLOOR_S)

    def log(self, text: str) -> None:
        if not self.cfg.quiet:
            print(f"[sitl{self.cfg.instance} t={self.sim.t_us / 1e6:8.2f}] {text}", file=sys.stderr, flush=True)

    # ----------------------------------------------------------------- main loop
    def run(self) -> int:
        cfg = self.cfg
        speed = cfg.speed
        period_us = self.sim.control_period_us
        wall0 = time.monotonic()
        sim0 = self.sim.t_us
        socks = [l.sock for l in self.links.values()]
        self.log(f"vehicle {self.sysid} ({self.sim.af.name}) up: GCS udp {cfg.bind_host}:{18570 + cfg.instance} -> "
                 f"{cfg.remote_host}:14550, API udp {cfg.bind_host}:{14580 + cfg.instance} -> "
                 f"{cfg.remote_host}:{14540 + cfg.instance}, speed {speed:g}"
                 + (f", tlog {self.tlog_path}" if self.tlog else ""))
        next_service = 0.0
        while self.running:
            wall = time.monotonic()
            if cfg.duration_s is not None and self.sim.t_us >= cfg.duration_s * 1e6:
                break
            # how far may the simulation go?
            if speed > 0:
                target_us = sim0 + int((wall - wall0) * speed * 1e6)
            else:
                target_us = None
            slice_end = wall + SLICE_S
            ran = 0
            while self.running:
                if target_us is not None and self.sim.t_us + period_us > target_us:
                    break
                self.sim.control_tick()
                ran += 1
                if ran % 4 == 0 and time.monotonic() > slice_end:
                    break
            self._after_ticks()
            wall = time.monotonic()
            if wall >= next_service or ran == 0:
                self.service(wall)
                next_service = wall + 0.002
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

    def _after_ticks(self) -> None:
        sim = self.sim
        self.vehicle.truth = sim.ground_truth() if True else None
        if len(sim.events) > self._events_seen:
            for e in sim.events[self._events_seen:]:
                self.log(e)
                self.send([self.vehicle.statustext(2, e[:50])], time.monotonic())
            self._events_seen = len(sim.events)
        if self.bus is not None:
            self.bus.publish(self)

    def close(self) -> None:
        for l in self.links.values():
            l.close()
        if self.tlog is not None:
            self.tlog.close()
        if self.bus is not None:
            self.bus.close()
        self.log("stopped")


def install_signal_handlers(app: VehicleApp) -> None:
    def stop(signum, frame):
        app.running = False
    signal.signal(signal.SIGINT, stop)
    signal.signal(signal.SIGTERM, stop)
