"""Rehearsal campaigns: N seeded in-process flights of one mission, in parallel on Dask distributed.

    from gcs_scripts.rehearsal import run_campaign, mission_from_world, Conditions
    result = run_campaign(mission_from_world(world), 20, seed=1,
                          conditions=Conditions(wind_m_s=(0, 5), gust_std_m_s=(0, 1)))
    print(result.success_rate, result.wilson_interval(), result.min_clearance_m)

Where the runs go: ``workers=K`` starts a :class:`distributed.LocalCluster` of K single-threaded worker processes
on 127.0.0.1 (default: one per core, no dashboard); ``scheduler="tcp://HOST:PORT"`` uses an existing cluster
(``dask scheduler`` / ``dask worker``, or any deployment); ``client=`` an existing :class:`distributed.Client`.
Each run is a task ``fly_run(mission, draw_run(seed, conditions, mission.length_m))``; the mission is scattered
to the workers once.  A run that raises comes back as outcome ``error`` with the exception's text; a worker that
dies under a run (the task's ``KilledWorker``) marks that run ``error`` and the campaign goes on (a LocalCluster's
scheduler is started with ``allowed-failures`` 0, so the run is not retried on another worker; an external
scheduler retries it as it is configured to, then reports it).

Ctrl-C: while a campaign runs in the main thread, SIGINT only sets a flag (:class:`InterruptFlag`, installed before
the cluster starts): a KeyboardInterrupt raised at a random point could land inside a finaliser (a Dask
``Future.__del__``), where Python prints and drops it, and the campaign would go on.  The gather loop wakes at
least every 0.2 s, sees the flag, cancels the runs not finished and returns the finished ones (``interrupted``
True).  The workers of a LocalCluster ignore SIGINT (a terminal's Ctrl-C reaches the whole process group: a worker
killed by it would turn its run into an ``error``).  A second Ctrl-C raises KeyboardInterrupt: in the gather loop
it means the same as the first, elsewhere (a cluster shutdown that hangs) it stops there.  Outside the main thread
(no signal handler can be installed) a KeyboardInterrupt in the gather loop does the same as the flag.
"""
from __future__ import annotations

import contextlib
import math
import os
import sys
import time
import uuid
from dataclasses import dataclass, field

from .conditions import Conditions, draw_run
from .interrupt import IgnoreSigintPlugin, InterruptFlag
from .mission import RehearsalMission
from .record import Outcome, RunRecord

__all__ = ["CampaignResult", "run_campaign", "local_cluster", "wilson_interval", "run_task"]

POLL_S = 0.2                # the gather loop looks at the Ctrl-C flag at least this often, s


def wilson_interval(successes: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion.

    Parameters
    ----------
    successes : int
        Successful trials.
    n : int
        Trials (0 gives (0, 1)).
    z : float
        Normal quantile (1.96: 95 %).

    Returns
    -------
    tuple of 2 float
        (low, high), fractions in [0, 1].
    """
    if n <= 0:
        return 0.0, 1.0
    p = successes / n
    den = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return max(0.0, centre - half), min(1.0, centre + half)


@dataclass
class CampaignResult:
    """The finished runs of a campaign and how they were run.

    Attributes
    ----------
    mission : RehearsalMission
        The mission flown.
    conditions : Conditions
        The campaign's ranges.
    seeds : list of int
        The seeds asked for.
    records : list of RunRecord
        The finished runs, by seed (fewer than ``seeds`` when interrupted).
    interrupted : bool
        Ctrl-C stopped the campaign.
    wall_s : float
        Wall time from submitting the first run to the last result, s (the cluster's start and the workers'
        imports excluded).
    n_workers : int
        Worker threads of the cluster (one flight each at a time; the most seen during the campaign).
    cluster : str
        Which cluster ran it (``"LocalCluster 2 workers"`` or the scheduler address).
    """
    mission: RehearsalMission
    conditions: Conditions
    seeds: list
    records: list = field(default_factory=list)
    interrupted: bool = False
    wall_s: float = 0.0
    n_workers: int = 0
    cluster: str = ""

    def count(self, outcome: Outcome) -> int:
        """Runs that ended with ``outcome``.

        Parameters
        ----------
        outcome : Outcome

        Returns
        -------
        int
        """
        return sum(r.outcome is outcome for r in self.records)

    @property
    def success_rate(self) -> float:
        """Completed runs / finished runs (NaN with none)."""
        return self.count(Outcome.COMPLETED) / len(self.records) if self.records else math.nan

    def wilson_interval(self, z: float = 1.96) -> tuple[float, float]:
        """Wilson interval of the success rate (see :func:`wilson_interval`).

        Parameters
        ----------
        z : float
            Normal quantile (1.96: 95 %).

        Returns
        -------
        tuple of 2 float
        """
        return wilson_interval(self.count(Outcome.COMPLETED), len(self.records), z)

    @property
    def min_clearance_m(self) -> float:
        """Smallest true clearance over every run that flew, m (inf without obstacles, NaN without a run)."""
        v = [r.min_clearance_m for r in self.records if not math.isnan(r.min_clearance_m)]
        return min(v) if v else math.nan

    def throughput(self) -> dict:
        """Flights per minute and simulated seconds per wall second per worker (and the CPU the workers got).

        Returns
        -------
        dict
            ``flights_per_min`` = finished runs / wall minutes; ``sim_s_per_wall_s_per_worker`` = the vehicle
            seconds of all runs (boot included) / wall seconds / worker threads; ``sim_s_per_wall_s`` (all
            workers together); ``sim_s_per_cpu_s`` = vehicle seconds / CPU seconds of the flying threads (the
            speed of one flight on a free core); ``cpu_share_per_worker`` = CPU seconds / wall seconds / workers
            (1.0: each worker had a core to itself; lower: the machine is shared); ``wall_s``; ``n_workers``.
        """
        sim = sum(r.sim_time_s for r in self.records)
        cpu = sum(r.cpu_s for r in self.records)
        w = max(self.wall_s, 1e-9)
        n = max(self.n_workers, 1)
        return {"flights_per_min": 60.0 * len(self.records) / w, "sim_s_per_wall_s": sim / w,
                "sim_s_per_wall_s_per_worker": sim / w / n, "sim_s_per_cpu_s": sim / cpu if cpu > 0 else math.nan,
                "cpu_share_per_worker": cpu / w / n, "wall_s": self.wall_s, "n_workers": self.n_workers}


def run_task(mission: RehearsalMission, spec, run_fn=None) -> RunRecord:
    """What a worker runs: ``run_fn(mission, spec)`` (default :func:`~gcs_scripts.rehearsal.flight.fly_run`).

    An exception becomes an ``error`` record with its text (the campaign goes on).

    Parameters
    ----------
    mission : RehearsalMission
        The mission.
    spec : RunSpec
        The run.
    run_fn : callable or None
        ``run_fn(mission, spec) -> RunRecord``; a test hook (None: fly it).

    Returns
    -------
    RunRecord
    """
    if run_fn is None:
        from .flight import fly_run as run_fn
    try:
        return run_fn(mission, spec)
    except Exception as e:                      # noqa: BLE001 - any failure of one run is that run's error
        return RunRecord(spec.seed, Outcome.ERROR, reason=f"{type(e).__name__}: {e}")


@contextlib.contextmanager
def local_cluster(n_workers: int | None = None):
    """A loopback LocalCluster: ``n_workers`` single-threaded worker processes, no dashboard, no retries.

    A worker that dies is restarted by its nanny; the run it was flying is reported (``KilledWorker``).  The
    workers ignore SIGINT (:class:`IgnoreSigintPlugin`): Ctrl-C is the campaign's to handle.

    Parameters
    ----------
    n_workers : int or None
        Worker processes (default ``os.cpu_count()``).

    Yields
    ------
    distributed.Client
        A client of the cluster (closed with it).
    """
    import dask
    import distributed
    n = n_workers or os.cpu_count() or 1
    # allowed-failures 0: a run that kills its worker is not retried elsewhere; worker-saturation 1.0: a worker
    # holds only the run it executes, so a dying worker takes no queued run down with it
    with dask.config.set({"distributed.scheduler.allowed-failures": 0,
                          "distributed.scheduler.worker-saturation": 1.0}):
        cluster = distributed.LocalCluster(n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1",
                                           dashboard_address="127.0.0.1:0", worker_dashboard_address=None,
                                           silence_logs=50)
    try:
        with distributed.Client(cluster) as client:
            client.register_plugin(IgnoreSigintPlugin())
            yield client
    finally:
        cluster.close()


def _warm_up() -> None:
    """Import the in-process composition (run on every worker before a campaign is timed)."""
    from . import flight  # noqa: F401


def _n_threads(client) -> int:
    return sum(w.get("nthreads", 1) for w in client.scheduler_info()["workers"].values())


def run_campaign(mission: RehearsalMission, runs: int, *, seed: int = 0, conditions: Conditions = Conditions(),
                 workers: int | None = None, scheduler: str | None = None, client=None, progress=None,
                 run_fn=None) -> CampaignResult:
    """Fly ``runs`` seeded rehearsals of ``mission`` on Dask and collect their records.

    Stable API (``fly_planned_mission --rehearse`` calls it).

    Parameters
    ----------
    mission : RehearsalMission
        From :func:`~gcs_scripts.rehearsal.mission.mission_from_world`, ``mission_from_plan_file`` or
        ``mission_from_mavsdk_items``.
    runs : int
        Number of runs (>= 1); their seeds are ``seed, seed + 1, ..., seed + runs - 1``.
    seed : int
        First run seed (>= 0).
    conditions : Conditions
        Wind, gust, sensor, failure ranges and flight options.
    workers : int or None
        LocalCluster worker processes (default: one per core); ignored with ``scheduler`` or ``client``.
    scheduler : str or None
        Address of an existing Dask scheduler (``tcp://host:port``).
    client : distributed.Client or None
        An existing client (its cluster is used and left running).
    progress : callable or None
        ``progress(done, total, record)`` after each finished run (e.g. a
        :class:`~gcs_scripts.rehearsal.report.ProgressBar`).
    run_fn : callable or None
        Test hook: ``run_fn(mission, spec) -> RunRecord`` instead of flying (must be importable by the workers).

    Returns
    -------
    CampaignResult
        Records sorted by seed; ``interrupted`` if Ctrl-C stopped it.

    Raises
    ------
    ValueError
        ``runs`` < 1 or ``seed`` < 0.
    OSError
        The scheduler cannot be reached (distributed's own error, within 10 s).
    """
    if runs < 1 or seed < 0:
        raise ValueError(f"runs must be >= 1 and seed >= 0 (got runs={runs}, seed={seed})")
    seeds = list(range(seed, seed + runs))
    result = CampaignResult(mission, conditions, seeds)
    with contextlib.ExitStack() as stack:
        stop = stack.enter_context(InterruptFlag())    # before the cluster starts: Ctrl-C while it starts counts
        if client is None and scheduler is None:
            client = stack.enter_context(local_cluster(workers))
            result.cluster = f"LocalCluster {_n_threads(client)} workers (127.0.0.1)"
        elif client is None:
            import distributed
            client = stack.enter_context(distributed.Client(scheduler, timeout=10))
            client.wait_for_workers(1, timeout=60)
            result.cluster = f"scheduler {scheduler}"
        else:
            result.cluster = f"client {getattr(client, 'scheduler', None) and client.scheduler.address}"
        result.n_workers = _n_threads(client)
        _collect(client, mission, conditions, seeds, run_fn, progress, result, stop)
    result.records.sort(key=lambda r: r.seed)
    return result


def _collect(client, mission, conditions, seeds, run_fn, progress, result: CampaignResult,
             stop: InterruptFlag) -> None:
    """Submit every run and gather them as they finish (fills ``result``; Ctrl-C keeps what is done).

    The loop polls (every :data:`POLL_S` at the latest) instead of blocking in ``as_completed``, so that the Ctrl-C
    flag is seen however long a run takes; on Ctrl-C the runs not finished are cancelled and the ones that had
    finished successfully by then are kept.
    """
    import distributed
    tag = uuid.uuid4().hex[:8]
    if stop.is_set:                              # Ctrl-C while the cluster started: nothing submitted
        result.interrupted = True
        print("\ninterrupted: no run started", file=sys.stderr)
        return
    client.run(_warm_up)                         # imports the flight stack on every worker before the clock starts
    t0 = time.perf_counter()
    [mfut] = client.scatter([mission], broadcast=True)
    futs = {}
    for s in seeds:
        spec = draw_run(s, conditions, mission.length_m)
        futs[client.submit(run_task, mfut, spec, run_fn, key=f"rehearsal-{tag}-seed{s}", pure=False)] = s
    pending = set(futs)
    ac = distributed.as_completed(list(futs))
    try:
        while pending:
            batch = ac.next_batch(block=False)
            if stop.is_set:                      # keep what had finished; a run that failed after Ctrl-C (e.g.
                batch = [f for f in batch if f.status == "finished"]    # its worker got the SIGINT) is dropped
            for fut in batch:
                pending.discard(fut)
                _record(fut, futs[fut], client, progress, result, t0)
            if stop.is_set:
                break
            if not batch:
                with ac.thread_condition:        # notified when a run finishes; the timeout bounds the latency
                    ac.thread_condition.wait(timeout=POLL_S)
    except KeyboardInterrupt:                    # a second Ctrl-C, or no handler (not the main thread)
        stop.event.set()
    finally:
        if stop.is_set and pending:
            result.interrupted = True
            client.cancel(list(pending))
        result.wall_s = time.perf_counter() - t0
        if result.interrupted:
            print(f"\ninterrupted: keeping the {len(result.records)} finished runs", file=sys.stderr)


def _record(fut, seed: int, client, progress, result: CampaignResult, t0: float) -> None:
    """Append the record of one finished future (a failed task or dead worker: an ``error`` record)."""
    try:
        rec = fut.result()
    except Exception as e:                      # noqa: BLE001 - KilledWorker (a worker died), CancelledError, ...
        rec = RunRecord(seed, Outcome.ERROR, reason=f"worker failed: {type(e).__name__}: {e}"[:300])
    result.records.append(rec)
    result.wall_s = time.perf_counter() - t0
    result.n_workers = max(result.n_workers, _n_threads(client))    # workers may join late
    if progress is not None:
        progress(len(result.records), len(result.seeds), rec)

