"""``python -m sitl.split``: split-mode SITL, the simulator and the flight stack as two processes.

    python -m sitl.split --speed S --instance N --home LAT,LON,ALT [--world F] [--seed K] [--airframe A]
                         [--wind W] [--sensors P] [--truth-control] [--log-dir D] [--param NAME=VALUE ...]
                         [--signing gcs=POLICY,api=POLICY --signing-key FILE | --signing-passphrase TEXT]
                         [--signing-state FILE]      (signing flags go to the flight-stack process)
                         [--bind HOST [--insecure]] [--gcs-target HOST:PORT] [--api-target HOST:PORT]

Starts ``python -m sitl --sim-only`` (PX4 simulator MAVLink API, TCP server on 4560+N) and ``python -m
autopilot --simulator tcp:127.0.0.1:4560+N`` (the flight stack, on the same ground-station ports as
``python -m sitl``) as children, so it is a drop-in ``SITL_CMD`` for the acceptance suite.  The link
options (``--bind``, ``--insecure``, ``--gcs-target``, ``--api-target``) go to the flight stack, which owns
the ground links; the simulator link stays on loopback.

Signals: SIGINT / SIGTERM / SIGHUP are forwarded to both children (they may have had them already,
from a signal to the process group); whatever is still alive after ``GRACE_S`` is killed.  The exit
status is 0 after a requested stop.  If a child ends by itself, the other one is stopped and the
launcher exits with status 1 (or the child's own non-zero status).  The children die with the
launcher (``PR_SET_PDEATHSIG``) even if it is killed outright.
"""
from __future__ import annotations

import argparse
import ctypes
import signal
import subprocess
import sys
import time

GRACE_S = 4.0


def _die_with_parent() -> None:          # runs in the child between fork and exec
    try:
        libc = ctypes.CDLL("libc.so.6", use_errno=True)
        libc.prctl(1, signal.SIGTERM)      # PR_SET_PDEATHSIG
    except Exception:
        pass


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="python -m sitl.split", description=__doc__.splitlines()[0])
    ap.add_argument("--speed", default="1")
    ap.add_argument("--instance", type=int, default=0)
    ap.add_argument("--home", default=None)
    ap.add_argument("--airframe", default=None)
    ap.add_argument("--world", default=None)
    ap.add_argument("--wind", default=None)
    ap.add_argument("--seed", default=None)
    ap.add_argument("--sensors", default=None)
    ap.add_argument("--duration", default=None)
    ap.add_argument("--truth-control", action="store_true")
    ap.add_argument("--log-dir", default=None)
    ap.add_argument("--param", action="append", default=[])
    ap.add_argument("--quiet", action="store_true")
    for opt in ("--signing", "--signing-key", "--signing-passphrase", "--signing-state"):   # -> the flight stack
        ap.add_argument(opt, default=None)
    from autopilot.shell.link_options import add_link_arguments
    add_link_arguments(ap)          # passed to python -m autopilot (the ground links)
    return ap


def commands(args) -> tuple[list[str], list[str]]:
    py = sys.executable
    sim = [py, "-m", "sitl", "--sim-only", "--speed", str(args.speed), "--instance", str(args.instance)]
    for opt, val in (("--home", args.home), ("--airframe", args.airframe), ("--world", args.world),
                     ("--wind", args.wind), ("--seed", args.seed), ("--sensors", args.sensors),
                     ("--duration", args.duration)):
        if val is not None:
            sim += [opt, str(val)]
    ap = [py, "-m", "autopilot", "--simulator", f"tcp:127.0.0.1:{4560 + args.instance}", "--instance",
          str(args.instance)]
    if args.airframe is not None:
        ap += ["--airframe", args.airframe]
    if args.truth_control:
        ap.append("--truth-control")
    if args.log_dir is not None:
        ap += ["--log-dir", args.log_dir]
    for p in args.param:
        ap += ["--param", p]
    for opt, val in (("--signing", args.signing), ("--signing-key", args.signing_key),
                     ("--signing-passphrase", args.signing_passphrase), ("--signing-state", args.signing_state)):
        if val is not None:
            ap += [opt, val]
    from autopilot.shell.link_options import link_argv
    ap += link_argv(args)
    if args.quiet:
        sim.append("--quiet")
        ap.append("--quiet")
    return sim, ap


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    sim_cmd, ap_cmd = commands(args)
    stop_sig: list[int] = []

    def on_signal(signum, frame):
        if not stop_sig:
            stop_sig.append(signum)
    for s in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        signal.signal(s, on_signal)

    procs: dict[str, subprocess.Popen] = {}
    try:
        procs["sim"] = subprocess.Popen(sim_cmd, stdin=subprocess.DEVNULL, preexec_fn=_die_with_parent)
        procs["autopilot"] = subprocess.Popen(ap_cmd, stdin=subprocess.DEVNULL, preexec_fn=_die_with_parent)
    except OSError as e:
        print(f"python -m sitl.split: cannot start: {e}", file=sys.stderr)
        _stop(procs, signal.SIGTERM)
        return 1

    status = 0
    ended_by_itself = None
    while not stop_sig:
        for name, p in procs.items():
            rc = p.poll()
            if rc is not None:
                ended_by_itself = (name, rc)
                break
        if ended_by_itself:
            break
        time.sleep(0.05)

    if ended_by_itself:
        name, rc = ended_by_itself
        print(f"python -m sitl.split: {name} exited by itself with status {rc}; stopping the other", file=sys.stderr)
        _stop(procs, signal.SIGTERM)
        status = rc if rc and rc > 0 else 1
    else:
        codes = _stop(procs, stop_sig[0])
        bad = {n: rc for n, rc in codes.items() if rc not in (0, -signal.SIGINT, -signal.SIGTERM, -stop_sig[0])}
        if bad:
            print(f"python -m sitl.split: unclean child exit: {bad}", file=sys.stderr)
            status = 1
    return status


def _stop(procs: dict, sig: int) -> dict:
    """Forward ``sig`` to the children, wait GRACE_S, kill the rest; returns their exit codes."""
    for p in procs.values():
        if p.poll() is None:
            try:
                p.send_signal(sig)
            except ProcessLookupError:
                pass
    end = time.monotonic() + GRACE_S
    codes = {}
    for name, p in procs.items():
        try:
            codes[name] = p.wait(timeout=max(0.0, end - time.monotonic()))
        except subprocess.TimeoutExpired:
            p.kill()
            codes[name] = p.wait()
            print(f"python -m sitl.split: {name} did not stop within {GRACE_S:g} s: killed", file=sys.stderr)
    return codes


if __name__ == "__main__":
    sys.exit(main())
