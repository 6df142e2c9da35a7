"""Split mode on every shipped airframe: ``python -m sitl --sim-only --airframe A`` (PX4-numbered rotors) flown by
``python -m autopilot --airframe A`` over TCP lockstep (``--speed 5``).

The simulator's rotor i is PX4's motor i+1 (``HIL_ACTUATOR_CONTROLS.controls[i]``), so the same pair of airframe
files would host PX4's own flight stack; here our flight stack flies it on its EKF.  Commanded over the API link
(pymavlink); judged on the simulator's ground truth (HIL_STATE_QUATERNION, requested with SET_MESSAGE_INTERVAL):
take off to 5 m, hold 5 sim-s.  Instances: the first of 140..149 this process claims
(``reserve_instance``: test_hitl's 115..119 and the other tests' ranges stay apart), loopback only.
"""
from __future__ import annotations

import math
import sys
import time

import pytest
from pymavlink.dialects.v20 import common as M

from autopilot.frames import lla_to_ned
from tests.e2e.vehicle_procs import Gcs, free_port, release_instance, reserve_instance, start, stop, text

pytestmark = pytest.mark.e2e
SPEED = 5.0
ALT_M = 5.0


@pytest.mark.parametrize("k,airframe", [(0, "hexa_x"), (1, "quad_x")] + [pytest.param(k, a, marks=pytest.mark.slow)
                                                                    for k, a in ((2, "octo_x"), (3, "hexa_x_notes"))])
def test_split_mode_flies_each_airframe(tmp_path, k, airframe):
    n = reserve_instance(140, 149)
    if n is None:
        pytest.skip("no free instance in 140..149")
    try:
        _fly(tmp_path, n, airframe)
    finally:
        release_instance(n)


def _fly(tmp_path, n: int, airframe: str) -> None:
    api, gcs = free_port(), free_port()
    sim = start([sys.executable, "-m", "sitl", "--sim-only", "--speed", f"{SPEED:g}", "--instance", str(n),
                 "--airframe", airframe, "--seed", "2", "--no-zenoh",
                 "--gcs-target", f"127.0.0.1:{gcs}", "--api-target", f"127.0.0.1:{api}"], tmp_path / "sim.log")
    ap = start([sys.executable, "-m", "autopilot", "--simulator", f"tcp:127.0.0.1:{4560 + n}", "--instance", str(n),
                "--airframe", airframe, "--gcs-target", f"127.0.0.1:{gcs}", "--api-target", f"127.0.0.1:{api}",
                "--param", f"MIS_TAKEOFF_ALT={ALT_M}"], tmp_path / "ap.log")
    truth = {}

    def on_msg(conn, msg):
        if msg.get_type() == "HIL_STATE_QUATERNION":
            lla = (msg.lat * 1e-7, msg.lon * 1e-7, msg.alt * 1e-3)
            truth.setdefault("origin", lla)
            ned = lla_to_ned(*lla, *truth["origin"])
            qw, qx, qy, qz = msg.attitude_quaternion
            tilt = math.degrees(math.acos(max(-1.0, min(1.0, 1.0 - 2.0 * (qx * qx + qy * qy)))))
            truth["now"] = (ned, tilt)
    try:
        g = Gcs(api, n + 1)
        g.m.message_hooks.append(on_msg)
        assert g.m.wait_heartbeat(timeout=30) is not None, text(tmp_path / "ap.log")[-2000:]
        assert g.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, 115, 20000) == M.MAV_RESULT_ACCEPTED
        # retry while reading: a ground station that sleeps between tries lets its UDP receive buffer fill with
        # the streams (faster at --speed 5 and on a faster stack), and the kernel drops the COMMAND_ACK
        assert g.until(lambda: g.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1.0) == M.MAV_RESULT_ACCEPTED, 30)
        assert g.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, *[float("nan")] * 4) == M.MAV_RESULT_ACCEPTED

        def pump(seconds):
            end = time.monotonic() + seconds
            while time.monotonic() < end:
                g.m.recv_match(blocking=True, timeout=0.05)
        end = time.monotonic() + 30
        while time.monotonic() < end and not ("now" in truth and abs(-truth["now"][0][2] - ALT_M) < 0.3):
            pump(0.1)
        assert "now" in truth and abs(-truth["now"][0][2] - ALT_M) < 0.3, f"{airframe}: no takeoff {truth}"
        pump(3.0 / SPEED * 2)                                  # settle
        (n0, e0, _), _ = truth["now"]
        alts, drift, tilt = [], 0.0, 0.0
        end = time.monotonic() + 5.0 / SPEED * 2
        while time.monotonic() < end:
            pump(0.05)
            (nn, ee, dd), tl = truth["now"]
            alts.append(-dd)
            drift = max(drift, math.hypot(nn - n0, ee - e0))
            tilt = max(tilt, tl)
    finally:
        rc_ap, rc_sim = stop(ap), stop(sim)
    print(f"\n{airframe} split mode: hold {min(alts):.2f}..{max(alts):.2f} m, drift {drift:.2f} m, "
          f"max tilt {tilt:.1f} deg")
    assert ALT_M - 0.4 <= min(alts) and max(alts) <= ALT_M + 0.4
    assert drift < 1.0 and tilt < 10.0
    assert "crash" not in text(tmp_path / "sim.log").lower()
    assert rc_ap == 0 and rc_sim == 0
