"""MAVLink FTP and log download end to end, with unmodified third-party clients: MAVSDK 4.1's ``log_files``
lists and downloads a ``.ulg`` byte-identical, MAVSDK's ``ftp`` lists ``/`` and downloads a file (burst and
plain reads), and a scripted MAVProxy session (if ``mavproxy.py`` is installed) lists a directory.

One ``python -m sitl --no-zenoh`` per test (instances 75..77), loopback only: ``--gcs-target`` and
``--api-target`` are ports of this test.
"""
from __future__ import annotations

import asyncio
import os
import shutil
import socket
import subprocess
import sys
import time

import pytest

from tests.e2e.test_ports import _need_instance, _udp_free, vehicle

pytestmark = pytest.mark.e2e


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _wait_bound(port, proc, log, timeout_s=60.0):
    end = time.monotonic() + timeout_s
    while _udp_free(port):
        assert proc.poll() is None, open(log).read()[-2000:]
        assert time.monotonic() < end, "vehicle never bound its ports"
        time.sleep(0.1)


@pytest.fixture
def log_dir(tmp_path):
    d = tmp_path / "logs"
    (d / "log" / "2024-05-01").mkdir(parents=True)
    (d / "log" / "2024-05-01" / "12_00_00.ulg").write_bytes(b"ULog\x01\x12\x35" + os.urandom(100_000))
    (d / "hello.bin").write_bytes(os.urandom(5000))
    return d


def _start(n, log_dir, tmp_path, gcs_sock):
    _need_instance(n)
    api = _free_udp_port()
    args = ("--instance", str(n), "--log-dir", str(log_dir), "--gcs-target", f"127.0.0.1:{gcs_sock.getsockname()[1]}",
            "--api-target", f"127.0.0.1:{api}")
    return api, vehicle(*args, log_path=str(tmp_path / "vehicle.log"))


@pytest.fixture
def gcs_sock():
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    yield s
    s.close()


async def _mavsdk_session(api_port, body):
    from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
    config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(config) as m:
        await m.add_any_connection(f"udpin://127.0.0.1:{api_port}")
        system = await m.first_autopilot(timeout_s=30.0)
        assert system is not None, "no autopilot on the API port"
        return await body(system)


def test_mavsdk_log_files_download_byte_identical(tmp_path, log_dir, gcs_sock):
    from mavsdk.asyncio.plugins.log_files import LogFilesAsync
    api, ctx = _start(75, log_dir, tmp_path, gcs_sock)
    original = (log_dir / "log" / "2024-05-01" / "12_00_00.ulg").read_bytes()
    out = tmp_path / "download.ulg"

    async def body(system):
        lf = LogFilesAsync(system)
        entries = await asyncio.wait_for(lf.get_entries(), 30)
        assert [(e.id, e.size_bytes) for e in entries] == [(0, len(original))]
        assert entries[0].date == "2024-05-01T12:00:00Z"
        async for _result, _progress in lf.download_log_file(entries[0], str(out)):
            pass

    with ctx as proc:
        _wait_bound(14580 + 75, proc, str(tmp_path / "vehicle.log"))
        asyncio.run(asyncio.wait_for(_mavsdk_session(api, body), 120))
    assert out.read_bytes() == original


def test_mavsdk_ftp_lists_root_and_downloads(tmp_path, log_dir, gcs_sock):
    from mavsdk.asyncio.plugins.ftp import FtpAsync
    api, ctx = _start(76, log_dir, tmp_path, gcs_sock)
    original = (log_dir / "hello.bin").read_bytes()
    listed = {}

    async def body(system):
        ftp = FtpAsync(system)
        data = await asyncio.wait_for(ftp.list_directory("/"), 30)
        listed["root"] = list(data.entries)
        for burst, sub in ((True, "burst"), (False, "plain")):
            (tmp_path / sub).mkdir()        # MAVSDK's burst download does not create the local folder
            async for _result, _progress in ftp.download("/hello.bin", str(tmp_path / sub), burst):
                pass
        listed["crc"] = await ftp.are_files_identical(str(log_dir / "hello.bin"), "/hello.bin")

    with ctx as proc:
        _wait_bound(14580 + 76, proc, str(tmp_path / "vehicle.log"))
        asyncio.run(asyncio.wait_for(_mavsdk_session(api, body), 120))
    names = " ".join(str(e) for e in listed["root"])
    assert "hello.bin" in names and "log" in names
    assert (tmp_path / "burst" / "hello.bin").read_bytes() == original
    assert (tmp_path / "plain" / "hello.bin").read_bytes() == original
    assert listed["crc"] is True


def test_mavproxy_lists_a_directory(tmp_path, log_dir):
    exe = shutil.which("mavproxy.py") or os.path.join(os.path.dirname(sys.executable), "mavproxy.py")
    if not os.path.exists(exe):
        pytest.skip("mavproxy.py not installed")
    n = 77
    _need_instance(n)
    port = _free_udp_port()       # MAVProxy listens here; the vehicle's GCS link sends here
    api = _free_udp_port()
    args = ("--instance", str(n), "--log-dir", str(log_dir), "--gcs-target", f"127.0.0.1:{port}",
            "--api-target", f"127.0.0.1:{api}")
    with vehicle(*args, log_path=str(tmp_path / "vehicle.log")) as proc:
        _wait_bound(18570 + n, proc, str(tmp_path / "vehicle.log"))
        cmd = [sys.executable, exe, f"--master=udpin:127.0.0.1:{port}", "--non-interactive", "--nowait",
               f"--state-basedir={tmp_path}", "--cmd=module load ftp; ftp list /log/2024-05-01"]
        try:
            r = subprocess.run(cmd, cwd=str(tmp_path), stdin=subprocess.DEVNULL, capture_output=True, text=True,
                               timeout=25)
            text = r.stdout + r.stderr
        except subprocess.TimeoutExpired as e:        # MAVProxy runs until stopped: read what it printed
            text = (e.stdout or b"").decode(errors="replace") + (e.stderr or b"").decode(errors="replace")
    assert "12_00_00.ulg" in text, text[-3000:]
