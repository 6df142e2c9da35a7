"""Split mode: ``python -m sitl --sim-only`` (PX4 simulator MAVLink API, TCP 4560+N) + ``python -m autopilot``.

* ``test_split_takeoff_hold_land``: the ``python -m sitl.split`` launcher at ``--speed 5``, flown with
  MAVSDK on ``udpin://127.0.0.1:14540+N``: take off to 5 m, hold (within 0.5 m) for 10 sim-s, land,
  auto-disarm; then SIGINT to the process group stops both processes with exit status 0.
* ``test_lockstep_clock_waits_for_actuators``: a raw TCP client against ``--sim-only``: before its first
  answer the simulator freewheels; once it answers (lockstep flag) every HIL_SENSOR advances the clock
  by exactly one control period (4 ms); when it stops answering, HIL_SENSOR time stops advancing;
  when it answers again, the clock resumes at the next period.

Instances 91..98 only (the shared acceptance suite may be using instance 0): per xdist worker, two
instances (flight, lockstep).  Loopback only.
"""
from __future__ import annotations

import asyncio
import math
import os
import signal
import socket
import subprocess
import sys
import time

import pytest

from pymavlink.dialects.v20 import common as mavlink

from autopilot.mavlink.codec import Codec, Parser

pytestmark = pytest.mark.e2e

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
HOME = "47.397742,8.545594,488.0"
M = mavlink


def _instances() -> tuple[int, int]:
    wid = os.environ.get("PYTEST_XDIST_WORKER", "gw0")
    n = int(wid[2:]) if wid.startswith("gw") and wid[2:].isdigit() else 0
    base = 91 + (2 * n) % 8
    return base, base + 1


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
    mavsdk_asyncio = pytest.importorskip("mavsdk.asyncio")
    from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
    from mavsdk.asyncio.plugins.action import ActionAsync
    from mavsdk.asyncio.plugins.telemetry import TelemetryAsync
    del mavsdk_asyncio

    n, _ = _instances()
    speed = 5.0
    log = tmp_path / "split.log"
    proc = _start([sys.executable, "-m", "sitl.split", "--speed", f"{speed:g}", "--instance", str(n), "--home", HOME],
                  log)
    result: dict = {}

    async def fly():
        config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
        async with Mavsdk(config) as m:
            await m.add_any_connection(f"udpin://127.0.0.1:{14540 + n}")
            system = await m.first_autopilot(timeout_s=20)
            assert system is not None, "no autopilot on the API port"
            tel, act = TelemetryAsync(system), ActionAsync(system)
            latest: dict = {}

            async def pump(name):
                async for v in getattr(tel, "subscribe_" + name)():
                    latest[name] = v
            tasks = [asyncio.create_task(pump(x)) for x in ("position", "armed", "in_air", "attitude_euler")]
            try:
                end = time.monotonic() + 40
                while time.monotonic() < end:
                    h = await tel.health()
                    if h.is_global_position_ok and h.is_home_position_ok and h.is_armable:
                        break
                    await asyncio.sleep(0.2)
                else:
                    pytest.fail("not healthy within 40 s")

                def rel_alt():
                    p = latest.get("position")
                    return p.relative_altitude_m if p is not None else math.nan

                def sim_s():
                    a = latest.get("attitude_euler")
                    return a.timestamp_us / 1e6 if a is not None else math.nan

                async def wait_sim(cond, sim_timeout):
                    t_end = time.monotonic() + sim_timeout / speed + 5
                    while time.monotonic() < t_end:
                        if cond():
                            return True
                        await asyncio.sleep(0.02)
                    return False

                await act.set_takeoff_altitude(5.0)
                await act.arm()
                await act.takeoff()
                assert await wait_sim(lambda: abs(rel_alt() - 5.0) <= 0.5, 30), f"altitude {rel_alt():.2f} m"
                t_reach = sim_s()
                await wait_sim(lambda: sim_s() - t_reach >= 5.0, 10)        # settle
                t0 = sim_s()
                alts = []
                while sim_s() - t0 < 10.0:
                    alts.append(rel_alt())
                    await asyncio.sleep(0.02)
                result["hold"] = (min(alts), max(alts), len(alts))
                await act.land()
                assert await wait_sim(lambda: latest.get("in_air") is False, 40), "still in air"
                assert await wait_sim(lambda: latest.get("armed") is False, 20), "did not auto-disarm"
                result["landed"] = True
            finally:
                for t in tasks:
                    t.cancel()
                await asyncio.gather(*tasks, return_exceptions=True)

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
    _, n = _instances()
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
