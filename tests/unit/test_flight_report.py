"""The flight report renders any PX4 ULog: the real PX4 v1.15.3 log in ../shared, and a log missing most
topics (written with pyulog from a subset of it), into a valid PNG of sensible size."""
from __future__ import annotations

import json
import os
import struct

import pytest

from autopilot.frames import ned_to_lla

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
PX4_LOG = os.path.join(ROOT, "..", "shared", "data", "px4_v1_15_3", "flow3_mission_rtl.ulg")
HOME = (47.397742, 8.545594, 488.0)

pytestmark = pytest.mark.skipif(not os.path.exists(PX4_LOG), reason="../shared/data/px4_v1_15_3 is absent")


def png_size(path: str) -> tuple[int, int]:
    with open(path, "rb") as f:
        head = f.read(33)
    assert head[:8] == b"\x89PNG\r\n\x1a\n" and head[12:16] == b"IHDR"
    return struct.unpack(">II", head[16:24])


def flow3_plan(path) -> str:
    """The flow-3 mission as QGroundControl saves it: 4 waypoints at 10 m, a DO_CHANGE_SPEED, RTL."""
    items = []
    for ne in ((20, 0), (20, 20), None, (0, 20), (5, 5)):
        if ne is None:
            items.append({"type": "SimpleItem", "command": 178, "frame": 2, "params": [1, 8, -1, 0, 0, 0, 0]})
            continue
        lat, lon, _ = ned_to_lla(ne[0], ne[1], 0.0, *HOME)
        items.append({"type": "SimpleItem", "command": 16, "frame": 3, "params": [0, 0, 0, None, lat, lon, 10]})
    items.append({"type": "SimpleItem", "command": 20, "frame": 2, "params": [0] * 7})
    plan = {"fileType": "Plan", "version": 1, "mission": {"version": 2, "items": items,
                                                          "plannedHomePosition": list(HOME)}}
    p = os.path.join(path, "flow3.plan")
    with open(p, "w") as f:
        json.dump(plan, f)
    return p


def test_px4_log_renders_with_the_plan(tmp_path):
    from gcs_scripts.flight_report import main
    out = tmp_path / "out"
    assert main([PX4_LOG, "--out", str(out), "--plan", flow3_plan(str(tmp_path))]) == 0
    png = out / "flow3_mission_rtl_report.png"
    assert png.exists() and png.stat().st_size > 200_000
    w, h = png_size(str(png))
    assert 1000 <= w <= 3000 and 1500 <= h <= 4000


def test_plan_path_in_the_estimate_frame(tmp_path):
    from gcs_scripts.report_data import load, local_origin, plan_path_ne
    origin = local_origin(load(PX4_LOG))
    assert origin is not None and abs(origin[0] - HOME[0]) < 1e-4
    n, e = plan_path_ne(flow3_plan(str(tmp_path)), origin)
    # home, 4 waypoints (the speed change has no position), RTL back home
    assert len(n) == 6 and abs(n[1] - 20) < 0.5 and abs(e[2] - 20) < 0.5 and abs(n[-1]) < 0.5


def test_mode_timeline_of_the_px4_log():
    from gcs_scripts.report_data import load, mode_spans
    names = [s[3] for s in mode_spans(load(PX4_LOG))]
    assert "Mission" in names and "Return" in names


def test_a_log_without_most_topics_still_renders(tmp_path):
    from pyulog import ULog

    from gcs_scripts.flight_report import render
    small = str(tmp_path / "small.ulg")
    ULog(PX4_LOG, ["vehicle_status", "vehicle_local_position"]).write_ulog(small)
    png = render(small, str(tmp_path))
    w, h = png_size(png)
    assert w >= 1000 and h >= 1500


def test_an_unreadable_log_is_one_error_line(tmp_path, capsys):
    from gcs_scripts.flight_report import main
    bad = tmp_path / "bad.ulg"
    bad.write_bytes(b"not a ulog at all")
    assert main([str(bad), "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("flight_report: ")
