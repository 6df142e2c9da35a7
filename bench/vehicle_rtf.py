"""The whole vehicle's real-time factor at ``--speed 0``, measured from outside over MAVLink (issue 15).

    PYTHONPATH=. .venv/bin/python bench/vehicle_rtf.py [--sim-s 40] [--instance 196] [--tree DIR ...] [--rounds 1]

Starts ``python -m sitl --speed 0 --no-zenoh`` as its own process (loopback GCS and API targets on ports this
bench bound; never 14550) and flies it as a ground station would, with pymavlink on the GCS link: heartbeats at
1 Hz, arm + takeoff by COMMAND_LONG once the vehicle accepts them, then a DO_REPOSITION (COMMAND_INT) to a new
point every 8 s of vehicle time (a square of 20 m sides at 10 m; hover between them).  The vehicle's clock is
read from the messages it sends: ``time_boot_ms`` of ATTITUDE and SYSTEM_TIME against this process's monotonic
clock at receipt.  Printed per tree:

* ``rtf``: vehicle seconds per wall second, least-squares slope of ``time_boot_ms`` against wall time over the
  flight (from the takeoff command on);
* ``sim s per cpu s``: vehicle seconds per CPU second of the vehicle process (``/proc/<pid>/stat`` user +
  system time, read every 0.5 s of wall time over the same window), the figure that depends least on what else runs on the machine;
* the messages received per second, and the machine (``nproc``, CPU model, load average).

``--tree DIR`` (repeatable) runs the vehicle from another checkout (its directory on ``PYTHONPATH``), the
trees interleaved ``--rounds`` times, with each figure's ratio to the first tree.  Asserts nothing.

``--instance`` must be within ``python -m sitl``'s range (0..200); the default, 196, is one no test uses.
"""
from __future__ import annotations

import argparse
import math
import os
import socket
import statistics
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
sys.path.insert(0, ROOT)
sys.path.insert(0, HERE)

HOME = (47.397742, 8.545594)                 # sitl's default home (lat, lon deg)
SQUARE_NE_M = ((20.0, 0.0), (20.0, 20.0), (0.0, 20.0), (0.0, 0.0))
HOP_SIM_S = 8.0                              # vehicle seconds between two repositions
ALT_M = 10.0                                 # reposition altitude, m above home
CPU_MARK_S = 0.5                             # wall time between two reads of the vehicle's CPU time, s

def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _cpu_s(pid: int) -> float | None:
    """User + system CPU time of process ``pid`` so far, s (None when it is gone)."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            fields = f.read().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    except (OSError, IndexError, ValueError):
        return None


def _ll(dn_m: float, de_m: float) -> tuple[int, int]:
    """Latitude, longitude (degE7) of a point ``dn_m`` north, ``de_m`` east of HOME (spherical Earth)."""
    lat = HOME[0] + dn_m / 6378137.0 * 180 / math.pi
    lon = HOME[1] + de_m / (6378137.0 * math.cos(math.radians(HOME[0]))) * 180 / math.pi
    return int(lat * 1e7), int(lon * 1e7)


def _slope(xs: list, ys: list) -> float:
    """Least-squares slope of ys against xs."""
    n = len(xs)
    mx, my = sum(xs) / n, sum(ys) / n
    sxx = sum((x - mx) ** 2 for x in xs)
    return sum((x - mx) * (y - my) for x, y in zip(xs, ys)) / sxx if sxx > 0 else float("nan")


def fly(tree: str, sim_s: float, instance: int, wall_limit_s: float = 600.0) -> dict:
    """Start the vehicle from ``tree`` at ``--speed 0``, fly it for ``sim_s`` vehicle seconds, measure its pace.

    Parameters
    ----------
    tree : str
        Checkout to run ``python -m sitl`` from (put first on ``PYTHONPATH``).
    sim_s : float
        Vehicle seconds to fly (the vehicle's ``--duration``), s.
    instance : int
        ``--instance`` (its ports 18570+N, 14580+N must be free).
    wall_limit_s : float
        Give up after this much wall time, s.

    Returns
    -------
    dict
        ``rtf`` (vehicle s per wall s), ``sim_per_cpu`` (vehicle s per CPU s of the vehicle process),
        ``wall_s`` and ``sim_window_s`` of the measured window, ``msgs_per_s`` received on the GCS link,
        ``armed``, ``took_off``, ``max_alt_m`` (relative altitude seen in GLOBAL_POSITION_INT), ``hops``.
    """
    from pymavlink import mavutil
    gport, aport = _free_udp_port(), _free_udp_port()
    gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{gport}", source_system=255, source_component=190)
    api_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)      # the API link's target: bound, drained
    api_sock.bind(("127.0.0.1", aport))
    api_sock.setblocking(False)
    args = ["--speed", "0", "--no-zenoh", "--instance", str(instance), "--duration", f"{sim_s:g}",
            "--gcs-target", f"127.0.0.1:{gport}", "--api-target", f"127.0.0.1:{aport}"]
    cmd = [sys.executable, "-m", "sitl"] + args
    env = dict(os.environ, PYTHONPATH=tree + os.pathsep + os.environ.get("PYTHONPATH", ""))
    proc = subprocess.Popen(cmd, cwd=tree, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    samples_wall, samples_ms = [], []
    n_msgs, t_first = 0, None
    sysid, armed, took_off, hops, max_alt = None, False, False, 0, 0.0
    cpu_marks = []                  # (vehicle CPU s, newest time_boot_ms) every CPU_MARK_S of wall time
    next_hb = next_cmd = next_mark = 0.0
    next_hop_ms = None
    t_end = time.monotonic() + wall_limit_s
    try:
        while proc.poll() is None and time.monotonic() < t_end:
            now = time.monotonic()
            if sysid is not None and now >= next_hb:
                next_hb = now + 1.0
                gcs.mav.heartbeat_send(6, 8, 0, 0, 0)
            m = gcs.recv_match(blocking=True, timeout=0.01)
            try:
                while api_sock.recv(65535):
                    pass
            except OSError:
                pass
            if m is None:
                continue
            now = time.monotonic()
            typ = m.get_type()
            if sysid is None and typ == "HEARTBEAT":
                sysid = m.get_srcSystem()
            if took_off or armed:
                n_msgs += 1
            if typ in ("ATTITUDE", "SYSTEM_TIME") and took_off:
                samples_wall.append(now)
                samples_ms.append(m.time_boot_ms)
                if now >= next_mark:
                    next_mark = now + CPU_MARK_S
                    c = _cpu_s(proc.pid)
                    if c is not None:
                        cpu_marks.append((c, m.time_boot_ms))
            if typ == "GLOBAL_POSITION_INT":
                max_alt = max(max_alt, m.relative_alt / 1000.0)
            if typ == "COMMAND_ACK" and m.result == 0:
                if m.command == 400:
                    armed = True
                    next_cmd = now          # the takeoff at once: at RTF 50, 0.3 s of wall time is 15 s of
                    #                         vehicle time, past COM_DISARM_PRFLT (10 s): it would disarm first
                elif m.command == 22 and not took_off:
                    took_off, t_first = True, now
                    n_msgs = 0
            if sysid is not None and not took_off and now >= next_cmd:
                next_cmd = now + 0.3
                if not armed:
                    gcs.mav.command_long_send(sysid, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)
                else:
                    nan = float("nan")
                    gcs.mav.command_long_send(sysid, 1, 22, 0, 0, 0, 0, nan, nan, nan, nan)
            if took_off and typ == "ATTITUDE":
                if next_hop_ms is None:
                    next_hop_ms = m.time_boot_ms + HOP_SIM_S * 1000
                elif m.time_boot_ms >= next_hop_ms:
                    next_hop_ms += HOP_SIM_S * 1000
                    lat, lon = _ll(*SQUARE_NE_M[hops % len(SQUARE_NE_M)])
                    gcs.mav.command_int_send(sysid, 1, 6, 192, 0, 0, -1, 1, 0, float("nan"), lat, lon, ALT_M)
                    hops += 1
    finally:
        if proc.poll() is None:
            proc.terminate()
        proc.wait(timeout=30)
        gcs.close()
        api_sock.close()
    if max_alt < 0.5 * ALT_M:                    # on the ground the loop is cheaper: not a flight's figure
        print(f"  {tree}: the vehicle did not climb (max {max_alt:.1f} m): no figure", flush=True)
        samples_ms = []
    if len(samples_ms) < 10:
        return {"rtf": float("nan"), "sim_per_cpu": float("nan"), "wall_s": 0.0, "sim_window_s": 0.0,
                "msgs_per_s": 0.0, "armed": armed, "took_off": took_off, "max_alt_m": max_alt, "hops": hops}
    wall_s = samples_wall[-1] - samples_wall[0]
    sim_window_s = (samples_ms[-1] - samples_ms[0]) / 1000.0
    if len(cpu_marks) >= 2 and cpu_marks[-1][0] > cpu_marks[0][0]:
        sim_per_cpu = (cpu_marks[-1][1] - cpu_marks[0][1]) / 1000.0 / (cpu_marks[-1][0] - cpu_marks[0][0])
    else:
        sim_per_cpu = float("nan")
    return {"rtf": _slope(samples_wall, [ms / 1000.0 for ms in samples_ms]),
            "sim_per_cpu": sim_per_cpu,
            "wall_s": wall_s, "sim_window_s": sim_window_s,
            "msgs_per_s": n_msgs / (time.monotonic() - t_first) if t_first else 0.0,
            "armed": armed, "took_off": took_off, "max_alt_m": max_alt, "hops": hops}


def main(argv=None) -> int:
    """Fly each tree (interleaved rounds) and print its real-time factor over MAVLink."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sim-s", type=float, default=40.0, help="vehicle seconds per flight (default 40)")
    ap.add_argument("--instance", type=int, default=196, help="--instance of the vehicle, 0..200 (default 196)")
    ap.add_argument("--tree", action="append", default=[], help="checkout to run (repeatable; default: this one)")
    ap.add_argument("--rounds", type=int, default=1, help="interleaved rounds over the trees (default 1)")
    args = ap.parse_args(argv)
    from sim_speed import _machine
    trees = [os.path.abspath(t) for t in args.tree] or [ROOT]
    print("machine:", _machine())
    results: dict = {t: [] for t in trees}
    for rnd in range(args.rounds):
        for tree in trees:
            r = fly(tree, args.sim_s, args.instance)
            results[tree].append(r)
            print(f"round {rnd + 1} {tree}: RTF {r['rtf']:.2f} (vehicle {r['sim_window_s']:.1f} s in "
                  f"{r['wall_s']:.1f} s wall), {r['sim_per_cpu']:.2f} sim s per CPU s, {r['msgs_per_s']:.0f} msg/s "
                  f"on the GCS link, armed {r['armed']}, took off {r['took_off']} (max {r['max_alt_m']:.1f} m, "
                  f"{r['hops']} repositions); load {' '.join(f'{x:.2f}' for x in os.getloadavg())}", flush=True)
    base = trees[0]
    for tree in trees:
        rtf = [r["rtf"] for r in results[tree]]
        cpu = [r["sim_per_cpu"] for r in results[tree]]
        line = (f"{tree}: RTF mean {sum(rtf) / len(rtf):.2f} (median {statistics.median(rtf):.2f}, {min(rtf):.2f}-"
                f"{max(rtf):.2f}), sim s per CPU s mean {sum(cpu) / len(cpu):.2f}")
        if tree != base:
            ratios = [a["sim_per_cpu"] / b["sim_per_cpu"] for a, b in zip(results[tree], results[base])]
            rr = [a["rtf"] / b["rtf"] for a, b in zip(results[tree], results[base])]
            line += (f"; / {os.path.basename(base)}: RTF x{sum(rr) / len(rr):.2f}, "
                     f"per CPU s x{sum(ratios) / len(ratios):.2f} (per round {', '.join(f'{x:.2f}' for x in ratios)})")
        print(line)
    print("machine:", _machine())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
