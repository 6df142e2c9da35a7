"""``python -m autopilot.shell.localizer``: the localizer as a separate process on the zenoh bus.

    python -m autopilot.shell.localizer --bus tcp/127.0.0.1:7447 --sysid 1 [--prefix hexa/1/localizer]

Subscribes ``hexa/<sysid>/sim/sensors/{imu,gps,baro,mag}``, rebuilds the per-tick sensor frames
(every IMU sample, with the GNSS/baro/mag samples that arrived with it), runs the EKF
(:class:`autopilot.estimation.ekf.EkfEstimator`, built by :func:`autopilot.estimation.factory.make_estimator`)
and publishes the estimate under ``--prefix`` (default ``hexa/<sysid>/localizer``, so it never mixes with
the vehicle's own onboard estimate on ``hexa/<sysid>/fmu/out/...``), and listens on
``tcp/127.0.0.1:7647+N`` (N = sysid - 1) for its consumers (peers do not forward each other's data, so a
consumer connects to the vehicle *and* to the localizer):

* ``<prefix>/fmu/out/vehicle_odometry``, ``vehicle_local_position``, ``vehicle_attitude`` at 50 Hz of
  simulation time, ``estimator_status`` at 5 Hz (``source`` = 2).

Timestamps: ``timestamp_us`` is the simulation time of the newest IMU sample processed,
``timestamp_sample_us`` the estimate's time of validity; a consumer knows the estimate's age by comparing
with the vehicle's current simulation time (e.g. ``sim/ground_truth.timestamp_us``).  A liveliness token
``hexa/<sysid>/alive/localizer`` exists while the process runs.  Loopback-only, scouting off; ``--bus``
may be repeated (connect endpoints), ``--zenoh-config FILE`` replaces the defaults.

Shell code (wall clock, threads, sockets); the core it drives, :class:`Localizer`, is pure.
"""
from __future__ import annotations

import argparse
import json
import math
import queue
import signal
import sys
import time
from dataclasses import dataclass

from autopilot import bus_encoding as enc
from autopilot.estimation.factory import make_estimator
from autopilot.messages import BaroSample, GpsSample, ImuSample, MagSample, SensorFrame
from autopilot.shell.bus import estimator_status_record, odometry_record

PROG = "python -m autopilot.shell.localizer"
LISTEN_PORT_BASE = 7647
OUT_TOPICS = ("fmu/out/vehicle_odometry", "fmu/out/vehicle_local_position", "fmu/out/vehicle_attitude",
              "fmu/out/estimator_status")


@dataclass(frozen=True)
class LocalizerConfig:
    """Settings of the localizer process.

    Parameters
    ----------
    sysid : int
        MAVLink system id of the vehicle whose sensors are used (topics ``hexa/<sysid>/...``).
    bus : tuple of str
        zenoh endpoints to connect to; empty = ``tcp/127.0.0.1:7447+sysid-1`` (the vehicle's own).
    prefix : str or None
        Output key prefix; None = ``hexa/<sysid>/localizer``.
    listen : str or None
        zenoh listen endpoint for consumers; None = :func:`default_listen`, ``"none"`` = do not listen.
    zenoh_config : str or None
        zenoh JSON5 config file replacing the defaults.
    rate_hz : float
        Estimate publication rate, Hz of simulation time.
    param_overrides : tuple of (str, float)
        Estimator parameters ``(NAME, value)``.
    duration_s : float or None
        Exit after this many wall seconds (None: run until SIGINT/SIGTERM).
    quiet : bool
        No progress lines on stderr.
    """

    sysid: int = 1
    bus: tuple[str, ...] = ()
    prefix: str | None = None
    listen: str | None = None
    zenoh_config: str | None = None
    rate_hz: float = 50.0
    param_overrides: tuple[tuple[str, float], ...] = ()
    duration_s: float | None = None
    quiet: bool = False


def default_listen(sysid: int) -> str:
    """``tcp/127.0.0.1:<7647 + sysid - 1>``, where consumers connect for the estimate of vehicle ``sysid``
    (in peer mode the vehicle does not forward the localizer's output)."""
    return f"tcp/127.0.0.1:{LISTEN_PORT_BASE + sysid - 1}"


def build_config(cfg: LocalizerConfig):
    """The zenoh session config: peer, loopback, scouting off (or ``cfg.zenoh_config`` with overrides).

    Parameters
    ----------
    cfg : LocalizerConfig
        The process settings.

    Returns
    -------
    zenoh.Config
        The session config; a config file that cannot be read raises SystemExit with one line.
    """
    import zenoh
    connect = list(cfg.bus) or [f"tcp/127.0.0.1:{7447 + cfg.sysid - 1}"]
    if cfg.zenoh_config:
        try:
            conf = zenoh.Config.from_file(cfg.zenoh_config)
        except Exception as e:
            raise SystemExit(f"{PROG}: --zenoh-config {cfg.zenoh_config}: {' '.join(str(e).split())[:300]}")
        if cfg.bus:
            conf.insert_json5("connect/endpoints", json.dumps(connect))
        if cfg.listen:
            conf.insert_json5("listen/endpoints", json.dumps([] if cfg.listen == "none" else [cfg.listen]))
        return conf
    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("scouting/gossip/enabled", "false")
    listen = cfg.listen or default_listen(cfg.sysid)
    conf.insert_json5("listen/endpoints", json.dumps([] if listen == "none" else [listen]))
    conf.insert_json5("connect/endpoints", json.dumps(connect))
    return conf


class Localizer:
    """Sensor records in (any order across topics; IMU batches after their aux samples) -> estimates out.

    Pure: time is the records' simulation time.

    Parameters
    ----------
    params : ParamStore
        The estimator's parameters.
    publish : callable
        ``publish(topic, record)``: topic name (``"fmu/out/..."``) and record tuple (schema order).
    rate_hz : float
        Estimate publication rate, Hz of simulation time.
    status_hz : float
        estimator_status publication rate, Hz of simulation time.
    kind : str
        Estimator kind for :func:`~autopilot.estimation.factory.make_estimator` (default "ekf").
    """

    def __init__(self, params, publish, rate_hz: float = 50.0, status_hz: float = 5.0, kind: str = "ekf"):
        self.kind = kind
        self.params = params
        self.est = make_estimator(kind, params)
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
        """One decoded sensor record.

        Parameters
        ----------
        name : str
            Topic name below ``hexa/<sysid>/`` (``sim/sensors/imu``, ``.../gps``, ``.../baro``, ``.../mag``).
        r : tuple
            The record in schema order (:mod:`autopilot.bus_encoding`), times in us.
        """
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
        t = imu.t_us
        if self.last_t is not None and t <= self.last_t:
            if t < self.last_t - 1_000_000:          # the simulation restarted: start over
                self.est = make_estimator(self.kind, self.params)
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
            self.publish("fmu/out/estimator_status", estimator_status_record(self.est.status, t, 2))

    def _publish_estimate(self, t: int) -> None:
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


# ---------------------------------------------------------------------- the process
def main(cfg: LocalizerConfig) -> int:
    """Run the localizer process (settings ``cfg``) until SIGINT/SIGTERM or ``cfg.duration_s``.

    Returns the exit status: 0, or 2 for bad parameters / a zenoh session that does not open.
    """
    import zenoh
    from autopilot.param_table import build_registry
    from autopilot.params import ParamError
    try:
        params = build_registry(dict(cfg.param_overrides))
    except ParamError as e:
        print(f"{PROG}: --param: {e}", file=sys.stderr)
        return 2
    conf = build_config(cfg)
    t0 = time.perf_counter()
    try:
        session = zenoh.open(conf)
    except Exception as e:
        print(f"{PROG}: zenoh open failed: {' '.join(str(e).split())[:300]}", file=sys.stderr)
        return 2
    open_ms = (time.perf_counter() - t0) * 1e3
    src = f"hexa/{cfg.sysid}"
    prefix = (cfg.prefix or f"{src}/localizer").rstrip("/")
    pubs = {name: (session.declare_publisher(f"{prefix}/{name}", congestion_control=zenoh.CongestionControl.DROP),
                   enc.schema(name)) for name in OUT_TOPICS}
    counts = {"out": 0}

    def publish(name, rec):
        pub, sch = pubs[name]
        pub.put(enc.encode_values(sch, rec))
        counts["out"] += 1

    loc = Localizer(params, publish, rate_hz=cfg.rate_hz)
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
    if not cfg.quiet:
        print(f"localizer for vehicle {cfg.sysid}: in {src}/sim/sensors/*, out {prefix}/fmu/out/..., "
              f"listening on {cfg.listen or default_listen(cfg.sysid)}, zenoh open {open_ms:.1f} ms",
              file=sys.stderr, flush=True)
    _run(cfg, loc, inbox)
    try:
        token.undeclare()
        sub.undeclare()
    except Exception:
        pass
    session.close()
    if not cfg.quiet:
        print(f"localizer stopped: {loc.frames} frames in, {counts['out']} messages out, {errors['n']} bad payloads",
              file=sys.stderr, flush=True)
    return 0


def _run(cfg: LocalizerConfig, loc: Localizer, inbox: queue.SimpleQueue) -> None:
    """Main thread: hand the received records to the localizer until a signal or the duration ends."""
    running = {"on": True}

    def stop(signum, frame):
        running["on"] = False
    signal.signal(signal.SIGINT, stop)
    signal.signal(signal.SIGTERM, stop)
    end = None if cfg.duration_s is None else time.monotonic() + cfg.duration_s
    last_report = time.monotonic()
    while running["on"] and (end is None or time.monotonic() < end):
        try:
            name, rows = inbox.get(timeout=0.1)
        except queue.Empty:
            continue
        for r in rows:
            loc.on_record(name, r)
        if not cfg.quiet and time.monotonic() - last_report > 10.0:
            last_report = time.monotonic()
            st = loc.est.state
            print(f"localizer: {loc.frames} frames, t={st.t_us / 1e6:.1f} s, pos "
                  f"({st.pos_ned_m[0]:.2f}, {st.pos_ned_m[1]:.2f}, {st.pos_ned_m[2]:.2f})", file=sys.stderr, flush=True)


def build_parser() -> argparse.ArgumentParser:
    """The command line of ``python -m autopilot.shell.localizer``."""
    ap = argparse.ArgumentParser(prog=PROG, description=__doc__.splitlines()[0])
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
    return ap


def cli(argv=None) -> int:
    """Parse the command line (``argv``, default ``sys.argv[1:]``), then :func:`main`; returns the exit
    status (2 for a malformed ``--param``)."""
    args = build_parser().parse_args(argv)
    overrides = []
    for p in args.param:
        name, sep, value = p.partition("=")
        try:
            overrides.append((name.strip(), float(value)))
        except ValueError:
            print(f"{PROG}: --param {p!r}: expected NAME=VALUE", file=sys.stderr)
            return 2
    cfg = LocalizerConfig(sysid=args.sysid, bus=tuple(args.bus), prefix=args.prefix, listen=args.listen,
                          zenoh_config=args.zenoh_config, rate_hz=args.rate, param_overrides=tuple(overrides),
                          duration_s=args.duration, quiet=args.quiet)
    return main(cfg)


if __name__ == "__main__":
    sys.exit(cli())
