"""``python -m sitl --hitl serial:PATH:BAUD | udp:HOST:PORT``: the simulator for a real flight controller (HITL).

PX4's hardware-in-the-loop mode (``SYS_HITL=1`` on the board): the flight controller runs on its own clock and
the simulator is **free-running at real time**, with no lockstep:

* The simulator paces itself with the wall clock: one control period (4 ms) of physics per 4 ms of wall time.
  When it falls more than ``MAX_LAG_S`` behind (a loaded machine) it re-anchors instead of bursting.
* Out, at PX4's HITL rates (jMAVSim / Gazebo HITL with ``-r 250``): ``HIL_SENSOR`` every control period
  (250 Hz: IMU always, mag / baro with their ``fields_updated`` bits when sampled), ``HIL_GPS`` when the receiver
  delivers a fix (the sensor model's rate), ``HIL_STATE_QUATERNION`` (ground truth) at ``TRUTH_HZ`` (50 Hz),
  ``BATTERY_STATUS`` at 10 Hz and ``STATUSTEXT`` on a crash.  At 921600 baud this is about 25 % of the line.
* In: ``HIL_ACTUATOR_CONTROLS`` whenever they arrive (rotors ``controls[0..n-1]`` in [0, 1], armed with
  ``MAV_MODE_FLAG_SAFETY_ARMED``; the lockstep flag is ignored).  The last actuators are held.
* The world waits (frozen, nothing sent) until the flight controller's first message (a HEARTBEAT: a PX4 board
  streams them on its HITL port); from then on it runs.
* A link that drops (serial unplugged, UDP or serial silence for ``LINK_TIMEOUT_S``): one line
  ``flight controller link lost`` (no message for ``LINK_TIMEOUT_S``); the last actuators are held for
  ``ACTUATOR_HOLD_S`` after the last message and then the rotors are stopped (as ESCs stop without a signal);
  a lost serial port is re-opened every ``REOPEN_S``.  When messages
  arrive again: one line ``flight controller link back``, and the new actuators apply.
"""
from __future__ import annotations

import math
import select
import signal
import sys
import time

from autopilot.mavlink.codec import Codec, Parser
from autopilot.shell.hil_transport import REOPEN_S, LinkDown, LinkWatch, open_link
from pymavlink.dialects.v20 import common as mavlink

from .faults import FaultSchedule
from .hil_messages import SimMessages
from .lockstep import Simulation

M = mavlink
MAX_LAG_S = 0.25              # re-anchor the pacing when this far behind (wall s)
TRUTH_HZ = 50                 # HIL_STATE_QUATERNION rate, Hz
LINK_TIMEOUT_S = 0.3          # no message from the flight controller for this long: the link is lost (wall s)
ACTUATOR_HOLD_S = 1.0         # hold the last actuators this long after the last message, then stop the rotors


def stream_bytes_per_s(control_period_us: int, truth_every: int) -> float:
    """Bytes per second the HITL stream needs (MAVLink 2 frames: 12 bytes of header and checksum each).

    Parameters
    ----------
    control_period_us : int
        Control period, us (one HIL_SENSOR each).
    truth_every : int
        HIL_STATE_QUATERNION every this many periods.

    Returns
    -------
    float
        HIL_SENSOR + HIL_STATE_QUATERNION + HIL_GPS (10 Hz) + BATTERY_STATUS (10 Hz), bytes/s.
    """
    hz = 1e6 / control_period_us
    return (64 + 12) * hz + (64 + 12) * hz / truth_every + (39 + 12) * 10 + (41 + 12) * 10


class HitlServer:
    """The free-running HITL simulator on one serial or UDP link.

    Parameters
    ----------
    sim : Simulation
        The simulated world.
    link : SerialLink or UdpLink
        The opened link to the flight controller (:func:`autopilot.shell.hil_transport.open_link`).
    instance : int
        Instance number (system id ``instance + 1``).
    duration_s : float or None
        Stop after this much simulated time, s.
    quiet : bool
        No log lines on stderr.
    faults : sequence of ScheduledFault
        Motor faults (``--fail``) applied to the plant when the simulation time reaches them.
    """

    def __init__(self, sim: Simulation, link, instance: int = 0, *, duration_s: float | None = None,
                 quiet: bool = False, faults=()):
        self.sim = sim
        self.faults = FaultSchedule(faults)     # ``--fail``: motor faults on the plant at their sim times
        self.link = link
        self.instance = instance
        self.duration_s = duration_s
        self.quiet = quiet
        self.codec = Codec(instance + 1, 51)
        self.msgs = SimMessages(self.codec, self.log)
        self.parser = Parser(stream=True)
        self.watch = LinkWatch(LINK_TIMEOUT_S)
        self.running = True
        self.started = False
        self.motors = tuple(0.0 for _ in range(sim.af.n_rotors))
        self.armed = False
        self.stopped_rotors = False
        self._next_reopen = 0.0
        self._truth_every = max(1, int(round(1e6 / TRUTH_HZ / sim.control_period_us)))
        self.stats = {"sent": 0, "answers": 0, "steps": 0, "lost": 0, "reanchors": 0}

    def log(self, text: str) -> None:
        """One line on stderr, stamped with the instance and the sim time."""
        if not self.quiet:
            print(f"[sim{self.instance} t={self.sim.t_us / 1e6:8.2f}] {text}", file=sys.stderr, flush=True)

    # ------------------------------------------------------------------ link
    def _lost(self, why: str) -> None:
        self.stats["lost"] += 1
        self.log(f"flight controller link lost ({why}); holding the actuators {ACTUATOR_HOLD_S:g} s, "
                 "then rotors off")

    def _link_failed(self, err: LinkDown, wall: float) -> None:
        self.link.close()
        self._next_reopen = wall + REOPEN_S
        if self.watch.up:
            self.watch.up = False
            self._lost(str(err))

    def _reopen(self, wall: float) -> None:
        if self.link.is_open or wall < self._next_reopen:
            return
        self._next_reopen = wall + REOPEN_S
        try:
            self.link.open()
            self.parser = Parser(stream=True)
            self.log(f"{self.link.spec.describe()} re-opened")
        except LinkDown:
            pass

    def _read(self, wall: float) -> None:
        try:
            data = self.link.read()
        except LinkDown as e:
            self._link_failed(e, wall)
            return
        if not data:
            return
        for msg in self.parser.feed(data):
            if not self.started:
                self._start(wall)
            if self.watch.on_rx(wall) and self.stats["lost"] > 0:
                self.log("flight controller link back")
            if msg.get_type() != "HIL_ACTUATOR_CONTROLS":
                continue             # heartbeats and anything else a flight controller may send here
            ctl = msg.controls
            n = len(self.motors)
            self.motors = tuple(float(ctl[i]) if i < len(ctl) and math.isfinite(ctl[i]) else 0.0 for i in range(n))
            self.armed = bool(msg.mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
            self.stats["answers"] += 1
            self.stopped_rotors = False

    def _start(self, wall: float) -> None:
        self.started = True
        self._anchor_wall = wall
        self._anchor_sim = self.sim.t_us
        self.log("flight controller is talking: simulation running (free-running at real time)")

    def _send(self, frames: list[bytes]) -> None:
        if not self.link.is_open:
            return
        try:
            self.link.write(b"".join(frames))
        except LinkDown as e:
            self._link_failed(e, time.monotonic())

    # ------------------------------------------------------------------ one period
    def _tick(self, wall: float) -> None:
        """Hold or stop the actuators, integrate one control period, send this period's messages."""
        if self.watch.check(wall):
            self._lost(f"no message for {LINK_TIMEOUT_S:g} s")
        silent = self.watch.silence_s(wall)
        if self.watch.ever_up and silent > ACTUATOR_HOLD_S and not self.stopped_rotors:
            self.stopped_rotors = True
            self.motors = tuple(0.0 for _ in self.motors)
            self.armed = False
            self.log(f"no actuator message for {ACTUATOR_HOLD_S:g} s: rotors stopped")
        sim = self.sim
        for f in self.faults.due(sim.t_us):
            sim.set_motor_fault(f)
        sim.actuate(self.motors, self.armed)
        sim.advance()
        self.stats["steps"] += 1
        truth = (sim.t_us // sim.control_period_us) % self._truth_every == 0
        self._send(self.msgs.tick(sim, sim.sample_sensors(), truth=truth))
        self.stats["sent"] += 1

    def run(self) -> int:
        """Serve until stopped (SIGINT / SIGTERM, or ``duration_s``); returns the exit status 0."""
        sim = self.sim
        self.log(f"HITL simulator ({sim.af.name}, {sim.cfg.sensor_preset}) on {self.link.spec.describe()}: "
                 "free-running at real time, waiting for the flight controller")
        need = stream_bytes_per_s(sim.control_period_us, self._truth_every)
        baud = self.link.spec.baud
        if baud and need * 10 > 0.8 * baud:          # 8N1: 10 bits per byte on the line
            self.log(f"warning: the HITL stream needs about {need * 10 / 1000:.0f} kbit/s, more than 80 % of "
                     f"{baud} baud: messages will be dropped (use 921600)")
        self._anchor_wall = time.monotonic()
        self._anchor_sim = sim.t_us
        while self.running:
            if self.duration_s is not None and sim.t_us >= self.duration_s * 1e6:
                break
            wall = time.monotonic()
            self._reopen(wall)
            due = self._anchor_wall + (sim.t_us + sim.control_period_us - self._anchor_sim) / 1e6
            fd = self.link.fileno()
            timeout = max(0.0, min(due - wall, 0.05))
            try:
                r, _, _ = select.select([fd] if fd is not None else [], [], [], timeout)
            except (InterruptedError, OSError, ValueError):
                r = []
            wall = time.monotonic()
            self._read(wall)
            if not self.started:
                continue
            if wall >= due:
                if wall - due > MAX_LAG_S:
                    self._anchor_wall, self._anchor_sim = wall, sim.t_us
                    self.stats["reanchors"] += 1
                self._tick(wall)
        self.close()
        return 0

    def close(self) -> None:
        """Close the link and print the totals."""
        self.link.close()
        s = self.stats
        self.log(f"stopped: {s['steps']} steps, {s['sent']} HIL_SENSOR sent, {s['answers']} actuator messages, "
                 f"link lost {s['lost']} time(s), {s['reanchors']} re-anchor(s), "
                 f"{getattr(self.link, 'dropped_bytes', 0)} bytes dropped")


def run_hitl(args, sim_cfg, world, spec, faults=()) -> int:
    """``python -m sitl --hitl URL``: open the link (one-line error naming the port) and serve it.

    Parameters
    ----------
    args : argparse.Namespace
        ``instance``, ``duration``, ``quiet``.
    sim_cfg : SimConfig
        The simulation configuration.
    world : World or None
        Obstacles.
    spec : LinkSpec
        The parsed ``--hitl`` URL (serial or UDP).
    faults : sequence of ScheduledFault
        ``--fail`` motor faults, applied to the plant at their simulation times.

    Returns
    -------
    int
        Exit status: 0 after a requested stop, 2 if the link cannot be opened.
    """
    link = open_link(spec, server=True)
    try:
        link.open()
    except LinkDown as e:
        print(f"python -m sitl --hitl: {e}", file=sys.stderr)
        return 2
    sim = Simulation(sim_cfg, None, world=world)
    server = HitlServer(sim, link, args.instance, duration_s=getattr(args, "duration", None),
                        quiet=getattr(args, "quiet", False), faults=faults)

    def stop(signum, frame):
        server.running = False
    signal.signal(signal.SIGINT, stop)
    signal.signal(signal.SIGTERM, stop)
    return server.run()
