"""The whole vehicle's shell cost at ``--speed 0`` on a deterministic clock: wire hash, CPU and bytecodes per tick.

    PYTHONPATH=. .venv/bin/python bench/shell_cost.py [--sim-s 40] [--rtf 30] [--ops] [--bare 3000] [--truth]

Runs ``sitl.app.VehicleApp`` at ``--speed 0`` in this process with its wall clock (``time.monotonic``) replaced by
``sim time / RTF`` (``--rtf``, default 30: what a quiet machine gives), so the loop's batches, socket services and
wall-capped streams happen at the same simulated times on every run, whatever the load.  A scripted ground
station in this process (two bound loopback sockets as the GCS and API targets, never 14550) heartbeats at 1 Hz
of that clock, arms and takes off by COMMAND_LONG until acknowledged, then sends a DO_REPOSITION to a corner of
a 20 m square every 8 s of vehicle time.  Printed:

* ``wire``: SHA-256 of every datagram each target received, in order (length-prefixed): two trees that send the
  same bytes in the same order print the same hashes;
* ``loop``: CPU time of the vehicle thread (``time.thread_time``) per control tick over the run, and with
  ``--bare N``, the same vehicle's ``Vehicle.tick`` alone for N more ticks afterwards (the in-process figure;
  their difference is the shell's cost, up to the flight phase and the caches);
* ``--ops``: the bytecodes the shell's own functions execute per control tick (``sys.settrace`` opcode events
  in ``sitl/app*.py``, ``sitl/calibration_poser.py``, ``autopilot/mavlink/``, ``autopilot/shell/``): a count
  that does not depend on the machine's load (the run is ~20x slower with it).

Asserts nothing.  ``--instance`` picks the vehicle's ports (default 190; 0..200, never an acceptance one).
"""
from __future__ import annotations

import argparse
import hashlib
import json
import math
import os
import socket
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

HOME = (47.397742, 8.545594)
SQUARE_NE_M = ((20.0, 0.0), (20.0, 20.0), (0.0, 20.0), (0.0, 0.0))
SHELL_FILES = ("sitl/app.py", "sitl/app_batch.py", "calibration_poser", "autopilot/mavlink/", "autopilot/shell/")


def _ll(dn_m: float, de_m: float) -> tuple[int, int]:
    """Latitude, longitude (degE7) of a point ``dn_m`` north, ``de_m`` east of HOME (spherical Earth)."""
    lat = HOME[0] + dn_m / 6378137.0 * 180 / math.pi
    lon = HOME[1] + de_m / (6378137.0 * math.cos(math.radians(HOME[0]))) * 180 / math.pi
    return int(lat * 1e7), int(lon * 1e7)


def run(sim_s: float, rtf: float, instance: int, ops: bool = False, bare: int = 0, truth: bool = False) -> dict:
    """Fly the vehicle for ``sim_s`` s on the clock ``sim / rtf`` and measure its shell (see the module docstring).

    Parameters
    ----------
    sim_s : float
        Vehicle seconds to fly, s.
    rtf : float
        Real-time factor of the fake wall clock (vehicle s per wall s).
    instance : int
        ``--instance`` of the vehicle (its ports 18570+N, 14580+N).
    ops : bool
        Count the shell's bytecodes (slow).
    bare : int
        Control ticks of ``Vehicle.tick`` alone after the run (0: none).
    truth : bool
        Stream HIL_STATE_QUATERNION too (``--stream-truth``).

    Returns
    -------
    dict
        ``ticks``, ``loop_us`` and ``bare_us`` (CPU us per control tick), ``datagrams`` and ``wire`` per target,
        ``ops_per_tick`` (with ``ops``: total and per function), ``took_off``, ``alt_m``.
    """
    from pymavlink.dialects.v20 import common as M
    from sitl.app import AppConfig, VehicleApp
    from sitl.lockstep import SimConfig
    sinks = {}
    for name in ("gcs", "api"):
        s = sinks[name] = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.bind(("127.0.0.1", 0))
        s.setblocking(False)
        s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
    cfg = AppConfig(sim=SimConfig(seed=1), speed=0.0, instance=instance, quiet=True, duration_s=sim_s,
                    gcs_target=sinks["gcs"].getsockname(), api_target=sinks["api"].getsockname())
    app = VehicleApp(cfg)
    if truth:
        app.vehicle.stream_truth()
    sim, sysid = app.sim, instance + 1
    calls = [0]

    def fake_monotonic():
        calls[0] += 1                  # strictly increasing
        return 1000.0 + sim.t_us / (rtf * 1e6) + calls[0] * 1e-9
    gmav, gparse = M.MAVLink(None, srcSystem=255, srcComponent=190), M.MAVLink(None)
    gparse.robust_parsing = True
    vport = ("127.0.0.1", 18570 + instance)
    hashes = {n: hashlib.sha256() for n in sinks}
    counts = {n: 0 for n in sinks}
    st = {"next_hb": 0.0, "armed": False, "took_off": False, "next_cmd": 0.0, "hop": 0, "next_hop_us": 12e6}

    def drain():
        for n, s in sinks.items():
            while True:
                try:
                    d = s.recv(65535)
                except BlockingIOError:
                    break
                hashes[n].update(len(d).to_bytes(2, "little") + d)
                counts[n] += 1
                if n == "gcs" and not st["took_off"]:
                    for m in gparse.parse_buffer(d) or ():
                        if m.get_type() == "COMMAND_ACK" and m.result == 0:
                            st["armed"] |= m.command == 400
                            st["took_off"] |= m.command == 22
    service = app.service

    def ground_station_then_service(wall):
        drain()
        t, send = sim.t_us, lambda msg: sinks["gcs"].sendto(msg.pack(gmav), vport)
        if wall >= st["next_hb"]:
            st["next_hb"] = wall + 1.0
            send(M.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3))
        if t > 2e6 and not st["took_off"] and wall >= st["next_cmd"]:
            st["next_cmd"] = wall + 0.3
            nan = float("nan")
            send(M.MAVLink_command_long_message(sysid, 1, 22, 0, 0, 0, 0, nan, nan, nan, nan) if st["armed"]
                 else M.MAVLink_command_long_message(sysid, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0))
        if t > st["next_hop_us"]:
            st["next_hop_us"] += 8e6
            lat, lon = _ll(*SQUARE_NE_M[st["hop"] % 4])
            st["hop"] += 1
            send(M.MAVLink_command_int_message(sysid, 1, 6, 192, 0, 0, -1, 1, 0, float("nan"), lat, lon, 10.0))
        service(wall)
    app.service = ground_station_then_service
    counted: dict = {}

    def _local(frame, event, arg):
        if event == "opcode":
            k = frame.f_code.co_filename + ":" + frame.f_code.co_name
            counted[k] = counted.get(k, 0) + 1
        return _local

    def _global(frame, event, arg):
        fn = frame.f_code.co_filename
        if any(x in fn for x in SHELL_FILES):
            frame.f_trace_opcodes = True
            return _local
        return None
    real_monotonic = time.monotonic
    time.monotonic = fake_monotonic
    if ops:
        sys.settrace(_global)
    c0 = time.thread_time()
    try:
        app.run()
    finally:
        sys.settrace(None)
        time.monotonic = real_monotonic
    loop_s = time.thread_time() - c0
    drain()
    ticks = round(sim.t_us / sim.control_period_us)
    bare_us = None
    if bare:
        tick = app.vehicle_core.tick
        b0 = time.thread_time()
        for _ in range(bare):
            tick()
        bare_us = (time.thread_time() - b0) / bare * 1e6
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    per_fn = {k.replace(root + "/", ""): round(v / ticks, 2) for k, v in sorted(counted.items(), key=lambda kv: -kv[1])}
    return {"ticks": ticks, "loop_us": loop_s / ticks * 1e6, "bare_us": bare_us, "datagrams": counts,
            "wire": {n: h.hexdigest() for n, h in hashes.items()}, "took_off": st["took_off"],
            "alt_m": -sim.x[2], "ops_per_tick": round(sum(counted.values()) / ticks, 2) if ops else None,
            "ops_per_fn": per_fn if ops else None}


def main(argv=None) -> int:
    """Run once and print the figures (``--json``: one JSON line)."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sim-s", type=float, default=40.0, help="vehicle seconds (default 40)")
    ap.add_argument("--rtf", type=float, default=30.0, help="fake wall clock = sim time / RTF (default 30)")
    ap.add_argument("--instance", type=int, default=190, help="--instance of the vehicle (default 190)")
    ap.add_argument("--ops", action="store_true", help="count the shell's bytecodes per tick (slow)")
    ap.add_argument("--bare", type=int, default=0, help="Vehicle.tick alone for N ticks afterwards")
    ap.add_argument("--truth", action="store_true", help="stream HIL_STATE_QUATERNION too")
    ap.add_argument("--json", action="store_true", help="print one JSON line")
    args = ap.parse_args(argv)
    r = run(args.sim_s, args.rtf, args.instance, args.ops, args.bare, args.truth)
    if args.json:
        print(json.dumps(r))
        return 0
    print(f"{r['ticks']} ticks, took off {r['took_off']} (alt {r['alt_m']:.1f} m); datagrams {r['datagrams']}")
    print("wire " + " ".join(f"{n} {h[:16]}" for n, h in r["wire"].items()))
    line = f"loop {r['loop_us']:.1f} us CPU per tick"
    if r["bare_us"] is not None:
        line += f", Vehicle.tick alone {r['bare_us']:.1f} us (shell ~{r['loop_us'] - r['bare_us']:.1f} us)"
    print(line + f"; load {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    if r["ops_per_tick"] is not None:
        print(f"shell bytecodes per tick {r['ops_per_tick']:.1f}, of which:")
        for k, v in list(r["ops_per_fn"].items())[:12]:
            print(f"  {k:64} {v:8.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
