"""Deterministic trace of one scripted flight: the state and every outgoing MAVLink frame, hashed.

A sans-I/O composition (no sockets, a fake wall clock = vehicle time) of the same pieces ``python -m sitl``
uses (``sitl.vehicle.Vehicle``, ``MavlinkVehicle``, ``LinkService.update_liveness``) flies: idle, a
PARAM_SET, takeoff + arm, DO_REPOSITION, a 4-item mission upload + MISSION_START, a GCS heartbeat burst,
offboard position setpoints + DO_SET_MODE(OFFBOARD), DO_CHANGE_SPEED, RTL, landing and auto-disarm.

    python bench/trace_flight.py [SEED [T_END_S]]

prints the STATUSTEXT/ACK log, then ``state <sha256>`` (every tick's true state vector, float64) and
``wire <sha256>`` (every frame the vehicle sent).  Two trees that print the same hashes fly the same
flight bit for bit; this is how refactors are checked for unchanged behaviour.  Seed 1, 170 s:
``state b7706284...``, ``wire ab025d76...`` before and after the round-2 architecture refactor (issue 9);
``state d000422c...``, ``wire 85ca59ce...`` since the mixer's second desaturation pass became PX4's
(unconditional; issue 12's offboard crash); ``wire d9473e1e...`` since the calibration parameters joined
the table (PARAM_VALUE's count and index shift; the state is unchanged).
"""
from __future__ import annotations

import math
import sys
import types

import hashlib
import struct

from pymavlink.dialects.v20 import common as M

from autopilot.mavlink.vehicle_link import MavlinkVehicle
from autopilot.param_table import build_registry
from autopilot.shell.link_service import LinkService
from sitl.lockstep import SimConfig
from sitl.vehicle import make_vehicle


class _Null:
    def write(self, b):
        pass


GCS = M.MAVLink(_Null(), srcSystem=255, srcComponent=190)
ENC = M.MAVLink(_Null(), srcSystem=1, srcComponent=1)
PARSE = M.MAVLink(_Null())


def frame(msg):
    buf = msg.pack(GCS)
    GCS.seq = (GCS.seq + 1) % 256
    return PARSE.decode(bytearray(buf))


HOME = (47.397742, 8.545594)


def ll(dn, de):
    lat = HOME[0] + dn / 6378137.0 * 180 / math.pi
    lon = HOME[1] + de / (6378137.0 * math.cos(math.radians(HOME[0]))) * 180 / math.pi
    return int(lat * 1e7), int(lon * 1e7)


def cmd_long(c, *p):
    p = list(p) + [0.0] * (7 - len(p))
    return frame(M.MAVLink_command_long_message(1, 1, c, 0, *p))


def cmd_int(c, frame_, p1, p2, p3, p4, x, y, z):
    return frame(M.MAVLink_command_int_message(1, 1, frame_, c, 0, 0, p1, p2, p3, p4, x, y, z))


def run(compose, seed, t_end_s):
    sim, service, after = compose(seed)
    hs, ho = hashlib.sha256(), hashlib.sha256()
    n_out = 0
    pending = []
    mission = [(30, 0), (30, 30), (0, 30), (-10, 10)]
    upload = None
    events = []
    nan = float("nan")
    tick = 0
    script = {
        5.0: [frame(M.MAVLink_param_set_message(1, 1, b"RTL_RETURN_ALT", 15.0, M.MAV_PARAM_TYPE_REAL32))],
        20.0: [cmd_long(22, 0, 0, 0, nan, nan, nan, nan), cmd_long(400, 1)],
        35.0: [cmd_int(192, 6, -1, 1, 0, nan, *ll(25, 5), 12.0)],
        55.0: [frame(M.MAVLink_mission_count_message(1, 1, len(mission), 0))],
        95.0: [],
        120.0: [cmd_long(178, 1, 3.0, -1)],
        140.0: [cmd_long(20)],
    }
    times = sorted(script)
    while sim.t_us < t_end_s * 1e6:
        sim.control_tick()
        after(sim)
        tick += 1
        x = sim.x
        hs.update(struct.pack(f"<{len(x)}d", *x))
        if tick % 2:
            continue
        t = sim.t_us
        wall = t * 1e-6
        msgs = []
        while times and t >= times[0] * 1e6:
            msgs += script[times.pop(0)]
        if 70e6 <= t < 75e6 and t % 200_000 == 0:
            msgs.append(frame(M.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3)))
        if 100e6 <= t < 118e6 and t % 50_000 == 0:   # offboard position stream
            msgs.append(frame(M.MAVLink_set_position_target_local_ned_message(
                t // 1000, 1, 1, 1, 0x9F8, 10.0, -5.0, -8.0, 0, 0, 0, 0, 0, 0, 1.0, 0)))
        if t == 102_000_000:
            msgs.append(cmd_long(176, 1, 6, 0))
        if t == 110_000_000:
            msgs.append(frame(M.MAVLink_set_position_target_local_ned_message(
                t // 1000, 1, 1, 1, 0x9F8, 0.0, 0.0, -6.0, 0, 0, 0, 0, 0, 0, 3.0, 0)))
        if 111e6 <= t < 118e6 and t % 50_000 == 0:
            msgs[-1:] = [frame(M.MAVLink_set_position_target_local_ned_message(
                t // 1000, 1, 1, 1, 0x9F8, 0.0, 0.0, -6.0, 0, 0, 0, 0, 0, 0, 3.0, 0))]
        msgs += pending
        pending = []
        outs = service(t, wall, msgs)
        for o in outs:
            m = o.msg
            buf = m.pack(ENC)
            ho.update(bytes(buf))
            n_out += 1
            typ = m.get_type()
            if typ == "MISSION_REQUEST_INT":
                n, e = mission[m.seq]
                la, lo = ll(n, e)
                pending.append(frame(M.MAVLink_mission_item_int_message(
                    1, 1, m.seq, 6, 16, 0, 1, 0.0, 2.0, 0.0, nan, la, lo, 10.0, 0)))
            elif typ == "MISSION_ACK" and m.mission_type == 0 and m.type == 0:
                pending.append(cmd_long(300, 0, 0))
            elif typ == "STATUSTEXT":
                events.append(f"{t/1e6:7.2f} {m.text}")
            elif typ == "COMMAND_ACK":
                events.append(f"{t/1e6:7.2f} ACK {m.command} -> {m.result}")
    for e in events:
        print(e)
    st = sim.truth_state()
    print("final pos", [round(v, 3) for v in st.pos_ned_m], "crashed", sim.crashed)
    print("ticks", tick, "outs", n_out)
    print("state", hs.hexdigest())
    print("wire ", ho.hexdigest())


class _Adapter:
    def __init__(self, veh, link):
        self.veh, self.link = veh, link

    def control_tick(self):
        self.link.on_status(self.veh.tick())

    def __getattr__(self, name):
        return getattr(self.veh.sim, name)


def compose(seed):
    params = build_registry()
    params.set("MAV_SYS_ID", 1)
    veh = make_vehicle(SimConfig(seed=seed), params)
    v = MavlinkVehicle(veh.stack, params, 1, 1, veh.sim.af.mav_type)
    v.failure_hook = veh.sim.sensors.inject
    ns = types.SimpleNamespace(vehicle=v, stack=veh.stack, params=params)

    def service(t_us, wall, msgs):
        outs = []
        for m in msgs:
            outs += v.handle(m, t_us, wall, ("api", ("127.0.0.1", 14540)), "api")
        LinkService.update_liveness(ns, t_us, wall)
        outs += v.poll(t_us, wall)
        return outs

    def after(sim_):
        v.truth = veh.sim.ground_truth()
    return _Adapter(veh, v), service, after


def main(argv=None) -> int:
    """Run the scripted flight; ``argv``: [SEED [T_END_S]]."""
    argv = sys.argv[1:] if argv is None else argv
    seed = int(argv[0]) if argv else 1
    t_end = float(argv[1]) if len(argv) > 1 else 170.0
    run(compose, seed, t_end)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
