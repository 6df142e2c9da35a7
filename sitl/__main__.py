"""``python -m sitl``: a PX4-like hexarotor SITL vehicle on PX4's UDP ports.

Bad arguments and bad files give one clear line on stderr and exit status 2.
"""
from __future__ import annotations

import argparse
import math
import sys


def parse_home(text: str) -> tuple[float, float, float]:
    try:
        lat, lon, alt = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"--home {text!r}: expected LAT,LON,ALT_AMSL") from None
    if not (all(math.isfinite(v) for v in (lat, lon, alt)) and -90 <= lat <= 90 and -180 <= lon <= 180):
        raise argparse.ArgumentTypeError(f"--home {text!r}: latitude/longitude out of range")
    return lat, lon, alt


def parse_param(text: str) -> tuple[str, float]:
    name, sep, value = text.partition("=")
    try:
        if not sep:
            raise ValueError
        return name.strip(), float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--param {text!r}: expected NAME=VALUE") from None


class _OneLineParser(argparse.ArgumentParser):
    """Bad arguments: one line naming the problem, exit status 2 (no usage block)."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    ap = _OneLineParser(prog="python -m sitl", description=__doc__.splitlines()[0])
    ap.add_argument("--speed", type=float, default=1.0, help="sim seconds per wall second (0 = as fast as possible)")
    ap.add_argument("--instance", type=int, default=0, help="instance N: sysid N+1, ports +N")
    ap.add_argument("--home", type=parse_home, default=(47.397742, 8.545594, 488.0), help="LAT,LON,ALT_AMSL")
    ap.add_argument("--airframe", default="hexa_x", help="shipped airframe name or TOML file")
    ap.add_argument("--world", default=None, help="obstacle world (planning scenario JSON)")
    ap.add_argument("--wind", default=None, help="N,E[,D][:GUST_STD[:TAU]] or SPEED@FROM_DEG[:GUST_STD[:TAU]] m/s; "
                    "Dryden turbulence (MIL-F-8785C): MEAN:dryden[:W20|light|moderate|severe[:ALT_M]] "
                    "(W20 = wind at 20 ft, default the mean speed; scales at ALT_M, default 10 m)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--sensors", default="px4_gazebo", help="sensor noise preset (px4_gazebo, px4_sih, ideal)")
    ap.add_argument("--sensor-offsets", action="store_true",
                    help="uncalibrated sensors: gyro/accel/mag offsets, accel scale, IMU tilt fixed per seed")
    ap.add_argument("--log-dir", default=None,
                    help="write a .tlog per link here, and ULog flight logs (SDLOG_MODE: one per arming) under "
                         "DIR/log/YYYY-MM-DD/ (served by log download); DIR is the MAVLink FTP root")
    ap.add_argument("--ftp-root", default=None,
                    help="MAVLink FTP root directory (default: --log-dir, else a temporary directory)")
    ap.add_argument("--truth-control", action="store_true", help="fly on ground truth instead of the EKF")
    ap.add_argument("--stream-truth", action="store_true",
                    help="stream ground truth (HIL_STATE_QUATERNION) unasked (default: only on SET_MESSAGE_INTERVAL)")
    ap.add_argument("--estimator", choices=("ekf", "external"), default="ekf",
                    help="ekf: the in-process EKF; external: the estimate of a separate localizer process "
                         "(python -m autopilot.shell.localizer) received on the zenoh bus")
    ap.add_argument("--spawn-localizer", action="store_true",
                    help="with --estimator external: start python -m autopilot.shell.localizer as a child process")
    ap.add_argument("--localizer-lag-ms", type=float, default=60.0,
                    help="with --estimator external: hold the sim clock (bounded) while the newest estimate is "
                         "older than this many ms of sim time (0 = never wait)")
    ap.add_argument("--param", action="append", type=parse_param, default=[], help="NAME=VALUE (repeatable)")
    ap.add_argument("--duration", type=float, default=None, help="stop after this many sim seconds")
    ap.add_argument("--count", type=int, default=1, help="number of vehicles (instances N..N+count-1)")
    ap.add_argument("--quiet", action="store_true")
    ap.add_argument("--no-zenoh", action="store_true", help="do not open the zenoh bus")
    ap.add_argument("--zenoh-listen", default=None, help="zenoh listen endpoint (default tcp/127.0.0.1:7447+N)")
    ap.add_argument("--zenoh-connect", action="append", default=[], help="zenoh endpoint to connect to")
    ap.add_argument("--zenoh-config", default=None, help="zenoh JSON5 config file")
    ap.add_argument("--sim-only", action="store_true", help="simulator alone, PX4 simulator API on TCP 4560+N")
    from autopilot.shell.signing_service import add_signing_arguments
    add_signing_arguments(ap)
    from autopilot.shell.link_options import add_link_arguments
    add_link_arguments(ap)          # --bind, --insecure, --gcs-target, --api-target
    return ap


#: highest instance: sysid N + 1 must fit MAVLink's 1..254 (ports 14580+N, 18570+N stay below 19000)
MAX_INSTANCE = 200


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    from autopilot.shell.link_options import check_bind, insecure_host, probe_ports, vehicle_ports
    bind_error = check_bind(args)
    if not bind_error and args.count == 1 and 0 <= args.instance <= MAX_INSTANCE:   # ports taken: fail at start-up
        bind_error = probe_ports(args.bind, vehicle_ports(args.instance, args.sim_only))
        bind_error = bind_error and f"instance {args.instance}: {bind_error}"
    if bind_error:
        print(f"python -m sitl: {bind_error}", file=sys.stderr)
        return 2
    from sitl.airframe import AirframeError, load_airframe
    from sitl.environment import WindConfig
    from sitl.lockstep import SimConfig
    from sitl.sensors import PRESETS
    if args.speed < 0 or not math.isfinite(args.speed):
        print(f"python -m sitl: --speed {args.speed}: must be >= 0", file=sys.stderr)
        return 2
    if not (0 <= args.instance <= MAX_INSTANCE):
        print(f"python -m sitl: --instance {args.instance}: must be 0..{MAX_INSTANCE}", file=sys.stderr)
        return 2
    if args.sensors not in PRESETS:
        print(f"python -m sitl: --sensors {args.sensors!r}: unknown preset (known: {', '.join(sorted(PRESETS))})",
              file=sys.stderr)
        return 2
    try:
        load_airframe(args.airframe)            # check the file now: one clear line if it is bad
    except AirframeError as e:
        print(f"python -m sitl: {e}", file=sys.stderr)
        return 2
    try:
        wind = WindConfig.parse(args.wind) if args.wind else WindConfig()
    except ValueError as e:
        print(f"python -m sitl: {e}", file=sys.stderr)
        return 2
    world = None
    spawn = (0.0, 0.0, 0.0)
    if args.world:
        try:
            from sitl.world import load_world
            world = load_world(args.world)
        except (OSError, ValueError) as e:
            print(f"python -m sitl: {e}", file=sys.stderr)
            return 2
        sx, sy, _ = world.start
        spawn = (float(sy), float(sx), 0.0)         # ENU start -> NED ground point below it
    from autopilot.param_table import build_registry
    from autopilot.params import ParamError
    overrides = dict(args.param)
    try:
        build_registry(overrides, with_logger=args.log_dir is not None)
    except ParamError as e:
        print(f"python -m sitl: --param: {e}", file=sys.stderr)
        return 2
    if args.estimator == "external":
        if args.no_zenoh:
            print("python -m sitl: --estimator external needs the zenoh bus (drop --no-zenoh)", file=sys.stderr)
            return 2
        if args.sim_only:
            print("python -m sitl: --estimator external needs the flight stack (not --sim-only)", file=sys.stderr)
            return 2
    elif args.spawn_localizer:
        print("python -m sitl: --spawn-localizer needs --estimator external", file=sys.stderr)
        return 2
    if not (args.localizer_lag_ms >= 0 and math.isfinite(args.localizer_lag_ms)):
        print(f"python -m sitl: --localizer-lag-ms {args.localizer_lag_ms}: must be >= 0", file=sys.stderr)
        return 2
    from autopilot.shell.signing_service import SigningConfigError, signing_config_from_args
    try:
        signing = signing_config_from_args(args, args.instance, args.log_dir)
    except SigningConfigError as e:
        print(f"python -m sitl: {e}", file=sys.stderr)
        return 2
    if args.count > 1:
        from sitl.fleet import run_fleet          # one process per instance, sharing the world
        return run_fleet(args, sys.argv[1:] if argv is None else list(argv))
    sim_cfg = SimConfig(airframe=args.airframe, home_lla=args.home, seed=args.seed, sensor_preset=args.sensors,
                        wind=wind, spawn_ned_m=spawn, sensor_offsets=args.sensor_offsets)
    if args.sim_only:
        from sitl.hil_server import run_sim_only  # PX4 simulator MAVLink API on TCP 4560+N
        return run_sim_only(args, sim_cfg, world)
    bus = None
    if not args.no_zenoh:
        try:
            from autopilot.shell.bus import open_bus
            bus = open_bus(instance=args.instance, sysid=args.instance + 1, listen=args.zenoh_listen,
                           connect=args.zenoh_connect, config_file=args.zenoh_config)
        except ImportError:
            bus = None
            if args.estimator == "external":
                print("python -m sitl: --estimator external needs the zenoh bus (eclipse-zenoh not installed)",
                      file=sys.stderr)
                return 2
        except Exception as e:
            from autopilot.shell.bus import BusPortInUseError
            where = f"instance {args.instance}: " if isinstance(e, BusPortInUseError) else "cannot open the zenoh bus: "
            print(f"python -m sitl: {where}{e}", file=sys.stderr)
            return 2
    from sitl.app import AppConfig, VehicleApp, install_signal_handlers
    cfg = AppConfig(sim=sim_cfg,
                    speed=args.speed, instance=args.instance, truth_control=args.truth_control, log_dir=args.log_dir,
                    world=world, param_overrides=overrides, duration_s=args.duration, quiet=args.quiet, zenoh=bus,
                    estimator=args.estimator, localizer_lag_ms=args.localizer_lag_ms, signing=signing,
                    bind_host=args.bind, gcs_target=args.gcs_target, api_target=args.api_target,
                    insecure_host=insecure_host(args), ftp_root=args.ftp_root)
    try:
        app = VehicleApp(cfg)
    except OSError as e:
        from autopilot.shell.endpoint import PortInUseError
        if bus is not None:
            bus.close()
        what = "" if isinstance(e, PortInUseError) else "cannot open the MAVLink ports: "
        print(f"python -m sitl: instance {args.instance}: {what}{e}", file=sys.stderr)
        return 2
    install_signal_handlers(app)
    if args.stream_truth:
        app.net.vehicle.stream_truth()
    child = None
    if args.spawn_localizer:
        from autopilot.shell.bus import default_endpoint
        endpoint = args.zenoh_listen or default_endpoint(args.instance)
        child = spawn_localizer(endpoint, args.instance + 1, args.param, args.quiet)
        app.log(f"external localizer started (pid {child.pid}), connecting to {endpoint}")
    try:
        return app.run()
    finally:
        if child is not None:
            stop_child(child)


def spawn_localizer(endpoint: str, sysid: int, params, quiet: bool):
    """``python -m autopilot.shell.localizer`` as a child (same process group: a terminal's Ctrl-C reaches both;
    on Linux it also gets SIGTERM if the vehicle dies)."""
    import subprocess
    cmd = [sys.executable, "-m", "autopilot.shell.localizer", "--bus", endpoint, "--sysid", str(sysid)]
    for name, value in params:
        cmd += ["--param", f"{name}={value!r}"]
    if quiet:
        cmd.append("--quiet")

    def pdeathsig():
        try:
            import ctypes
            import signal
            ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)   # PR_SET_PDEATHSIG
        except Exception:
            pass
    import os
    import autopilot
    root = os.path.dirname(os.path.dirname(os.path.abspath(autopilot.__file__)))   # the same autopilot package
    env = dict(os.environ)
    env["PYTHONPATH"] = root + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    return subprocess.Popen(cmd, stdin=subprocess.DEVNULL, env=env,
                            preexec_fn=pdeathsig if sys.platform == "linux" else None)


def stop_child(child, timeout: float = 3.0) -> None:
    import signal
    import subprocess
    if child.poll() is None:
        try:
            child.send_signal(signal.SIGINT)
        except ProcessLookupError:
            pass
    try:
        child.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        child.kill()
        child.wait()


if __name__ == "__main__":
    sys.exit(main())
