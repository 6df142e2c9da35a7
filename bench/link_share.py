"""Share of telemetry encoding and socket service in the whole vehicle's loop at ``--speed 0`` (issue 15, item 4).

    PYTHONPATH=. .venv/bin/python bench/link_share.py [--sim-s 40] [--instance 171]

Runs the vehicle as ``python -m sitl --speed 0 --no-zenoh`` does (``sitl.app.VehicleApp``, in this process, so
its stages can be timed) with a pymavlink ground station in a child process on the GCS and API links (loopback
ports this bench picked; never 14550).  The ground station sends a heartbeat every second on both links, arms
and takes off once the vehicle accepts it, and counts what it receives.  ``perf_counter`` timers around the
loop's stages: the control ticks (simulation + flight stack), ``MavlinkVehicle.on_status``, the per-batch
bookkeeping (``_after_ticks``: simulator events; the ground truth only with a bus), and the socket service
(``LinkService.service``: receive and dispatch, link liveness, ``MavlinkVehicle.poll`` building the streams, ``LinkService.send`` encoding and
``sendto``).  Prints each stage's share of the loop, the real-time factor and the machine.  Asserts nothing.
``VehicleApp.service`` also does the shell's start-up work (on a warm numba cache the control kernels load from
disk at its second call, ~40 ms once, on the ground): it is timed on its own row and not counted as telemetry.

The timers' own cost (a clock read inside each timed call; the wrapper and both reads around it) is calibrated
on the same clock and subtracted in a last line (on ``time.thread_time`` a read costs ~1-1.5 us on this
project's VMs, and the loop is timed at ~4 reads per control tick).

``--clock process`` times the stages on the vehicle thread's CPU clock (``time.thread_time``: what other
processes take from the shared cores is not counted; the ground station child is another process), so the
shares stay meaningful on a loaded machine; the real-time factor is always wall time.

``--wall cpu`` runs the vehicle as if it had a core of its own: its wall clock (``time.monotonic``, which paces
the loop's socket services, the streams' wall-clock cap, heartbeats and link liveness) is replaced by the
vehicle thread's CPU time for the run.  On a loaded machine the real wall clock runs 3-5x faster than the
vehicle's CPU time, so the wall-paced streams send 3-5x more datagrams per CPU second than they would on a quiet
machine, and the share grows with the load; with ``--wall cpu`` it is the share a quiet machine would see.
"""
from __future__ import annotations

import argparse
import json
import os
import socket
import subprocess
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

GCS = r'''
import json, select, sys, time
from pymavlink import mavutil
gcs = mavutil.mavlink_connection("udpin:127.0.0.1:" + sys.argv[1], source_system=255, source_component=190)
api = mavutil.mavlink_connection("udpin:127.0.0.1:" + sys.argv[2], source_system=245, source_component=190)
n = {"gcs": 0, "api": 0}
nbytes = 0
t_end = time.monotonic() + float(sys.argv[3])
next_hb = 0.0
armed = took_off = False
next_cmd = 0.0
seen = False
sysid = 1
print("ready", flush=True)
while time.monotonic() < t_end:
    if select.select([sys.stdin], [], [], 0)[0]:
        break                                  # the bench closed our stdin: report
    now = time.monotonic()
    got = False
    for name, c in (("gcs", gcs), ("api", api)):
        m = c.recv_match(blocking=False)
        while m is not None:
            got = True
            n[name] += 1
            nbytes += len(m.get_msgbuf())
            if name == "gcs":
                if not seen and m.get_type() == "HEARTBEAT":
                    seen, sysid = True, m.get_srcSystem()
                if m.get_type() == "COMMAND_ACK" and m.result == 0:
                    if m.command == 400:
                        armed = True
                        next_cmd = 0.0   # takeoff at once (at RTF 40, 0.3 s wall is past COM_DISARM_PRFLT)
                    elif m.command == 22:
                        took_off = True
            m = c.recv_match(blocking=False)
    if seen and now >= next_hb:
        next_hb = now + 1.0
        for c in (gcs, api):
            c.mav.heartbeat_send(6, 8, 0, 0, 0)
    if seen and not took_off and now >= next_cmd:
        next_cmd = now + 0.3
        if not armed:
            gcs.mav.command_long_send(sysid, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)
        else:
            gcs.mav.command_long_send(sysid, 1, 22, 0, 0, 0, 0, float("nan"), float("nan"), float("nan"), float("nan"))
    if not got:
        time.sleep(0.0005)
print(json.dumps({"messages": n, "bytes": nbytes, "armed": armed, "took_off": took_off}), flush=True)
'''


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


clock = time.perf_counter      # --clock process: time.thread_time (the vehicle thread's CPU time)


class _Timer:
    def __init__(self, fn):
        self.fn, self.total_s, self.calls = fn, 0.0, 0

    def __call__(self, *a, **kw):
        t0 = clock()
        r = self.fn(*a, **kw)
        self.total_s += clock() - t0
        self.calls += 1
        return r


def _noop(*a, **kw):
    return None


def calibrate(n: int = 20000, repeat: int = 7) -> tuple:
    """The timers' own cost on this clock: what a :class:`_Timer` adds to the stage it measures (the clock read
    between its two reads) and to the time around it (the wrapper call and both reads), s per call; each the
    least of ``repeat`` batches of ``n`` calls of a timed no-op (the call of the no-op itself counted as
    overhead: the stages' own calls are timed with their work)."""
    inside = around = float("inf")
    for _ in range(repeat):
        t = _Timer(_noop)
        c0 = clock()
        for _ in range(n):
            t()
        around = min(around, (clock() - c0) / n)
        inside = min(inside, t.total_s / n)
    return inside, around


def measure(sim_s: float, instance: int, wall_limit_s: float = 300.0, cpu_wall: bool = False) -> dict:
    """Fly the whole vehicle at ``--speed 0`` for ``sim_s`` seconds of sim time with a ground station attached.

    Parameters
    ----------
    sim_s : float
        Simulated seconds to run, s.
    instance : int
        ``--instance`` number (its MAVLink and FTP ports must be free).
    wall_limit_s : float
        The ground station child gives up after this much wall time, s.
    cpu_wall : bool
        The vehicle's wall clock is its thread's CPU time (``--wall cpu``: as on a core of its own).

    Returns
    -------
    dict
        ``wall_s``, ``loop_s`` (the loop on the bench's clock), ``rtf`` (wall), per-stage seconds (``ticks``, ``on_status``, ``after_ticks``, ``app_service``
        (``VehicleApp.service``), ``service`` (``LinkService.service``, inside it), ``preload`` (the kernel preload,
        inside it),
        ``poll``, ``send``), the datagrams the vehicle sent (``datagrams``) and the ground station's counts
        (``gcs``).
    """
    from sitl.app import AppConfig, VehicleApp
    from sitl.lockstep import SimConfig
    gport, aport = _free_udp_port(), _free_udp_port()
    child = subprocess.Popen([sys.executable, "-c", GCS, str(gport), str(aport), str(wall_limit_s)],
                             stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    assert child.stdout.readline().strip() == "ready"
    cfg = AppConfig(sim=SimConfig(seed=1), speed=0.0, instance=instance, quiet=True, duration_s=sim_s,
                    gcs_target=("127.0.0.1", gport), api_target=("127.0.0.1", aport))
    app = VehicleApp(cfg)
    timers = {"ticks": _Timer(app.vehicle_core.tick), "on_status": _Timer(app.vehicle.on_status),
              "after_ticks": _Timer(app._after_ticks), "app_service": _Timer(app.service),
              "service": _Timer(app.net.service), "poll": _Timer(app.vehicle.poll), "send": _Timer(app.net.send),
              "preload": _Timer(app.kernel_warm_up.preload)}
    app.vehicle_core.tick = timers["ticks"]
    app.vehicle.on_status = timers["on_status"]
    app._after_ticks = timers["after_ticks"]
    app.service = timers["app_service"]          # VehicleApp.service: the socket service + the shell's start-up work
    app.net.service = timers["service"]          # LinkService.service: receive, dispatch, liveness, poll, send
    app.vehicle.poll = timers["poll"]
    app.net.send = timers["send"]
    app.kernel_warm_up.preload = timers["preload"]   # once, at the second service (start-up, not telemetry)
    t0, c0 = time.perf_counter(), clock()
    monotonic = time.monotonic
    if cpu_wall:
        time.monotonic = time.thread_time       # the vehicle's wall clock: its own CPU time (a core of its own)
    try:
        app.run()
    finally:
        time.monotonic = monotonic
    wall = time.perf_counter() - t0
    loop = clock() - c0
    out = child.communicate(input="", timeout=30)[0].strip().splitlines()
    gcs = json.loads(out[-1]) if out and out[-1].startswith("{") else {}
    sent = sum(link.tx_datagrams for link in app.net.links.values())
    return {"wall_s": wall, "loop_s": loop, "rtf": sim_s / wall, "gcs": gcs, "datagrams": sent,
            **{k: t.total_s for k, t in timers.items()}, "calls": {k: t.calls for k, t in timers.items()},
            "pos_d_m": app.sim.x[2]}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sim-s", type=float, default=40.0, help="simulated seconds (default 40)")
    ap.add_argument("--instance", type=int, default=171, help="--instance (ports +N; default 171)")
    ap.add_argument("--clock", choices=("wall", "process"), default="wall",
                    help="stage timers on perf_counter (default) or the vehicle thread's CPU time")
    ap.add_argument("--wall", choices=("real", "cpu"), default="real",
                    help="the vehicle's wall clock: real (default) or its own CPU time (as on a dedicated core)")
    args = ap.parse_args(argv)
    global clock
    if args.clock == "process":
        clock = time.thread_time
    from sim_speed import _machine
    print("machine:", _machine())
    r = measure(args.sim_s, args.instance, cpu_wall=args.wall == "cpu")
    w = r["loop_s"]
    print(f"whole vehicle at --speed 0 (vehicle wall clock: {args.wall}), {args.sim_s:g} s simulated in {r['wall_s']:.2f} s wall "
          f"({w:.2f} s on the {args.clock} clock): RTF {r['rtf']:.1f} "
          f"(final altitude {-r['pos_d_m']:.1f} m); ground station: {r['gcs']}")
    rows = (("control ticks (simulation + flight stack)", r["ticks"]),
            ("MavlinkVehicle.on_status (events queued)", r["on_status"]),
            ("after each batch (events; ground truth with a bus)", r["after_ticks"]),
            ("socket service (LinkService.service), of which:", r["service"]),
            ("  telemetry builders (MavlinkVehicle.poll)", r["poll"]),
            ("  encoding + sendto (LinkService.send)", r["send"]),
            ("  receive, dispatch, liveness (the rest)", r["service"] - r["poll"] - r["send"]),
            ("kernel preload (start-up, once, on the ground)", r["preload"]),
            ("rest of VehicleApp.service (warm-up poll, reboot)", r["app_service"] - r["service"] - r["preload"]),
            ("loop overhead (pacing, select, timers)", w - r["ticks"] - r["on_status"] - r["after_ticks"]
             - r["app_service"]))
    for name, sec in rows:
        print(f"{name:52} {sec:7.3f} s {sec / w * 100:5.1f}%")
    print(f"telemetry encoding + socket service: {(r['service'] + r['on_status']) / w * 100:.1f}% of the loop "
          f"({r['calls']['service']} services, {r['calls']['send']} sends)")
    # the same without the timers' own cost: each stage loses one clock read per call (and its nested timers'
    # whole cost), the loop every timer's whole cost
    inside, around = calibrate()
    calls = r["calls"]
    on_status = r["on_status"] - calls["on_status"] * inside
    service = r["service"] - calls["service"] * inside - (calls["poll"] + calls["send"]) * around
    loop = w - sum(calls.values()) * around
    print(f"without the timers' own cost ({inside * 1e6:.2f} us inside a timed call, {around * 1e6:.2f} us around "
          f"it, calibrated on this clock): telemetry encoding + socket service {(service + on_status) / loop * 100:.1f}% "
          f"of the loop (on_status {on_status / max(1, calls['ticks']) * 1e6:.2f} us per tick)")
    n, ticks = max(1, r["datagrams"]), max(1, r["calls"]["ticks"])
    # the share depends on the load (datagrams follow wall time, ticks CPU time): the costs per item do not
    print(f"per datagram sent ({r['datagrams']}): socket service {r['service'] / n * 1e6:.1f} us (builders "
          f"{r['poll'] / n * 1e6:.1f}, encoding + sendto {r['send'] / n * 1e6:.1f}); per control tick "
          f"{r['ticks'] / ticks * 1e6:.1f} us + on_status {r['on_status'] / ticks * 1e6:.1f} us")


if __name__ == "__main__":
    main()
