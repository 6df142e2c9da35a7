"""Split mode: ``python -m sitl --sim-only`` (PX4 simulator MAVLink API, TCP 4560+N) + ``python -m autopilot``.

* ``test_split_takeoff_hold_land``: the ``python -m sitl.split`` launcher at ``--speed 5``, flown with
  MAVSDK on the flight stack's ``--api-target`` (a free loopback port): take off to 5 m, hold (within 0.5 m)
  for 10 sim-s, land,
  auto-disarm; then SIGINT to the process group stops both processes with exit status 0.
* ``test_lockstep_clock_waits_for_actuators``: a raw TCP client against ``--sim-only``: before its first
  answer the simulator freewheels; once it answers (lockstep flag) every HIL_SENSOR advances the clock
  by exactly one control period (4 ms); when it stops answering, HIL_SENSOR time stops advancing;
  when it answers again, the clock resumes at the next period.

Instances 91..98 only (the shared acceptance suite may be using instance 0), one reserved per test with
``tests.e2e.vehicle_procs.reserve_instance``.  Loopback only: the flight stack's GCS and API targets are free
loopback ports (never UDP 14550).
"""
from __future__ import annotations

import asyncio
import os
import signal
import socket
import subprocess
import sys
import time

import pytest

from pymavlink.dialects.v20 import common as mavlink

from autopilot.mavlink.codec import Codec, Parser
from tests.e2e.vehicle_procs import free_port, reserve_instance

pytestmark = pytest.mark.e2e

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
HOME = "47.397742,8.545594,488.0"
M = mavlink


def _instance() -> int:
    """An instance of 91..98 reserved for this process (:func:`tests.e2e.vehicle_procs.reserve_instance`)."""
    k = reserve_instance(91, 98)
    if k is None:
        pytest.skip("no free instance in 91..98")
    return k


def _start(cmd: list[str], log_path) -> subprocess.Popen:
    log = open(log_path, "wb")
    try:
        return subprocess.Popen(cmd, cwd=ROOT, stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT,
                                start_new_session=True)
    finally:
        log.close()


def _group_alive(pgid: int) -> bool:
    try:
        os.killpg(pgid, 0)
        return True
    except ProcessLookupError:
        return False


def _stop_group(p: subprocess.Popen, timeout: float = 5.0) -> tuple[int | None, float]:
    """SIGINT to the process group, as the acceptance suite does; returns (exit status, seconds to go)."""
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


def _tail(path, n=30) -> str:
    try:
        with open(path, "rb") as f:
            return "\n".join(f.read().decode(errors="replace").splitlines()[-n:])
    except OSError:
        return ""


# ----------------------------------------------------------------------------- flight through the launcher
def test_split_takeoff_hold_land(tmp_path):
    pytest.importorskip("mavsdk.asyncio")
    from tests.e2e.mavsdk_flight import flight

    n, api = _instance(), free_port()
    speed = 5.0
    log = tmp_path / "split.log"
    proc = _start([sys.executable, "-m", "sitl.split", "--speed", f"{speed:g}", "--instance", str(n), "--home", HOME,
                   "--gcs-target", f"127.0.0.1:{free_port()}", "--api-target", f"127.0.0.1:{api}"],   # (never 14550)
                  log)
    result: dict = {}

    async def fly():
        async with flight(n, speed, connect_timeout_s=20, wall_slack_s=5, api_port=api) as f:
            await f.wait_healthy(40, "not healthy")
            act = f.act
            await act.set_takeoff_altitude(5.0)
            await act.arm()
            await act.takeoff()
            assert await f.wait_sim(lambda: abs(f.rel_alt() - 5.0) <= 0.5, 30), f"altitude {f.rel_alt():.2f} m"
            t_reach = f.sim_s()
            await f.wait_sim(lambda: f.sim_s() - t_reach >= 5.0, 10)        # settle
            t0 = f.sim_s()
            alts = []
            while f.sim_s() - t0 < 10.0:
                alts.append(f.rel_alt())
                await asyncio.sleep(0.02)
            result["hold"] = (min(alts), max(alts), len(alts))
            await act.land()
            assert await f.wait_sim(lambda: f.latest.get("in_air") is False, 40), "still in air"
            assert await f.wait_sim(lambda: f.latest.get("armed") is False, 20), "did not auto-disarm"
            result["landed"] = True

    try:
        asyncio.run(asyncio.wait_for(fly(), 180))
    finally:
        rc, took = _stop_group(proc)
    lo, hi, k = result["hold"]
    print(f"split mode hold at 5 m: {lo:.2f}..{hi:.2f} m over {k} samples; stopped in {took:.2f} s, status {rc}")
    assert k > 20
    assert abs(lo - 5.0) <= 0.5 and abs(hi - 5.0) <= 0.5, f"hold {lo:.2f}..{hi:.2f} m\n{_tail(log)}"
    assert result.get("landed")
    assert rc == 0, f"exit status {rc} after SIGINT (took {took:.2f} s)\n{_tail(log)}"
    assert took < 5.0


# ----------------------------------------------------------------------------- lockstep, raw TCP client
class RawClient:
    def __init__(self, port: int, deadline_s: float = 20.0):
        end = time.monotonic() + deadline_s
        while True:
            try:
                self.sock = socket.create_connection(("127.0.0.1", port), timeout=1.0)
                break
            except OSError:
                if time.monotonic() > end:
                    raise
                time.sleep(0.1)
        self.sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self.parser = Parser(stream=True)
        self.codec = Codec(200, 1)
        self.queue: list = []
        self.seen: dict[str, int] = {}

    def recv_until(self, typ: str, timeout: float):
        """Next message of type typ (others are counted), or None after timeout wall-s."""
        end = time.monotonic() + timeout
        while True:
            while self.queue:
                m = self.queue.pop(0)
                self.seen[m.get_type()] = self.seen.get(m.get_type(), 0) + 1
                if m.get_type() == typ:
                    return m
            left = end - time.monotonic()
            if left <= 0:
                return None
            self.sock.settimeout(left)
            try:
                data = self.sock.recv(65536)
            except socket.timeout:
                return None
            if not data:
                return None
            self.queue += self.parser.feed(data)

    def answer(self, t_us: int, armed: bool = False) -> None:
        mode = M.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0
        self.sock.sendall(self.codec.encode(M.MAVLink_hil_actuator_controls_message(t_us, [0.0] * 16, mode, 1)))

    def close(self):
        self.sock.close()


def test_lockstep_clock_waits_for_actuators(tmp_path):
    n = _instance()          # (--sim-only: no ground links, only TCP 4560+N)
    log = tmp_path / "sim.log"
    proc = _start([sys.executable, "-m", "sitl", "--sim-only", "--speed", "5", "--instance", str(n), "--home", HOME],
                  log)
    try:
        c = RawClient(4560 + n)
        # freewheeling: HIL_SENSOR keeps coming before we answer anything
        first = c.recv_until("HIL_SENSOR", 10.0)
        assert first is not None, _tail(log)
        fw = [first]
        for _ in range(5):
            m = c.recv_until("HIL_SENSOR", 2.0)
            assert m is not None, "the simulator does not freewheel before the first answer"
            fw.append(m)
        assert all(b.time_usec >= a.time_usec for a, b in zip(fw, fw[1:]))
        assert first.fields_updated & 0x3F == 0x3F            # accel + gyro in every message
        # lockstep: answer each HIL_SENSOR with its time (the ones still in flight from freewheeling
        # get answers too; the simulator waits for the answer to the newest one it sent)
        last = fw[-1]
        times = [last.time_usec]
        fields = 0
        c.answer(last.time_usec)
        for _ in range(300):
            m = c.recv_until("HIL_SENSOR", 2.0)
            assert m is not None, "no HIL_SENSOR after an answer"
            times.append(m.time_usec)
            fields |= m.fields_updated
            c.answer(m.time_usec)
        steps = [b - a for a, b in zip(times, times[1:])]
        assert all(s == 4000 for s in steps), f"lockstep steps not 4 ms: {sorted(set(steps))}"
        assert fields & 0x1C0 == 0x1C0 and fields & 0x1A00 == 0x1A00       # mag and baro sampled too
        assert c.seen.get("HIL_STATE_QUATERNION", 0) >= 300
        assert c.seen.get("HIL_GPS", 0) >= 3
        assert c.seen.get("BATTERY_STATUS", 0) >= 1
        # stop answering: the one HIL_SENSOR we answered last arrives, then the clock stops
        m = c.recv_until("HIL_SENSOR", 2.0)
        assert m is not None and m.time_usec == times[-1] + 4000
        frozen = m.time_usec
        assert c.recv_until("HIL_SENSOR", 1.5) is None, "HIL_SENSOR kept coming without an answer"
        # resume: exactly one period later
        c.answer(frozen)
        m = c.recv_until("HIL_SENSOR", 2.0)
        assert m is not None and m.time_usec == frozen + 4000
        c.close()
    finally:
        rc, took = _stop_group(proc)
    assert rc == 0, f"exit status {rc}\n{_tail(log)}"
    assert took < 5.0
