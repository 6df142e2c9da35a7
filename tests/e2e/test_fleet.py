"""Three vehicles at once: ``python -m sitl --count 3 --world W`` flown by ``python -m gcs_scripts.fly_fleet``.

Each vehicle has its own system id, MAVLink ports and zenoh prefix; the ground script plans and flies a
mission per vehicle concurrently over MAVSDK and writes one plot with all tracks.  Instances: three consecutive of
43..47, reserved (``tests.e2e.vehicle_procs.reserve_instances``); loopback only, nothing to UDP 14550.
"""
import os
import signal
import subprocess
import sys
import time

import pytest

from tests.e2e.vehicle_procs import free_port, reserve_instances

pytestmark = pytest.mark.e2e

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
WORLD = os.path.join(ROOT, "sitl", "worlds", "demo_forest.json")


def _base_instance() -> int:
    """Instance N of vehicle 0: three consecutive of 43..47 reserved for this process (test_ports has 41, 42)."""
    n = reserve_instances(43, 47, 3)
    if n is None:
        pytest.skip("no three free consecutive instances in 43..47")
    return n


def test_three_vehicles_fly_their_missions_at_once(tmp_path):
    # Given three vehicles started by one command, sharing one world
    k = _base_instance()
    sitl = subprocess.Popen([sys.executable, "-m", "sitl", "--count", "3", "--instance", str(k), "--speed", "4",
                             "--world", WORLD, "--quiet",
                             # every vehicle's GCS link to one free loopback port (never UDP 14550); the API
                             # targets 14540+k.. explicitly (fly_fleet connects by --instance here; --url per vehicle also works)
                             "--gcs-target", f"127.0.0.1:{free_port()}", "--api-target", f"127.0.0.1:{14540 + k}"],
                            cwd=ROOT, start_new_session=True,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    png = tmp_path / "fleet.png"
    try:
        time.sleep(1.5)
        assert sitl.poll() is None, sitl.stdout.read()
        # When the fleet script plans and flies one mission per vehicle
        r = subprocess.run([sys.executable, "-m", "gcs_scripts.fly_fleet", "--world", WORLD, "--count", "3",
                            "--instance", str(k), "--plan-time", "0.5", "--png", str(png), "--timeout", "240"],
                           cwd=ROOT, capture_output=True, text=True, timeout=300)
        out = r.stdout + r.stderr
        # Then every vehicle finishes, nobody crashes or comes too close, and the plot is written
        assert r.returncode == 0, out[-3000:]
        assert png.exists() and png.stat().st_size > 10_000
        assert "crash" not in out.lower(), out[-3000:]
    finally:
        if sitl.poll() is None:
            os.killpg(sitl.pid, signal.SIGINT)
            try:
                sitl.wait(15)
            except subprocess.TimeoutExpired:
                os.killpg(sitl.pid, signal.SIGKILL)
    assert sitl.returncode == 0
