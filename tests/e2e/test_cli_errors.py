"""Bad arguments and bad files: ``python -m sitl`` (and the ground scripts) print one error line, exit 2.

No vehicle flies here: every case must fail during argument/file validation, before any port is opened
(instance 59, free loopback GCS/API targets and ``--no-zenoh`` are used in case one does not).
"""
from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from tests.e2e.vehicle_procs import free_port

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
pytestmark = pytest.mark.e2e


def run(module: str, *args, timeout: float = 30.0) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", module, *args], cwd=ROOT, capture_output=True, text=True,
                          timeout=timeout, stdin=subprocess.DEVNULL)


def assert_one_line_error(p: subprocess.CompletedProcess, *needles: str) -> None:
    lines = [l for l in p.stderr.splitlines() if l.strip()]
    assert p.returncode == 2, f"exit status {p.returncode}, stderr: {p.stderr!r}"
    assert len(lines) == 1, f"expected one error line on stderr, got {len(lines)}: {p.stderr!r}"
    for n in needles:
        assert n.lower() in lines[0].lower(), f"{n!r} not in {lines[0]!r}"
    assert "Traceback" not in p.stderr


def good_world(**over) -> dict:
    d = {"bounds": [0, 0, 0, 20, 20, 10], "start": [2, 2, 3], "goal": [18, 18, 3], "goal_radius": 1.0,
         "safety_radius": 0.5, "max_edge": 5.0,
         "obstacles": [{"type": "cylinder", "center": [10, 10], "radius": 1.0, "zmin": 0, "zmax": 12}]}
    d.update(over)
    return d


def sitl(*args):
    # (loopback targets and no zenoh, in case a case gets past start-up: nothing may reach UDP 14550)
    return run("sitl", "--instance", "59", "--quiet", "--duration", "1", "--no-zenoh",
               "--gcs-target", f"127.0.0.1:{free_port()}", "--api-target", f"127.0.0.1:{free_port()}", *args)


def test_home_out_of_range():
    assert_one_line_error(sitl("--home", "95,0,0"), "--home")


def test_home_malformed():
    assert_one_line_error(sitl("--home", "47.3,8.5"), "--home")


def test_unknown_airframe():
    assert_one_line_error(sitl("--airframe", "nosuch"), "nosuch")


def test_malformed_airframe_toml(tmp_path):
    f = tmp_path / "broken.toml"
    f.write_text('name = "broken"\nmass_kg = [1.5\n')
    assert_one_line_error(sitl("--airframe", str(f)), "broken.toml")


def test_missing_world_file():
    assert_one_line_error(sitl("--world", "missing.json"), "missing.json")


def test_world_unknown_obstacle_type(tmp_path):
    d = good_world()
    d["obstacles"].append({"type": "sphere", "center": [5, 5, 5], "radius": 1.0})
    f = tmp_path / "w.json"
    f.write_text(json.dumps(d))
    assert_one_line_error(sitl("--world", str(f)), "sphere")


def test_world_invalid_json(tmp_path):
    f = tmp_path / "w.json"
    f.write_text('{"bounds": [0, 0, 0, 1, 1, 1],')
    assert_one_line_error(sitl("--world", str(f)), "json")


def test_negative_speed():
    assert_one_line_error(sitl("--speed", "-1"), "--speed")


def test_unknown_param():
    assert_one_line_error(sitl("--param", "NO_SUCH_PARAM=1"), "NO_SUCH_PARAM")


def test_fly_planned_mission_missing_world():
    p = run("gcs_scripts.fly_planned_mission", "--instance", "59", "--world", "missing.json")
    assert_one_line_error(p, "missing.json")


def test_fly_planned_mission_bad_world(tmp_path):
    d = good_world()
    d["obstacles"][0]["type"] = "cone"
    f = tmp_path / "w.json"
    f.write_text(json.dumps(d))
    p = run("gcs_scripts.fly_planned_mission", "--instance", "59", "--world", str(f))
    assert_one_line_error(p, "cone")
