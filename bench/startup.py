"""Start-up time of the whole vehicle: ``python -m sitl`` to its first datagram, cold and warm numba cache.

    PYTHONPATH=. .venv/bin/python bench/startup.py [--repeat 3] [--instance 200] [--importtime 10]

Binds two loopback UDP sockets (port 0: the system picks free ports, never 14550), starts
``python -m sitl --no-zenoh --speed 0 --instance N --gcs-target 127.0.0.1:<gcs> --api-target 127.0.0.1:<api>``
and times from ``Popen`` to the first datagram on either socket (a HEARTBEAT: the vehicle is up), then stops
the child (SIGINT, then SIGKILL after 10 s).  Two caches:

* **cold**: ``NUMBA_CACHE_DIR`` is a fresh empty directory for every run, so every ``njit(cache=True)``
  kernel the start-up needs is compiled (the Python bytecode caches stay warm: they are part of any
  install);
* **warm**: ``NUMBA_CACHE_DIR`` is one directory, filled by an untimed run first (a second start of the
  same install).

``--tree DIR`` starts another checkout (e.g. main) with this bench.  Each is run ``--repeat`` times; the best (least disturbed by the shared machine) and all runs are printed,
with the machine (nproc, CPU, load).  ``--importtime N`` also prints the N largest cumulative entries of
``python -X importtime -c "import sitl.app, autopilot.estimation.ekf"`` (what the vehicle imports before its
first datagram).  Prints numbers only; it asserts nothing about time.
"""
from __future__ import annotations

import argparse
import os
import re
import select
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))     # the tree started (--tree)
IMPORTS = "import sitl.app, autopilot.estimation.ekf"


def _machine() -> str:
    """``nproc N, <CPU model>, load average a b c`` of this machine."""
    model = "?"
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    model = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    la = " ".join(f"{v:.2f}" for v in os.getloadavg())
    return f"nproc {os.cpu_count()}, {model}, load average {la}"


def _cpu_s(pid: int) -> float:
    """CPU time (user + system) the process ``pid`` has used so far, s (``/proc/PID/stat``; NaN elsewhere)."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            fields = f.read().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError, IndexError):
        return float("nan")


def time_to_first_datagram(instance: int, cache_dir: str, timeout_s: float = 120.0) -> tuple[float, float]:
    """Start one vehicle and time it to its first datagram.

    Parameters
    ----------
    instance : int
        ``--instance`` of the vehicle (the brief's range).
    cache_dir : str
        ``NUMBA_CACHE_DIR`` for the child.
    timeout_s : float
        Give up after this long, s.

    Returns
    -------
    tuple of 2 float
        Wall time from ``Popen`` to the first datagram received on the GCS or API socket, s, and the CPU time
        the vehicle had used by then, s (less dependent on the machine's load than the wall time).

    Raises
    ------
    RuntimeError
        The vehicle exited or sent nothing within ``timeout_s``.
    """
    socks = []
    for _ in range(2):
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.bind(("127.0.0.1", 0))
        socks.append(s)
    gcs, api = (s.getsockname()[1] for s in socks)
    env = dict(os.environ, NUMBA_CACHE_DIR=cache_dir, PYTHONPATH=ROOT)
    cmd = [sys.executable, "-m", "sitl", "--no-zenoh", "--speed", "0", "--instance", str(instance),
           "--gcs-target", f"127.0.0.1:{gcs}", "--api-target", f"127.0.0.1:{api}", "--quiet"]
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        while True:
            left = timeout_s - (time.perf_counter() - t0)
            if left <= 0:
                raise RuntimeError("no datagram within the timeout")
            ready, _, _ = select.select(socks, [], [], min(left, 0.5))
            if ready:
                dt = time.perf_counter() - t0
                cpu = _cpu_s(proc.pid)
                ready[0].recv(4096)
                return dt, cpu
            if proc.poll() is not None:
                raise RuntimeError(f"the vehicle exited ({proc.returncode}): {proc.stderr.read().decode()[-500:]}")
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        for s in socks:
            s.close()


def import_top(n: int) -> tuple[float, list]:
    """The ``n`` largest cumulative import times of :data:`IMPORTS` (``python -X importtime``).

    Parameters
    ----------
    n : int
        Rows returned.

    Returns
    -------
    tuple of (float, list of (float, str))
        Total wall time of the child, s; ``(cumulative s, module)`` rows, largest first.
    """
    env = dict(os.environ, PYTHONPATH=ROOT)
    t0 = time.perf_counter()
    r = subprocess.run([sys.executable, "-X", "importtime", "-c", IMPORTS], cwd=ROOT, env=env,
                       capture_output=True, text=True, check=True)
    total = time.perf_counter() - t0
    rows = []
    for line in r.stderr.splitlines():
        m = re.match(r"import time:\s+(\d+) \|\s+(\d+) \|(\s*)(\S+)", line)
        if m:
            rows.append((int(m.group(2)) * 1e-6, len(m.group(3)), m.group(4)))
    rows.sort(key=lambda r: -r[0])
    return total, [(c, ("  " * ((d - 1) // 2)) + name) for c, d, name in rows[:n]]


def main(argv=None) -> None:
    global ROOT
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--instance", type=int, default=200)
    ap.add_argument("--importtime", type=int, default=10, help="rows of the -X importtime view (0: none)")
    ap.add_argument("--no-cold", action="store_true", help="warm cache only (a cold start compiles for ~20 s)")
    ap.add_argument("--tree", default=ROOT, help="the checkout to start (default: this one)")
    args = ap.parse_args(argv)
    ROOT = os.path.abspath(args.tree)
    print(f"tree {ROOT}")
    print(f"machine: {_machine()}, python {sys.version.split()[0]}")
    warm_dir = tempfile.mkdtemp(prefix="startup-warm-")
    try:
        time_to_first_datagram(args.instance, warm_dir)          # fills the warm cache (untimed)
        runs: dict = {"cold": [], "warm": []}
        if args.no_cold:
            del runs["cold"]
        for _ in range(args.repeat):                              # interleaved: load drift hits both
            if not args.no_cold:
                cold_dir = tempfile.mkdtemp(prefix="startup-cold-")
                try:
                    runs["cold"].append(time_to_first_datagram(args.instance, cold_dir))
                finally:
                    shutil.rmtree(cold_dir, ignore_errors=True)
            runs["warm"].append(time_to_first_datagram(args.instance, warm_dir))
    finally:
        shutil.rmtree(warm_dir, ignore_errors=True)
    for kind, ts in runs.items():
        print(f"{kind} numba cache: best {min(t for t, _ in ts):.2f} s to the first datagram, "
              f"CPU {min(c for _, c in ts):.2f} s (runs {', '.join(f'{t:.2f}/{c:.2f}' for t, c in ts)})")
    if args.importtime:
        total, rows = import_top(args.importtime)
        print(f"python -X importtime -c {IMPORTS!r}: {total:.2f} s wall, largest cumulative:")
        for c, name in rows:
            print(f"  {c:6.3f} s  {name}")
    print(f"machine after: {_machine()}")


if __name__ == "__main__":
    main()
