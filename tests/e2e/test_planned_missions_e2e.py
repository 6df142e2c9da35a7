"""End to end: ``fly_planned_mission`` (MAVSDK 4.1) against ``python -m sitl --world W``, judged on ground truth
(HIL_STATE_QUATERNION, asked for with MAVSDK's ``set_rate_ground_truth``): the bug-trap world and the shared
``01_open_wall`` scenario are planned with the flight margin and flown with no collision and a true clearance of
at least the vehicle radius; a world too narrow for the margin is refused before anything is uploaded; a
rehearsal below its threshold refuses to fly.

Instances 160-169 (ports 14700+, loopback; never 14550).  Speed: E2E_SPEED (default 10).
"""
from __future__ import annotations

import asyncio
import contextlib
import json
import os
import signal
import subprocess
import sys

import pytest

from gcs_scripts import common as gc
from gcs_scripts import fly_planned_mission as fpm
from gcs_scripts.planning.corridor import VEHICLE_RADIUS_M
from sitl.world import load_world
from tests.e2e.vehicle_procs import claim_instance, release_instance, udp_free

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
SCEN = "/work/shared/bench/planning/scenarios"
BUG_TRAP = os.path.join(ROOT, "sitl", "worlds", "bug_trap.json")
SPEED = float(os.environ.get("E2E_SPEED", "10"))
pytestmark = pytest.mark.e2e

gc.quiet_mavsdk_log()


_free = udp_free


def _instance() -> int:
    for k in range(160, 170):       # (claimed first: the other xdist worker may run this module's other test)
        if claim_instance(k):
            if all(_free(p) for p in (14540 + k, 14580 + k, 18570 + k, 24540 + k)):
                return k
            release_instance(k)
    pytest.skip("no free SITL instance in 160..169")


@contextlib.contextmanager
def sitl(world_path: str, log_path: str):
    """``python -m sitl --world`` on instance 160..169 (API link 127.0.0.1:14540+N, GCS link to a dead port)."""
    k = _instance()
    cmd = [sys.executable, "-m", "sitl", "--speed", f"{SPEED:g}", "--quiet", "--no-zenoh", "--instance", str(k),
           "--gcs-target", f"127.0.0.1:{24540 + k}", "--api-target", f"127.0.0.1:{14540 + k}", "--world", world_path]
    with open(log_path, "wb") as log:
        p = subprocess.Popen(cmd, cwd=ROOT, stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT,
                             start_new_session=True)
    try:
        yield f"udpin://127.0.0.1:{14540 + k}"
    finally:
        for sig, t in ((signal.SIGINT, 10), (signal.SIGKILL, 5)):
            with contextlib.suppress(ProcessLookupError):
                p.send_signal(sig)
            try:
                p.wait(t)
                break
            except subprocess.TimeoutExpired:
                continue
        release_instance(k)


def _fly(world_path, tmp_path, seed):
    world = load_world(world_path)
    with sitl(world_path, str(tmp_path / "sitl.log")) as url:
        r = asyncio.run(fpm.fly(url, world, None, 1.0, seed, str(tmp_path / "out"), connect_timeout=30,
                                timeout=600.0))     # wall s: generous for a loaded 2-core box
    print(f"\n[{world.name}] planned {r.planned_length:.1f} m, flight {r.flight_time_s:.1f} s, min true clearance "
          f"{r.min_clearance:.2f} m (estimate {r.min_clearance_estimate:.2f} m), {len(r.truth)} truth samples")
    return world, r


def _judge(world, r):
    assert r.crash is None, f"crash: {r.crash}"
    assert r.finished and r.landed, "mission did not finish / land"
    assert len(r.truth) > 100, "no ground truth received"
    assert r.min_clearance >= VEHICLE_RADIUS_M, f"true clearance {r.min_clearance:.2f} m"
    # the margin keeps the truth at least the world's safety radius away (measured 1.4-1.7 m)
    assert r.min_clearance >= world.safety_radius, f"true clearance {r.min_clearance:.2f} m"


def test_bug_trap_flown_with_the_margin(tmp_path):
    world, r = _fly(BUG_TRAP, tmp_path, 2)
    _judge(world, r)


@pytest.mark.skipif(not os.path.isdir(SCEN), reason="shared scenarios not present")
@pytest.mark.slow
def test_shared_open_wall_flown_with_the_margin(tmp_path):
    world, r = _fly(os.path.join(SCEN, "01_open_wall.json"), tmp_path, 1)
    _judge(world, r)


def _cli(url_world, tmp_path, *extra, timeout=240):
    url, world = url_world
    return subprocess.run([sys.executable, "-m", "gcs_scripts.fly_planned_mission", "--url", url, "--world", world,
                           "--out", str(tmp_path / "out"), "--time-budget", "0.5", *extra], cwd=ROOT,
                          capture_output=True, text=True, timeout=timeout, stdin=subprocess.DEVNULL)


@pytest.mark.skipif(not os.path.isdir(SCEN), reason="shared scenarios not present")
def test_a_world_too_narrow_for_the_margin_is_refused_before_upload(tmp_path):
    slot = os.path.join(SCEN, "04_narrow_slot.json")
    with sitl(slot, str(tmp_path / "sitl.log")) as url:
        p = _cli((url, slot), tmp_path)
    err = p.stderr.strip().splitlines()
    assert p.returncode == 1, p.stdout + p.stderr
    assert err and err[-1].startswith("error: refusing to upload: RRT* found no path"), p.stderr
    assert "flight margin 1.15 m" in p.stdout and "uploading" not in p.stdout and "arming" not in p.stdout


def test_a_rehearsal_below_its_threshold_refuses_to_fly(tmp_path):
    # Given a 20 m hop beside one pillar, rehearsed twice, with a clearance threshold it cannot meet
    w = {"name": "hop", "bounds": [0, 0, 1, 40, 40, 10], "start": [10, 10, 3], "goal": [25, 10, 3], "goal_radius": 1,
         "safety_radius": 0.5, "max_edge": 5, "obstacles": [{"type": "cylinder", "center": [18, 16], "radius": 1,
                                                            "zmin": 0, "zmax": 10}]}
    path = tmp_path / "hop.json"
    path.write_text(json.dumps(w))
    with sitl(str(path), str(tmp_path / "sitl.log")) as url:
        p = _cli((url, str(path)), tmp_path, "--rehearse", "2", "--workers", "2", "--min-clearance", "20",
                 timeout=400)
    print(p.stdout[-2000:])
    assert p.returncode == 1, p.stdout + p.stderr
    assert "rehearsal: 2/2 runs completed" in p.stdout
    assert p.stderr.strip().splitlines()[-1].startswith(
        "error: refusing to fly: rehearsal minimum true clearance"), p.stderr
    assert "mission items" not in p.stdout and "arming" not in p.stdout
