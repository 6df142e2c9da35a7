"""Under CPU starvation (issue 12 item 5): one busy loop per core, a full flight at ``--speed 5`` and ``--speed 10``.

Each case starts ``python -m sitl --speed S`` (instances 50..59; GCS and API targets on free loopback ports, never
UDP 14550), two CPU hogs (``python -c "while 1: pass"``)
and flies it with MAVSDK: takeoff to 5 m; an offboard position sequence (a 5 m climb, a 180 deg yaw, 5 m moves
north and east, a second 180 deg yaw, a descent); a two-waypoint mission; land.  Judged on ground truth
(HIL_STATE_QUATERNION, received through MAVSDK's MavlinkDirect) and the SITL's own log:

* no ``CRASH`` line in the log; the ground-truth descent rate within 1 m of the ground stays below 3 m/s;
* every position of the offboard sequence is reached within 0.5 m (truth, about the estimator's origin);
* the vehicle's HEARTBEATs never arrive more than 1.5 s apart (wall time, as stamped on receipt);
* simulated time never runs faster than 1.5 x SPEED over any second of wall time (no catch-up burst).

Each hog runs in a session of its own: under the kernel's autogroup scheduling (on by default) a hog in
the test's own session would only compete with the test, not with the SITL.  The hogs are killed in a
``finally``.  Run by hand to print the figures::

    python tests/e2e/test_starvation.py SPEED [HOGS [INSTANCE [HOGS_IN_THIS_SESSION]]]

with ``STARVE_STALL=EVERY_S,FOR_S`` to also freeze the SITL (SIGSTOP) now and then.

``test_pacing_slows_down_after_a_stall`` checks the pacing itself in process, on a shifted wall clock.
"""
from __future__ import annotations

import asyncio
import contextlib
import json
import math
import os
import signal
import subprocess
import sys
import time

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)

from mavsdk.asyncio.plugins.action import ActionAsync  # noqa: E402
from mavsdk.asyncio.plugins.mission import MissionAsync, MissionItem, MissionPlan  # noqa: E402
from mavsdk.asyncio.plugins.offboard import OffboardAsync, PositionNedYaw  # noqa: E402
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync  # noqa: E402
from mavsdk.plugins.mavlink_direct import MavlinkDirect  # noqa: E402

from autopilot.frames import lla_to_ned, ned_to_lla  # noqa: E402
from gcs_scripts import common as gc  # noqa: E402
from tests.e2e.vehicle_procs import claim_instance, free_port, udp_free  # noqa: E402

pytestmark = pytest.mark.e2e

TAKEOFF_M = 5.0
# offboard legs: (north, east, down) about the takeoff point, m, and yaw, deg
LEGS = [((0.0, 0.0, -10.0), 0.0),          # climb 5 m
        ((0.0, 0.0, -10.0), 180.0),        # 180 deg yaw
        ((5.0, 0.0, -10.0), 180.0),        # 5 m north
        ((5.0, 5.0, -10.0), 180.0),        # 5 m east
        ((5.0, 5.0, -10.0), 0.0),          # 180 deg yaw back
        ((5.0, 5.0, -6.0), 0.0)]           # descend 4 m
MISSION_NE_M = [(0.0, 5.0), (0.0, 0.0)]    # mission waypoints about the takeoff point, m, at 6 m
REACH_M, YAW_TOL_DEG, HOLD_S, LEG_SIM_S = 0.5, 10.0, 2.0, 25.0
HOG = "while 1: pass"


def _ports_free(k: int) -> bool:
    return udp_free(14540 + k, 14580 + k, 18570 + k)


def pick_instance(first: int) -> int:
    """The first instance in 50..59 (starting at ``first``) whose UDP ports are free."""
    for i in range(10):
        k = 50 + (first - 50 + i) % 10
        if _ports_free(k) and claim_instance(k):
            return k
    pytest.skip("no free SITL instance in 50..59")


@contextlib.contextmanager
def hogs(n: int, n_here: int = 0):
    """``n`` busy-loop processes (one per core), each in a session of its own (a scheduling group of its own
    under autogroup scheduling, as an unrelated program would be), plus ``n_here`` in this process's session
    (starving the ground station); all killed (by pid) on exit."""
    procs = [subprocess.Popen([sys.executable, "-c", HOG], stdin=subprocess.DEVNULL, start_new_session=i < n)
             for i in range(n + n_here)]
    try:
        yield procs
    finally:
        for p in procs:
            with contextlib.suppress(ProcessLookupError):
                p.kill()
        for p in procs:
            p.wait()


class Truth:
    """Ground truth and heartbeats as they arrive (stamped with wall time in MAVSDK's callback thread)."""

    def __init__(self, sysid: int):
        self.sysid = sysid
        self.hb_wall: list[float] = []
        self.samples: list[tuple] = []      # (wall s, sim s, lat deg, lon deg, alt m AMSL, vz m/s, yaw deg)
        self.texts: list[tuple[float, str]] = []     # (sim s, STATUSTEXT)

    def on_heartbeat(self, msg, _ud=None) -> None:
        if msg.system_id == self.sysid and msg.component_id == 1:
            self.hb_wall.append(time.monotonic())

    def on_state(self, msg, _ud=None) -> None:
        if msg.system_id != self.sysid:
            return
        f = json.loads(msg.fields_json)
        w, x, y, z = f["attitude_quaternion"]
        yaw = math.degrees(math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)))
        self.samples.append((time.monotonic(), f["time_usec"] / 1e6, f["lat"] * 1e-7, f["lon"] * 1e-7,
                             f["alt"] / 1000.0, f["vz"] / 100.0, yaw))

    def on_text(self, msg, _ud=None) -> None:
        if msg.system_id == self.sysid:
            self.texts.append((self.sim_s(), json.loads(msg.fields_json).get("text", "")))

    def sim_s(self) -> float:
        return self.samples[-1][1] if self.samples else math.nan

    def ned(self, origin) -> tuple[tuple[float, float, float], float]:
        s = self.samples[-1]
        return lla_to_ned(s[2], s[3], s[4], *origin), s[6]


def _yaw_err(a: float, b: float) -> float:
    return abs((a - b + 180.0) % 360.0 - 180.0)


async def wait_sim(truth: Truth, cond, sim_s: float, wall_s: float) -> bool:
    """Poll ``cond`` until true, for at most ``sim_s`` of vehicle time (and ``wall_s`` of wall time)."""
    t0, end = truth.sim_s(), time.monotonic() + wall_s
    while time.monotonic() < end and not truth.sim_s() - t0 > sim_s:
        if cond():
            return True
        await asyncio.sleep(0.02)
    return cond()


async def offboard_sequence(off, truth: Truth, origin, p0, speed: float) -> list[tuple]:
    """Fly LEGS; returns (leg, reached, error after holding m, yaw error deg, sim s to arrive) per leg."""
    await off.set_position_ned(PositionNedYaw(p0[0], p0[1], p0[2], 0.0))
    await off.start()
    legs, wall_per_leg = [], LEG_SIM_S / speed * 6 + 10
    for i, (ned, yaw) in enumerate(LEGS):
        target = (p0[0] + ned[0], p0[1] + ned[1], ned[2])
        await off.set_position_ned(PositionNedYaw(*target, yaw))

        def errors():
            pos, y = truth.ned(origin)
            return math.dist(pos, target), _yaw_err(y, yaw)

        t0 = truth.sim_s()
        ok = await wait_sim(truth, lambda: errors()[0] < REACH_M and errors()[1] < YAW_TOL_DEG, LEG_SIM_S,
                            wall_per_leg)
        took = truth.sim_s() - t0
        await wait_sim(truth, lambda: False, HOLD_S, wall_per_leg)
        e, ye = errors()
        legs.append((i, ok, e, ye, took))
    await off.stop()
    return legs


async def fly(instance: int, speed: float, log=print, api_port: int | None = None) -> dict:
    """The whole flight against a running SITL on ``instance`` (MAVSDK on ``api_port``, default 14540+N); returns the
    figures (see :func:`judge`)."""
    sysid, res = instance + 1, {}
    url = gc.url_for_instance(instance) if api_port is None else f"udpin://127.0.0.1:{api_port}"
    async with gc.connected(url, 30) as (_, drone):
        tel, act, off, mis = TelemetryAsync(drone), ActionAsync(drone), OffboardAsync(drone), MissionAsync(drone)
        truth = Truth(sysid)
        direct = MavlinkDirect(drone._system)
        subs = [direct.subscribe_message("HEARTBEAT", truth.on_heartbeat),
                direct.subscribe_message("HIL_STATE_QUATERNION", truth.on_state),
                direct.subscribe_message("STATUSTEXT", truth.on_text)]
        res["truth"] = truth
        slow = 6.0 / speed                         # wall s per sim s, generous (starved)
        await gc.wait_healthy(tel, 60)
        o = await tel.get_gps_global_origin()
        origin = (o.latitude_deg, o.longitude_deg, o.altitude_m)
        ground_alt = truth.samples[-1][4]
        res["ground_alt"] = ground_alt
        await act.set_takeoff_altitude(TAKEOFF_M)
        await act.arm()
        await act.takeoff()
        await gc.wait_altitude(tel, TAKEOFF_M, 0.5, 30 * slow + 10)
        await wait_sim(truth, lambda: False, 2.0, 5 * slow)
        pv = (await tel.position_velocity_ned()).position
        p0 = (pv.north_m, pv.east_m, pv.down_m)
        log(f"offboard from NED {p0[0]:.2f} {p0[1]:.2f} {p0[2]:.2f} at sim {truth.sim_s():.1f} s")
        res["legs"] = await offboard_sequence(off, truth, origin, p0, speed)
        items = []
        for dn, de in MISSION_NE_M:
            lat, lon, _ = ned_to_lla(p0[0] + dn, p0[1] + de, 0.0, *origin)
            items.append(MissionItem(latitude_deg=lat, longitude_deg=lon, relative_altitude_m=6.0, speed_m_s=5.0,
                                     is_fly_through=False, acceptance_radius_m=1.0))
        await mis.set_return_to_launch_after_mission(False)
        await mis.upload_mission(MissionPlan(items))
        await mis.start_mission()
        await gc.wait_until(mis.is_mission_finished, 40 * slow + 10, "mission finished", poll=0.2)
        res["mission"] = True
        await act.land()
        await gc.wait_disarmed(tel, 40 * slow + 10)
        res["landed"] = True
        for s in subs:
            direct.unsubscribe_message(s)
    return res


def judge(res: dict, log_text: str) -> dict:
    """Figures: crash lines, max descent rate within 1 m of the ground, worst leg error, max heartbeat gap."""
    truth = res["truth"]
    g = res.get("ground_alt", math.nan)
    near = [s[5] for s in truth.samples if s[4] - g < 1.0]
    hb = truth.hb_wall
    gaps = [b - a for a, b in zip(hb, hb[1:])]
    wall_span = truth.samples[-1][0] - truth.samples[0][0] if truth.samples else math.nan
    sim_span = truth.samples[-1][1] - truth.samples[0][1] if truth.samples else math.nan
    burst = 0.0                             # fastest sim/wall over any 1 s of wall time, / speed
    j = 0
    for i, s in enumerate(truth.samples):
        while truth.samples[j][0] < s[0] - 1.0:
            j += 1
        if s[0] - truth.samples[j][0] > 0.8:
            burst = max(burst, (s[1] - truth.samples[j][1]) / (s[0] - truth.samples[j][0]))
    return {"fastest_sim_per_wall_1s": burst, "crash_lines": [l for l in log_text.splitlines() if "CRASH" in l],
            "max_descent_near_ground_m_s": max(near, default=math.nan),
            "legs": res.get("legs", []),
            "max_hb_gap_s": max(gaps, default=math.inf), "heartbeats": len(hb),
            "sim_per_wall": sim_span / wall_span if wall_span else math.nan,
            "texts": [f"{t:.1f} {x}" for t, x in truth.texts if "Mode" in x or "ail" in x or "rash" in x]}


def run_case(speed: float, n_hogs: int, instance: int, log_path: str, log=print, n_here: int = 0) -> tuple[dict, dict]:
    """Start the SITL (and the hogs), fly, stop everything; returns (raw result, figures)."""
    api = free_port()
    cmd = [sys.executable, "-m", "sitl", "--speed", f"{speed:g}", "--instance", str(instance), "--no-zenoh",
           "--stream-truth",          # ground truth (HIL_STATE_QUATERNION) unasked: the judge reads it
           "--api-target", f"127.0.0.1:{api}", "--gcs-target", f"127.0.0.1:{free_port()}"]   # (never UDP 14550)
    res: dict = {}
    with hogs(n_hogs, n_here), open(log_path, "wb") as logf:
        proc = subprocess.Popen(cmd, cwd=ROOT, stdin=subprocess.DEVNULL, stdout=logf, stderr=subprocess.STDOUT,
                                start_new_session=True)
        stall = os.environ.get("STARVE_STALL")        # "EVERY_S,FOR_S": also freeze the SITL now and then
        if stall:
            import threading
            every, length = (float(x) for x in stall.split(","))

            def freeze():
                while proc.poll() is None:
                    time.sleep(every)
                    with contextlib.suppress(ProcessLookupError):
                        proc.send_signal(signal.SIGSTOP)
                        time.sleep(length)
                        proc.send_signal(signal.SIGCONT)
            threading.Thread(target=freeze, daemon=True).start()
        try:
            async def go():
                res.update(await fly(instance, speed, log, api))
            try:
                asyncio.run(asyncio.wait_for(go(), 150))
            except Exception as e:
                res["error"] = gc.describe_error(e)
        finally:
            with contextlib.suppress(ProcessLookupError):
                proc.send_signal(signal.SIGINT)
            try:
                proc.wait(10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
    with open(log_path, errors="replace") as f:
        text = f.read()
    if "truth" not in res:
        res["truth"] = Truth(instance + 1)
    return res, judge(res, text)


@pytest.mark.parametrize("speed", [pytest.param(5.0, marks=pytest.mark.slow), 10.0])
def test_flight_under_cpu_starvation(speed, tmp_path):
    gc.quiet_mavsdk_log()
    n = pick_instance(50 if speed == 5.0 else 55)
    log_path = str(tmp_path / "sitl.log")
    res, fig = run_case(speed, 2, n, log_path)
    print(f"speed {speed:g}: {fig}")
    assert "error" not in res, f"{res['error']}; log: {fig['crash_lines'] + fig['texts']}"
    assert not fig["crash_lines"], fig["crash_lines"]
    assert fig["max_descent_near_ground_m_s"] < 3.0, fig["max_descent_near_ground_m_s"]
    for i, ok, e, ye, _took in fig["legs"]:
        assert ok and e < REACH_M, f"leg {i} {LEGS[i]}: reached {ok}, error {e:.2f} m, yaw error {ye:.1f} deg"
    assert len(fig["legs"]) == len(LEGS)
    assert res.get("mission") and res.get("landed")
    assert fig["max_hb_gap_s"] <= 1.5, f"heartbeat gap {fig['max_hb_gap_s']:.2f} s"
    # when the loop falls behind, simulated time slows down; it never races to catch up (no time warp)
    assert fig["fastest_sim_per_wall_1s"] < 1.5 * speed, fig["fastest_sim_per_wall_1s"]


def test_pacing_slows_down_after_a_stall(monkeypatch):
    """A 1 s stall of the vehicle process at --speed 5 (the wall clock jumps): no catch-up burst afterwards.

    In process, the wall clock the loop reads jumps 1 s ahead once the simulation reaches 1 sim-s.  After
    the jump the simulation runs ahead of ``speed x wall`` (counted from the jump) by at most
    BEHIND_MAX_SIM_S (it re-anchors its pacing) instead of catching the missed 5 sim-s up at full speed.
    """
    from sitl import app as sitl_app
    from sitl.lockstep import SimConfig

    speed = 5.0
    cfg = sitl_app.AppConfig(sim=SimConfig(seed=1), speed=speed, instance=pick_instance(58), quiet=True,
                             duration_s=3.0, gcs_target=("127.0.0.1", free_port()),      # (never UDP 14550)
                             api_target=("127.0.0.1", free_port()))
    app = sitl_app.VehicleApp(cfg)
    real, shift = time.monotonic, [0.0]

    def clock():
        if not shift[0] and app.sim.t_us >= 1_000_000:
            shift[0] = 1.0                     # the process "did not run" for 1 s of wall time
        return real() + shift[0]
    monkeypatch.setattr(sitl_app.time, "monotonic", clock)
    served = []
    service = app.service

    def record(wall):
        served.append((wall, app.sim.t_us, shift[0]))
        service(wall)
    app.service = record
    app.run()
    after = [(w, t) for w, t, sh in served if sh]
    (w_s, t_s), end = after[0], after[-1]
    ahead_us = max(t - t_s - (w - w_s) * speed * 1e6 for w, t in after)
    print(f"1 s stall at sim 1 s, --speed 5: after it the sim ran at most {ahead_us / 1e3:.0f} ms ahead of the pace, "
          f"{(end[1] - t_s) / 1e6:.2f} sim-s in {end[0] - w_s:.2f} s wall; slowed {app.pace_slips}x by "
          f"{app.pace_lost_s:.2f} s")
    assert ahead_us <= sitl_app.BEHIND_MAX_SIM_S * 1e6 + 2 * app.sim.control_period_us
    # the injected 1 s stall is absorbed (at least 0.9 s of pace given up); real load may add further slips
    assert app.pace_slips >= 1 and app.pace_lost_s >= 0.9


if __name__ == "__main__":
    sp, nh = float(sys.argv[1]), int(sys.argv[2]) if len(sys.argv) > 2 else 2
    inst = int(sys.argv[3]) if len(sys.argv) > 3 else 50
    here = int(sys.argv[4]) if len(sys.argv) > 4 else 0
    gc.quiet_mavsdk_log()
    t = time.monotonic()
    r, figs = run_case(sp, nh, inst, f"/tmp/starve_{inst}.log", n_here=here)
    print("error:", r.get("error"), "wall", round(time.monotonic() - t, 1))
    for k, v in figs.items():
        print(k, v)
