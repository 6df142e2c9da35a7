"""``python -m autopilot``: the flight stack alone, flying a simulator over PX4's simulator MAVLink API.

    python -m autopilot --simulator tcp:127.0.0.1:4560 | serial:PATH:BAUD | udp:HOST:PORT
                        [--instance N] [--truth-control] [--log-dir DIR]
                        [--param NAME=VALUE ...] [--airframe hexa_x]
                        [--signing gcs=POLICY,api=POLICY] [--signing-key FILE | --signing-passphrase TEXT]
                        [--bind HOST [--insecure]] [--gcs-target HOST:PORT] [--api-target HOST:PORT]

It is the TCP client of ``python -m sitl --sim-only`` (or of any PX4-compatible simulator), runs in
lockstep with it (its clock is the simulator's HIL_SENSOR time) and exposes the same ground-station
ports as ``python -m sitl``: GCS UDP 18570+N -> 14550, API UDP 14580+N -> 14540+N.  With
``serial:PATH:BAUD`` or ``udp:HOST:PORT`` it is the flight controller of a HITL simulator (``python -m
sitl --hitl``): free-running on its own wall clock, as a PX4 board with SYS_HITL=1
(:mod:`autopilot.shell.hitl_link`).  Bad arguments (and a serial port that cannot be opened) give one clear
line on stderr and exit status 2.
"""
from __future__ import annotations

import argparse
import sys


def _param(text: str) -> tuple[str, float]:
    name, sep, value = text.partition("=")
    try:
        if not sep or not name.strip():
            raise ValueError
        return name.strip(), float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--param {text!r}: expected NAME=VALUE") from None


class _OneLineParser(argparse.ArgumentParser):
    """Bad arguments: one line naming the problem, exit status 2 (no usage block)."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    from autopilot.shell.link_options import add_link_arguments
    ap = _OneLineParser(prog="python -m autopilot", description=__doc__.splitlines()[0])
    ap.add_argument("--simulator", default=None, help="tcp:HOST:PORT of the lockstep simulator (default "
                    "tcp:127.0.0.1:4560+N), or a free-running HITL link serial:PATH:BAUD / udp:HOST:PORT")
    ap.add_argument("--instance", type=int, default=0, help="instance N: sysid N+1, ports +N")
    ap.add_argument("--airframe", default="hexa_x", help="shipped airframe name or TOML file (control allocation)")
    ap.add_argument("--truth-control", action="store_true", help="fly on the simulator's ground truth instead of the EKF")
    ap.add_argument("--log-dir", default=None, help="write a .tlog per ground link here, and ULog "
                    "flight logs (SDLOG_MODE: one per arming) under DIR/log/YYYY-MM-DD/")
    ap.add_argument("--param", action="append", type=_param, default=[], help="NAME=VALUE (repeatable)")
    ap.add_argument("--quiet", action="store_true")
    from autopilot.shell.signing_service import add_signing_arguments
    add_signing_arguments(ap)
    add_link_arguments(ap)          # --bind, --insecure, --gcs-target, --api-target
    return ap


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    from autopilot.shell.link_options import check_bind, insecure_host, probe_ports, vehicle_ports
    bind_error = check_bind(args)
    if not bind_error and 0 <= args.instance <= 200:       # ports taken: fail before the slow start-up
        bind_error = probe_ports(args.bind, vehicle_ports(args.instance))
        bind_error = bind_error and f"instance {args.instance}: {bind_error}"
    if bind_error:
        print(f"python -m autopilot: {bind_error}", file=sys.stderr)
        return 2
    from autopilot.param_table import build_registry
    from autopilot.params import ParamError
    from autopilot.shell.hil_client import ClientConfig, ConfigError, HilClient, install_signal_handlers, \
        load_geometry, parse_simulator_url
    prog = "python -m autopilot"
    if not (0 <= args.instance <= 200):
        print(f"{prog}: --instance {args.instance}: must be 0..200", file=sys.stderr)
        return 2
    from autopilot.shell.hil_transport import LinkKind, LinkSpecError, parse_link
    try:
        if args.simulator and args.simulator.strip().split(":", 1)[0] in ("serial", "udp"):
            sim = parse_link(args.simulator, "--simulator", (LinkKind.SERIAL, LinkKind.UDP, LinkKind.TCP))
        else:
            sim = parse_simulator_url(args.simulator) if args.simulator else ("127.0.0.1", 4560 + args.instance)
        geom = load_geometry(args.airframe)
    except (ConfigError, LinkSpecError) as e:
        print(f"{prog}: {e}", file=sys.stderr)
        return 2
    overrides = dict(args.param)
    try:
        build_registry(overrides, with_logger=args.log_dir is not None)
    except ParamError as e:
        print(f"{prog}: --param: {e}", file=sys.stderr)
        return 2
    from autopilot.shell.signing_service import SigningConfigError, signing_config_from_args
    try:
        signing = signing_config_from_args(args, args.instance, args.log_dir)
    except SigningConfigError as e:
        print(f"{prog}: {e}", file=sys.stderr)
        return 2
    if not isinstance(sim, tuple):                        # a HITL link: the port must open (one line if not)
        from autopilot.shell.hil_transport import LinkDown, open_link
        probe = open_link(sim, server=False)
        try:
            probe.open()
        except LinkDown as e:
            print(f"{prog}: --simulator: {e}", file=sys.stderr)
            return 2
        probe.close()
    cfg = ClientConfig(simulator=sim, instance=args.instance, airframe=args.airframe, truth_control=args.truth_control,
                       log_dir=args.log_dir, param_overrides=overrides, quiet=args.quiet, signing=signing,
                       bind_host=args.bind, gcs_target=args.gcs_target, api_target=args.api_target,
                       insecure_host=insecure_host(args))
    try:
        client = HilClient(cfg, geom)
    except OSError as e:
        from autopilot.shell.endpoint import PortInUseError
        what = "" if isinstance(e, PortInUseError) else "cannot open the MAVLink ports: "
        print(f"{prog}: instance {args.instance}: {what}{e}", file=sys.stderr)
        return 2
    if client.hitl is not None:
        client.hitl.open()
    install_signal_handlers(client)
    return client.run()


if __name__ == "__main__":
    sys.exit(main())
