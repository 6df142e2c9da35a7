"""End to end: each test starts its own ``python -m sitl`` and flies it with MAVSDK 4.x, like a user would.

Instances: 20 + crc32(test name) % 30 + 5 * xdist worker number, moved on to the next free instance in
11..60 if one of its UDP ports is taken (instance 0 is the acceptance suite's; 10 would make MAVSDK bind
14550, QGroundControl's port).  Each vehicle's API target (MAVSDK) and GCS target are free loopback ports (never
UDP 14550).  Speed: E2E_SPEED (default 5).
"""
from __future__ import annotations

import asyncio
import contextlib
import json
import math
import os
import signal
import socket
import subprocess
import sys
import time
import zlib

import pytest

from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.mission import MissionAsync, MissionItem, MissionPlan
from mavsdk.asyncio.plugins.offboard import OffboardAsync, PositionNedYaw
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync
from mavsdk.plugins.mavlink_direct import MavlinkDirect

from autopilot.frames import lla_to_ned

from gcs_scripts import common as gc
from gcs_scripts import fly_planned_mission as fpm
from gcs_scripts.planning.mission import enu_to_lla, lla_to_enu
from sitl.world import load_world
from tests.e2e.vehicle_procs import claim_instance, udp_free

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
DEMO_WORLD = os.environ.get("E2E_DEMO_WORLD") or os.path.join(ROOT, "sitl", "worlds", "demo_forest.json")
SPEED = float(os.environ.get("E2E_SPEED", "5"))
pytestmark = pytest.mark.e2e

gc.quiet_mavsdk_log()


def wall(sim_s: float) -> float:
    """A generous wall timeout for sim_s simulated seconds (slow 2-core boxes included)."""
    return 2.0 * sim_s / SPEED + 10.0


# ------------------------------------------------------------------------------------------ the SITL
def _ports_free(k: int) -> bool:
    return udp_free(14540 + k, 14580 + k, 18570 + k)


def pick_instance(name: str) -> int:
    if os.environ.get("E2E_INSTANCE"):                 # a fixed instance (helpers run in their own range)
        return int(os.environ["E2E_INSTANCE"])
    worker = os.environ.get("PYTEST_XDIST_WORKER", "gw0")
    w = int("".join(c for c in worker if c.isdigit()) or 0)
    first = 20 + zlib.crc32(name.encode()) % 30 + 5 * w
    for i in range(50):
        k = 11 + (first - 11 + i) % 50           # 11..60
        if _ports_free(k) and claim_instance(k):
            return k
    pytest.skip("no free SITL instance in 11..60")


class Sitl:
    def __init__(self, instance: int, log_path: str, *extra: str):
        self.instance = instance
        api = _free_udp_port()
        self.url = f"udpin://127.0.0.1:{api}"
        self.log_path = log_path
        targets = ["--api-target", f"127.0.0.1:{api}"]
        if "--gcs-target" not in extra:
            targets += ["--gcs-target", f"127.0.0.1:{_free_udp_port()}"]       # (never UDP 14550)
        cmd = [sys.executable, "-m", "sitl", "--speed", f"{SPEED:g}", "--quiet", "--no-zenoh", "--instance",
               str(instance), *targets, *extra]
        with open(log_path, "wb") as log:
            self.proc = subprocess.Popen(cmd, cwd=ROOT, stdin=subprocess.DEVNULL, stdout=log,
                                         stderr=subprocess.STDOUT, start_new_session=True)

    def stop(self) -> int | None:
        """SIGINT, then SIGTERM/SIGKILL if it hangs; returns the exit status after SIGINT (None if it hung)."""
        p = self.proc
        if p.poll() is not None:
            return p.returncode
        rc = None
        for sig, t in ((signal.SIGINT, 10), (signal.SIGTERM, 5), (signal.SIGKILL, 5)):
            with contextlib.suppress(ProcessLookupError):
                p.send_signal(sig)
            try:
                code = p.wait(t)
                return code if sig == signal.SIGINT else rc
            except subprocess.TimeoutExpired:
                continue
        return rc


@pytest.fixture
def sitl(request, tmp_path):
    """Factory: ``sitl(*extra_args)`` starts one SITL for this test; always stopped at teardown."""
    started = []

    def start(*extra):
        s = Sitl(pick_instance(request.node.name), str(tmp_path / "sitl.log"), *extra)
        started.append(s)
        return s
    yield start
    for s in started:
        early = s.proc.poll()
        rc = s.stop()
        assert early is None, f"the SITL exited by itself (status {early}): {tail(s.log_path)}"
        assert rc == 0, f"the SITL did not exit cleanly on SIGINT (status {rc})"


def tail(path: str) -> str:
    with contextlib.suppress(OSError), open(path, errors="replace") as f:
        return " | ".join(l.strip() for l in f.readlines()[-5:])
    return ""


def run(coro):
    return asyncio.run(coro)


@contextlib.asynccontextmanager
async def vehicle(url: str):
    """Connected drone + telemetry; the vehicle's STATUSTEXTs are printed (shown by pytest on failure)."""
    async with gc.connected(url, 30) as (_, drone):
        tel = TelemetryAsync(drone)

        async def show():
            async for st in tel.subscribe_status_text():
                print(f"vehicle: [{st.type.name}] {st.text}", flush=True)
        task = asyncio.create_task(show())
        try:
            yield drone, tel
        finally:
            task.cancel()
            await asyncio.gather(task, return_exceptions=True)


async def arm_and_takeoff(tel, act, alt: float):
    await gc.wait_healthy(tel, wall(30))
    await act.set_takeoff_altitude(alt)
    await act.arm()
    await act.takeoff()
    await gc.wait_in_air(tel, wall(10))
    return await gc.wait_altitude(tel, alt, 0.5, wall(30))


# ------------------------------------------------------------------------------------------ tests
def test_takeoff_and_land(sitl):
    s = sitl()

    async def main():
        async with vehicle(s.url) as (drone, tel):
            act = ActionAsync(drone)
            await arm_and_takeoff(tel, act, 5.0)
            assert await tel.in_air() is True
            await asyncio.sleep(3.0 / SPEED * 2)             # ~ 2x3 sim s of hover
            p = await tel.position()
            assert abs(p.relative_altitude_m - 5.0) <= 0.5, f"relative altitude {p.relative_altitude_m:.2f} m"
            await act.land()
            await gc.wait_disarmed(tel, wall(40))
            assert await tel.armed() is False
            assert await tel.in_air() is False
    run(main())


def test_mission_three_waypoints_rtl(sitl):
    s = sitl()

    async def main():
        async with vehicle(s.url) as (drone, tel):
            act, mis = ActionAsync(drone), MissionAsync(drone)
            await gc.wait_healthy(tel, wall(30))
            h = await tel.home()
            items = []
            for n, e in ((12, 0), (12, 12), (0, 12)):
                lat, lon, _ = enu_to_lla(h.latitude_deg, h.longitude_deg, h.absolute_altitude_m, e, n, 6.0)
                items.append(MissionItem(latitude_deg=lat, longitude_deg=lon, relative_altitude_m=6.0, speed_m_s=6.0,
                                         is_fly_through=True, acceptance_radius_m=2.0))
            await mis.set_return_to_launch_after_mission(True)
            await mis.upload_mission(MissionPlan(items))
            await act.arm()
            await mis.start_mission()
            await gc.wait_until(mis.is_mission_finished, wall(120), "mission finished", poll=0.2)
            await gc.wait_disarmed(tel, wall(90))
            p = await tel.position()
            e, n, _ = lla_to_enu(h.latitude_deg, h.longitude_deg, h.absolute_altitude_m, p.latitude_deg,
                                 p.longitude_deg, p.absolute_altitude_m)
            assert math.hypot(e, n) <= 2.0, f"landed {math.hypot(e, n):.2f} m from home"
            assert await tel.in_air() is False
    run(main())


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_offboard_position_goto(sitl):
    # judged on ground truth (HIL_STATE_QUATERNION through MAVSDK's MavlinkDirect) with PX4's 0.3 m; the GCS link
    # goes to a free loopback port, not 14550
    s = sitl("--gcs-target", f"127.0.0.1:{_free_udp_port()}")
    samples, times = [], []

    def on_truth(msg, _ud=None):
        if msg.system_id == s.instance + 1:
            f = json.loads(msg.fields_json)
            samples.append((f["lat"] * 1e-7, f["lon"] * 1e-7, f["alt"] / 1000.0))
            times.append(f["time_usec"] * 1e-6)

    def samples_t():
        return times[-1]

    async def main():
        async with vehicle(s.url) as (drone, tel):
            act, off = ActionAsync(drone), OffboardAsync(drone)
            # the plugin object must outlive the subscription: a MavlinkDirect that is only referenced by its own
            # callback cycle is destroyed (and unsubscribed) by the next cyclic garbage collection
            direct = MavlinkDirect(drone._system)
            sub = direct.subscribe_message("HIL_STATE_QUATERNION", on_truth)
            await tel.set_rate_ground_truth(20.0)
            await arm_and_takeoff(tel, act, 5.0)
            o = await tel.get_gps_global_origin()
            origin = (o.latitude_deg, o.longitude_deg, o.altitude_m)
            p0 = (await tel.position_velocity_ned()).position
            target = (p0.north_m + 6.0, p0.east_m - 4.0, -6.0)
            await off.set_position_ned(PositionNedYaw(p0.north_m, p0.east_m, p0.down_m, 0.0))
            await off.start()
            await off.set_position_ned(PositionNedYaw(*target, 0.0))

            def err(pv):
                q = pv.position
                return math.dist((q.north_m, q.east_m, q.down_m), target)
            await gc.first(tel.subscribe_position_velocity_ned(), lambda pv: err(pv) < 0.5, wall(30), "the setpoint")

            def truth_err():
                return math.dist(lla_to_ned(*samples[-1], *origin), target)
            # the vehicle overshoots by up to ~0.65 m (the velocity integrator, MPC_XY_VEL_I_ACC 1.2, winds up on the
            # 7 m move) and comes back slowly; judged once it is within PX4's 0.3 m on truth and after 3 s more
            t_arrive, peak, settled = samples_t(), 0.0, None
            give_up = time.monotonic() + wall(25.0)
            while samples_t() - t_arrive < 25.0:
                assert time.monotonic() < give_up, (f"the ground truth stopped: {len(times)} samples, the last at "
                                                    f"{samples_t() - t_arrive:.1f} s after arriving")
                await asyncio.sleep(0.2 / SPEED)
                peak = max(peak, truth_err())
                if samples_t() - t_arrive > 3.0 and truth_err() < 0.3:
                    settled = samples_t() - t_arrive
                    break
            assert settled is not None, f"not within 0.3 m of the target on truth 25 s after arriving ({truth_err():.2f} m)"
            await asyncio.sleep(3.0 / SPEED)
            est, truth = err(await tel.position_velocity_ned()), truth_err()
            print(f"\n[offboard goto] truth: peak error {peak:.3f} m after arriving, within 0.3 m {settled:.1f} s after "
                  f"arriving; 3 s later truth {truth:.3f} m, estimate {est:.3f} m")
            assert truth < 0.3, f"true position error {truth:.2f} m after holding (estimate {est:.2f} m)"
            await off.stop()
            await act.land()
            await gc.wait_disarmed(tel, wall(40))
            direct.unsubscribe_message(sub)
    run(main())


def test_fly_planned_mission_demo_world(sitl, tmp_path):
    world = load_world(DEMO_WORLD)
    s = sitl("--world", DEMO_WORLD)
    r = run(fpm.fly(s.url, world, None, 0.5, 3, str(tmp_path / "out"), connect_timeout=30, timeout=wall(200)))
    assert r.crash is None, f"crash: {r.crash}"
    assert r.finished, "mission did not finish"
    assert r.landed, "not disarmed at the goal"
    assert len(r.track) > 50
    assert r.min_clearance >= 0.0 and r.min_clearance > 0.3, f"min clearance {r.min_clearance:.2f} m"
    end = r.track[-1]
    assert math.hypot(end[0] - world.goal[0], end[1] - world.goal[1]) < 2.0, f"landed at {end[:2]}, not the goal"
    for k in ("png", "plan", "track"):
        assert os.path.getsize(r.files[k]) > 0


def test_takeoff_and_land_script_exit_status(sitl):
    s = sitl()
    p = subprocess.run([sys.executable, "-m", "gcs_scripts.takeoff_and_land", "--url", s.url,
                        "--alt", "4", "--hold", "0.5"], cwd=ROOT, capture_output=True, text=True,
                       timeout=wall(120), stdin=subprocess.DEVNULL)
    assert p.returncode == 0, p.stdout + p.stderr
    assert "landed and disarmed" in p.stdout
