"""ULog logging (issue 13 item 1-2): the streaming writer read back by pyulog, PX4's topics and formats
(compared with a real PX4 v1.15.3 log), parameters, info and logged messages, SDLOG_MODE sessions.

One in-process flight (lockstep, no sockets) is logged once for the module: 12 s on the ground, takeoff,
hold, a parameter change, sticks, land, 15 s on the ground.
"""
from __future__ import annotations

import io
import math
import os
from contextlib import redirect_stdout

import numpy as np
import pytest
from pyulog import ULog
from pyulog.info import show_info
from pyulog.ulog2csv import convert_ulog2csv

from autopilot.logging.params import LogAction, LogMode, LogSession
from autopilot.logging.px4_formats import FORMATS
from autopilot.logging.ulog_recorder import DEFAULT_INTERVAL_MS, TOPICS
from autopilot.param_table import build_registry
from autopilot.shell.flight_logger import FlightLogger
from autopilot.shell.ulog_writer import TopicPacker, UlogWriter, ulog_path
from autopilot.stack_io import Arm, Land, ManualControl, Takeoff
from sitl.lockstep import SimConfig
from sitl.vehicle import make_vehicle

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
REFERENCE = os.path.join(ROOT, "..", "shared", "data", "px4_v1_15_3", "flow3_mission_rtl.ulg")
WALL_UNIX_S = 1_800_000_000.0          # 2027-01-15 08:00:00 UTC


def _fly(log_dir, mode=0, armings=1, profile=1):
    """Fly ``armings`` takeoff/land cycles with a logger; returns (logger, params, vehicle)."""
    params = build_registry({"SDLOG_MODE": mode, "SDLOG_PROFILE": profile}, with_logger=True)
    v = make_vehicle(SimConfig(seed=1), params)
    clock = iter(WALL_UNIX_S + 60.0 * i for i in range(100))
    logger = FlightLogger(str(log_dir), params, (13, 1, 1), truth_origin_lla=v.sim.cfg.home_lla,
                          wall_clock=lambda: next(clock))
    logger.boot(v.t_us)

    def cb(st):
        logger.step(st, v.sim.truth_state)
    v.run_for(12.0, cb)
    for k in range(armings):
        v.command(Takeoff())
        v.command(Arm())
        v.run_for(14.0, cb)
        if k == 0:
            params.set("MPC_XY_P", 0.9)
            v.stack.set_manual(ManualControl(v.t_us, 0.1, -0.2, 0.5, 0.3))
            logger.text(4, "simulator: wind gust")
        v.run_for(2.0, cb)
        v.command(Land())
        v.run_for(20.0, cb)
    logger.close()
    return logger, params, v


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    logger, params, v = _fly(tmp_path_factory.mktemp("ulog"))
    assert len(logger.paths) == 1
    return logger.paths[0], ULog(logger.paths[0]), params


def _fields(fmt):
    """(type, array size, name) of a format string, trailing padding included."""
    out = []
    for f in filter(None, fmt.split(";")):
        typ, name = f.split(" ")
        n = 0
        if "[" in typ:
            typ, n = typ[:-1].split("[")
        out.append((typ, int(n), name))
    return out


# ------------------------------------------------------------------ the file
def test_pyulog_reads_every_topic_without_corruption(flight):
    # Given the logged flight, When pyulog reads it, Then no corruption, and every topic has data
    path, u, _ = flight
    assert not u.has_data_appended and not u.file_corruption
    assert {d.name for d in u.data_list} == set(TOPICS)
    assert all(d.multi_id == 0 for d in u.data_list)


def test_path_is_px4_layout(flight):
    # Then the file is DIR/log/YYYY-MM-DD/HH_MM_SS.ulg in UTC
    path = flight[0]
    assert path.replace(os.sep, "/").endswith("/log/2027-01-15/08_00_00.ulg")


def test_formats_are_px4s(flight):
    # Then each topic's format is the PX4 v1.15 one, field by field
    u = flight[1]
    for name in TOPICS:
        got = [tuple(f) for f in u.message_formats[name].fields]
        assert got == _fields(FORMATS[name]), name


def test_formats_match_the_reference_px4_log():
    # Given PX4 v1.15.3's own log of a flight in this simulator, Then the topic formats are the same
    if not os.path.exists(REFERENCE):
        pytest.skip("reference PX4 ULog not present")
    ref = ULog(REFERENCE, ["vehicle_status"])
    for name in TOPICS:
        fields = [tuple(f) for f in ref.message_formats[name].fields]
        assert fields == _fields(FORMATS[name]), name
    # and the topics logged by PX4 in that flight are logged here under the same names
    ref_all = ULog(REFERENCE)
    logged = {d.name for d in ref_all.data_list}
    assert set(TOPICS) - {"manual_control_setpoint"} <= logged


def test_topic_rates_follow_px4_logger_intervals(flight):
    # Then each scheduled topic comes at (about) its PX4 interval; sensor_combined every tick (250 Hz)
    u = flight[1]
    for name, iv_ms in DEFAULT_INTERVAL_MS.items():
        ts = u.get_dataset(name).data["timestamp"]
        if name in ("sensor_gps", "vehicle_status", "vehicle_land_detected", "manual_control_setpoint") or len(ts) < 5:
            continue
        dt_ms = np.median(np.diff(ts)) / 1000.0
        want = max(iv_ms, 4)
        if name == "vehicle_gps_position":
            want = 200            # the GNSS runs at 5 Hz: every fix is logged
        assert want * 0.9 <= dt_ms <= want * 1.25, (name, dt_ms)


def test_values_are_the_flight(flight):
    # Then the estimate, setpoints, truth and motors are the flight's: climbed, armed, the truth near the estimate
    u = flight[1]
    lp = u.get_dataset("vehicle_local_position").data
    gt = u.get_dataset("vehicle_local_position_groundtruth").data
    assert lp["z"].min() < -2.0 and lp["xy_valid"].any()
    i = np.searchsorted(gt["timestamp"], lp["timestamp"][len(lp["z"]) // 2])
    assert abs(gt["z"][i] - lp["z"][len(lp["z"]) // 2]) < 1.0
    q = u.get_dataset("vehicle_attitude").data
    norm = np.sqrt(sum(q[f"q[{k}]"] ** 2 for k in range(4)))
    assert np.allclose(norm, 1.0, atol=1e-5)
    st = u.get_dataset("vehicle_status").data
    assert set(st["arming_state"]) == {1, 2} and st["system_type"][0] == 13
    am = u.get_dataset("actuator_motors").data
    assert am["control[0]"].max() > 0.2 and np.isnan(am["control[6]"]).all()
    gp = u.get_dataset("vehicle_global_position").data
    assert abs(gp["lat"][0] - 47.397742) < 1e-3 and abs(gp["alt"][0] - 488.0) < 3.0
    gps = u.get_dataset("vehicle_gps_position").data
    assert gps["fix_type"][-1] >= 3 and gps["time_utc_usec"][0] > 1_700_000_000 * 10 ** 6
    sc = u.get_dataset("sensor_combined").data
    assert abs(np.median(sc["accelerometer_m_s2[2]"]) + 9.8) < 0.5 and sc["gyro_integral_dt"][-1] == 4000
    man = u.get_dataset("manual_control_setpoint").data
    assert man["throttle"][0] == pytest.approx(0.0) and man["roll"][0] == pytest.approx(-0.2)


def test_estimator_innovations_and_test_ratios(flight):
    # Then estimator_status has the test ratios and the innovation topics have GNSS/baro/heading values
    u = flight[1]
    es = u.get_dataset("estimator_status").data
    assert np.nanmax(es["vel_test_ratio"]) > 0 and np.nanmax(es["pos_horiz_accuracy"]) > 0
    assert (es["solution_status_flags"][-1] & 1) == 1
    inn = u.get_dataset("estimator_innovations").data
    var = u.get_dataset("estimator_innovation_variances").data
    rat = u.get_dataset("estimator_innovation_test_ratios").data
    for f in ("gps_hvel[0]", "gps_vvel", "gps_hpos[1]", "baro_vpos", "heading"):
        assert np.isfinite(inn[f][-1]) and var[f][-1] > 0 and 0 <= rat[f][-1] < 5, f
    assert np.nanmax(np.abs(inn["gps_hpos[0]"])) < 5.0


def test_parameters_info_and_messages(flight):
    # Then all registry parameters are in the log with their values and defaults, the change is logged,
    # the info messages are PX4's, and every STATUSTEXT is a logged message
    _, u, params = flight
    assert set(u.initial_parameters) == set(params.names)
    assert u.initial_parameters["SDLOG_MODE"] == 0 and isinstance(u.initial_parameters["SDLOG_MODE"], int)
    assert u.initial_parameters["MPC_XY_P"] != pytest.approx(0.9)
    assert [(n, round(v, 3)) for _, n, v in u.changed_parameters] == [("MPC_XY_P", 0.9)]
    for key in ("sys_name", "ver_sw", "ver_sw_release", "ver_hw", "sys_os_name", "sys_toolchain",
                "time_ref_utc", "sys_uuid", "ver_data_format"):
        assert key in u.msg_info_dict, key
    assert u.msg_info_dict["time_ref_utc"] == 0 and u.msg_info_dict["sys_uuid"]
    texts = [m.message for m in u.logged_messages]
    for t in ("Armed", "Takeoff detected", "simulator: wind gust", "Landing detected"):
        assert any(t in x for x in texts), t
    assert {m.log_level_str() for m in u.logged_messages} >= {"INFO", "WARNING"}


def test_ulog_info_and_ulog2csv_run(flight, tmp_path):
    # When pyulog's ulog_info and ulog2csv run on the log, Then they print / write every topic
    path, u, _ = flight
    out = io.StringIO()
    with redirect_stdout(out):
        show_info(u, True)
    assert "vehicle_local_position" in out.getvalue() and "sys_name" in out.getvalue()
    convert_ulog2csv(path, None, str(tmp_path), ",", None, None)
    csvs = {f for f in os.listdir(tmp_path) if f.endswith(".csv")}
    assert {f"{os.path.basename(path)[:-4]}_{t}_0.csv" for t in TOPICS} <= csvs


# ------------------------------------------------------------------ writer pieces
def test_writer_streams_as_it_goes(tmp_path):
    # Given a writer, When data is written and flushed, Then the file already holds it (no whole-file buffer)
    w = UlogWriter(str(tmp_path / "a.ulg"), 1000)
    w.format("battery_status", FORMATS["battery_status"])
    w.add_logged(0, "battery_status")
    p = TopicPacker(0, FORMATS["battery_status"])
    for k in range(2000):
        w.data(p.pack({"timestamp": 1000 + k, "voltage_v": 16.0, "cell_count": 4, "connected": True}))
    w.flush()
    assert os.path.getsize(tmp_path / "a.ulg") == w.bytes_written > 2000 * 160
    w.close()
    d = ULog(str(tmp_path / "a.ulg")).get_dataset("battery_status").data
    assert len(d["timestamp"]) == 2000 and d["cell_count"][0] == 4 and d["voltage_v"][0] == 16.0


def test_packer_rejects_unknown_fields():
    # Given a record naming a field the topic does not have, Then packing fails loudly
    with pytest.raises(KeyError):
        TopicPacker(0, FORMATS["vehicle_attitude"]).pack({"timestamp": 0, "qq": (1, 0, 0, 0)})


def test_ulog_path_is_unique(tmp_path):
    # Given a log already started in this second, Then the next one gets a suffix
    a = ulog_path(str(tmp_path), WALL_UNIX_S)
    open(a, "wb").close()
    b = ulog_path(str(tmp_path), WALL_UNIX_S)
    assert b.endswith("08_00_00_1.ulg") and a != b


# ------------------------------------------------------------------ SDLOG_MODE
@pytest.mark.parametrize("mode, boot, seq", [
    # arming sequence 1,0,1,0 -> actions at each step
    (LogMode.ARM_TO_DISARM, LogAction.NONE, [LogAction.START, LogAction.STOP, LogAction.START, LogAction.STOP]),
    (LogMode.BOOT_TO_DISARM, LogAction.START, [LogAction.NONE, LogAction.STOP, LogAction.START, LogAction.STOP]),
    (LogMode.BOOT_TO_SHUTDOWN, LogAction.START, [LogAction.NONE] * 4),
    (LogMode.DISABLED, LogAction.NONE, [LogAction.NONE] * 4),
])
def test_log_session_modes(mode, boot, seq):
    # Given SDLOG_MODE, When the vehicle boots, arms, disarms, arms, disarms, Then logs open and close as PX4's
    s = LogSession(mode)
    assert s.boot() is boot
    assert [s.update(a) for a in (True, False, True, False)] == seq
    assert s.update(False) is LogAction.NONE
    assert s.shutdown() is (LogAction.STOP if mode == LogMode.BOOT_TO_SHUTDOWN else LogAction.NONE)


@pytest.mark.parametrize("mode, files", [(0, 2), pytest.param(1, 2, marks=pytest.mark.slow), (2, 1),
                                         pytest.param(-1, 0, marks=pytest.mark.slow)])
def test_one_log_per_arming(tmp_path, mode, files):
    # Given two takeoff/land cycles, Then SDLOG_MODE 0 and 1 write two logs, 2 one, -1 none
    logger, _, _ = _fly(tmp_path, mode=mode, armings=2)
    assert len(logger.paths) == files
    for p in logger.paths:
        u = ULog(p)
        st = u.get_dataset("vehicle_status").data
        assert 2 in set(st["arming_state"])
        if mode == 0:
            assert st["arming_state"][0] == 2 and st["arming_state"][-1] == 1


def test_logger_params_only_with_a_log_dir():
    # The SDLOG_* parameters are in the registry only when the vehicle logs (PX4: with its logger module)
    assert "SDLOG_MODE" not in build_registry()
    reg = build_registry(with_logger=True)
    assert reg["SDLOG_MODE"] == 0 and reg["SDLOG_PROFILE"] == 1 and reg.definition("SDLOG_MODE").type == "INT32"
    assert math.isfinite(reg["SDLOG_UTC_OFFSET"])
