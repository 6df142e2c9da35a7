"""Throughput of rehearsal campaigns on Dask: flights per minute and simulated s per wall s per worker, 1 vs 2 workers.

    PYTHONPATH=. .venv/bin/python bench/rehearsal_throughput.py [--runs-per-worker 8] [--repeats 2]
        [--scheduler tcp://HOST:PORT]

The mission: take off to 5 m, fly an L (12 m east, 8 m north, stop at each corner), land; on the EKF with
px4_gazebo sensor noise, 0-3 m/s wind, 0-0.5 m/s gusts (about 45 s of vehicle time per run, boot included).
For K in (1, 2) a LocalCluster of K single-threaded worker processes flies ``K x --runs-per-worker`` runs; the
configurations are interleaved ``--repeats`` times (1, 2, 1, 2, ...) so both see the same machine load, and the
best repeat of each is reported with the ratio 2 workers / 1 worker.  With ``--scheduler`` it measures that
cluster instead (its worker count, ``--runs-per-worker`` runs per worker).

How throughput is computed (any cluster): a campaign's wall time runs from submitting the first run to the last
result (the cluster's start and the workers' first imports are excluded); flights/min = finished runs / wall
minutes; simulated s per wall s per worker = the vehicle seconds of all runs / wall seconds / worker threads;
CPU share per worker = CPU seconds of the flying threads / wall seconds / workers (1.0: a free core each).
A run is one task on one single-threaded worker, so W workers on W free cores give W x one worker's rate when
there are at least W runs (plus the tail of the last runs); more threads per worker process do not help (the
simulation holds the GIL).  Prints numbers only; asserts nothing.
"""
from __future__ import annotations

import argparse
import os
import platform
import sys
from types import SimpleNamespace

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from autopilot.frames import ned_to_lla                                   # noqa: E402
from gcs_scripts.rehearsal import Conditions, local_cluster, mission_from_mavsdk_items, run_campaign  # noqa: E402
from gcs_scripts.rehearsal.mission import DEFAULT_ORIGIN_LLA            # noqa: E402

CONDITIONS = Conditions(wind_m_s=(0.0, 3.0), gust_std_m_s=(0.0, 0.5))


def bench_mission():
    """The L-shaped mission (takeoff 5 m, 12 m east, 8 m north, land), MAVSDK-style items, no obstacles."""
    home = DEFAULT_ORIGIN_LLA

    def item(e, n, alt, action="NONE", speed=4.0):
        lat, lon, _ = ned_to_lla(n, e, 0.0, *home)
        return SimpleNamespace(latitude_deg=lat, longitude_deg=lon, relative_altitude_m=alt, speed_m_s=speed,
                               is_fly_through=False, acceptance_radius_m=0.5, yaw_deg=None, loiter_time_s=None,
                               vehicle_action=SimpleNamespace(name=action))
    items = [item(0, 0, 5, "TAKEOFF"), item(12, 0, 5), item(12, 8, 5), item(12, 8, 5, "LAND", speed=2.0)]
    return mission_from_mavsdk_items(items, home, None, name="bench L")


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "?"


def _load() -> str:
    try:
        return " ".join(f"{v:.2f}" for v in os.getloadavg())
    except OSError:
        return "?"


def _line(k, res) -> str:
    tp = res.throughput()
    return (f"  {k} worker{'s' if k > 1 else ' '}: {len(res.records):2d} runs in {tp['wall_s']:6.1f} s wall -> "
            f"{tp['flights_per_min']:5.2f} flights/min, {tp['sim_s_per_wall_s_per_worker']:5.2f} sim s per wall s per "
            f"worker ({tp['sim_s_per_wall_s']:5.2f} all workers); CPU share per worker {tp['cpu_share_per_worker']:.2f}, "
            f"{tp['sim_s_per_cpu_s']:.2f} sim s per CPU s; outcomes "
            f"{sorted({r.outcome.value for r in res.records})}")


def main(argv=None) -> int:
    """Run the benchmark (see the module docstring); returns 0.

    Parameters
    ----------
    argv : list of str or None
        Arguments.

    Returns
    -------
    int
    """
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs-per-worker", type=int, default=8,
                    help="runs per worker (default 8: with 2, the 4-6 s campaigns are dominated by the last run's tail)")
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--scheduler", default=None, help="measure this cluster instead of LocalClusters of 1 and 2")
    args = ap.parse_args(argv)
    mission = bench_mission()
    print(f"machine: nproc {os.cpu_count()}, CPU {_cpu_model()}, load average {_load()} (before)")
    print(f"mission {mission.name}: {mission.n_items} items, {mission.length_m:.1f} m; conditions {CONDITIONS.wind_m_s} "
          f"m/s wind, {CONDITIONS.gust_std_m_s} m/s gusts, sensors {CONDITIONS.sensors}, on the EKF")
    if args.scheduler:
        import distributed
        with distributed.Client(args.scheduler, timeout=10) as c:
            n = sum(w["nthreads"] for w in c.scheduler_info()["workers"].values())
            res = run_campaign(mission, n * args.runs_per_worker, seed=100, conditions=CONDITIONS, client=c)
        print(_line(n, res))
        return 0
    best: dict = {}
    seed = 100
    for rep in range(args.repeats):
        for k in (1, 2):
            with local_cluster(k) as c:
                res = run_campaign(mission, k * args.runs_per_worker, seed=seed, conditions=CONDITIONS, client=c)
            seed += k * args.runs_per_worker
            print(f"repeat {rep + 1}:" + _line(k, res)[1:] + f"  [load {_load()}]", flush=True)
            tp = res.throughput()
            if k not in best or tp["flights_per_min"] > best[k]["flights_per_min"]:
                best[k] = tp
    r = best[2]["flights_per_min"] / best[1]["flights_per_min"]
    rs = best[2]["sim_s_per_wall_s"] / best[1]["sim_s_per_wall_s"]
    print(f"best: 1 worker {best[1]['flights_per_min']:.2f} flights/min ({best[1]['sim_s_per_wall_s_per_worker']:.2f} "
          f"sim s/wall s/worker); 2 workers {best[2]['flights_per_min']:.2f} flights/min "
          f"({best[2]['sim_s_per_wall_s_per_worker']:.2f} sim s/wall s/worker)")
    print(f"2 workers / 1 worker: {r:.2f}x flights/min, {rs:.2f}x simulated s per wall s (target >= 1.8x)")
    print(f"CPU share per worker: 1 worker {best[1]['cpu_share_per_worker']:.2f}, 2 workers "
          f"{best[2]['cpu_share_per_worker']:.2f} (1.0 = a free core each); one flight on a free core: "
          f"{best[1]['sim_s_per_cpu_s']:.2f} sim s per CPU s")
    print(f"load average {_load()} (after); on a shared machine the ratio is bounded by the free cores")
    print("cluster throughput = finished runs / wall minutes; per worker = sum of run vehicle seconds / wall s / "
          "worker threads (see the docstring)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
