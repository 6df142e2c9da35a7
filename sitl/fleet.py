"""``python -m sitl --count K``: K vehicles, one ``python -m sitl`` process each, sharing one world.

Vehicle k (k = 0..K-1) is instance N+k: sysid N+k+1, MAVLink ports +N+k (MAVSDK
``udpin://127.0.0.1:14540+N+k``), zenoh prefix ``hexa/<N+k+1>/``, zenoh listen ``tcp/127.0.0.1:7447+N+k``.
Each vehicle connects its zenoh session to the vehicles before it (a full loopback mesh), so every vehicle
receives the others' ``sim/ground_truth`` and reports another vehicle within 1.0 m (STATUSTEXT + log line).

Spawn points: all vehicles share the home (``--home``), so they share one geodetic frame and one world;
vehicle 0 spawns below the world's start, vehicle k at the first free point of a ring of
``SPAWN_SPACING_M`` around it (a per-vehicle copy of the world file with only ``start`` moved; obstacles and
bounds are unchanged).  Without ``--world`` vehicle k's ``--home`` is moved ``k * SPAWN_SPACING_M`` east
instead.  Sensor seeds differ (``--seed S+k``).

Link options: ``--bind``, ``--insecure`` and ``--gcs-target`` go to every vehicle unchanged;
``--api-target HOST:PORT`` gives vehicle k ``HOST:PORT+k`` (as the default 14540+N+k).

Signals: SIGINT/SIGTERM are forwarded to every vehicle; the fleet exits when they have all exited (with
the first non-zero status, if any).  A vehicle that fails at start (status 2) stops the others.
"""
from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import tempfile
import time

from autopilot.frames import ned_to_lla

SPAWN_SPACING_M = 3.0

# options of python -m sitl that take a value (so their value is skipped together with them)
_VALUED = {"--speed", "--instance", "--home", "--airframe", "--world", "--wind", "--seed", "--sensors", "--log-dir",
           "--param", "--duration", "--count", "--zenoh-listen", "--zenoh-connect", "--zenoh-config",
           "--signing", "--signing-key", "--signing-passphrase", "--signing-state",
           "--bind", "--gcs-target", "--api-target", "--ftp-root"}
_DROP = {"--count", "--instance", "--seed", "--world", "--home", "--signing-state", "--api-target"}


def strip_args(argv: list[str]) -> list[str]:
    """argv without the options that the fleet sets per vehicle (``--opt v`` and ``--opt=v`` forms)."""
    out, i = [], 0
    while i < len(argv):
        a = argv[i]
        name = a.split("=", 1)[0]
        if name in _DROP:
            i += 1 if "=" in a or name not in _VALUED else 2
            continue
        out.append(a)
        i += 1
    return out


from sitl.world import ring_offsets  # noqa: E402  (shared with gcs_scripts.fly_fleet)


def spawn_points(world, count: int, spacing: float = SPAWN_SPACING_M):
    """ENU start points for ``count`` vehicles: the world's start, then free points around it."""
    import numpy as np
    s0 = [float(v) for v in world.start]
    pts = [s0]
    margin = float(getattr(world, "safety_radius", 0.5))
    for de, dn in ring_offsets(spacing, 64 * count):
        if len(pts) >= count:
            break
        p = [s0[0] + de, s0[1] + dn, s0[2]]
        if not world.contains(np.array(p)):
            continue
        if not world.points_clear(np.array(p), margin)[0]:
            continue
        if all(math.hypot(p[0] - q[0], p[1] - q[1]) >= spacing * 0.99 for q in pts):
            pts.append(p)
    if len(pts) < count:
        raise ValueError(f"{count} vehicles: found free spawn points for only {len(pts)} near the world's start")
    return pts


def shifted_home(home, east_m: float):
    """A home position moved east (the autopilot's geodesy, :func:`autopilot.frames.ned_to_lla`).

    Parameters
    ----------
    home : tuple of 3 float
        (latitude deg, longitude deg, altitude m AMSL).
    east_m : float
        Eastward shift, m.

    Returns
    -------
    tuple of 3 float
        The shifted (latitude deg, longitude deg, altitude m AMSL).
    """
    lat, lon, alt = home
    return ned_to_lla(0.0, east_m, 0.0, lat, lon, alt)


def _api_target_argv(args, k: int) -> list[str]:
    """``--api-target HOST:PORT+k`` for vehicle k when the fleet was given ``--api-target HOST:PORT``."""
    api = getattr(args, "api_target", None)
    if api is None:
        return []
    if api[1] + k > 65535:
        raise ValueError(f"--api-target {api[0]}:{api[1]}: port {api[1] + k} for vehicle {k} is out of range")
    return ["--api-target", f"{api[0]}:{api[1] + k}"]


def vehicle_argvs(args, argv: list[str], tmpdir: str) -> list[list[str]]:
    base = strip_args(list(argv))
    n0, count = args.instance, args.count
    out = []
    starts = None
    if args.world:
        from sitl.world import load_world
        world = load_world(args.world)
        with open(args.world, encoding="utf-8") as f:
            raw = json.load(f)
        starts = spawn_points(world, count)
    for k in range(count):
        a = list(base) + ["--instance", str(n0 + k), "--seed", str(args.seed + k)]
        if getattr(args, "signing_state", None):
            root, ext = os.path.splitext(args.signing_state)
            a += ["--signing-state", f"{root}-{n0 + k}{ext or '.json'}"]     # one replay state per vehicle
        a += _api_target_argv(args, k)
        if args.world:
            if k == 0:
                a += ["--world", args.world]
            else:
                d = dict(raw)
                d["start"] = starts[k]
                d["name"] = f"{raw.get('name', 'world')}_vehicle{k}"
                path = os.path.join(tmpdir, f"world_vehicle{k}.json")
                with open(path, "w", encoding="utf-8") as f:
                    json.dump(d, f)
                a += ["--world", path]
            a += ["--home", ",".join(f"{v:.9f}" for v in args.home)]
        else:
            h = shifted_home(args.home, k * SPAWN_SPACING_M)
            a += ["--home", ",".join(f"{v:.9f}" for v in h)]
        if not args.no_zenoh and not args.zenoh_config:
            for j in range(k):
                a += ["--zenoh-connect", f"tcp/127.0.0.1:{7447 + n0 + j}"]
        out.append(a)
    return out


def run_fleet(args, argv: list[str]) -> int:
    if args.count < 1 or args.instance + args.count - 1 > 100:
        print(f"python -m sitl: --count {args.count}: instances {args.instance}..{args.instance + args.count - 1} "
              "must lie in 0..100", file=sys.stderr)
        return 2
    if args.zenoh_listen:
        print("python -m sitl: --zenoh-listen names one endpoint and cannot be shared by --count vehicles "
              "(each listens on tcp/127.0.0.1:7447+N by default)", file=sys.stderr)
        return 2
    if args.sim_only:
        print("python -m sitl: --sim-only with --count is not supported", file=sys.stderr)
        return 2
    tmpdir = tempfile.mkdtemp(prefix="sitl_fleet_")
    try:
        argvs = vehicle_argvs(args, argv, tmpdir)
    except (OSError, ValueError) as e:
        print(f"python -m sitl: {e}", file=sys.stderr)
        return 2
    procs: list[subprocess.Popen] = []
    stopping = {"sig": None}

    def forward(signum, frame):
        stopping["sig"] = signum
        for p in procs:
            if p.poll() is None:
                try:
                    p.send_signal(signum)
                except OSError:
                    pass
    old = {s: signal.signal(s, forward) for s in (signal.SIGINT, signal.SIGTERM)}
    rc = 0
    try:
        for k, a in enumerate(argvs):
            procs.append(subprocess.Popen([sys.executable, "-m", "sitl", *a]))
            if not args.quiet:
                api = args.api_target or ("127.0.0.1", 14540 + args.instance)
                print(f"fleet: vehicle {k}: instance {args.instance + k}, sysid {args.instance + k + 1}, MAVSDK "
                      f"udpin://{api[0]}:{api[1] + k}"
                      + ("" if args.no_zenoh else f", zenoh tcp/127.0.0.1:{7447 + args.instance + k} "
                         f"hexa/{args.instance + k + 1}/**"), file=sys.stderr, flush=True)
        while True:
            alive = [p for p in procs if p.poll() is None]
            failed = [p for p in procs if p.returncode not in (None, 0)]
            if failed and rc == 0:
                rc = failed[0].returncode if failed[0].returncode > 0 else 1
                if stopping["sig"] is None:          # one vehicle failed: stop the fleet
                    stopping["sig"] = signal.SIGTERM
                    for p in alive:
                        p.terminate()
            if not alive:
                break
            time.sleep(0.1)
    finally:
        for p in procs:
            if p.poll() is None:
                p.terminate()
                try:
                    p.wait(5)
                except subprocess.TimeoutExpired:
                    p.kill()
        for s, h in old.items():
            signal.signal(s, h)
        for name in os.listdir(tmpdir):
            try:
                os.remove(os.path.join(tmpdir, name))
            except OSError:
                pass
        try:
            os.rmdir(tmpdir)
        except OSError:
            pass
    if stopping["sig"] is not None and rc in (-signal.SIGINT, -signal.SIGTERM):
        rc = 0
    return rc
