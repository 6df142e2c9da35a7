"""The zenoh bus end to end: ``python -m sitl`` read and commanded with a plain zenoh session.

The reader here uses ``zenoh`` and ``struct`` only, with the record layouts written out from
docs/zenoh.md (not the project's decoder), so the test also checks the documented wire format.
Loopback only: peer mode, scouting off, explicit ``tcp/127.0.0.1`` endpoints.  Instances 62..90
(4 per xdist worker); the acceptance suite owns instance 0.
"""
from __future__ import annotations

import json
import math
import os
import socket
import struct
import subprocess
import sys
import threading
import time

import pytest

from autopilot.frames import lla_to_ned
from tests.e2e.vehicle_procs import claim_instance, free_port

zenoh = pytest.importorskip("zenoh")

pytestmark = pytest.mark.e2e

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
SPEED = 5.0

HDR = struct.Struct("<BBH")
# layouts from docs/zenoh.md, encoding version 1
LPOS = struct.Struct("<qq" + "d" * 10 + "B" * 6 + "d" * 5)           # id 1
ODOM = struct.Struct("<qqB" + "d" * 7 + "B" + "d" * 15 + "BBB")      # id 3
TRUTH = struct.Struct("<q" + "d" * 16 + "BB")                         # id 20
IMU = struct.Struct("<q" + "d" * 6)                                    # id 21
STATUS = struct.Struct("<qBBBqBBBBBq")                                # id 5
ACK = struct.Struct("<qqBBB")                                          # id 10
CMD = struct.Struct("<qq" + "d" * 7 + "BBBBB")                         # id 41
TRAJ = struct.Struct("<q" + "d" * 14)                                  # id 40


def worker_index() -> int:
    w = os.environ.get("PYTEST_XDIST_WORKER", "gw0")
    return int("".join(c for c in w if c.isdigit()) or 0)


def _tcp_free(port: int) -> bool:
    with socket.socket() as s:
        try:
            s.bind(("127.0.0.1", port))
            return True
        except OSError:
            return False


def _udp_free(port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        try:
            s.bind(("127.0.0.1", port))
            return True
        except OSError:
            return False


def pick_instance(slot: int) -> int:
    base = 62 + (4 * worker_index() + slot) % 29
    for k in range(29):
        n = 62 + (base - 62 + k) % 29
        if _tcp_free(7447 + n) and _tcp_free(7647 + n) \
                and all(_udp_free(p) for p in (14540 + n, 14580 + n, 18570 + n)) and claim_instance(n):
            return n
    pytest.skip("no free instance in 62..90")


def decode(payload: bytes, tid: int, st: struct.Struct) -> list[tuple]:
    magic, ver, got = HDR.unpack_from(payload)
    assert (magic, ver, got) == (0x68, 1, tid), (magic, ver, got)
    body = payload[HDR.size:]
    assert len(body) % st.size == 0, (len(body), st.size)
    return list(st.iter_unpack(body))


def zconf(*connect: str):
    c = zenoh.Config()
    c.insert_json5("mode", '"peer"')
    c.insert_json5("scouting/multicast/enabled", "false")
    c.insert_json5("scouting/gossip/enabled", "false")
    c.insert_json5("listen/endpoints", "[]")
    c.insert_json5("connect/endpoints", json.dumps(list(connect)))
    return c


class Recorder:
    """Subscribes hexa/<id>/** and keeps (wall, key, payload) for every sample."""

    def __init__(self, session, key: str):
        self.lock = threading.Lock()
        self.samples: list[tuple[float, str, bytes]] = []
        self.sub = session.declare_subscriber(key, self._on)

    def _on(self, s):
        with self.lock:
            self.samples.append((time.monotonic(), str(s.key_expr), s.payload.to_bytes()))

    def since(self, t0: float, suffix: str):
        with self.lock:
            return [(w, p) for w, k, p in self.samples if w >= t0 and k.endswith(suffix)]

    def last(self, suffix: str):
        with self.lock:
            for w, k, p in reversed(self.samples):
                if k.endswith(suffix):
                    return p
        return None


def start_sitl(instance: int, *extra: str, log=None):
    cmd = [sys.executable, "-m", "sitl", "--instance", str(instance), "--speed", f"{SPEED:g}", "--quiet",
           "--gcs-target", f"127.0.0.1:{free_port()}",                      # (never UDP 14550)
           "--api-target", f"127.0.0.1:{free_port()}", *extra]
    return subprocess.Popen(cmd, cwd=ROOT, stdout=log or subprocess.DEVNULL, stderr=log or subprocess.STDOUT)


def stop(p: subprocess.Popen) -> None:
    if p.poll() is None:
        p.terminate()
        try:
            p.wait(10)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait(5)


def wait_for(pred, timeout: float, what: str, poll: float = 0.05):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        v = pred()
        if v:
            return v
        time.sleep(poll)
    raise AssertionError(f"timed out after {timeout:g} s waiting for {what}")


def send_command(session, sysid: int, command: int, *params: float):
    p = list(params) + [math.nan] * (7 - len(params))
    session.put(f"hexa/{sysid}/fmu/in/vehicle_command",
                HDR.pack(0x68, 1, 41) + CMD.pack(0, command, *p, sysid, 1, 255, 190, 0),
                congestion_control=zenoh.CongestionControl.BLOCK)


def test_topics_rates_commands_offboard_and_localizer(tmp_path):
    n = pick_instance(0)
    sysid = n + 1
    log = open(tmp_path / "sitl.log", "wb")
    t_spawn = time.monotonic()
    sitl = start_sitl(n, log=log)
    loc = None
    session = session2 = None
    try:
        session = wait_for(lambda: _try_open(zconf(f"tcp/127.0.0.1:{7447 + n}")), 15, "the vehicle's zenoh port")
        rec = Recorder(session, f"hexa/{sysid}/**")
        # the localizer listens on 7647+N; this second session connects to it (peers do not forward)
        loc_port = 7647 + n
        alive = []
        lsub = session.liveliness().declare_subscriber(f"hexa/{sysid}/alive/**",
                                                       lambda s: alive.append((str(s.key_expr), str(s.kind))),
                                                       history=True)
        wait_for(lambda: rec.last("fmu/out/vehicle_local_position"), 15, "vehicle_local_position")
        print(f"first local position {time.monotonic() - t_spawn:.2f} s after spawn")
        loc = subprocess.Popen([sys.executable, "-m", "autopilot.shell.localizer", "--bus", f"tcp/127.0.0.1:{7447 + n}",
                                "--sysid", str(sysid), "--quiet"], cwd=ROOT, stdout=log, stderr=subprocess.STDOUT)
        session2 = wait_for(lambda: _try_open(zconf(f"tcp/127.0.0.1:{loc_port}")), 15, "the localizer's zenoh port")
        rec2 = Recorder(session2, f"hexa/{sysid}/localizer/**")
        alive2 = []
        lsub2 = session2.liveliness().declare_subscriber(f"hexa/{sysid}/alive/**",
                                                         lambda s: alive2.append(str(s.key_expr)), history=True)
        # a user arms once the localizer's estimate is valid: an EKF that starts in flight takes its local
        # origin where it starts (as PX4's EKF2 does), so its NED frame would not be the simulator's.  Under
        # load (CI's two workers) the process takes seconds to import and load its compiled kernels.
        t_loc = time.monotonic()

        def loc_valid():
            p = rec2.last("localizer/fmu/out/vehicle_local_position")
            return p is not None and decode(p, 1, LPOS)[-1][12] == 1
        wait_for(loc_valid, 60, "the localizer's valid local position")
        print(f"localizer valid {time.monotonic() - t_loc:.2f} s after its zenoh port opened")

        # ---- rates (wall Hz = sim Hz x SPEED) over 2 s
        t0 = time.monotonic()
        time.sleep(2.0)
        dt = time.monotonic() - t0
        rates = {}
        for topic in ("fmu/out/vehicle_local_position", "fmu/out/vehicle_attitude", "fmu/out/vehicle_odometry",
                      "fmu/out/estimator_status", "fmu/out/vehicle_status", "fmu/out/battery_status",
                      "fmu/out/actuator_motors", "fmu/out/vehicle_land_detected", "fmu/out/mission_progress",
                      "sim/ground_truth", "sim/sensors/imu", "sim/sensors/gps", "sim/sensors/baro", "sim/sensors/mag"):
            rates[topic] = len(rec.since(t0, f"{sysid}/{topic}")) / dt
        print("wall rates:", {k: round(v, 1) for k, v in rates.items()})
        # sim-time rate from timestamps (independent of how fast the machine is)
        lp = [decode(p, 1, LPOS)[0] for _, p in rec.since(t0, f"{sysid}/fmu/out/vehicle_local_position")]
        sim_hz = (len(lp) - 1) / ((lp[-1][0] - lp[0][0]) * 1e-6)
        imu = [r for _, p in rec.since(t0, "sim/sensors/imu") for r in decode(p, 21, IMU)]
        imu_hz = (len(imu) - 1) / ((imu[-1][0] - imu[0][0]) * 1e-6)
        print(f"sim-time rates: local position {sim_hz:.1f} Hz, imu {imu_hz:.1f} Hz")
        # 50 Hz of sim time, at most one record per batch of control ticks: a loaded machine that runs the
        # loop in coarser batches than 20 ms of sim time publishes at the batch rate (never above 50 Hz)
        assert 35 <= sim_hz <= 52
        assert 240 <= imu_hz <= 260
        steps = [b[0] - a[0] for a, b in zip(imu, imu[1:])]
        assert max(steps) == min(steps) == 4000, "every IMU sample, in order"
        for topic, r in rates.items():
            assert r > 0, f"{topic} not received"
        assert any("alive/autopilot" in k for k, _ in alive) and any("alive/sim" in k for k, _ in alive)

        # ---- arm + takeoff over fmu/in/vehicle_command (retry arm until the estimator is ready)
        def armed_ack():
            send_command(session, sysid, 400, 1.0)
            time.sleep(0.3)
            acks = [decode(p, 10, ACK)[0] for _, p in rec.since(0, "fmu/out/vehicle_command_ack")]
            return any(a[1] == 400 and a[2] == 0 for a in acks)
        wait_for(armed_ack, 30, "ARM accepted over zenoh", poll=0.2)
        send_command(session, sysid, 22)     # NAV_TAKEOFF, altitude NaN = MIS_TAKEOFF_ALT
        wait_for(lambda: any(a[1] == 22 and a[2] == 0 for a in
                             (decode(p, 10, ACK)[0] for _, p in rec.since(0, "fmu/out/vehicle_command_ack"))),
                 5, "TAKEOFF accepted")
        # a command with a NaN where a number is required is refused, like over MAVLink
        send_command(session, sysid, 176, math.nan, math.nan)
        wait_for(lambda: any(a[1] == 176 and a[2] == 2 for a in
                             (decode(p, 10, ACK)[0] for _, p in rec.since(0, "fmu/out/vehicle_command_ack"))),
                 5, "DO_SET_MODE(NaN) denied")

        def climbed():
            p = rec.last("fmu/out/vehicle_local_position")
            return p is not None and decode(p, 1, LPOS)[-1][4] < -1.8
        wait_for(climbed, 30, "local position z < -1.8 m after takeoff")
        lp = decode(rec.last("fmu/out/vehicle_local_position"), 1, LPOS)[-1]
        gt = decode(rec.last("sim/ground_truth"), 20, TRUTH)[-1]
        print(f"after takeoff: estimate z {lp[4]:.2f} m, truth z {gt[3]:.2f} m")
        assert abs(lp[4] - gt[3]) < 1.0
        st = decode(rec.last("fmu/out/vehicle_status"), 5, STATUS)[-1]
        assert st[1] == 2, "armed"

        # ---- offboard over fmu/in/trajectory_setpoint + DO_SET_MODE(offboard)
        x0, y0, z0 = lp[2], lp[3], lp[4]
        target = (x0 + 3.0, y0, z0)
        stop_sp = threading.Event()

        def stream():
            while not stop_sp.is_set():
                nan = math.nan
                session.put(f"hexa/{sysid}/fmu/in/trajectory_setpoint",
                            HDR.pack(0x68, 1, 40) + TRAJ.pack(0, *target, *(nan,) * 9, 0.0, nan))
                time.sleep(0.03)
        th = threading.Thread(target=stream, daemon=True)
        th.start()
        try:
            time.sleep(0.3)
            send_command(session, sysid, 176, 1.0, 6.0)   # DO_SET_MODE custom, main mode 6 = offboard
            wait_for(lambda: decode(rec.last("fmu/out/vehicle_status"), 5, STATUS)[-1][3] == 10, 5, "OFFBOARD mode")

            def arrived():
                r = decode(rec.last("fmu/out/vehicle_local_position"), 1, LPOS)[-1]
                return abs(r[2] - target[0]) < 0.5 and abs(r[3] - target[1]) < 0.5
            wait_for(arrived, 30, "offboard target reached")
        finally:
            stop_sp.set()
            th.join()

        # ---- the separate localizer publishes its own estimate, with timestamps
        def loc_odom():
            p = rec2.last("localizer/fmu/out/vehicle_odometry")
            return p and decode(p, 3, ODOM)[-1]
        od = wait_for(loc_odom, 15, "localizer vehicle_odometry")
        wait_for(lambda: any("alive/localizer" in k for k in alive2), 5, "localizer liveliness token")
        time.sleep(1.0)          # let it converge on the new position
        od = loc_odom()
        gt = decode(rec.last("sim/ground_truth"), 20, TRUTH)[-1]
        age_ms = (gt[0] - od[1]) / 1e3
        print(f"localizer: pos ({od[3]:.2f}, {od[4]:.2f}, {od[5]:.2f}), truth ({gt[1]:.2f}, {gt[2]:.2f}, {gt[3]:.2f}), "
              f"estimate age {age_ms:.0f} ms sim, source {od[-1]}")
        assert od[-1] == 2 and od[2] == 1
        assert od[1] <= od[0]
        assert abs(od[5] - gt[3]) < 1.5, "localizer height follows the truth"
        lsub.undeclare()
        lsub2.undeclare()
    finally:
        if session2 is not None:
            session2.close()
        if loc is not None:
            stop(loc)
        stop(sitl)
        if session is not None:
            session.close()
        log.close()
    assert sitl.returncode == 0, (tmp_path / "sitl.log").read_text(errors="replace")[-2000:]


def _try_open(conf):
    """Open a session once the vehicle's port accepts connections (a peer with no reachable endpoint
    still opens, so probe the TCP port first)."""
    import re
    port = int(re.search(r":(\d+)", conf.get_json("connect/endpoints")).group(1))
    with socket.socket() as s:
        s.settimeout(0.2)
        if s.connect_ex(("127.0.0.1", port)) != 0:
            return None
    return zenoh.open(conf)


def _listening_tcp_ports(pid: int) -> set[int]:
    inodes = set()
    for fd in os.listdir(f"/proc/{pid}/fd"):
        try:
            link = os.readlink(f"/proc/{pid}/fd/{fd}")
        except OSError:
            continue
        if link.startswith("socket:["):
            inodes.add(link[8:-1])
    ports = set()
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        try:
            lines = open(table).read().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            f = line.split()
            if f[3] == "0A" and f[9] in inodes:        # LISTEN
                ports.add(int(f[1].rsplit(":", 1)[1], 16))
    return ports


def test_no_zenoh_opens_no_port_and_default_listens_on_loopback_only():
    n = pick_instance(1)
    p_off = start_sitl(n, "--no-zenoh")
    try:
        wait_for(lambda: not _udp_free(14580 + n), 15, "the --no-zenoh vehicle's MAVLink port")
        time.sleep(0.5)
        assert p_off.poll() is None
        assert _listening_tcp_ports(p_off.pid) == set(), "--no-zenoh must not listen on any TCP port"
        maps = open(f"/proc/{p_off.pid}/maps").read()
        assert "zenoh" not in maps, "--no-zenoh must not even load the zenoh library"
    finally:
        stop(p_off)
    assert p_off.returncode == 0
    m = pick_instance(2)
    p_on = start_sitl(m)
    try:
        wait_for(lambda: _listening_tcp_ports(p_on.pid), 15, "the zenoh listen port")
        wait_for(lambda: not _udp_free(14580 + m), 15, "the vehicle's MAVLink port")
        time.sleep(0.5)
        assert _listening_tcp_ports(p_on.pid) == {7447 + m}
        # bound to 127.0.0.1 only (not 0.0.0.0 / ::)
        with socket.socket() as s:
            s.settimeout(0.5)
            assert s.connect_ex(("127.0.0.1", 7447 + m)) == 0
        local = [l.split() for l in open("/proc/net/tcp").read().splitlines()[1:]]
        mine = [f for f in local if f[3] == "0A" and int(f[1].rsplit(":", 1)[1], 16) == 7447 + m]
        assert mine and all(f[1].startswith("0100007F:") for f in mine)
    finally:
        stop(p_on)
    assert p_on.returncode == 0


def test_fleet_of_two_distinct_spawns_on_the_bus():
    n = pick_instance(3)
    if not (_tcp_free(7447 + n + 1) and claim_instance(n + 1)):          # (claim: its UDP ports are free too)
        pytest.skip("instance N+1 busy")
    p = subprocess.Popen([sys.executable, "-m", "sitl", "--count", "2", "--instance", str(n), "--speed", "5",
                          "--quiet", "--duration", "30", "--gcs-target", f"127.0.0.1:{free_port()}",
                          "--api-target", f"127.0.0.1:{free_port()}"],        # (vehicle k: that port + k)
                         cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    session = None
    try:
        for port in (7447 + n, 7448 + n):
            wait_for(lambda: not _tcp_free(port), 15, f"fleet zenoh port {port}")
        session = zenoh.open(zconf(f"tcp/127.0.0.1:{7447 + n}", f"tcp/127.0.0.1:{7448 + n}"))
        rec = Recorder(session, "hexa/*/sim/ground_truth")
        last = {}

        def both():
            for sid in (n + 1, n + 2):
                q = rec.last(f"hexa/{sid}/sim/ground_truth")
                if q is None:
                    return False
                last[sid] = decode(q, 20, TRUTH)[-1]
            return True
        wait_for(both, 15, "ground truth of both vehicles")
        a, b = last[n + 1], last[n + 2]
        # TRUTH: ..., lat 14, lon 15 -> separation in metres (the stack's one geodesy)
        dn, de, _ = lla_to_ned(b[14], b[15], 0.0, a[14], a[15], 0.0)
        print(f"fleet spawn separation {math.hypot(de, dn):.2f} m")
        assert 2.5 < math.hypot(de, dn) < 3.5
        p.send_signal(2)          # SIGINT to the fleet: forwarded, both exit
        assert p.wait(15) == 0, p.stderr.read().decode(errors="replace")[-1500:]
    finally:
        if session is not None:
            session.close()
        stop(p)
