"""``python -m autopilot``: the flight stack alone, against a simulator over PX4's simulator MAVLink API.

The flight-stack half of split mode (``python -m sitl --sim-only`` is the other half; either side can
be swapped for a PX4-compatible counterpart).  Like PX4's ``SimulatorMavlink`` this process is the
**TCP client** of the simulator (default ``tcp:127.0.0.1:4560+N``), reconnecting until it is there:

* ``HIL_SENSOR`` (IMU every message; mag / baro when their ``fields_updated`` bits are set) is the
  lockstep trigger.  Its ``time_usec`` *is* this process's clock: one :meth:`FlightStack.step` runs per
  message and ``HIL_ACTUATOR_CONTROLS`` (rotors in ``controls[0..n-1]`` in [0, 1], ``mode`` with
  ``MAV_MODE_FLAG_SAFETY_ARMED`` when armed, ``flags`` = lockstep) goes back immediately, stamped with
  the same ``time_usec``.
* ``HIL_GPS`` becomes the next frame's :class:`~autopilot.messages.GpsSample` (``time_usec`` is the
  time of validity if it is plausible, else the receipt time); ``HIL_STATE_QUATERNION`` is the ground
  truth (HIL_STATE_QUATERNION telemetry, ``--truth-control``); ``BATTERY_STATUS`` (our simulator's
  extra) gives voltage and current; ``STATUSTEXT`` (crash reports) is forwarded to the ground links.
* The ground links are the same :class:`~autopilot.shell.link_service.LinkService` as ``python -m
  sitl`` uses (GCS UDP 18570+N -> 14550, API UDP 14580+N -> 14540+N), serviced at least every
  ``SERVICE_S`` of wall time from one ``select`` over the TCP and UDP sockets.
* Failure injection (``MAV_CMD_INJECT_FAILURE``) acts here, on the received samples: ``off`` drops
  them, ``stuck`` repeats the last good one.

With ``--simulator serial:PATH:BAUD`` or ``udp:HOST:PORT`` the link is PX4's HITL link instead, free-running on
this process's own clock (:mod:`autopilot.shell.hitl_link`): no lockstep flag, HIL_SENSOR stamped on our clock.

The airframe geometry (control allocation) is configured on this side, as PX4's airframe scripts do:
``--airframe`` names a shipped airframe file (``autopilot/airframes/NAME.toml``) or a path.
"""
from __future__ import annotations

import errno
import math
import select
import signal
import socket
import sys
import time
from dataclasses import dataclass, field, replace

from pymavlink.dialects.v20 import common as mavlink

from autopilot.airframe_file import AirframeError, load_airframe
from autopilot.estimation.factory import make_estimator
from autopilot.flight_stack import FlightStack
from autopilot.frames import lla_to_ned
from autopilot.mavlink.codec import Codec, Parser
from autopilot.messages import (AirframeGeometry, BaroSample, GpsSample, GroundTruth, ImuSample, MagSample,
                                SensorFrame, VehicleState)
from autopilot.param_table import build_registry
from autopilot.shell.flight_logger import FlightLogger
from autopilot.shell.hil_transport import LinkSpec
from autopilot.shell.hitl_link import FreeRunningLink, latest_sensors
from autopilot.shell.link_service import LinkService
from autopilot.shell.metadata_service import serve_metadata
from autopilot.stack_io import StackInput

M = mavlink
SERVICE_S = 0.002            # longest wall time between two services of the ground links
RECONNECT_S = 0.5            # wall time between two connection attempts to the simulator
FIELDS_ACCEL, FIELDS_GYRO, FIELDS_MAG = 0x7, 0x38, 0x1C0
FIELDS_BARO = 0x200 | 0x800 | 0x1000          # abs_pressure | pressure_alt | temperature
LOCKSTEP_FLAG = 1                              # HIL_ACTUATOR_CONTROLS_FLAGS_LOCKSTEP
UINT16_MAX = 65535


class ConfigError(ValueError):
    """Bad command line / airframe for the flight-stack process (one-line message)."""


# ----------------------------------------------------------------------------- configuration

def parse_simulator_url(text: str) -> tuple[str, int]:
    """``tcp:HOST:PORT`` (or ``HOST:PORT``) -> (host, port)."""
    t = text.strip()
    if t.startswith("tcp://"):
        t = t[6:]
    elif t.startswith("tcp:"):
        t = t[4:]
    elif t.split(":", 1)[0] in ("udp", "udpin", "udpout", "serial"):
        raise ConfigError(f"--simulator {text!r}: only tcp:HOST:PORT is supported")
    host, sep, port = t.rpartition(":")
    try:
        if not sep or not host:
            raise ValueError
        p = int(port)
        if not 0 < p < 65536:
            raise ValueError
    except ValueError:
        raise ConfigError(f"--simulator {text!r}: expected tcp:HOST:PORT") from None
    return host, p


def load_geometry(name_or_path: str = "hexa_x") -> AirframeGeometry:
    """The control-allocation part of an airframe file (parsed by :mod:`autopilot.airframe_file`)."""
    try:
        return load_airframe(name_or_path).geometry()
    except AirframeError as e:
        raise ConfigError(str(e)) from None


@dataclass
class ClientConfig:
    simulator: tuple[str, int] | LinkSpec = ("127.0.0.1", 4560)   # TCP lockstep, or a serial / UDP HITL link
    instance: int = 0
    airframe: str = "hexa_x"
    truth_control: bool = False
    log_dir: str | None = None
    bind_host: str = "127.0.0.1"
    remote_host: str = "127.0.0.1"
    param_overrides: dict = field(default_factory=dict)
    quiet: bool = False
    signing: object = None          # autopilot.shell.signing_service.SigningConfig, None = signing off
    gcs_target: tuple | None = None     # (host, port) the GCS link sends to; None = (remote_host, 14550)
    api_target: tuple | None = None     # (host, port) the API link sends to; None = (remote_host, 14540+N)
    insecure_host: str | None = None    # non-loopback bind without signing (--insecure): warned each minute


def _i16(v: float) -> int:
    return max(-32768, min(32767, int(round(v)))) if v == v else 0


# ----------------------------------------------------------------------------- the process

class HilClient:
    def __init__(self, cfg: ClientConfig, geometry: AirframeGeometry | None = None):
        self.cfg = cfg
        n = cfg.instance
        self.sysid = n + 1
        geom = geometry or load_geometry(cfg.airframe)
        self.geom = geom
        params = build_registry(cfg.param_overrides, with_logger=cfg.log_dir is not None)
        params.set("MAV_SYS_ID", self.sysid)
        self.params = params
        self.stack = self._make_stack()
        self.net = LinkService(self.stack, params, n, geom.mav_type, bind_host=cfg.bind_host,
                               remote_host=cfg.remote_host, log_dir=cfg.log_dir, label="autopilot",
                               signing=cfg.signing, gcs_target=cfg.gcs_target, api_target=cfg.api_target,
                               insecure_host=cfg.insecure_host)
        self.net.log = self.log
        self.vehicle = self.net.vehicle
        self.metadata = serve_metadata(self.vehicle, params, ftp_port=self.net.files, model_name=geom.name)
        self.vehicle.failure_hook = self.inject
        self.vehicle.motor_failure_hook = self.inject_motor
        self.motor_faults: dict[int, tuple] = {}       # motor index0 -> (kind, thrust fraction, stuck output)
        # ULog (--log-dir): one log per arming (SDLOG_MODE), every STATUSTEXT a logged message
        self.flight_log = None
        if cfg.log_dir is not None:
            self.flight_log = FlightLogger(cfg.log_dir, params, (geom.mav_type, self.sysid, 1), hw="SITL",
                                           log=self.log)
            self.net.text_hook = self.flight_log.text
            self.flight_log.boot(0)
        self.codec = Codec(self.sysid, 1)
        self.running = True
        self.hitl = FreeRunningLink(cfg.simulator, self.codec, self.log) if isinstance(cfg.simulator, LinkSpec) \
            else None                  # free-running HITL link (serial / UDP), else TCP lockstep
        self._t0 = time.monotonic()
        # simulator link
        self.sock: socket.socket | None = None
        self.parser = Parser(stream=True)
        self._next_connect = 0.0
        self._connected_once = False
        self._fresh_link = False
        self._waiting_logged = False
        # vehicle time and the latest simulator data
        self.t_us = 0
        self.steps = 0
        self._stepped = False
        self.pending_gps: GpsSample | None = None
        self.truth: GroundTruth | None = None
        self.truth_origin = None
        self.voltage_v = float("nan")
        self.current_a = float("nan")
        self.crashed = False
        self.last_out = None
        self._last_mag = (0.0, 0.0, 0.0)
        # failure injection on the received samples
        self.failures: dict[str, str] = {}
        self._last_good: dict[str, object] = {}
        self.rx_counts: dict[str, int] = {}

    def _make_stack(self) -> FlightStack:
        est = make_estimator("ekf", self.params, truth_control=self.cfg.truth_control)
        return FlightStack(self.geom, self.params, est, truth_control=self.cfg.truth_control)

    def _reboot(self) -> None:
        """A fresh flight stack (as after a reboot) on the same links, parameters and stored mission."""
        st = self._make_stack()
        self.stack = st
        self.net.rebind(st)
        self.truth = None
        self.truth_origin = None
        self.pending_gps = None
        self.crashed = False
        self.last_out = None
        self._stepped = False
        self._last_good.clear()

    def _truth(self):
        """The latest ground truth from the simulator (HIL_STATE_QUATERNION), or None."""
        return self.truth

    def log(self, text: str) -> None:
        if not self.cfg.quiet:
            print(f"[autopilot{self.cfg.instance} t={self.t_us / 1e6:8.2f}] {text}", file=sys.stderr, flush=True)

    # ------------------------------------------------------------------ failure injection
    def inject(self, sensor: str, mode: str | None) -> None:
        if mode is None or mode == "ok":
            self.failures.pop(sensor, None)
        else:
            self.failures[sensor] = mode
        self.log(f"failure injection: {sensor} {mode or 'ok'}")

    def inject_motor(self, motor: int, kind: str, fraction: float) -> bool:
        """MAV_CMD_INJECT_FAILURE for a motor, applied to the outputs sent to the simulator (PX4 FailureInjector).

        Parameters
        ----------
        motor : int
            Motor number 1..n, 0 = every motor.
        kind : str
            ``"ok"`` (restore), ``"off"`` (output 0), ``"stuck"`` (output frozen at its value now) or
            ``"partial"`` (output times ``fraction``: the commands are thrust-linear).
        fraction : float
            Thrust fraction of a partial failure, 0..1.

        Returns
        -------
        bool
            False if the airframe has no such motor.
        """
        n = len(self.geom.rotors)
        if not 0 <= motor <= n:
            return False
        last = self.last_out.motors if self.last_out is not None else (0.0,) * n
        for i in (range(n) if motor == 0 else [motor - 1]):
            if kind == "ok":
                self.motor_faults.pop(i, None)
            else:
                self.motor_faults[i] = (kind, fraction, float(last[i]))
        self.log(f"failure injection: {'all motors' if motor == 0 else f'motor {motor}'} {kind} (output stage)")
        return True

    def _apply_failure(self, sensor: str, sample, t_us: int):
        if sample is None:
            return None
        mode = self.failures.get(sensor)
        if mode == "off":
            return None
        if mode == "stuck":
            last = self._last_good.get(sensor)
            return replace(last, t_us=t_us) if last is not None else None
        self._last_good[sensor] = sample
        return sample

    # ------------------------------------------------------------------ simulator link
    def _connect(self, wall: float) -> None:
        self._next_connect = wall + RECONNECT_S
        if self.hitl is not None:
            return
        host, port = self.cfg.simulator
        s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        s.settimeout(0.5)
        try:
            s.connect((host, port))
        except OSError as e:
            s.close()
            if not self._waiting_logged:
                self._waiting_logged = True
                self.log(f"waiting for the simulator at tcp:{host}:{port} ({e.strerror or e})")
            return
        s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        s.settimeout(1.0)            # sends: a simulator that stops reading is dropped after 1 s
        self.sock = s
        self.parser = Parser(stream=True)
        self._waiting_logged = False
        self._fresh_link = True
        self.log(f"connected to the simulator at tcp:{host}:{port}")
        self._connected_once = True

    def _disconnect(self, why: str) -> None:
        if self.sock is not None:
            try:
                self.sock.close()
            except OSError:
                pass
            self.sock = None
            self.log(f"simulator link lost ({why}); reconnecting")
            self._next_connect = time.monotonic() + RECONNECT_S

    def _send_sim(self, msg) -> None:
        if self.hitl is not None:
            self.hitl.send(self.codec.encode(msg), time.monotonic())
            return
        if self.sock is None:
            return
        try:
            self.sock.sendall(self.codec.encode(msg))
        except (OSError, socket.timeout) as e:
            self._disconnect(f"send: {e}")

    def _read_sim(self) -> None:
        if self.hitl is not None:
            for msg in latest_sensors(self.hitl.read(time.monotonic()), self.hitl.stats):
                self._handle_safely(msg)
            return
        s = self.sock
        if s is None:
            return
        try:
            data = s.recv(1 << 16, socket.MSG_DONTWAIT)
        except (BlockingIOError, InterruptedError):
            return
        except OSError as e:
            if e.errno in (errno.EAGAIN, errno.EWOULDBLOCK):
                return
            self._disconnect(f"receive: {e}")
            return
        if not data:
            self._disconnect("closed by the simulator")
            return
        for msg in self.parser.feed(data):
            self._handle_safely(msg)
            if self.sock is None:
                return

    def _handle_safely(self, msg) -> None:
        try:
            self.handle_sim(msg)
        except Exception as e:    # a bad message from the simulator never takes the process down
            self.log(f"error handling simulator {msg.get_type()}: {type(e).__name__}: {e}")

    # ------------------------------------------------------------------ simulator messages
    def handle_sim(self, msg) -> None:
        typ = msg.get_type()
        self.rx_counts[typ] = self.rx_counts.get(typ, 0) + 1
        if typ == "HIL_SENSOR":
            self.on_hil_sensor(msg)
        elif typ == "HIL_GPS":
            self.on_hil_gps(msg)
        elif typ == "HIL_STATE_QUATERNION":
            self.on_hil_state(msg)
        elif typ == "BATTERY_STATUS":
            self.on_battery(msg)
        elif typ == "STATUSTEXT":
            self.on_statustext(msg)

    def on_hil_gps(self, m) -> None:
        t = int(m.time_usec)
        now = self.t_us
        if self.hitl is not None:                       # free-running: the time of validity on our clock
            t = min(self.hitl.clock.to_local(t, now), now)
        if not (now - 1_000_000 <= t <= now + 10_000):   # not a plausible time of validity: receipt time
            t = now
        vn, ve, vd = m.vn / 100.0, m.ve / 100.0, m.vd / 100.0
        eph = m.eph / 100.0 if m.eph != UINT16_MAX else 99.0
        epv = m.epv / 100.0 if m.epv != UINT16_MAX else 99.0
        sats = m.satellites_visible if m.satellites_visible != 255 else 0
        self.pending_gps = GpsSample(t, m.lat * 1e-7, m.lon * 1e-7, m.alt * 1e-3, (vn, ve, vd), eph, epv,
                                     int(m.fix_type), int(sats))

    def on_hil_state(self, m) -> None:
        lat, lon, alt = m.lat * 1e-7, m.lon * 1e-7, m.alt * 1e-3
        if self.truth_origin is None:
            self.truth_origin = (lat, lon, alt)
            self.stack.set_truth_origin(self.truth_origin)
            if self.flight_log is not None:
                self.flight_log.truth_origin_lla = self.truth_origin
        n, e, d = lla_to_ned(lat, lon, alt, *self.truth_origin)
        q = tuple(float(v) for v in m.attitude_quaternion)
        st = VehicleState(int(m.time_usec), (n, e, d), (m.vx / 100.0, m.vy / 100.0, m.vz / 100.0), q,
                          (m.rollspeed, m.pitchspeed, m.yawspeed))
        self.truth = GroundTruth(st, lat, lon, alt, False, self.crashed)

    def on_battery(self, m) -> None:
        cells = [v for v in m.voltages if v != UINT16_MAX]
        ext = [v for v in getattr(m, "voltages_ext", ()) if v not in (0, UINT16_MAX)]
        if cells:
            self.voltage_v = (sum(cells) + sum(ext)) / 1000.0
        self.current_a = m.current_battery / 100.0 if m.current_battery != -1 else float("nan")

    def on_statustext(self, m) -> None:
        text = m.text if isinstance(m.text, str) else bytes(m.text).decode(errors="replace")
        text = text.rstrip("\x00")
        self.log(f"simulator: {text}")
        if text.upper().startswith("CRASH"):
            self.crashed = True
        self.net.statustext(int(m.severity), text, time.monotonic())

    def on_hil_sensor(self, m) -> None:
        t = int(m.time_usec)
        if self.hitl is not None:                       # free-running: our own clock
            t = self.hitl.clock.stamp(t, int((time.monotonic() - self._t0) * 1e6))
        elif self._stepped and t <= self.t_us:
            if t < self.t_us - 1_000_000 and self._fresh_link:
                # a new (restarted) simulator: its clock starts again; so does the flight stack
                self.log(f"simulator time went back from {self.t_us / 1e6:.2f} to {t / 1e6:.2f} s: restarting the flight stack")
                self._reboot()
            else:
                # a repeated or old sample (a freewheeling simulator): answer, do not step the stack again
                self._send_controls(t)
                return
        self._fresh_link = False
        self.t_us = t
        fu = int(m.fields_updated)
        imu = ImuSample(t, (m.xacc, m.yacc, m.zacc), (m.xgyro, m.ygyro, m.zgyro))
        mag = MagSample(t, (m.xmag, m.ymag, m.zmag)) if fu & FIELDS_MAG else None
        baro = None
        if fu & FIELDS_BARO:
            p_pa = m.abs_pressure * 100.0
            if fu & 0x800 and math.isfinite(m.pressure_alt):
                alt = float(m.pressure_alt)
            else:
                from autopilot.frames import alt_from_pressure
                alt = alt_from_pressure(p_pa)
            baro = BaroSample(t, p_pa, alt, float(m.temperature))
        gps, self.pending_gps = self.pending_gps, None
        frame = SensorFrame(t, imu, self._apply_failure("gps", gps, t), self._apply_failure("baro", baro, t),
                            self._apply_failure("mag", mag, t))
        truth = self.truth.state if self.truth is not None else None
        out = self.stack.step(t, StackInput(frame, self.voltage_v, self.current_a, self.crashed, truth))
        self.vehicle.on_status(out)
        if self.flight_log is not None:
            self.flight_log.step(out, self._truth)
        self.last_out = out
        self._stepped = True
        self.steps += 1
        self._send_controls(t)
        self.vehicle.truth = self.truth

    def _send_controls(self, t_us: int) -> None:
        out = self.last_out
        controls = [0.0] * 16
        armed = False
        if out is not None:
            armed = bool(out.armed)
            for i, u in enumerate(out.motors[:16]):
                controls[i] = min(1.0, max(0.0, float(u))) if u == u else 0.0
            for i, (kind, fraction, stuck) in self.motor_faults.items():
                controls[i] = 0.0 if kind == "off" else (stuck if kind == "stuck" else controls[i] * fraction)
        mode = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (M.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0)
        flags = 0 if self.hitl is not None else LOCKSTEP_FLAG
        self._send_sim(M.MAVLink_hil_actuator_controls_message(t_us, controls, mode, flags))

    # ------------------------------------------------------------------ main loop
    def service(self, wall: float) -> None:
        self.net.service(self.t_us, wall)
        if self.net.take_reboot_request():       # MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, ACK already sent
            self.log("reboot: flight stack restarted (parameters kept)")
            self._reboot()

    def run(self) -> int:
        sim_url = self.hitl.describe() if self.hitl is not None else "tcp:%s:%d" % self.cfg.simulator
        self.log(f"flight stack {self.sysid} ({self.geom.name}) up: {self.net.describe()}, "
                 f"simulator {sim_url}{', truth control' if self.cfg.truth_control else ''}")
        udp = self.net.sockets()
        next_service = 0.0
        while self.running:
            wall = time.monotonic()
            if self.hitl is not None:
                self.hitl.service(wall, M.MAVLink_heartbeat_message(
                    self.geom.mav_type, M.MAV_AUTOPILOT_PX4, 0, 0, M.MAV_STATE_ACTIVE, 3))
                fd = self.hitl.fileno()
                sim_r = [fd] if fd is not None else []
            else:
                if self.sock is None and wall >= self._next_connect:
                    self._connect(wall)
                sim_r = [self.sock] if self.sock is not None else []
            rlist = list(udp) + sim_r
            timeout = max(0.0, min(next_service - wall, SERVICE_S))
            if self.sock is None and self.hitl is None:
                timeout = max(0.0, min(timeout, self._next_connect - wall))
            try:
                r, _, _ = select.select(rlist, [], [], timeout)
            except InterruptedError:
                r = []
            except (OSError, ValueError):
                r = []
                if self.sock is not None and self.sock.fileno() < 0:
                    self.sock = None
            if sim_r and sim_r[0] in r:
                self._read_sim()
            wall = time.monotonic()
            if wall >= next_service or any(s in r for s in udp):
                self.service(wall)
                next_service = wall + SERVICE_S
        self.close()
        return 0

    def close(self) -> None:
        if self.hitl is not None:
            self.hitl.close()
        if self.sock is not None:
            try:
                self.sock.close()
            except OSError:
                pass
            self.sock = None
        if self.flight_log is not None:
            self.flight_log.close()
        self.net.close()
        extra = f", {self.hitl.stats['skipped']} stale HIL_SENSOR skipped" if self.hitl is not None else ""
        self.log(f"stopped after {self.steps} steps{extra}")


def install_signal_handlers(client: HilClient) -> None:
    def stop(signum, frame):
        client.running = False
    signal.signal(signal.SIGINT, stop)
    signal.signal(signal.SIGTERM, stop)
