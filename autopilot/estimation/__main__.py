"""``python -m autopilot.estimation``: the localizer as a separate process on the zenoh bus.

    python -m autopilot.estimation --bus tcp/127.0.0.1:7447 --sysid 1 [--prefix hexa/1/localizer]

Subscribes ``hexa/<sysid>/sim/sensors/{imu,gps,baro,mag}``, rebuilds the per-tick sensor frames
(every IMU sample, with the GNSS/baro/mag samples that arrived with it), runs
:class:`autopilot.estimation.ekf.Estimator` and publishes the estimate under ``--prefix`` (default
``hexa/<sysid>/localizer``, so it never mixes with the vehicle's own onboard estimate on
``hexa/<sysid>/fmu/out/...``), and listens on ``tcp/127.0.0.1:7647+N`` (N = sysid - 1) for its consumers
(peers do not forward each other's data, so a consumer connects to the vehicle *and* to the localizer):

* ``<prefix>/fmu/out/vehicle_odometry``, ``vehicle_local_position``, ``vehicle_attitude`` at 50 Hz of
  simulation time, ``estimator_status`` at 5 Hz (``source`` = 2).

Timestamps: ``timestamp_us`` is the simulation time of the newest IMU sample processed,
``timestamp_sample_us`` the estimate's time of validity; a consumer knows the estimate's age by comparing
with the vehicle's current simulation time (e.g. ``sim/ground_truth.timestamp_us``).  A liveliness token
``hexa/<sysid>/alive/localizer`` exists while the process runs.  Loopback-only, scouting off; ``--bus``
may be repeated (connect endpoints), ``--zenoh-config FILE`` replaces the defaults.
"""
from __future__ import annotations

import argparse
import json
import math
import queue
import signal
import sys
import time

from autopilot import bus_encoding as enc


def parse_args(argv=None):
    ap = argparse.ArgumentParser(prog="python -m autopilot.estimation", description=__doc__.splitlines()[0])
    ap.add_argument("--bus", action="append", default=[], help="zenoh endpoint to connect to (default "
                    "tcp/127.0.0.1:7447+sysid-1, the vehicle's own listen endpoint); repeatable")
    ap.add_argument("--sysid", type=int, default=1)
    ap.add_argument("--prefix", default=None, help="output key prefix (default hexa/<sysid>/localizer)")
    ap.add_argument("--listen", default=None, help="zenoh listen endpoint for consumers of the estimate (default "
                    "tcp/127.0.0.1:7647+sysid-1; 'none' = do not listen)")
    ap.add_argument("--zenoh-config", default=None, help="zenoh JSON5 config file (replaces the defaults)")
    ap.add_argument("--rate", type=float, default=50.0, help="estimate publication rate, Hz of sim time")
    ap.add_argument("--param", action="append", default=[], help="estimator parameter NAME=VALUE")
    ap.add_argument("--duration", type=float, default=None, help="exit after this many wall seconds")
    ap.add_argument("--quiet", action="store_true")
    return ap.parse_args(argv)


LISTEN_PORT_BASE = 7647


def default_listen(sysid: int) -> str:
    """Consumers connect here: in peer mode the vehicle does not forward the localizer's output."""
    return f"tcp/127.0.0.1:{LISTEN_PORT_BASE + sysid - 1}"


def build_config(args):
    import zenoh
    connect = args.bus or [f"tcp/127.0.0.1:{7447 + args.sysid - 1}"]
    if args.zenoh_config:
        try:
            conf = zenoh.Config.from_file(args.zenoh_config)
        except Exception as e:
            raise SystemExit(f"python -m autopilot.estimation: --zenoh-config {args.zenoh_config}: "
                             f"{' '.join(str(e).split())[:300]}")
        if args.bus:
            conf.insert_json5("connect/endpoints", json.dumps(connect))
        if args.listen:
            conf.insert_json5("listen/endpoints", json.dumps([] if args.listen == "none" else [args.listen]))
        return conf
    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("scouting/gossip/enabled", "false")
    listen = args.listen or default_listen(args.sysid)
    conf.insert_json5("listen/endpoints", json.dumps([] if listen == "none" else [listen]))
    conf.insert_json5("connect/endpoints", json.dumps(connect))
    return conf


class Localizer:
    """Sensor records in (any order across topics; IMU batches after their aux samples) -> estimates out."""

    def __init__(self, params, publish, rate_hz: float = 50.0, status_hz: float = 5.0):
        from autopilot.estimation.ekf import Estimator
        self._cls = Estimator
        self.params = params
        self.est = Estimator(params)
        self.publish = publish           # (topic name, record tuple) -> None
        self.period_us = int(1e6 / rate_hz)
        self.status_period_us = int(1e6 / status_hz)
        self.next_pub = None
        self.next_status = None
        self.gps: list = []
        self.baro: list = []
        self.mag: list = []
        self.last_t = None
        self.frames = 0
        self.resets = 0

    def on_record(self, name: str, r: tuple) -> None:
        from autopilot.messages import BaroSample, GpsSample, ImuSample, MagSample
        if name == "sim/sensors/imu":
            self._on_imu(ImuSample(r[0], (r[1], r[2], r[3]), (r[4], r[5], r[6])))
        elif name == "sim/sensors/gps":
            self.gps.append((r[0], GpsSample(r[1], r[2], r[3], r[4], (r[5], r[6], r[7]), r[8], r[9], r[10], r[11])))
        elif name == "sim/sensors/baro":
            self.baro.append((r[0], BaroSample(r[0], r[1], r[2], r[3])))
        elif name == "sim/sensors/mag":
            self.mag.append((r[0], MagSample(r[0], (r[1], r[2], r[3]))))

    @staticmethod
    def _take(buf: list, t: int):
        """The newest sample that arrived at or before t (older ones are dropped as superseded)."""
        got = None
        while buf and buf[0][0] <= t:
            got = buf.pop(0)[1]
        return got

    def _on_imu(self, imu) -> None:
        from autopilot.messages import SensorFrame
        t = imu.t_us
        if self.last_t is not None and t <= self.last_t:
            if t < self.last_t - 1_000_000:          # the simulation restarted: start over
                self.est = self._cls(self.params)
                self.next_pub = self.next_status = None
                self.resets += 1
            else:
                return                               # duplicate / out of order
        self.last_t = t
        frame = SensorFrame(t, imu, self._take(self.gps, t), self._take(self.baro, t), self._take(self.mag, t))
        self.est.update(frame)
        self.frames += 1
        if self.next_pub is None or t >= self.next_pub:
            self.next_pub = t + self.period_us
            self._publish_estimate(t)
        if self.next_status is None or t >= self.next_status:
            self.next_status = t + self.status_period_us
            from autopilot.shell.bus import estimator_status_record
            self.publish("fmu/out/estimator_status", estimator_status_record(self.est.status, t, 2))

    def _publish_estimate(self, t: int) -> None:
        from autopilot.shell.bus import odometry_record
        est = self.est
        st = est.state
        es = est.status
        self.publish("fmu/out/vehicle_odometry", odometry_record(est, st, t, source=2))
        self.publish("fmu/out/vehicle_attitude", (t, st.t_us) + tuple(st.q_wxyz))
        q = st.q_wxyz
        heading = math.atan2(2.0 * (q[0] * q[3] + q[1] * q[2]), 1.0 - 2.0 * (q[2] * q[2] + q[3] * q[3]))
        o = est.origin or (math.nan, math.nan, math.nan)
        valid = int(bool(es.local_position_valid))
        glob = int(bool(es.global_position_valid))
        self.publish("fmu/out/vehicle_local_position",
                     (t, st.t_us) + tuple(st.pos_ned_m) + tuple(st.vel_ned_m_s) + tuple(st.accel_ned_m_s2)
                     + (heading, valid, valid, int(bool(es.flags & 2)), int(bool(es.flags & 4)), glob, glob)
                     + tuple(o) + (es.pos_horiz_accuracy_m, es.pos_vert_accuracy_m))


def main(argv=None) -> int:
    args = parse_args(argv)
    import zenoh
    from autopilot.params import ParamError, build_registry
    overrides = {}
    for p in args.param:
        name, sep, value = p.partition("=")
        try:
            overrides[name.strip()] = float(value)
        except ValueError:
            print(f"python -m autopilot.estimation: --param {p!r}: expected NAME=VALUE", file=sys.stderr)
            return 2
    try:
        params = build_registry(overrides)
    except ParamError as e:
        print(f"python -m autopilot.estimation: --param: {e}", file=sys.stderr)
        return 2
    conf = build_config(args)
    t0 = time.perf_counter()
    try:
        session = zenoh.open(conf)
    except Exception as e:
        print(f"python -m autopilot.estimation: zenoh open failed: {' '.join(str(e).split())[:300]}", file=sys.stderr)
        return 2
    open_ms = (time.perf_counter() - t0) * 1e3
    src = f"hexa/{args.sysid}"
    prefix = (args.prefix or f"{src}/localizer").rstrip("/")
    pubs = {}
    for name in ("fmu/out/vehicle_odometry", "fmu/out/vehicle_local_position", "fmu/out/vehicle_attitude",
                 "fmu/out/estimator_status"):
        pubs[name] = (session.declare_publisher(f"{prefix}/{name}", congestion_control=zenoh.CongestionControl.DROP),
                      enc.schema(name))
    counts = {"out": 0}

    def publish(name, rec):
        pub, sch = pubs[name]
        pub.put(enc.encode_values(sch, rec))
        counts["out"] += 1

    loc = Localizer(params, publish, rate_hz=args.rate)
    inbox: queue.SimpleQueue = queue.SimpleQueue()
    errors = {"n": 0}

    def on_sample(sample):
        try:
            sch, rows = enc.decode_values(sample.payload.to_bytes())
        except Exception:
            errors["n"] += 1
            return
        inbox.put((sch.name, rows))

    sub = session.declare_subscriber(f"{src}/sim/sensors/*", on_sample)
    token = session.liveliness().declare_token(f"{src}/alive/localizer")
    running = {"on": True}

    def stop(signum, frame):
        running["on"] = False
    signal.signal(signal.SIGINT, stop)
    signal.signal(signal.SIGTERM, stop)
    if not args.quiet:
        print(f"localizer for vehicle {args.sysid}: in {src}/sim/sensors/*, out {prefix}/fmu/out/..., "
              f"listening on {args.listen or default_listen(args.sysid)}, zenoh open {open_ms:.1f} ms", file=sys.stderr, flush=True)
    end = None if args.duration is None else time.monotonic() + args.duration
    last_report = time.monotonic()
    while running["on"] and (end is None or time.monotonic() < end):
        try:
            name, rows = inbox.get(timeout=0.1)
        except queue.Empty:
            continue
        for r in rows:
            loc.on_record(name, r)
        if not args.quiet and time.monotonic() - last_report > 10.0:
            last_report = time.monotonic()
            st = loc.est.state
            print(f"localizer: {loc.frames} frames, t={st.t_us / 1e6:.1f} s, pos "
                  f"({st.pos_ned_m[0]:.2f}, {st.pos_ned_m[1]:.2f}, {st.pos_ned_m[2]:.2f})", file=sys.stderr, flush=True)
    try:
        token.undeclare()
        sub.undeclare()
    except Exception:
        pass
    session.close()
    if not args.quiet:
        print(f"localizer stopped: {loc.frames} frames in, {counts['out']} messages out, {errors['n']} bad payloads",
              file=sys.stderr, flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
