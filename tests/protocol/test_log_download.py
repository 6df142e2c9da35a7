"""Log download (sans-I/O LogServer over the UlogDirectory store, fake clock): list with ids 0..N-1 sorted
by the time in the name, empty directory answers num_logs 0, byte-identical data, ranges, end, erase."""
from __future__ import annotations

import calendar
import os

import pytest

from autopilot.mavlink.log_protocol import LOG_DATA_LEN, LogServer
from autopilot.shell.log_store import UlogDirectory, time_from_name
from tests.protocol.mav_helpers import PEER, Peer, roundtrip, types


@pytest.fixture
def logdir(tmp_path):
    d = tmp_path / "log"
    (d / "2024-05-02").mkdir(parents=True)
    (d / "2024-05-01").mkdir(parents=True)
    (d / "2024-05-02" / "08_00_00.ulg").write_bytes(os.urandom(1000))
    (d / "2024-05-01" / "23_59_59.ulg").write_bytes(os.urandom(90 * 3))
    (d / "2024-05-02" / "07_30_00.ulg").write_bytes(os.urandom(5))
    (d / "2024-05-02" / "notes.txt").write_text("not a log")
    return d


@pytest.fixture
def srv(logdir):
    return LogServer(UlogDirectory(str(logdir)), 1, 1, entries_per_call=2, data_packets_per_call=4)


gcs = Peer()


def run(srv, msg, armed=False):
    outs = srv.handle(msg, 0.0, PEER, armed=armed)
    while True:
        more = srv.poll(0.0)
        if not more:
            break
        outs += more
    assert all(o.peer == PEER for o in outs)
    return [roundtrip(o.msg) for o in outs]


def ts(day, hms):
    return calendar.timegm(tuple(map(int, day.split("-") + hms.split("_"))) + (0, 0, 0))


def test_time_from_name():
    assert time_from_name("2024-05-02/08_00_00.ulg") == ts("2024-05-02", "08_00_00")
    assert time_from_name("log001.ulg") is None and time_from_name("x/08_00_00.ulg") is None


def test_list_sorted_by_time_ids_from_zero(srv, logdir):
    es = run(srv, gcs.msg("log_request_list", 1, 1, 0, 0xFFFF))
    assert types_of(es) == ["LOG_ENTRY"] * 3
    assert [e.id for e in es] == [0, 1, 2] and {e.num_logs for e in es} == {3} and {e.last_log_num for e in es} == {2}
    assert [e.size for e in es] == [270, 5, 1000]
    assert [e.time_utc for e in es] == [ts("2024-05-01", "23_59_59"), ts("2024-05-02", "07_30_00"),
                                        ts("2024-05-02", "08_00_00")]


def types_of(msgs):
    return [m.get_type() for m in msgs]


def test_list_range_clamped(srv):
    es = run(srv, gcs.msg("log_request_list", 1, 1, 1, 1))
    assert [(e.id, e.last_log_num) for e in es] == [(1, 1)]
    es = run(srv, gcs.msg("log_request_list", 1, 1, 2, 50))
    assert [(e.id, e.num_logs, e.last_log_num) for e in es] == [(2, 3, 2)]


def test_empty_log_directory_answers_zero_logs(tmp_path):
    for store in (UlogDirectory(str(tmp_path / "missing")), None):
        es = run(LogServer(store, 1, 1), gcs.msg("log_request_list", 1, 1, 0, 0xFFFF))
        assert [(e.id, e.num_logs, e.last_log_num, e.size) for e in es] == [(0, 0, 0, 0)]


def download(srv, log_id, size, chunk=LOG_DATA_LEN * 7):
    got = bytearray()
    while len(got) < size:
        ds = run(srv, gcs.msg("log_request_data", 1, 1, log_id, len(got), chunk))
        assert ds and all(d.id == log_id for d in ds)
        for d in ds:
            assert d.ofs == len(got)
            got += bytes(d.data[:d.count])
    return bytes(got)


def test_download_is_byte_identical(srv, logdir):
    run(srv, gcs.msg("log_request_list", 1, 1, 0, 0xFFFF))
    for i, name in enumerate(["2024-05-01/23_59_59.ulg", "2024-05-02/07_30_00.ulg", "2024-05-02/08_00_00.ulg"]):
        data = (logdir / name).read_bytes()
        assert download(srv, i, len(data)) == data


def test_data_counts_and_past_end(srv):
    run(srv, gcs.msg("log_request_list", 1, 1, 0, 0xFFFF))
    ds = run(srv, gcs.msg("log_request_data", 1, 1, 0, 0, 0xFFFFFFFF))
    assert [d.count for d in ds] == [90, 90, 90]
    ds = run(srv, gcs.msg("log_request_data", 1, 1, 0, 270, 90))
    assert [(d.ofs, d.count) for d in ds] == [(270, 0)]
    ds = run(srv, gcs.msg("log_request_data", 1, 1, 2, 100, 10))
    assert [(d.ofs, d.count) for d in ds] == [(100, 10)]
    assert run(srv, gcs.msg("log_request_data", 1, 1, 7, 0, 90)) == []      # unknown id: ignored


def test_data_stops_a_listing_and_end_stops_data(srv):
    run(srv, gcs.msg("log_request_list", 1, 1, 0, 0xFFFF))
    first = srv.handle(gcs.msg("log_request_list", 1, 1, 0, 0xFFFF), 0.0, PEER)
    assert len(first) == 2
    ds = srv.handle(gcs.msg("log_request_data", 1, 1, 2, 0, 1000), 0.0, PEER)
    assert types(ds) == ["LOG_DATA"] * 4
    assert srv.handle(gcs.msg("log_request_end", 1, 1), 0.0, PEER) == []
    assert srv.poll(0.0) == []


def test_erase_deletes_logs_but_not_while_armed(srv, logdir):
    run(srv, gcs.msg("log_erase", 1, 1), armed=True)
    assert [e.text for e in srv.take_events()] == ["Log erase refused while armed"]
    assert len(list(logdir.rglob("*.ulg"))) == 3
    run(srv, gcs.msg("log_erase", 1, 1))
    assert list(logdir.rglob("*.ulg")) == [] and (logdir / "2024-05-02" / "notes.txt").exists()
    es = run(srv, gcs.msg("log_request_list", 1, 1, 0, 0xFFFF))
    assert [(e.id, e.num_logs) for e in es] == [(0, 0)]


def test_foreign_target_ignored(srv):
    assert srv.handle(gcs.msg("log_request_list", 9, 1, 0, 0xFFFF), 0.0, PEER) == []


def test_links_out_of_the_log_dir_are_not_listed(srv, logdir, tmp_path):
    (tmp_path / "secret.ulg").write_bytes(b"s")
    os.symlink(tmp_path / "secret.ulg", logdir / "2024-05-02" / "09_00_00.ulg")
    es = run(srv, gcs.msg("log_request_list", 1, 1, 0, 0xFFFF))
    assert len(es) == 3


def test_vehicle_routes_log_and_ftp():
    from autopilot.mavlink.vehicle_link import MavlinkVehicle
    from autopilot.param_table import build_registry
    import types as pytypes
    stack = pytypes.SimpleNamespace(status=pytypes.SimpleNamespace(armed=False))
    v = MavlinkVehicle(stack, build_registry(), 1, 1)
    outs = v.handle(gcs.msg("log_request_list", 1, 1, 0, 0xFFFF), 0, 0.0, PEER, "api")
    assert types(outs) == ["LOG_ENTRY"] and outs[0].msg.num_logs == 0
    from autopilot.mavlink.ftp_payload import Payload, FtpOpcode
    p = Payload(opcode=FtpOpcode.OPEN_FILE_RO, size=17, data=b"@PARAM/param.pck\0").encode()
    (o,) = v.handle(gcs.msg("file_transfer_protocol", 0, 1, 1, p), 0, 0.0, PEER, "api")
    r = Payload.decode(o.msg.payload)
    assert (r.opcode, r.data[0]) == (FtpOpcode.NAK, 10)
