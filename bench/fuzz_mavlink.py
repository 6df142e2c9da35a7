#!/usr/bin/env python3
"""Fuzz both MAVLink links of a ``python -m sitl`` process (issue 12, item 4).

    python bench/fuzz_mavlink.py [--frames 1000000] [--rate 20000] [--signing off|required] [--instance 60]

Starts ``python -m sitl --no-zenoh --instance N`` with its GCS and API targets on loopback sockets this
bench bound (nothing goes to 14550), and sends ``--frames`` datagrams (:mod:`fuzz_frames`: random bytes,
well-formed messages of every common-dialect type with random fields, state-changing commands, mutated
frames with recomputed CRC, bad CRC, truncated and oversized datagrams, MAVLink 1 and 2, frames signed
with wrong keys) alternately to its GCS port 18570+N and API port 14580+N, paced at ``--rate`` per
wall second (bounded in count and in wall time).

A pymavlink ground station (SIGNED with the vehicle's key under ``--signing required``) uploads a
mission, a fence and a rally point and sets a parameter, then reads the state (all parameters, the three
plans, arming and mode) before and after the fuzz.  Reported: datagrams sent and the rate, the
vehicle's counters (its ``link:`` line at shutdown: datagrams, messages, parser drops by reason, handler
exceptions, signing refusals), whether it stayed up, the longest gap between heartbeats on each target
port (limit 1.5 s), and the state comparison.  Pass: 0 handler exceptions, process up, gaps <= 1.5 s,
and with ``--signing required`` 0 state changes (without signing the fuzz may change the state: that is
what signing is for; the changes are printed).
"""
from __future__ import annotations

import argparse
import hashlib
import os
import socket
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from fuzz_frames import FrameFuzzer, Kind            # noqa: E402
from mav_client import MavClient, state_diff, state_summary      # noqa: E402
from sitl_probe import HEARTBEAT_LIMIT_S, HeartbeatWatcher, VehicleProcess, machine, vehicle_ports   # noqa: E402

PASSPHRASE = "fuzz bench passphrase"


@dataclass
class FuzzResult:
    """What one fuzz run measured.

    Attributes
    ----------
    sent : int
        Datagrams sent (each one fuzz item).
    wall_s : float
        Wall time of the sending, s.
    kinds : dict of str to int
        Datagrams per :class:`fuzz_frames.Kind`.
    counters : dict or None
        The vehicle's ``link:`` counters (:meth:`VehicleProcess.counters`).
    alive : bool
        The vehicle was still running after the fuzz.
    exit_code : int or None
        Its exit status on SIGINT (0 = clean).
    gaps_s : dict of str to float
        Longest wall gap between heartbeats per target port (``"gcs"``, ``"api"``), s.
    before, after : dict or None
        The state read by the ground station before and after.
    changes : list of str
        :func:`mav_client.state_diff` of ``before`` and ``after``.
    """
    signing: str
    sent: int = 0
    wall_s: float = 0.0
    kinds: dict = field(default_factory=dict)
    counters: dict | None = None
    alive: bool = False
    exit_code: int | None = None
    gaps_s: dict = field(default_factory=dict)
    before: dict | None = None
    after: dict | None = None
    changes: list = field(default_factory=list)
    generator_errors: int = 0
    gap_end_s: dict = field(default_factory=dict)    # when the longest gap ended, s after the fuzz started
    log_tail: str = ""

    @property
    def rate(self) -> float:
        return self.sent / self.wall_s if self.wall_s > 0 else 0.0

    def problems(self) -> list[str]:
        """Why the run fails (empty = pass)."""
        out = []
        if not self.alive:
            out.append("the vehicle process died")
        if self.exit_code != 0:
            out.append(f"exit status {self.exit_code} on SIGINT")
        if self.counters is None:
            out.append("no link counters in the vehicle log")
        elif self.counters.get("handler_errors", -1) != 0:
            out.append(f"{self.counters.get('handler_errors')} handler exceptions")
        for name, gap in self.gaps_s.items():
            if gap > HEARTBEAT_LIMIT_S:
                out.append(f"{name} heartbeat gap {gap:.2f} s > {HEARTBEAT_LIMIT_S} s")
        if self.signing == "required" and self.changes:
            out.append(f"{len(self.changes)} state changes with signing required")
        return out


def send_fuzz(fuzzer: FrameFuzzer, ports, frames: int, rate: float, max_wall_s: float, alive) -> tuple[int, float]:
    """Send ``frames`` datagrams alternately to ``ports`` on 127.0.0.1, at most ``rate`` per wall second.

    Stops early after ``max_wall_s`` or when ``alive()`` turns False (checked every 0.25 s).

    Returns
    -------
    tuple of (int, float)
        Datagrams sent, wall seconds taken.
    """
    addrs = [("127.0.0.1", p) for p in ports]
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        s.setblocking(False)
        t0 = time.monotonic()
        next_check = t0 + 0.25
        sent = 0
        while sent < frames:
            now = time.monotonic()
            if now >= next_check:
                next_check = now + 0.25
                if now - t0 > max_wall_s or not alive():
                    break
            ahead = sent / rate - (now - t0)
            if ahead > 0.002:
                time.sleep(ahead)
            for _ in range(min(64, frames - sent)):
                data, _ = fuzzer.datagram()
                try:
                    s.sendto(data, addrs[sent % 2])
                except OSError:                # our own socket buffer full: counted as sent, never arrives
                    time.sleep(0.001)
                sent += 1
        return sent, time.monotonic() - t0


def _in_thread(fn, nice: int):
    """``fn()`` in a thread of its own with ``nice`` added to that thread's niceness (Linux: per thread)."""
    box = {}

    def body():
        if nice:
            try:
                tid = threading.get_native_id()
                os.setpriority(os.PRIO_PROCESS, tid, os.getpriority(os.PRIO_PROCESS, tid) + nice)
            except (OSError, AttributeError):
                pass
        try:
            box["value"] = fn()
        except BaseException as e:        # re-raised in the caller
            box["error"] = e
    t = threading.Thread(target=body, name="fuzz-sender")
    t.start()
    t.join()
    if "error" in box:
        raise box["error"]
    return box["value"]


def run_fuzz(frames: int = 10 ** 6, rate: float = 20000.0, signing: str = "off", instance: int = 60,
             seed: int = 1, speed: float = 1.0, log_dir: str | None = None, progress=print,
             max_wall_s: float | None = None, nice: int = 10) -> FuzzResult:
    """Start a vehicle, read its state, fuzz both links, read the state again, stop it; the measurements.

    Parameters
    ----------
    frames : int
        Datagrams to send.
    rate : float
        Most datagrams per wall second.
    signing : str
        ``"off"`` (default policy) or ``"required"`` (``--signing gcs=required,api=required``).
    instance : int
        Vehicle instance (ports 18570+N, 14580+N).
    seed : int
        Fuzz seed.
    speed : float
        The vehicle's ``--speed``.
    log_dir : str or None
        Where the vehicle log and signing state go (default: a temporary directory).
    progress : callable
        ``progress(text)`` for progress lines.
    max_wall_s : float or None
        Most wall seconds of sending (default ``max(600, 3 * frames / rate + 30)``).
    nice : int
        Niceness of the sending thread only (the load generator yields the CPU to the vehicle first).
    """
    log_dir = log_dir or tempfile.mkdtemp(prefix="fuzz-mavlink-")
    os.makedirs(log_dir, exist_ok=True)
    res = FuzzResult(signing=signing)
    sysid = instance + 1
    key = hashlib.sha256(PASSPHRASE.encode()).digest() if signing == "required" else None
    args = ["--speed", f"{speed:g}"]
    if signing == "required":
        args += ["--signing", "gcs=required,api=required", "--signing-passphrase", PASSPHRASE,
                 "--signing-state", os.path.join(log_dir, f"signing-{instance}.json")]
    watcher = HeartbeatWatcher(sysid).start()
    veh = VehicleProcess(instance, watcher.ports, args, os.path.join(log_dir, f"sitl{instance}-{signing}.log"))
    gcs_port, api_port = vehicle_ports(instance)
    try:
        if not watcher.wait_first(60.0, veh.alive):
            raise RuntimeError(f"no heartbeats from the vehicle: {veh.log_text()[-1500:]}")
        gs = MavClient(sysid, gcs_port, key)
        try:
            if gs.hello() is None:
                raise RuntimeError("the ground station got no heartbeat")
            gs.set_up_plans()
            res.before = gs.read_state()
        finally:
            gs.close()
        progress(f"before: {state_summary(res.before)}")
        fuzzer = FrameFuzzer(sysid, seed, param_names=[n for n in res.before["params"]])
        watcher.reset()
        t0_unix = time.time()
        progress(f"fuzzing: {frames} datagrams at <= {rate:g}/s to ports {gcs_port} and {api_port} ...")
        max_wall = max_wall_s or max(600.0, frames / rate * 3 + 30)
        res.sent, res.wall_s = _in_thread(lambda: send_fuzz(fuzzer, (gcs_port, api_port), frames, rate, max_wall,
                                                            veh.alive), nice)
        res.kinds = {k.value: n for k, n in fuzzer.counts.items()}
        res.generator_errors = fuzzer.generator_errors
        time.sleep(2.0)                       # the vehicle drains its socket buffers
        res.gaps_s = watcher.gaps()
        res.gap_end_s = {n: (t - t0_unix if t else None) for n, t in watcher.max_gap_end.items()}
        res.alive = veh.alive()
        if res.alive:
            gs = MavClient(sysid, gcs_port, key)
            try:
                if gs.hello() is None:
                    raise RuntimeError("the ground station got no heartbeat after the fuzz")
                res.after = gs.read_state()
            finally:
                gs.close()
            res.changes = state_diff(res.before, res.after)
            progress(f"after:  {state_summary(res.after)}")
    finally:
        res.exit_code = veh.stop()
        watcher.close()
        res.counters = veh.counters()
        res.log_tail = veh.log_text()[-3000:]
    return res


def report(res: FuzzResult) -> str:
    """The figures of one run as text."""
    c = res.counters or {}
    lines = [f"signing {res.signing}: sent {res.sent} datagrams in {res.wall_s:.1f} s ({res.rate:.0f}/s); "
             + ", ".join(f"{k} {n}" for k, n in res.kinds.items())
             + (f"; generator errors {res.generator_errors}" if res.generator_errors else ""),
             f"  vehicle {c.get('line', 'wrote no link: line')}",
             f"  vehicle received {c.get('rx_datagrams', 0)} datagrams (the fuzz's {res.sent} + the ground station's; "
             f"the rest dropped by the kernel, receive buffer full), handler exceptions {c.get('handler_errors')}, "
             f"process {'up' if res.alive else 'DEAD'}, exit status {res.exit_code}",
             "  longest heartbeat gap: " + ", ".join(f"{n} port {g:.2f} s" for n, g in res.gaps_s.items())
             + f" (limit {HEARTBEAT_LIMIT_S} s; ended "
             + ", ".join(f"{t:.1f} s" if t is not None else "-" for t in res.gap_end_s.values())
             + f" into the {res.wall_s:.0f} s fuzz)"]
    if res.before is not None and res.after is not None:
        lines.append(f"  state before: {state_summary(res.before)}")
        lines.append(f"  state after:  {state_summary(res.after)}")
        what = "state changes" + ("" if res.signing == "required" else " (allowed without signing)")
        lines.append(f"  {what}: {len(res.changes)}" + "".join(f"\n    {d}" for d in res.changes[:25])
                     + (f"\n    ... {len(res.changes) - 25} more" if len(res.changes) > 25 else ""))
    problems = res.problems()
    lines.append("  PASS" if not problems else "  FAIL: " + "; ".join(problems))
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    ap.add_argument("--frames", type=int, default=10 ** 6)
    ap.add_argument("--rate", type=float, default=20000.0, help="most datagrams per wall second")
    ap.add_argument("--signing", choices=("off", "required", "both"), default="off")
    ap.add_argument("--instance", type=int, default=60)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--speed", type=float, default=1.0, help="the vehicle's --speed")
    ap.add_argument("--log-dir", default=None)
    ap.add_argument("--max-wall", type=float, default=None, help="most wall seconds of sending per mode")
    ap.add_argument("--nice", type=int, default=10,
                    help="lower this bench's priority (the load generator) so the vehicle gets the CPU first")
    a = ap.parse_args(argv)
    print(f"machine: {machine()}", flush=True)
    modes = ("off", "required") if a.signing == "both" else (a.signing,)
    ok = True
    for i, mode in enumerate(modes):
        res = run_fuzz(a.frames, a.rate, mode, a.instance + i, a.seed, a.speed, a.log_dir,
                       progress=lambda t: print(t, flush=True), max_wall_s=a.max_wall, nice=a.nice)
        print(report(res), flush=True)
        ok = ok and not res.problems()
    print(f"machine after: {machine()}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
