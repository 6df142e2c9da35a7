"""The flight stack flying on the external localizer's estimate, end to end.

``python -m sitl --estimator external --spawn-localizer --speed 2``: the vehicle starts
``python -m autopilot.shell.localizer`` as a child process, which subscribes the vehicle's sensor topics on the
zenoh bus and publishes its estimate on ``hexa/<sysid>/localizer/fmu/out/...``; the vehicle's flight stack
flies on that estimate (ExternalEstimator: propagated to the current tick with the IMU).  MAVSDK on
the vehicle's ``--api-target`` (a free loopback port) takes off to 5 m, checks a 5 sim-s hold within 0.5 m
(MAVSDK's altitude,
i.e. the estimate, and -- through a zenoh session on the vehicle's endpoint -- the ground truth), lands
and waits for the auto-disarm; SIGINT to the process group then stops the vehicle and the localizer,
exit status 0.  The estimate's age (sim time) is read from the vehicle's closing log line; its maximum in the
air is checked (on the ground the localizer may still be starting).

Instances 70..79 (2 per xdist worker, moved on if a port is taken); the acceptance suite owns instance 0.
Loopback only (the GCS target is a free loopback port too, never UDP 14550).  Whole test < 60 s.
"""
from __future__ import annotations

import asyncio
import os
import re
import signal
import socket
import subprocess
import sys
import time

import pytest

from tests.e2e.vehicle_procs import claim_instance, free_port

pytestmark = pytest.mark.e2e

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
HOME = "47.397742,8.545594,488.0"
SPEED = 2.0


def _worker() -> int:
    w = os.environ.get("PYTEST_XDIST_WORKER", "gw0")
    return int("".join(c for c in w if c.isdigit()) or 0)


def _free(port: int, kind=socket.SOCK_STREAM) -> bool:
    with socket.socket(socket.AF_INET, kind) as s:
        try:
            s.bind(("127.0.0.1", port))
            return True
        except OSError:
            return False


def pick_instance() -> int:
    base = (2 * _worker()) % 10
    for k in range(10):
        n = 70 + (base + k) % 10
        if (_free(7447 + n) and _free(7647 + n)
                and all(_free(p, socket.SOCK_DGRAM) for p in (14540 + n, 14580 + n, 18570 + n))
                and claim_instance(n)):
            return n
    pytest.skip("no free instance in 70..79")


def _group_alive(pgid: int) -> bool:
    try:
        os.killpg(pgid, 0)
        return True
    except ProcessLookupError:
        return False


def _stop_group(p: subprocess.Popen, timeout: float = 6.0):
    t0 = time.monotonic()
    try:
        os.killpg(p.pid, signal.SIGINT)
    except ProcessLookupError:
        pass
    rc = None
    try:
        rc = p.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        pass
    while _group_alive(p.pid) and time.monotonic() - t0 < timeout:
        time.sleep(0.05)
    took = time.monotonic() - t0
    if rc is None or _group_alive(p.pid):
        try:
            os.killpg(p.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        p.wait()
        return None, took
    return rc, took


def _read(path) -> str:
    try:
        with open(path, "rb") as f:
            return f.read().decode(errors="replace")
    except OSError:
        return ""


def _truth_reader(n: int):
    """Ground truth height (m above the spawn point) from the vehicle's zenoh bus, or None without zenoh."""
    try:
        import zenoh
    except ImportError:
        return None, None
    from autopilot import bus_encoding as enc
    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("scouting/gossip/enabled", "false")
    conf.insert_json5("listen/endpoints", "[]")
    conf.insert_json5("connect/endpoints", f'["tcp/127.0.0.1:{7447 + n}"]')
    session = zenoh.open(conf)
    latest: dict = {}

    def on_truth(sample):
        try:
            d = enc.decode_one(sample.payload.to_bytes(), "sim/ground_truth")
            latest["h"] = -d["position_d_m"]
            latest["t"] = d["timestamp_us"]
        except Exception:
            pass
    session.declare_subscriber(f"hexa/{n + 1}/sim/ground_truth", on_truth)
    return session, latest


def test_takeoff_hold_land_on_the_external_localizer(tmp_path):
    pytest.importorskip("mavsdk.asyncio")
    from tests.e2e.mavsdk_flight import flight

    t_start = time.monotonic()
    n, api = pick_instance(), free_port()
    log = tmp_path / "sitl.log"
    with open(log, "wb") as f:
        proc = subprocess.Popen([sys.executable, "-m", "sitl", "--estimator", "external", "--spawn-localizer",
                                 "--speed", f"{SPEED:g}", "--instance", str(n), "--home", HOME,
                                 "--gcs-target", f"127.0.0.1:{free_port()}",        # (never UDP 14550)
                                 "--api-target", f"127.0.0.1:{api}"],
                                cwd=ROOT, stdin=subprocess.DEVNULL, stdout=f, stderr=subprocess.STDOUT,
                                start_new_session=True)
    session = None
    truth: dict = {}
    result: dict = {}

    async def fly():
        async with flight(n, SPEED, connect_timeout_s=15, wall_slack_s=3, api_port=api) as f:
            await f.wait_healthy(20, "not healthy (external estimate)")
            act = f.act
            await act.set_takeoff_altitude(5.0)
            await act.arm()
            await act.takeoff()
            assert await f.wait_sim(lambda: abs(f.rel_alt() - 5.0) <= 0.3, 20), f"altitude {f.rel_alt():.2f} m"
            t_reach = f.sim_s()
            await f.wait_sim(lambda: f.sim_s() - t_reach >= 2.0, 5)        # settle
            t0 = f.sim_s()
            alts, truths = [], []
            while f.sim_s() - t0 < 5.0:
                alts.append(f.rel_alt())
                if "h" in truth:
                    truths.append(truth["h"])
                await asyncio.sleep(0.02)
            result["hold"] = (min(alts), max(alts), len(alts))
            result["truth"] = truths
            await act.land()
            assert await f.wait_sim(lambda: f.latest.get("in_air") is False, 20), "still in air"
            assert await f.wait_sim(lambda: f.latest.get("armed") is False, 10), "did not auto-disarm"
            result["landed"] = True

    try:
        try:
            session, truth = _truth_reader(n)
        except Exception:
            session, truth = None, {}
        truth = truth if truth is not None else {}
        asyncio.run(asyncio.wait_for(fly(), 50))
    finally:
        if session is not None:
            try:
                session.close()
            except Exception:
                pass
        rc, took = _stop_group(proc)
    text = _read(log)
    tail = "\n".join(text.splitlines()[-25:])
    lo, hi, k = result["hold"]
    tr = result.get("truth") or []
    m = re.search(r"age mean ([\d.]+) ms, max ([\d.]+) ms \(sim\), in the air mean ([\d.]+) ms, max ([\d.]+) ms", text)
    age = (f"estimate age mean {m.group(1)} ms, max {m.group(2)} ms (sim); in the air mean {m.group(3)} ms, max "
           f"{m.group(4)} ms" if m else "estimate age: no summary")
    truth_txt = f", truth {min(tr):.2f}..{max(tr):.2f} m ({len(tr)} samples)" if tr else ""
    print(f"external localizer hold at 5 m: estimate {lo:.2f}..{hi:.2f} m over {k} samples{truth_txt}; {age}; "
          f"stopped in {took:.2f} s, status {rc}; test {time.monotonic() - t_start:.1f} s")
    assert k > 20
    assert abs(lo - 5.0) <= 0.5 and abs(hi - 5.0) <= 0.5, f"hold {lo:.2f}..{hi:.2f} m\n{tail}"
    if tr:
        assert abs(min(tr) - 5.0) <= 0.5 and abs(max(tr) - 5.0) <= 0.5, f"truth {min(tr):.2f}..{max(tr):.2f} m"
    assert result.get("landed")
    assert "external localizer started" in text and "localizer for vehicle" in text, tail
    assert "localizer stopped" in text, f"the localizer did not stop cleanly\n{tail}"
    # in the air (measured 28-36 ms, also beside two CPU hogs): before arming, the localizer may still be loading
    # (under CI load its first second lagged by up to 1.45 s, and the simulator then stops waiting for it)
    assert m is not None and float(m.group(4)) < 80.0, tail
    assert rc == 0, f"exit status {rc} after SIGINT (took {took:.2f} s)\n{tail}"
    assert took < 5.0
    assert time.monotonic() - t_start < 60.0
