"""``python -m sitl --sim-only``: the simulator alone, speaking PX4's simulator MAVLink API (shell).

PX4 ``SimulatorMavlink`` semantics (``shared/design/anchors.md`` Part 1 §2.1), so either side can be
replaced by a PX4-compatible counterpart:

* The simulator is the **TCP server** on ``4560+N`` (loopback); the flight stack (``python -m
  autopilot`` or PX4) connects.  One flight stack at a time; when it goes, the next one may connect.
* Out, per control period (4 ms): ``HIL_GPS`` when the receiver delivers a fix (``time_usec`` = the
  receiver's delivery time, its latency after the time of validity), ``HIL_STATE_QUATERNION`` (ground truth), ``BATTERY_STATUS`` at 10 Hz and ``STATUSTEXT`` on
  a crash (extras, which PX4 ignores), and last ``HIL_SENSOR`` for sim time ``t`` (IMU always, mag and
  baro with their ``fields_updated`` bits when sampled).  ``HIL_SENSOR.time_usec`` is the flight
  stack's clock.
* In: ``HIL_ACTUATOR_CONTROLS``: rotors ``controls[0..n-1]`` in [0, 1], armed when ``mode`` has
  ``MAV_MODE_FLAG_SAFETY_ARMED``, ``flags`` bit 0 = lockstep.
* **Lockstep**: after sending ``HIL_SENSOR(t)`` the simulator waits for the ``HIL_ACTUATOR_CONTROLS``
  answering it (``time_usec >= t``), applies it, integrates one control period and sends
  ``HIL_SENSOR(t + 4 ms)``.  A flight stack that stops answering stops the clock.
* **Start-up (freewheeling)**: with nobody connected the world is frozen.  Once a client is connected
  but before its first answer, the simulator keeps sending, stepping with the rotors off at the pace
  (``--speed``, or 1 when it is 0).  A client that answers without the lockstep flag gets a free-running
  simulation at the pace, with its latest actuators.
* Pacing: sim time runs at ``--speed`` times wall time (0 = as fast as the flight stack answers).  The
  anchor is reset when the loop falls more than ``MAX_LAG_S`` behind (no catch-up bursts).

The same ``Simulation`` as ``python -m sitl`` (without a flight stack): sensors sampled once per control
period from the true state, then the physics sub-steps with the received rotor commands held.
"""
from __future__ import annotations

import errno
import math
import select
import signal
import socket
import sys
import time

from pymavlink.dialects.v20 import common as mavlink

from autopilot.mavlink.codec import Codec, Parser
from autopilot.shell.endpoint import PortInUseError

from .faults import FaultSchedule
from .hil_messages import SimMessages
from .lockstep import Simulation

M = mavlink
MAX_LAG_S = 0.25              # re-anchor the pacing when this far behind (wall s)
STALE_ANSWER_GRACE_S = 0.1    # accept a differently stamped answer after this long (wall s)
LOCKSTEP_FLAG = 1

WAITING, FREEWHEEL, LOCKSTEP, FREE = "waiting", "freewheel", "lockstep", "free-running"


class HilServer:
    def __init__(self, sim: Simulation, instance: int = 0, speed: float = 1.0, *, bind_host: str = "127.0.0.1",
                 port: int | None = None, duration_s: float | None = None, quiet: bool = False):
        self.sim = sim
        self.instance = instance
        self.speed = speed
        self.duration_s = duration_s
        self.quiet = quiet
        self.codec = Codec(instance + 1, 51)      # MAV_COMP_ID_SIMULATOR... any id: PX4 does not check it
        self.lsock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        # SO_REUSEADDR on TCP only skips TIME_WAIT after a restart: Linux still refuses a second listener
        self.lsock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        port = 4560 + instance if port is None else port
        try:
            self.lsock.bind((bind_host, port))
        except OSError as e:
            self.lsock.close()
            if e.errno == errno.EADDRINUSE:
                raise PortInUseError("TCP", port, "simulator link") from None
            raise
        self.lsock.listen(1)
        self.lsock.setblocking(False)
        self.port = self.lsock.getsockname()[1]
        self.conn: socket.socket | None = None
        self.parser = Parser(stream=True)
        self.state = WAITING
        self.running = True
        self.sent_t_us = -1          # time_usec of the last HIL_SENSOR sent
        self.sent_wall = 0.0
        self.stale_answer = False    # an answer stamped before sent_t_us arrived after the send
        self.motors = tuple(0.0 for _ in range(sim.af.n_rotors))
        self.armed = False
        self.msgs = SimMessages(self.codec, self.log)
        self._anchor_wall = time.monotonic()
        self._anchor_sim = sim.t_us
        self.faults = FaultSchedule()     # motor faults of the plant (sitl.faults), applied at their sim time
        self.stats = {"sent": 0, "answers": 0, "stale": 0, "steps": 0, "connections": 0}

    def log(self, text: str) -> None:
        if not self.quiet:
            print(f"[sim{self.instance} t={self.sim.t_us / 1e6:8.2f}] {text}", file=sys.stderr, flush=True)

    # ------------------------------------------------------------------ connection
    def _accept(self) -> None:
        try:
            conn, addr = self.lsock.accept()
        except (BlockingIOError, InterruptedError):
            return
        except OSError as e:
            self.log(f"accept failed: {e}")
            return
        conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        conn.settimeout(2.0)          # sends: a client that stops reading is dropped after 2 s
        self.conn = conn
        self.parser = Parser(stream=True)
        self.state = FREEWHEEL
        self.stats["connections"] += 1
        self.log(f"flight stack connected from {addr[0]}:{addr[1]}")
        self._reanchor()
        self._send_tick()

    def _drop(self, why: str) -> None:
        if self.conn is not None:
            try:
                self.conn.close()
            except OSError:
                pass
            self.conn = None
            self.log(f"flight stack disconnected ({why}); world frozen until the next one connects")
        self.state = WAITING
        self.motors = tuple(0.0 for _ in self.motors)
        self.armed = False

    def _send(self, frames: bytes) -> None:
        if self.conn is None:
            return
        try:
            self.conn.sendall(frames)
        except (OSError, socket.timeout) as e:
            self._drop(f"send: {e}")

    # ------------------------------------------------------------------ messages out
    def _send_tick(self) -> None:
        """Everything for the current sim time, HIL_SENSOR last (the lockstep trigger)."""
        sim = self.sim
        out = self.msgs.tick(sim, sim.sample_sensors())
        self.sent_t_us = sim.t_us
        self.sent_wall = time.monotonic()
        self.stale_answer = False
        self.stats["sent"] += 1
        self._send(b"".join(out))

    # ------------------------------------------------------------------ messages in
    def _read(self) -> bool:
        """Read what the flight stack sent; True if the outstanding HIL_SENSOR has been answered."""
        conn = self.conn
        try:
            data = conn.recv(1 << 16, socket.MSG_DONTWAIT)
        except (BlockingIOError, InterruptedError):
            return False
        except OSError as e:
            self._drop(f"receive: {e}")
            return False
        if not data:
            self._drop("closed by the flight stack")
            return False
        answered = False
        for msg in self.parser.feed(data):
            if msg.get_type() != "HIL_ACTUATOR_CONTROLS":
                continue        # heartbeats and anything else a flight stack may send here
            ctl = msg.controls
            n = len(self.motors)
            self.motors = tuple(float(ctl[i]) if i < len(ctl) and math.isfinite(ctl[i]) else 0.0 for i in range(n))
            self.armed = bool(msg.mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
            self.stats["answers"] += 1
            lockstep = bool(msg.flags & LOCKSTEP_FLAG)
            if self.state == FREEWHEEL:
                self.state = LOCKSTEP if lockstep else FREE
                self.log(f"flight stack answered: {self.state}")
                self._reanchor()
                answered = True
            elif self.state == FREE and lockstep:
                self.state = LOCKSTEP
                self.log("flight stack switched to lockstep")
                answered = True
            elif self.state == LOCKSTEP and not lockstep:
                self.state = FREE
                self.log("flight stack left lockstep: free-running")
            if msg.time_usec >= self.sent_t_us:
                answered = True
            else:
                self.stale_answer = True
                self.stats["stale"] += 1
        return answered

    # ------------------------------------------------------------------ stepping
    def _step(self, motors, armed: bool) -> None:
        for fault in self.faults.due(self.sim.t_us):
            self.sim.set_motor_fault(fault)
            self.log(f"plant fault: {fault.describe()}")
        self.sim.actuate(tuple(motors), armed)
        self.sim.advance()
        self.stats["steps"] += 1

    def _pace_speed(self) -> float:
        if self.state in (LOCKSTEP,):
            return self.speed
        return self.speed if self.speed > 0 else 1.0

    def _reanchor(self) -> None:
        self._anchor_wall = time.monotonic()
        self._anchor_sim = self.sim.t_us

    def _due_wall(self, t_us: int) -> float | None:
        speed = self._pace_speed()
        if speed <= 0:
            return None
        return self._anchor_wall + (t_us - self._anchor_sim) / 1e6 / speed

    def _wait_until(self, due: float | None) -> None:
        if due is None:
            return
        now = time.monotonic()
        if now - due > MAX_LAG_S:
            self._reanchor()
            return
        while self.running and due - now > 0:
            time.sleep(min(due - now, 0.05))
            now = time.monotonic()

    # ------------------------------------------------------------------ main loop
    def run(self) -> int:
        sim = self.sim
        self.log(f"simulator ({sim.af.name}, {sim.cfg.sensor_preset}) up: PX4 simulator API on tcp "
                 f"{self.lsock.getsockname()[0]}:{self.port}, speed {self.speed:g}, waiting for the flight stack")
        period = sim.control_period_us
        while self.running:
            if self.duration_s is not None and sim.t_us >= self.duration_s * 1e6:
                break
            if self.conn is None:
                try:
                    r, _, _ = select.select([self.lsock], [], [], 0.1)
                except InterruptedError:
                    r = []
                if r:
                    self._accept()
                continue
            if self.state == LOCKSTEP:
                try:
                    r, _, _ = select.select([self.conn], [], [], 0.1)
                except InterruptedError:
                    r = []
                answered = bool(r) and self._read()
                if self.conn is None:
                    continue
                if not answered and self.state == LOCKSTEP and self.stale_answer \
                        and time.monotonic() - self.sent_wall > STALE_ANSWER_GRACE_S:
                    answered = True          # a counterpart that stamps its answers differently
                if answered:
                    self._step(self.motors, self.armed)
                    self._wait_until(self._due_wall(sim.t_us))
                    if self.running:
                        self._send_tick()
                continue
            # freewheel (no answer yet: rotors off) or free-running (latest actuators): step at the pace
            due = self._due_wall(sim.t_us + period)
            timeout = max(0.0, min(due - time.monotonic(), 0.1))
            try:
                r, _, _ = select.select([self.conn], [], [], timeout)
            except InterruptedError:
                r = []
            if r:
                answered = self._read()
                if self.conn is None:
                    continue
                if answered and self.state == LOCKSTEP:
                    self._step(self.motors, self.armed)
                    self._wait_until(self._due_wall(sim.t_us))
                    if self.running:
                        self._send_tick()
                    continue
            now = time.monotonic()
            if now >= due:
                if now - due > MAX_LAG_S:
                    self._reanchor()
                if self.state == FREEWHEEL:
                    self._step(tuple(0.0 for _ in self.motors), False)
                else:
                    self._step(self.motors, self.armed)
                self._send_tick()
        self.close()
        return 0

    def close(self) -> None:
        if self.conn is not None:
            try:
                self.conn.close()
            except OSError:
                pass
            self.conn = None
        self.lsock.close()
        s = self.stats
        self.log(f"stopped: {s['steps']} steps, {s['sent']} HIL_SENSOR sent, {s['answers']} answers "
                 f"({s['stale']} stale), {s['connections']} connection(s)")


def run_sim_only(args, sim_cfg, world, faults=()) -> int:
    """``python -m sitl --sim-only``: the simulator alone on TCP 4560+N (PX4 simulator MAVLink API)."""
    from autopilot.shell.link_options import is_loopback
    bind = getattr(args, "bind", "127.0.0.1")
    if not is_loopback(bind) and not getattr(args, "insecure", False):      # this link is never signed
        print(f"python -m sitl --sim-only: --bind {bind}: the simulator link is unsigned; a non-loopback bind "
              "needs --insecure", file=sys.stderr)
        return 2
    sim = Simulation(sim_cfg, None, world=world)
    try:
        server = HilServer(sim, args.instance, args.speed, bind_host=bind, duration_s=getattr(args, "duration", None),
                           quiet=getattr(args, "quiet", False))
    except PortInUseError as e:
        print(f"python -m sitl --sim-only: instance {args.instance}: {e}", file=sys.stderr)
        return 2
    except OSError as e:
        print(f"python -m sitl --sim-only: cannot listen on tcp {bind}:{4560 + args.instance}: {e}", file=sys.stderr)
        return 2

    server.faults = FaultSchedule(faults)          # --fail: motor faults of the plant

    def stop(signum, frame):
        server.running = False
    signal.signal(signal.SIGINT, stop)
    signal.signal(signal.SIGTERM, stop)
    return server.run()
