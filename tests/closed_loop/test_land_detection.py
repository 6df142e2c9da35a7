"""Land detection after touchdown, in process, on the EKF with sensor noise, judged on ground truth.

PX4 v1.15's multicopter land detector goes through ground contact, maybe landed and landed, each a third of
``LNDMC_TRIG_TIME`` (1 s); on ground contact its position controller cuts the thrust to ``MPC_THR_MIN``, which
the maybe-landed stage needs (docs: ``autopilot/modes/land_detector.py``).  ``../shared/design/anchors.md`` sets
the goal "land detection <= ~1 s after touchdown"; the PX4 v1.15.3 reference ULog of flow 3 shows the three
stages 0.336 s apart.  Touchdown here is the simulator's ground contact (``sim.on_ground``, the truth).

Measured (2 vCPU AMD EPYC, seeds 3, 5, 7 from 10 m): touchdown -> landed 1.04-1.05 s (the single 0.9 s timer that
needed low thrust before it started: 1.4-1.9 s).  Limits: no earlier than the three stages allow after touchdown
(1 s less a tick) and at most 1.3 s (PX4's reference flight: about 1.27 s from the end of its descent).
"""
from __future__ import annotations

import pytest

from autopilot.logging.ulog_topics_system import vehicle_land_detected_record
from autopilot.stack_io import Land
from sitl.lockstep import SimConfig
from tests.closed_loop.test_flight import takeoff_and_settle

#: each stage's time (LNDMC_TRIG_TIME / 3) on the commander's 8 ms pass grid, plus the pass on which it reads the
#: previous stage: 0.336-0.344 s apart (PX4's reference ULog: 0.336 s)
STAGE_GAP_S = (0.33, 0.36)
LANDED_AFTER_TOUCHDOWN_MIN_S = 0.99
LANDED_AFTER_TOUCHDOWN_MAX_S = 1.3
COM_DISARM_LAND_S = 2.0


@pytest.mark.parametrize("seed", [3, 5, 7])
def test_landed_about_one_second_after_touchdown(seed):
    veh = takeoff_and_settle(SimConfig(seed=seed, sensor_preset="px4_gazebo"), settle_s=2.0)
    sim = veh.sim
    assert veh.command(Land()).result == 0
    t_land_cmd = sim.t_us
    t_touch = t_landed = t_disarmed = t_contact = t_maybe = None
    texts = []
    while sim.t_us - t_land_cmd < 40e6 and t_disarmed is None:
        st = veh.tick()
        texts.extend(e.text for e in st.events)
        if t_touch is None and sim.on_ground:
            t_touch = sim.t_us
        if t_touch is not None:
            assert sim.on_ground, "bounced off the ground after touchdown"
        if t_contact is None and st.ground_contact:
            t_contact = sim.t_us
            rec = vehicle_land_detected_record(st)        # what the ULog's vehicle_land_detected carries
            assert rec["ground_contact"] and not rec["maybe_landed"] and not rec["landed"]
        if t_maybe is None and st.maybe_landed:
            t_maybe = sim.t_us
            assert st.ground_contact and not st.landed
        if t_landed is None and st.landed:
            t_landed = sim.t_us
            assert st.ground_contact and st.maybe_landed
        if t_landed is not None and not st.armed:
            t_disarmed = sim.t_us
    assert t_touch is not None and t_landed is not None and t_disarmed is not None
    after = (t_landed - t_touch) / 1e6
    print(f"\n[land seed {seed}] land command -> touchdown {(t_touch - t_land_cmd) / 1e6:.2f} s, touchdown -> "
          f"landed {after:.3f} s, landed -> disarmed {(t_disarmed - t_landed) / 1e6:.2f} s")
    assert not sim.crashed, sim.crash_reason
    assert t_touch <= t_contact < t_maybe < t_landed
    print(f"[land seed {seed}] stages: touchdown -> ground contact {(t_contact - t_touch) / 1e6:.3f} s, -> maybe landed "
          f"{(t_maybe - t_contact) / 1e6:.3f} s, -> landed {(t_landed - t_maybe) / 1e6:.3f} s")
    for gap_us in (t_maybe - t_contact, t_landed - t_maybe):
        assert STAGE_GAP_S[0] <= gap_us / 1e6 <= STAGE_GAP_S[1]
    assert LANDED_AFTER_TOUCHDOWN_MIN_S <= after <= LANDED_AFTER_TOUCHDOWN_MAX_S
    assert abs((t_disarmed - t_landed) / 1e6 - COM_DISARM_LAND_S) <= 0.02
    assert "Landing detected" in texts
