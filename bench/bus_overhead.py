"""Cost of the zenoh bus: real-time factor of the in-process vehicle loop with and without publishing.

    python bench/bus_overhead.py [--sim-s 20] [--blocks 6] [--no-subscriber]

One VehicleApp (instance 85: MAVLink ports +85, zenoh tcp/127.0.0.1:7532), stepped as fast as possible in
batches of 5 control ticks (20 ms of sim time, what ``--speed 1`` does per loop turn).  Blocks alternate
between "off" (the bus is not called) and "on" (``bus.record_sensors(frame)`` every tick and
``bus.publish(t_us, status, truth)`` after every batch, as ``python -m sitl`` does), in the same run,
so drift in machine load hits both; a separate subscriber process (plain zenoh) takes ``hexa/**`` so the
publications really leave the process.  Prints RTF off/on and their ratio.  Asserts nothing about time.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

SUB = r'''
import json, sys, time, zenoh
c = zenoh.Config()
c.insert_json5("mode", '"peer"')
c.insert_json5("scouting/multicast/enabled", "false")
c.insert_json5("scouting/gossip/enabled", "false")
c.insert_json5("listen/endpoints", "[]")
c.insert_json5("connect/endpoints", json.dumps([sys.argv[1]]))
s = zenoh.open(c)
n = [0, 0]
def cb(x):
    n[0] += 1; n[1] += len(x.payload.to_bytes())
sub = s.declare_subscriber("hexa/**", cb)
print("ready", flush=True)
sys.stdin.readline()
print(json.dumps({"messages": n[0], "bytes": n[1]}), flush=True)
s.close()
'''


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sim-s", type=float, default=20.0, help="sim seconds per mode (split over the blocks)")
    ap.add_argument("--blocks", type=int, default=20, help="blocks per mode (alternating off/on)")
    ap.add_argument("--instance", type=int, default=85)
    ap.add_argument("--no-subscriber", action="store_true")
    args = ap.parse_args(argv)

    from autopilot.shell.bus import open_bus
    from autopilot.stack_io import Arm, Takeoff
    from sitl.app import AppConfig, VehicleApp
    from sitl.lockstep import SimConfig

    bus = open_bus(instance=args.instance, sysid=args.instance + 1)
    print(f"zenoh bus open: {bus.open_ms:.1f} ms ({bus.endpoint})")
    app = VehicleApp(AppConfig(sim=SimConfig(), instance=args.instance, quiet=True, zenoh=None))
    bus.bind(link=app.vehicle, send=app.net.send, log=app.log)
    sub = None
    if not args.no_subscriber:
        sub = subprocess.Popen([sys.executable, "-c", SUB, bus.endpoint], stdin=subprocess.PIPE,
                               stdout=subprocess.PIPE, text=True)
        sub.stdout.readline()
        time.sleep(0.3)
    sim, veh = app.sim, app.vehicle_core
    # arm and hover so the whole stack (position control, mixer) runs, as in flight
    veh.run_for(8.0)
    veh.command(Arm())
    veh.command(Takeoff())
    veh.run_for(6.0)
    batch = 5
    per_block = args.sim_s / args.blocks
    wall = {"off": 0.0, "on": 0.0}
    cpu = {"off": 0.0, "on": 0.0}       # this process's CPU time, zenoh's threads included
    simt = {"off": 0.0, "on": 0.0}
    published0 = bus.published
    pair_ratios = []
    last_off = None
    for b in range(2 * args.blocks):
        mode = "off" if b % 2 == 0 else "on"
        if mode == "off":
            bus.detach()
        t_end = sim.t_us + int(per_block * 1e6)
        t0_sim = sim.t_us
        w0 = time.perf_counter()
        c0 = time.process_time()
        while sim.t_us < t_end:
            if mode == "on":
                for _ in range(batch):
                    veh.tick()
                    bus.record_sensors(veh.frame)
            else:
                for _ in range(batch):
                    veh.tick()
            truth = app.vehicle.truth = sim.ground_truth()
            if mode == "on":
                bus.publish(sim.t_us, veh.status, truth)
        dw = time.perf_counter() - w0
        cpu[mode] += time.process_time() - c0
        wall[mode] += dw
        simt[mode] += (sim.t_us - t0_sim) / 1e6
        rtf = (sim.t_us - t0_sim) / 1e6 / dw
        if mode == "off":
            last_off = rtf
        else:
            pair_ratios.append(rtf / last_off)
    n_pub = bus.published - published0
    got = None
    if sub is not None:
        time.sleep(0.5)
        sub.stdin.write("\n")
        sub.stdin.flush()
        got = json.loads(sub.stdout.readline())
        sub.wait(5)
    bus.close()
    app.net.close()
    rtf_off = simt["off"] / wall["off"]
    rtf_on = simt["on"] / wall["on"]
    print(f"RTF without publishing: {rtf_off:.2f}  (sim {simt['off']:.1f} s in {wall['off']:.2f} s)")
    print(f"RTF with publishing:    {rtf_on:.2f}  (sim {simt['on']:.1f} s in {wall['on']:.2f} s)")
    print(f"ratio on/off: {rtf_on / rtf_off:.3f}  (overhead {100 * (1 - rtf_on / rtf_off):.1f} % of the RTF)")
    cr = (simt["on"] / cpu["on"]) / (simt["off"] / cpu["off"])
    print(f"CPU-time RTF (robust to other tenants): off {simt['off'] / cpu['off']:.2f}, on {simt['on'] / cpu['on']:.2f}, "
          f"ratio {cr:.3f} (overhead {100 * (1 - cr):.1f} %)")
    pair_ratios.sort()
    med = pair_ratios[len(pair_ratios) // 2]
    print(f"median of {len(pair_ratios)} adjacent block pairs: {med:.3f} (overhead {100 * (1 - med):.1f} %), "
          f"quartiles {pair_ratios[len(pair_ratios) // 4]:.3f}..{pair_ratios[3 * len(pair_ratios) // 4]:.3f}")
    print(f"published {n_pub} messages ({n_pub / simt['on']:.0f} per sim second)"
          + (f"; the subscriber process received {got['messages']} ({got['bytes'] / 1e3:.0f} kB)" if got else ""))
    print(f"altitude at the end {-sim.x[2]:.2f} m (hovering: the stack ran in flight)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
