"""Rehearsal campaigns on Dask distributed (issue 14, deliverables 3, 5, 6), judged on the simulator's truth.

A short mission (takeoff to 2.5 m, a 6 m leg past a pillar, land) flown on the EKF with sensor noise, wind and
gusts: a 4-run campaign on a 2-worker LocalCluster, the same seeds again (same outcomes and numbers, bit for bit),
a run that kills its worker (that run ``error``, the others reported), Ctrl-C from the command line (the
finished runs written), an unreachable goal (one clear error line, no cluster started) and the scheduler-address path (``dask scheduler`` + two ``dask worker`` on 127.0.0.1, random
ports, through the command line with ``--out``).
"""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from types import SimpleNamespace

import distributed
import pytest

from autopilot.frames import ned_to_lla
from gcs_scripts.rehearsal import (RECORD_FIELDS, Conditions, Outcome, local_cluster, mission_from_mavsdk_items,
                                   run_campaign, write_plan_file)
from gcs_scripts.rehearsal.mission import DEFAULT_ORIGIN_LLA
from sitl.world import World
from tests.e2e import rehearsal_hooks

pytestmark = pytest.mark.timeout(900)
ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
WORLD = {"name": "pillar", "bounds": [0, 0, 1, 24, 12, 8], "start": [3, 6, 2.5], "goal": [9, 6, 2.5],
         "goal_radius": 0.5, "safety_radius": 0.5, "max_edge": 6.0,
         "obstacles": [{"type": "cylinder", "center": [6.0, 8.5], "radius": 1.0, "zmin": 0, "zmax": 12},
                       {"type": "box", "min": [14, 0, 0], "max": [15, 12, 8]}]}
CONDITIONS = Conditions(wind_m_s=(0.0, 3.0), gust_std_m_s=(0.0, 0.5))


def _env() -> dict:
    return {**os.environ, "PYTHONPATH": ROOT}


@pytest.fixture(scope="module")
def world():
    return World.from_dict(WORLD, source="pillar.json")


@pytest.fixture(scope="module")
def mission(world):
    sx, sy = float(world.start[0]), float(world.start[1])
    home = ned_to_lla(sy, sx, 0.0, *DEFAULT_ORIGIN_LLA)

    def item(e, n, alt, action="NONE", speed=3.0):
        lat, lon, _ = ned_to_lla(n - sy, e - sx, 0.0, *home)
        return SimpleNamespace(latitude_deg=lat, longitude_deg=lon, relative_altitude_m=alt, speed_m_s=speed,
                               is_fly_through=False, acceptance_radius_m=0.5, yaw_deg=None, loiter_time_s=None,
                               vehicle_action=SimpleNamespace(name=action))
    # MAVSDK items as fly_planned_mission builds them: takeoff, one leg, waypoint + land action at the goal
    items = [item(3, 6, 2.5, "TAKEOFF"), item(9, 6, 2.5), item(9, 6, 2.5, "LAND", speed=2.0)]
    return mission_from_mavsdk_items(items, home, world, name="pillar hop")


@pytest.fixture(scope="module")
def client():
    with local_cluster(2) as c:
        yield c


@pytest.fixture(scope="module")
def campaign(mission, client):
    return run_campaign(mission, 4, seed=10, conditions=CONDITIONS, client=client)


def test_four_run_campaign_on_two_workers(campaign):
    # Given a 4-run campaign of a short hop in 0-3 m/s wind on a 2-worker LocalCluster (fixture)
    recs = campaign.records
    for r in recs:
        print(f"\n[campaign] seed {r.seed}: {r.to_dict()} {r.wind} sim {r.sim_time_s:.1f} s wall {r.wall_s:.1f} s",
              end="")
    print(f"\n[campaign] throughput {campaign.throughput()}")
    # Then every run comes back, by seed, with the fields
    assert [r.seed for r in recs] == [10, 11, 12, 13] and campaign.n_workers == 2
    assert all(tuple(r.to_dict()) == RECORD_FIELDS for r in recs)
    # and the hop completes without touching anything, judged on truth
    # (measured: clearance 1.10-1.80 m, cross-track 0.24-0.43 m, landing 0.04-0.34 m, 18 s, 1.0-1.1 Wh)
    assert all(r.outcome is Outcome.COMPLETED for r in recs), [r.reason for r in recs]
    assert campaign.min_clearance_m >= CONDITIONS.vehicle_radius_m
    assert max(r.max_cross_track_m for r in recs) < 0.9
    assert max(r.landing_error_m for r in recs) < 0.7
    assert all(10.0 < r.flight_time_s < 45.0 and 0.3 < r.energy_wh < 4.0 for r in recs)
    # and different seeds fly different flights
    assert len({r.max_cross_track_m for r in recs}) == 4


def test_same_seeds_same_outcomes_and_numbers(campaign, mission, client):
    # When seeds 11 and 12 are flown again in another campaign (other worker processes, other order)
    again = run_campaign(mission, 2, seed=11, conditions=CONDITIONS, client=client)
    first = {r.seed: r for r in campaign.records}
    # Then the outcomes and every number are identical
    for r in again.records:
        assert r.to_dict() == first[r.seed].to_dict()
        assert (r.track_enu == first[r.seed].track_enu).all()


def test_a_worker_that_dies_marks_its_run_error(mission, client):
    # Given a campaign whose run of seed 21 kills its worker process (test hook: os._exit)
    res = run_campaign(mission, 2, seed=20, conditions=CONDITIONS, client=client,
                       run_fn=rehearsal_hooks.exit_on_seed)
    by_seed = {r.seed: r for r in res.records}
    print(f"\n[killed worker] {[(r.seed, r.outcome.value, r.reason[:60]) for r in res.records]}")
    # Then that run is an error naming the dead worker, and the others are reported
    assert sorted(by_seed) == [20, 21]
    assert by_seed[21].outcome is Outcome.ERROR and "KilledWorker" in by_seed[21].reason
    assert by_seed[20].outcome is Outcome.COMPLETED


@pytest.mark.parametrize("goal, expect", [((14.5, 6.0, 2.5), "obstacle"), ((20.0, 6.0, 2.5), "no path")])
def test_unreachable_goal_is_one_clear_error(tmp_path, goal, expect):
    # Given a goal inside the wall, or behind it (the wall spans the whole world)
    wfile = tmp_path / "pillar.json"
    wfile.write_text(json.dumps(WORLD))
    t0 = time.monotonic()
    p = subprocess.run([sys.executable, "-m", "gcs_scripts.rehearse", "--world", str(wfile), "--goal",
                        ",".join(map(str, goal)), "--runs", "2", "--time-budget", "0.3"],
                       capture_output=True, text=True, env=_env(), cwd=ROOT, timeout=120)
    print(f"\n[unreachable] rc {p.returncode} in {time.monotonic() - t0:.1f} s: {p.stderr.strip()}")
    # Then one line on stderr, exit status 2, and no campaign started
    lines = p.stderr.strip().splitlines()
    assert p.returncode == 2 and len(lines) == 1
    assert lines[0].startswith("error: goal") and expect in lines[0] and "unreachable" in lines[0]
    assert "rehearsing" not in p.stdout


def test_ctrl_c_keeps_the_finished_runs(tmp_path, mission):
    # Given a 6-run campaign on one worker from the command line, in its own process group (as in a terminal)
    plan, wfile, out = tmp_path / "hop.plan", tmp_path / "pillar.json", tmp_path / "out"
    write_plan_file(mission, str(plan))
    wfile.write_text(json.dumps(WORLD))
    p = subprocess.Popen([sys.executable, "-m", "gcs_scripts.rehearse", "--plan", str(plan), "--world", str(wfile),
                          "--runs", "6", "--seed", "10", "--workers", "1", "--out", str(out)],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=_env(), cwd=ROOT,
                         start_new_session=True)
    try:
        # When Ctrl-C arrives after the first run finished: SIGINT to the whole process group, the LocalCluster's
        # worker process included, as a terminal sends it (the progress bar redraws with \r, not newlines: read
        # the raw bytes as they come)
        seen, fd = b"", p.stderr.fileno()
        while b"1/6 runs" not in seen:
            chunk = os.read(fd, 4096)
            if not chunk:
                break
            seen += chunk
        assert b"1/6 runs" in seen, seen[-500:]
        os.killpg(p.pid, signal.SIGINT)
        stdout, stderr = p.communicate(timeout=120)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
    print(f"\n[ctrl-c] rc {p.returncode}\n{stdout}\n{stderr[-600:]}")
    # Then the finished runs are printed and written, none of them an error (the worker ignored the SIGINT),
    # the runs not finished are dropped, and the exit status says interrupted
    d = json.loads((out / "campaign.json").read_text())
    assert p.returncode == 130 and d["summary"]["interrupted"] is True
    assert 1 <= len(d["runs"]) < 6 and d["runs"][0]["seed"] == 10
    assert [r["outcome"] for r in d["runs"]] == ["completed"] * len(d["runs"])
    assert "(interrupted)" in stdout and "Traceback" not in stderr


def _start(args, log):
    return subprocess.Popen([sys.executable, "-m", "dask", *args], stdout=log, stderr=subprocess.STDOUT,
                            env=_env(), cwd=ROOT)


def test_scheduler_address_path_with_dask_scheduler_and_two_workers(tmp_path, mission, world):
    # Given a dask scheduler and two dask workers on loopback (random ports, no dashboards)
    sfile, log = tmp_path / "scheduler.json", open(tmp_path / "dask.log", "w")
    loopback = ["--host", "127.0.0.1", "--no-dashboard", "--dashboard-address", "127.0.0.1:0"]
    procs = [_start(["scheduler", *loopback, "--port", "0", "--scheduler-file", str(sfile)], log)]
    try:
        deadline = time.monotonic() + 60
        while not sfile.exists() and time.monotonic() < deadline:
            time.sleep(0.2)
        address = json.loads(sfile.read_text())["address"]
        assert address.startswith("tcp://127.0.0.1:")
        for _ in range(2):
            procs.append(_start(["worker", address, "--nthreads", "1", "--nworkers", "1", *loopback], log))
        with distributed.Client(address, timeout=30) as c:
            c.wait_for_workers(2, timeout=120)
        plan, wfile, out = tmp_path / "hop.plan", tmp_path / "pillar.json", tmp_path / "out"
        write_plan_file(mission, str(plan))
        wfile.write_text(json.dumps(WORLD))
        # When a 2-run campaign of the plan is sent to that scheduler from the command line
        p = subprocess.run([sys.executable, "-m", "gcs_scripts.rehearse", "--plan", str(plan), "--world", str(wfile),
                            "--runs", "2", "--seed", "10", "--wind", "0:3", "--gusts", "0:0.5", "--scheduler", address,
                            "--out", str(out)], capture_output=True, text=True, env=_env(), cwd=ROOT, timeout=600)
        print(f"\n[scheduler] {p.stdout}")
        assert p.returncode == 0, p.stderr[-2000:]
        # Then campaign.json holds the runs with exactly the fields, beside the CSV, the PNG and the plan
        d = json.loads((out / "campaign.json").read_text())
        assert [tuple(r) for r in d["runs"]] == [RECORD_FIELDS] * 2
        assert [r["outcome"] for r in d["runs"]] == ["completed"] * 2
        assert d["summary"]["throughput"]["n_workers"] == 2 and address in d["summary"]["cluster"]
        assert all((out / f).stat().st_size > 0 for f in ("campaign.csv", "campaign.png", "mission.plan"))
        assert "success rate 100 %" in p.stdout
    finally:
        for proc in reversed(procs):
            proc.terminate()
        for proc in procs:
            try:
                proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                proc.kill()
        log.close()
