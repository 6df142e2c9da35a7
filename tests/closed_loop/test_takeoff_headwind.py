"""The first leg after a takeoff in a headwind (issue 14, deliverable 2), closed loop on the EKF, judged on truth.

The maze rehearsal's first two items (takeoff to 3 m, the first waypoint 8.2 m east-north-east at 3.19 m, a
0.3 m acceptance radius), seed 10's draw (wind from 90 deg, gusts 0.7 m/s) with the wind raised from 4.7 to
5.5 m/s: the climb drifts the vehicle behind the first leg by more than its acceptance radius, so the takeoff
point is flown to first (PX4 "previous waypoint in front").  Before the fix the climb went through the takeoff
point's altitude at 1.8 m/s and the vehicle rose 1.7 m above the leg (1.89 m max cross-track).
"""
from __future__ import annotations

import dataclasses
import json

import numpy as np

from gcs_scripts.rehearsal import Conditions, mission_from_plan_file
from gcs_scripts.rehearsal.conditions import draw_run
from gcs_scripts.rehearsal.flight import fly_run
from gcs_scripts.rehearsal.record import Outcome

HOME_LLA = (47.39779596722211, 8.54567348099651, 488.0)
WP1 = (47.3978313, 8.5457691, 3.1873961061444023)


def _item(seq: int, command: int, params, frame: int = 6, alt=None) -> dict:
    return {"AMSLAltAboveTerrain": None, "Altitude": alt, "AltitudeMode": 1, "autoContinue": True,
            "command": command, "doJumpId": seq, "frame": frame, "type": "SimpleItem", "params": params}


def _plan(path) -> None:
    """Takeoff to 3 m, 4 m/s, the first waypoint (hold 0.5 s, acceptance 0.3 m), land there."""
    items = [_item(1, 22, [None, None, None, None, HOME_LLA[0], HOME_LLA[1], 3.0], alt=3.0),
             _item(2, 178, [1.0, 4.0, -1.0, 0.0, 0.0, 0.0, None], frame=2),
             _item(3, 16, [0.5, 0.3, 0.0, None, WP1[0], WP1[1], WP1[2]], alt=WP1[2]),
             _item(4, 21, [None, None, None, None, WP1[0], WP1[1], 0.0], alt=0.0)]
    plan = {"fileType": "Plan", "version": 1, "groundStation": "QGroundControl",
            "geoFence": {"version": 2, "circles": [], "polygons": []},
            "rallyPoints": {"version": 2, "points": []},
            "mission": {"version": 2, "firmwareType": 12, "vehicleType": 13, "cruiseSpeed": 5.0, "hoverSpeed": 5.0,
                        "globalPlanAltitudeMode": 1, "plannedHomePosition": list(HOME_LLA), "items": items}}
    path.write_text(json.dumps(plan))


def test_first_leg_after_a_takeoff_behind_it_in_a_headwind_stays_near_its_altitude(tmp_path):
    # Given the maze plan's takeoff and first waypoint, seed 10's conditions with a 5.5 m/s wind from 90 deg
    plan = tmp_path / "first_leg.plan"
    _plan(plan)
    mission = mission_from_plan_file(str(plan))
    spec = draw_run(10, Conditions(wind_m_s=(0.0, 5.0), gust_std_m_s=(0.0, 1.0)), mission.length_m)
    spec = dataclasses.replace(spec, wind_speed_m_s=5.5, time_limit_s=45.0)
    # When it is flown on the EKF (sensor noise, gusts)
    rec = fly_run(mission, spec)
    track = np.asarray(rec.track_enu, float)
    above_m = float(track[:, 2].max()) - WP1[2]
    print(f"[takeoff headwind] {rec.wind}: {rec.outcome.value}, max cross-track {rec.max_cross_track_m:.3f} m, "
          f"truth up to {above_m:.3f} m above the first leg's 3.19 m")
    # Then it completes, and the truth never rises more than 0.3 m above the leg (measured: never above it,
    # -0.01 m; max cross-track 0.69 m; 1.70 m above and 1.89 m cross-track before the fix)
    assert rec.outcome is Outcome.COMPLETED, rec.reason
    assert above_m < 0.3
    assert rec.max_cross_track_m < 1.4
