"""The vehicle's zenoh bus (shell): publishes the PX4-named topics, takes offboard setpoints and commands.

    bus = open_bus(instance=N, sysid=N + 1)          # peer, loopback, listens on tcp/127.0.0.1:7447+N
    bus.bind(link=vehicle_link, send=link_service.send, log=log, estimator=external_estimator_or_None)
    ...  bus.record_sensors(frame)              # main thread, every control tick (the frame the stack got)
    ...  bus.publish(t_us, status, truth)       # main thread, after every batch of control ticks
    bus.close()

Topics are ``hexa/<sysid>/<topic>`` with the names and wire format of :mod:`autopilot.bus_encoding`
(docs/zenoh.md).  Rates are in **simulation time** (``BusRates``); telemetry uses
``CongestionControl.DROP`` (a slow subscriber never stalls the vehicle), commands and their acks
``BLOCK`` + ``RELIABLE``.

Threading: zenoh subscriber callbacks run on zenoh's threads.  They only decode and append to a
``deque`` (thread-safe append/popleft); every effect on the flight stack happens in :meth:`Bus.publish`
in the vehicle's main thread, through the same validation as the MAVLink path (the command handler of
the bound :class:`~autopilot.mavlink.vehicle_link.MavlinkVehicle` for ``fmu/in/vehicle_command``, the
SET_POSITION_TARGET_LOCAL_NED checks for ``fmu/in/trajectory_setpoint``).  The bus reads only explicit
values: the flight stack's :class:`~autopilot.stack_io.FlightStatus`, the sensor frames it is handed
and the simulator's ground truth.

Defaults (safe): peer mode, multicast and gossip scouting off, one listen endpoint
``tcp/127.0.0.1:7447+N`` (``DEFAULT_PORT_BASE + instance``), no connect endpoints.  ``--zenoh-listen``
replaces the listen endpoint, ``--zenoh-connect`` adds connect endpoints (e.g. another host's router),
``--zenoh-config FILE`` starts from a zenoh JSON5 file instead of these defaults (listen/connect options
still override its endpoints).  Opening takes a few ms (the 500 ms default scouting delay only applies
with multicast scouting on).
"""
from __future__ import annotations

import json
import math
import time
from collections import deque
from dataclasses import dataclass

from autopilot import bus_encoding as enc

DEFAULT_PORT_BASE = 7447
PREFIX = "hexa"
PROXIMITY_M = 1.0
PROXIMITY_CLEAR_M = 1.5
PEER_STALE_S = 1.0            # wall seconds after which another vehicle's ground truth is ignored

# PX4 nav_state values (vehicle_status.msg) for our modes
class BusError(RuntimeError):
    """The bus could not be configured or opened (one-line message)."""


class BusPortInUseError(BusError):
    """The zenoh listen port is held by another process (``zenoh port tcp/127.0.0.1:7447 already in use``)."""


@dataclass
class BusRates:
    """Publication rates, Hz of simulation time (0 = off)."""
    local_position: float = 50.0
    attitude: float = 50.0
    odometry: float = 50.0
    actuator_motors: float = 25.0
    ground_truth: float = 30.0
    status: float = 5.0            # estimator_status, vehicle_status, battery_status, land detector, mission
    sensors: bool = True           # sim/sensors/*: every sample (IMU batched)
    imu_batch: int = 10            # IMU samples per payload (250 Hz -> 25 payloads/s)
    proximity: float = 10.0        # vehicle-vehicle proximity check

    def finest_period_us(self) -> int:
        """The shortest publication period, us of simulation time (0 when every stream is off).

        The shell calls ``Bus.publish`` at least this often in simulation time, so a loaded machine that runs
        the loop in coarse batches still publishes every stream at its rate in simulation time.

        Returns
        -------
        int
            ``1e6 / max(rate)`` over the periodic streams, us; 0 when all are off.
        """
        fastest = max(self.local_position, self.attitude, self.odometry, self.actuator_motors,
                      self.ground_truth, self.status, self.proximity)
        return int(1e6 / fastest) if fastest > 0 else 0


def default_endpoint(instance: int) -> str:
    return f"tcp/127.0.0.1:{DEFAULT_PORT_BASE + int(instance)}"


def build_config(instance: int = 0, listen: str | None = None, connect=(), config_file: str | None = None):
    """The zenoh.Config for a vehicle (see the module docstring for the defaults)."""
    import zenoh
    connect = [c for c in (connect or []) if c]
    if config_file:
        try:
            conf = zenoh.Config.from_file(config_file)
        except Exception as e:        # zenoh raises ZError with a multi-line message
            msg = " ".join(str(e).split())
            raise BusError(f"--zenoh-config {config_file}: {msg[:300]}") from None
        if listen:
            conf.insert_json5("listen/endpoints", json.dumps([listen]))
        if connect:
            conf.insert_json5("connect/endpoints", json.dumps(connect))
        return conf
    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("scouting/gossip/enabled", "false")
    conf.insert_json5("listen/endpoints", json.dumps([listen or default_endpoint(instance)]))
    conf.insert_json5("connect/endpoints", json.dumps(connect))
    return conf


def open_session(instance: int = 0, listen: str | None = None, connect=(), config_file: str | None = None):
    import zenoh
    conf = build_config(instance, listen, connect, config_file)
    try:
        return zenoh.open(conf)
    except Exception as e:
        msg = " ".join(str(e).split())
        where = listen or (default_endpoint(instance) if not config_file else config_file)
        if "Address already in use" in msg:
            raise BusPortInUseError(f"zenoh port {where} already in use") from None
        raise BusError(f"zenoh open failed ({where}): {msg[:300]}") from None


def open_bus(instance: int = 0, sysid: int | None = None, listen: str | None = None, connect=(),
             config_file: str | None = None, rates: BusRates | None = None, components=("autopilot", "sim"),
             proximity: bool = True) -> "Bus":
    t0 = time.perf_counter()
    session = open_session(instance, listen, connect, config_file)
    bus = Bus(session, instance + 1 if sysid is None else sysid, rates=rates, components=components,
              proximity=proximity)
    bus.open_ms = (time.perf_counter() - t0) * 1e3
    bus.endpoint = listen or (default_endpoint(instance) if not config_file else f"config {config_file}")
    return bus


def _fin(v) -> bool:
    return isinstance(v, (int, float)) and math.isfinite(v)


class Bus:
    TELEMETRY = ("fmu/out/vehicle_local_position", "fmu/out/vehicle_attitude", "fmu/out/vehicle_odometry",
                 "fmu/out/estimator_status", "fmu/out/vehicle_status", "fmu/out/battery_status",
                 "fmu/out/actuator_motors", "fmu/out/vehicle_land_detected", "fmu/out/mission_progress",
                 "sim/ground_truth", "sim/sensors/imu", "sim/sensors/gps", "sim/sensors/baro", "sim/sensors/mag")

    def __init__(self, session, sysid: int, *, rates: BusRates | None = None, components=("autopilot", "sim"),
                 proximity: bool = True):
        import zenoh
        self.z = zenoh
        self.session = session
        self.sysid = int(sysid)
        self.prefix = f"{PREFIX}/{self.sysid}"
        self.rates = rates or BusRates()
        self.open_ms = 0.0
        self.endpoint = ""
        self._closed = False
        self.pubs = {}
        self.schemas = {}
        # matching[name]: some subscriber wants this topic (kept by zenoh's matching listeners); nothing is
        # encoded for a topic nobody subscribes to, so an unwatched bus costs next to nothing
        self.matching: dict[str, bool] = {}
        self._listeners = []
        for name in self.TELEMETRY:
            pub = session.declare_publisher(
                f"{self.prefix}/{name}", congestion_control=zenoh.CongestionControl.DROP,
                priority=zenoh.Priority.DATA, reliability=zenoh.Reliability.RELIABLE)
            self.pubs[name] = pub
            self.schemas[name] = enc.schema(name)
            self.matching[name] = False
            try:
                self._listeners.append(pub.declare_matching_listener(
                    lambda st, name=name: self.matching.__setitem__(name, bool(st.matching))))
                self.matching[name] = bool(pub.matching_status.matching)
            except Exception:                # no matching support: always publish
                self.matching[name] = True
        self.pubs["fmu/out/vehicle_command_ack"] = session.declare_publisher(
            f"{self.prefix}/fmu/out/vehicle_command_ack", congestion_control=zenoh.CongestionControl.BLOCK,
            priority=zenoh.Priority.INTERACTIVE_HIGH, reliability=zenoh.Reliability.RELIABLE)
        self.inbox: deque = deque(maxlen=1024)        # zenoh callbacks -> main thread; oldest dropped when full
        self.rx_errors = 0
        self.rx_count = 0
        self.rejected = 0
        self.subs = [session.declare_subscriber(f"{self.prefix}/fmu/in/trajectory_setpoint", self._on_in),
                     session.declare_subscriber(f"{self.prefix}/fmu/in/vehicle_command", self._on_in)]
        self.tokens = [session.liveliness().declare_token(f"{self.prefix}/alive/{c}") for c in components]
        # vehicle-vehicle proximity (fleets): the other vehicles' ground truth, newest per sysid
        self.others: dict[int, tuple] = {}
        self.near: set[int] = set()
        self.proximity_events: deque = deque(maxlen=256)     # (t_us, sysid, dist_m), newest kept
        if proximity:
            self.subs.append(session.declare_subscriber(f"{PREFIX}/*/sim/ground_truth", self._on_other_truth,
                                                        allowed_origin=zenoh.Locality.REMOTE))
        self._due: dict[str, int] = {}
        self._frames: list = []          # sensor frames since the last publish() (drained there, one per tick)
        self._link = None
        self._send = None
        self._log = None
        self._estimator = None
        self._imu: list = []
        self._aux: list = []
        self._last_status_key = None
        self.published = 0
        # --estimator external: the localizer process's output, fed to the bound estimator in publish()
        self.loc_inbox: deque = deque(maxlen=256)     # localizer estimates -> main thread; oldest dropped
        self.loc_rx = 0
        self._loc_sub = None

    LOCALIZER_TOPICS = ("fmu/out/vehicle_odometry", "fmu/out/vehicle_local_position", "fmu/out/estimator_status")

    def subscribe_localizer(self, prefix: str | None = None) -> None:
        """``--estimator external``: take the estimate of ``python -m autopilot.shell.localizer`` (``<prefix>/fmu/out/
        {vehicle_odometry,vehicle_local_position,estimator_status}``, default prefix ``hexa/<sysid>/localizer``)
        and hand it to the bound estimator's ``feed`` in :meth:`publish`.  The sensors go out every publish()
        (no IMU batching) so the localizer's estimate is as fresh as possible."""
        prefix = (prefix or f"{self.prefix}/localizer").rstrip("/")
        self.localizer_prefix = prefix
        self.rates.imu_batch = 1
        self._loc_sub = self.session.declare_subscriber(f"{prefix}/fmu/out/*", self._on_localizer,
                                                        allowed_origin=self.z.Locality.REMOTE)
        self.subs.append(self._loc_sub)

    # ------------------------------------------------------------------ zenoh threads: decode + enqueue only
    def _on_localizer(self, sample) -> None:
        try:
            sch, rows = enc.decode_values(sample.payload.to_bytes())
        except Exception:
            self.rx_errors += 1
            return
        if sch.name in self.LOCALIZER_TOPICS:
            self.loc_inbox.append((sch.name, rows, time.monotonic()))

    def _on_in(self, sample) -> None:
        try:
            sch, rows = enc.decode_values(sample.payload.to_bytes())
        except Exception:
            self.rx_errors += 1
            return
        if sch.name not in ("fmu/in/trajectory_setpoint", "fmu/in/vehicle_command"):
            self.rx_errors += 1
            return
        for r in rows:
            self.inbox.append((sch.name, r, time.monotonic()))

    def _on_other_truth(self, sample) -> None:
        try:
            parts = str(sample.key_expr).split("/")
            sid = int(parts[1])
            if sid == self.sysid or not 1 <= sid <= 255:      # MAVLink sysids only: `others` stays <= 255 entries
                return
            d = enc.decode_one(sample.payload.to_bytes(), "sim/ground_truth")
        except Exception:
            return
        self.others[sid] = (time.monotonic(), d["lat_deg"], d["lon_deg"], d["alt_amsl_m"], d["on_ground"],
                            d["timestamp_us"])

    # ------------------------------------------------------------------ main thread
    def bind(self, link=None, send=None, log=None, estimator=None) -> None:
        """Connect the bus's inputs to the vehicle (once, by the shell that composes it).

        Parameters
        ----------
        link : MavlinkVehicle or None
            Handles ``fmu/in/vehicle_command`` (as COMMAND_LONG) and ``fmu/in/trajectory_setpoint``
            (stored as an offboard setpoint after the MAVLink checks).
        send : callable or None
            ``send(outs, wall_s)``: sends the messages a command produced besides its ack (MAVLink).
        log : callable or None
            ``log(text)`` for one-line notices.
        estimator : ExternalEstimator or None
            Fed with the localizer process's records (``--estimator external``).
        """
        self._link, self._send, self._log, self._estimator = link, send, log, estimator

    def record_sensors(self, frame) -> None:
        """Queue one control tick's sensor frame for ``sim/sensors/*`` (every sample goes out, not only the last).

        Parameters
        ----------
        frame : SensorFrame
            The frame the flight stack was handed this tick.
        """
        if self.rates.sensors and not self._closed:
            self._frames.append(frame)

    def detach(self) -> None:
        """Drop the queued sensor frames (a run that stops publishing for a while)."""
        self._frames.clear()
        self._imu.clear()
        self._aux.clear()

    def _is_due(self, name: str, t_us: int, rate_hz: float) -> bool:
        if rate_hz <= 0:
            return False
        nxt = self._due.get(name)
        if nxt is not None and t_us < nxt:
            return False
        period = int(1e6 / rate_hz)
        # keep the average rate exact when publish() is called at a coarser step (catch up one period)
        self._due[name] = t_us + period if nxt is None or t_us - nxt >= 2 * period else nxt + period
        return True

    def _put(self, name: str, *records) -> None:
        if not self.matching[name]:
            return
        sch = self.schemas[name]
        try:
            self.pubs[name].put(enc.encode_values(sch, *records))
            self.published += 1
        except Exception:
            pass

    def publish(self, t_us: int, status, truth=None) -> None:
        """Apply queued inputs, then publish what is due at vehicle time ``t_us``.

        Parameters
        ----------
        t_us : int
            Vehicle time, us.
        status : FlightStatus
            The flight stack's current status.
        truth : GroundTruth or None
            The simulator's ground truth at ``t_us`` (``sim/ground_truth`` and the proximity check).
        """
        if self._closed:
            return
        wall = time.monotonic()
        if self.inbox:
            self._apply_inbox(t_us, wall)
        if self.loc_inbox:
            self.feed_localizer()
        t = t_us
        r = self.rates
        self._publish_sensors(t)
        st = status.state
        mt = self.matching
        if st is not None:
            if self._is_due("lpos", t, r.local_position) and mt["fmu/out/vehicle_local_position"]:
                self._put_local_position(status, st, t)
            if self._is_due("att", t, r.attitude) and mt["fmu/out/vehicle_attitude"]:
                self._put("fmu/out/vehicle_attitude", (t, st.t_us) + tuple(st.q_wxyz))
            if self._is_due("odom", t, r.odometry) and mt["fmu/out/vehicle_odometry"]:
                self._put("fmu/out/vehicle_odometry", odometry_record_from_status(status, st, t))
        if self._is_due("motors", t, r.actuator_motors) and mt["fmu/out/actuator_motors"]:
            m = tuple(float(v) for v in status.motors)[:12]
            self._put("fmu/out/actuator_motors", (t, int(bool(status.armed)), len(m))
                      + m + (math.nan,) * (12 - len(m)))
        if truth is not None and self._is_due("truth", t, r.ground_truth) and mt["sim/ground_truth"]:
            gt = truth
            s = gt.state
            self._put("sim/ground_truth", (t, *s.pos_ned_m, *s.vel_ned_m_s, *s.q_wxyz, *s.rate_frd_rad_s,
                                           gt.lat_deg, gt.lon_deg, gt.alt_amsl_m, int(bool(gt.on_ground)),
                                           int(bool(gt.crashed))))
        nav = status.nav
        key = (status.armed, status.mode, status.landed, status.in_takeoff, nav.mission_cur, nav.mission_state,
               nav.mission_count)
        changed = key != self._last_status_key
        if self._is_due("status", t, r.status) or changed:
            self._last_status_key = key
            self._put_status(status, t)
        if truth is not None and self.others and self._is_due("prox", t, r.proximity):
            self._check_proximity(t, truth, wall)

    def feed_localizer(self) -> None:
        """Main thread: the queued localizer records to the bound ExternalEstimator."""
        feed = getattr(self._estimator, "feed", None)
        while self.loc_inbox:
            try:
                name, rows, rx_wall = self.loc_inbox.popleft()
            except IndexError:
                break
            if feed is None:
                continue
            for r in rows:
                self.loc_rx += 1
                try:
                    feed(name, r, rx_wall)
                except Exception:
                    self.rx_errors += 1

    # ------------------------------------------------------------------ publishers
    def _publish_sensors(self, t: int) -> None:
        frames = self._frames
        if not frames:
            return
        mt = self.matching
        if not (mt["sim/sensors/imu"] or mt["sim/sensors/gps"] or mt["sim/sensors/baro"] or mt["sim/sensors/mag"]):
            frames.clear()
            self._imu.clear()
            self._aux.clear()
            return
        imu, aux = self._imu, self._aux
        for f in frames:
            i = f.imu
            imu.append((i.t_us, *i.accel_frd_m_s2, *i.gyro_frd_rad_s))
            g = f.gps
            if g is not None:
                aux.append(("sim/sensors/gps", (f.t_us, g.t_us, g.lat_deg, g.lon_deg, g.alt_amsl_m)
                            + tuple(g.vel_ned_m_s) + (g.eph_m, g.epv_m, int(g.fix_type), int(g.satellites) & 0xFF)))
            b = f.baro
            if b is not None:
                aux.append(("sim/sensors/baro", (f.t_us, b.pressure_pa, b.alt_amsl_m, b.temperature_c)))
            m = f.mag
            if m is not None:
                aux.append(("sim/sensors/mag", (f.t_us,) + tuple(m.field_frd_gauss)))
        frames.clear()
        if len(imu) >= self.rates.imu_batch:
            # the samples that arrived with (or before) the IMU samples go first, so a consumer that
            # rebuilds per-tick sensor frames has them when the IMU batch arrives
            for name, rec in aux:
                self._put(name, rec)
            aux.clear()
            self._put("sim/sensors/imu", *imu)
            imu.clear()

    def _put_local_position(self, status, st, t: int) -> None:
        es = status.estimator
        o = status.origin_lla
        q = st.q_wxyz
        heading = math.atan2(2.0 * (q[0] * q[3] + q[1] * q[2]), 1.0 - 2.0 * (q[2] * q[2] + q[3] * q[3]))
        if es is not None:
            xy = z = int(bool(es.local_position_valid))
            vxy = int(bool(es.flags & 2))
            vz = int(bool(es.flags & 4))
            eph, epv = es.pos_horiz_accuracy_m, es.pos_vert_accuracy_m
        else:
            xy = z = vxy = vz = 1
            eph = epv = 0.0
        ref = o if o is not None else (math.nan, math.nan, math.nan)
        glob = int(o is not None and bool(xy))
        self._put("fmu/out/vehicle_local_position",
                  (t, st.t_us) + tuple(st.pos_ned_m) + tuple(st.vel_ned_m_s) + tuple(st.accel_ned_m_s2)
                  + (heading, xy, z, vxy, vz, glob, glob) + tuple(ref) + (eph, epv))

    def _put_status(self, c, t: int) -> None:
        from autopilot.modes.mode_table import custom_mode, nav_state
        mode = int(c.mode)
        try:
            cm, ns = custom_mode(c.mode), nav_state(c.mode)
        except Exception:
            cm, ns = 0, 255
        self._put("fmu/out/vehicle_status",
                  (t, 2 if c.armed else 1, ns, mode & 0xFF, cm, int(bool(c.failsafe)),
                   int(bool(c.prearm_ok)), int(bool(c.crashed)), self.sysid & 0xFF, 1,
                   int(c.t_armed_us) if c.armed else 0))
        es = c.estimator
        if es is not None:
            self._put("fmu/out/estimator_status", estimator_status_record(es, t, c.estimator_source))
        b = c.battery
        self._put("fmu/out/battery_status", (t, b.voltage_v, b.current_a, b.remaining, b.consumed_mah,
                                             int(b.cell_count) & 0xFF, int(c.battery_warning) & 0xFF))
        self._put("fmu/out/vehicle_land_detected", (t, int(bool(c.landed)), int(bool(c.landed)),
                                                    int(bool(c.in_takeoff)), int(bool(c.took_off))))
        nav = c.nav
        total = nav.mission_count
        self._put("fmu/out/mission_progress", (t, int(nav.mission_cur), total, int(nav.mission_state) & 0xFF,
                                               int(nav.mission_state == 5), int(nav.mission_version)))

    # ------------------------------------------------------------------ inputs
    def _apply_inbox(self, t: int, wall: float) -> None:
        while self.inbox:
            try:
                name, rec, _rx_wall = self.inbox.popleft()
            except IndexError:
                break
            self.rx_count += 1
            try:
                if self._link is None:
                    continue
                if name == "fmu/in/trajectory_setpoint":
                    self._apply_setpoint(rec, t, wall)
                else:
                    self._apply_command(rec, t, wall)
            except Exception as e:        # never let one message take the vehicle down
                self.rx_errors += 1
                if self._log:
                    self._log(f"zenoh {name}: {type(e).__name__}: {e}")

    def _apply_setpoint(self, rec, t: int, wall: float) -> None:
        """Same checks as SET_POSITION_TARGET_LOCAL_NED in MAV_FRAME_LOCAL_NED (NaN = not controlled)."""
        from autopilot.messages import TrajectorySetpoint
        from autopilot.stack_io import OffboardSetpoint
        v = self._link
        vals = (rec[1], rec[2], rec[3], rec[4], rec[5], rec[6], rec[7], rec[8], rec[9], rec[13], rec[14])
        if any(math.isinf(x) for x in vals) or any(x == x and abs(x) > 1e5 for x in vals):
            v.rejected_setpoints += 1
            self.rejected += 1
            return
        if all(x != x for x in vals[:9]):   # nothing controlled at all
            v.rejected_setpoints += 1
            self.rejected += 1
            return
        x, y, z, vx, vy, vz, ax, ay, az, yaw, yr = vals
        tr = TrajectorySetpoint(t, (x, y, z), (vx, vy, vz), (ax, ay, az), yaw, yr)
        v.store_offboard(OffboardSetpoint(t, traj=tr), t, wall)

    def _apply_command(self, rec, t: int, wall: float) -> None:
        from pymavlink.dialects.v20 import common as M
        d = dict(zip(enc.schema("fmu/in/vehicle_command").names, rec))
        msg = M.MAVLink_command_long_message(d["target_system"], d["target_component"], int(d["command"]) & 0xFFFF,
                                             d["confirmation"], *(d[f"param{i}"] for i in range(1, 8)))
        msg._header = M.MAVLink_header(msg.id, srcSystem=d["source_system"], srcComponent=d["source_component"])
        v = self._link
        v.t_us, v.wall_s = t, wall
        outs = v.commands.handle(msg, t, "api", "api")
        rest = []
        for o in outs:
            if o.msg.get_type() == "COMMAND_ACK":
                try:
                    self.pubs["fmu/out/vehicle_command_ack"].put(enc.encode_values(
                        enc.schema("fmu/out/vehicle_command_ack"),
                        (t, int(o.msg.command), int(o.msg.result), d["source_system"], d["source_component"])))
                except Exception:
                    pass
            else:
                rest.append(o)
        if rest and self._send is not None:
            self._send(rest, wall)

    # ------------------------------------------------------------------ fleets
    def _check_proximity(self, t_us: int, gt, wall: float) -> None:
        from autopilot.frames import lla_to_ned
        for sid, (rx, lat, lon, alt, on_ground, _ts) in list(self.others.items()):
            if wall - rx > PEER_STALE_S:
                self.near.discard(sid)
                continue
            n, e, dd = lla_to_ned(lat, lon, alt, gt.lat_deg, gt.lon_deg, gt.alt_amsl_m)
            dist = math.sqrt(n * n + e * e + dd * dd)
            if dist < PROXIMITY_M and sid not in self.near:
                self.near.add(sid)
                self.proximity_events.append((t_us, sid, dist))
                text = f"Proximity: vehicle {sid} at {dist:.2f} m"
                if self._log:
                    self._log(f"VEHICLE PROXIMITY: vehicle {sid} within {dist:.2f} m (< {PROXIMITY_M:g} m)")
                if self._link is not None and self._send is not None:
                    self._send(self._link.statustext(2, text), wall)
            elif dist > PROXIMITY_CLEAR_M:
                self.near.discard(sid)

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        self.detach()
        for lst in self._listeners:
            try:
                lst.undeclare()
            except Exception:
                pass
        for tok in self.tokens:
            try:
                tok.undeclare()
            except Exception:
                pass
        try:
            self.session.close()
        except Exception:
            pass


# ---------------------------------------------------------------------- record builders (shared with the localizer)
def odometry_record_from_status(status, st, t: int) -> tuple:
    """vehicle_odometry record from the flight stack's status (covariances when it flies on an estimate)."""
    var = status.variance
    if var is None:
        pv = ov = vv = (0.0, 0.0, 0.0)
        source = 1
    else:
        pv, ov, vv = var.pos_ned_m2, var.att_rad2, var.vel_ned_m2_s2
        source = status.estimator_source
    return ((t, st.t_us, 1) + tuple(st.pos_ned_m) + tuple(st.q_wxyz) + (1,) + tuple(st.vel_ned_m_s)
            + tuple(st.rate_frd_rad_s) + tuple(pv) + tuple(ov) + tuple(vv) + (0, 0, source))


def odometry_record(est, st, t: int, source: int | None = None) -> tuple:
    """vehicle_odometry record from a VehicleState and (optionally) an estimator's covariances."""
    truth = est is None
    if source is None:
        source = 1 if truth else getattr(est, "source", 0)
    if not truth and hasattr(est, "position_covariance_ned"):
        pv = est.position_covariance_ned()
        ov = est.attitude_covariance()
        vv = est.velocity_covariance_ned()
    else:
        pv = ov = vv = (0.0, 0.0, 0.0)
    return ((t, st.t_us, 1) + tuple(st.pos_ned_m) + tuple(st.q_wxyz) + (1,) + tuple(st.vel_ned_m_s)
            + tuple(st.rate_frd_rad_s) + tuple(pv) + tuple(ov) + tuple(vv) + (0, 0, source))


def estimator_status_record(es, t: int, source: int) -> tuple:
    return (t, es.t_us, int(es.flags), es.vel_ratio, es.pos_horiz_ratio, es.pos_vert_ratio, es.mag_ratio,
            es.pos_horiz_accuracy_m, es.pos_vert_accuracy_m, int(bool(es.attitude_valid)),
            int(bool(es.local_position_valid)), int(bool(es.global_position_valid)), int(bool(es.converged)),
            int(bool(es.diverged)), int(es.gps_rejected_count), int(es.bad_samples), source)
