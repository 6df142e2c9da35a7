"""MAVLink FTP server (sans-I/O) over the SandboxFS port, fake clock: every opcode, sandbox refusals
(``..``, absolute paths, symlinks out of the root) with the right NAK, session bound and timeout, burst
read completeness, CRC32 (PX4's, checked against zlib and a bitwise reference), duplicate requests, virtual mounts, the @PARAM fallback."""
from __future__ import annotations

import os
import struct
import zlib

import pytest

from autopilot.mavlink.ftp_payload import MAX_DATA, FtpError as E, FtpOpcode as Op, Payload
from autopilot.mavlink.ftp_server import FtpServer
from autopilot.shell.ftp_files import SandboxFS
from tests.protocol.mav_helpers import PEER, Peer, roundtrip


@pytest.fixture
def root(tmp_path):
    r = tmp_path / "root"
    r.mkdir()
    (r / "log").mkdir()
    (r / "hello.txt").write_bytes(b"hello world")
    return r


@pytest.fixture
def srv(root):
    return FtpServer(SandboxFS(str(root)), 1, 1)


class Client:
    """A ground station: numbered requests, replies decoded from the wire."""

    def __init__(self, srv, peer=PEER):
        self.srv, self.peer, self.gcs, self.seq, self.now = srv, peer, Peer(), 0, 0.0

    def raw(self, opcode, data=b"", session=0, offset=0, size=None, seq=None):
        p = Payload(seq=self.seq if seq is None else seq, session=session, opcode=opcode,
                    size=len(data) if size is None else size, offset=offset, data=data)
        self.seq += 1
        return self.gcs.msg("file_transfer_protocol", 0, 1, 1, p.encode())

    def send(self, opcode, data=b"", **kw):
        outs = self.srv.handle(self.raw(opcode, data, **kw), self.now, self.peer)
        assert all(o.peer == self.peer for o in outs)
        return [Payload.decode(roundtrip(o.msg).payload) for o in outs]

    def one(self, opcode, data=b"", **kw):
        (r,) = self.send(opcode, data, **kw)
        assert r.req_opcode == opcode
        return r

    def path(self, opcode, path, **kw):
        return self.one(opcode, path.encode() + b"\0", **kw)


def px4_crc32(data: bytes) -> int:
    """PX4's ``crc32part(data, len, 0)`` (NuttX), bit by bit: reflected 0xEDB88320, no inversions."""
    crc = 0
    for b in data:
        crc ^= b
        for _ in range(8):
            crc = (crc >> 1) ^ (0xEDB88320 if crc & 1 else 0)
    return crc


def test_px4_crc32_is_zlib_without_inversions():
    data = os.urandom(1000)
    assert px4_crc32(data) == zlib.crc32(data, 0xFFFFFFFF) ^ 0xFFFFFFFF


def nak(r):
    assert r.opcode == Op.NAK, r
    return E(r.data[0])


def listing(c, path):
    names, off = [], 0
    while True:
        r = c.path(Op.LIST_DIRECTORY, path, offset=off)
        if r.opcode == Op.NAK:
            assert nak(r) == E.EOF
            return names
        items = r.data[:r.size].split(b"\0")[:-1]
        names += [i.decode() for i in items]
        off += len(items)


@pytest.fixture
def c(srv):
    return Client(srv)


def test_reply_mirrors_seq_and_is_addressed_to_the_sender(c):
    r = c.one(Op.NONE, seq=41)
    assert (r.opcode, r.seq) == (Op.ACK, 42)
    out = c.srv.handle(c.raw(Op.NONE), 0.0, PEER)[0].msg
    assert (out.target_system, out.target_component) == (245, 190)


def test_list_root_then_eof(c, root):
    (root / "log" / "a.ulg").write_bytes(b"x" * 5)
    assert listing(c, "/") == ["Dlog", "Fhello.txt\t11"]
    assert listing(c, "/log") == ["Fa.ulg\t5"]
    assert nak(c.path(Op.LIST_DIRECTORY, "/", offset=2)) == E.EOF


def test_empty_dir_is_eof_and_missing_dir_not_found(c, root):
    (root / "empty").mkdir()
    assert nak(c.path(Op.LIST_DIRECTORY, "/empty")) == E.EOF
    assert nak(c.path(Op.LIST_DIRECTORY, "/nope")) == E.FILE_NOT_FOUND


def test_long_listing_is_paged(c, root):
    for i in range(40):
        (root / "log" / f"file_{i:03d}_with_a_long_name.ulg").write_bytes(b"")
    names = listing(c, "/log")
    assert len(names) == 40 and len(set(names)) == 40


def test_open_read_terminate(c):
    r = c.path(Op.OPEN_FILE_RO, "/hello.txt")
    assert r.opcode == Op.ACK and r.size == 4 and struct.unpack("<I", r.data[:4])[0] == 11
    r = c.one(Op.READ_FILE, session=r.session, offset=6, size=MAX_DATA)
    assert r.data[:r.size] == b"world" and r.offset == 6
    assert nak(c.one(Op.READ_FILE, session=0, offset=11)) == E.EOF
    assert c.one(Op.TERMINATE_SESSION, session=0).opcode == Op.ACK
    assert nak(c.one(Op.READ_FILE, session=0)) == E.INVALID_SESSION
    assert nak(c.one(Op.TERMINATE_SESSION, session=0)) == E.INVALID_SESSION


def test_session_bound_and_reset(c, srv):
    assert [c.path(Op.OPEN_FILE_RO, "/hello.txt").session for _ in range(srv.max_sessions)] == [0, 1]
    assert nak(c.path(Op.OPEN_FILE_RO, "/hello.txt")) == E.NO_SESSIONS_AVAILABLE
    assert c.one(Op.RESET_SESSIONS).opcode == Op.ACK
    assert not srv.sessions
    assert c.path(Op.OPEN_FILE_RO, "/hello.txt").opcode == Op.ACK


def test_idle_session_closed_after_timeout(c, srv):
    c.path(Op.OPEN_FILE_RO, "/hello.txt")
    srv.poll(9.0)
    assert srv.sessions
    srv.poll(10.5)
    assert not srv.sessions


def test_create_write_crc_truncate(c, root):
    data = bytes(range(256)) * 3
    r = c.path(Op.CREATE_FILE, "/up.bin")
    assert r.opcode == Op.ACK
    for off in range(0, len(data), MAX_DATA):
        w = c.one(Op.WRITE_FILE, data[off:off + MAX_DATA], session=r.session, offset=off)
        assert w.opcode == Op.ACK and struct.unpack("<I", w.data[:4])[0] == len(data[off:off + MAX_DATA])
    c.one(Op.TERMINATE_SESSION, session=r.session)
    assert (root / "up.bin").read_bytes() == data
    crc = c.path(Op.CALC_FILE_CRC32, "/up.bin")
    assert struct.unpack("<I", crc.data[:4])[0] == px4_crc32(data) == zlib.crc32(data, 0xFFFFFFFF) ^ 0xFFFFFFFF
    assert c.path(Op.TRUNCATE_FILE, "/up.bin", offset=10).opcode == Op.ACK
    assert (root / "up.bin").read_bytes() == data[:10]
    # OpenFileWO keeps the content, CreateFile truncates
    r = c.path(Op.OPEN_FILE_WO, "/up.bin")
    assert struct.unpack("<I", r.data[:4])[0] == 10
    c.one(Op.WRITE_FILE, b"AB", session=r.session, offset=0)
    c.one(Op.TERMINATE_SESSION, session=r.session)
    assert (root / "up.bin").read_bytes() == b"AB" + data[2:10]
    assert nak(c.one(Op.WRITE_FILE, b"x", session=r.session)) == E.INVALID_SESSION


def test_write_to_read_session_refused(c):
    r = c.path(Op.OPEN_FILE_RO, "/hello.txt")
    assert nak(c.one(Op.WRITE_FILE, b"x", session=r.session)) == E.INVALID_SESSION


def test_dirs_remove_rename(c, root):
    assert c.path(Op.CREATE_DIRECTORY, "/d").opcode == Op.ACK
    assert nak(c.path(Op.CREATE_DIRECTORY, "/d")) == E.FILE_EXISTS
    assert c.one(Op.RENAME, b"/hello.txt\0/d/moved.txt\0").opcode == Op.ACK
    assert (root / "d" / "moved.txt").read_bytes() == b"hello world"
    assert nak(c.one(Op.RENAME, b"/d/moved.txt\0")) == E.FAIL_ERRNO
    r = c.path(Op.REMOVE_DIRECTORY, "/d")
    assert nak(r) == E.FAIL_ERRNO and r.size == 2           # not empty: errno in data[1]
    assert c.path(Op.REMOVE_FILE, "/d/moved.txt").opcode == Op.ACK
    assert nak(c.path(Op.REMOVE_FILE, "/d/moved.txt")) == E.FILE_NOT_FOUND
    assert c.path(Op.REMOVE_DIRECTORY, "/d").opcode == Op.ACK
    assert not (root / "d").exists()


@pytest.mark.parametrize("path", ["../secret", "/../secret", "log/../../secret", "/log/../hello.txt", ".."])
@pytest.mark.parametrize("opcode", [Op.OPEN_FILE_RO, Op.LIST_DIRECTORY, Op.CREATE_FILE, Op.REMOVE_FILE,
                                    Op.CALC_FILE_CRC32, Op.CREATE_DIRECTORY, Op.TRUNCATE_FILE])
def test_dotdot_is_protected(c, tmp_path, path, opcode):
    (tmp_path / "secret").write_text("s")
    assert nak(c.path(opcode, path)) == E.FILE_PROTECTED
    assert (tmp_path / "secret").read_text() == "s"


def test_absolute_paths_stay_in_the_root(c, tmp_path):
    (tmp_path / "secret").write_text("s")
    assert nak(c.path(Op.OPEN_FILE_RO, str(tmp_path / "secret"))) == E.FILE_NOT_FOUND
    assert nak(c.path(Op.OPEN_FILE_RO, "/etc/passwd")) == E.FILE_NOT_FOUND
    assert nak(c.path(Op.REMOVE_FILE, "/etc/passwd")) == E.FILE_NOT_FOUND


def test_symlinks_out_of_the_root_refused(c, root, tmp_path):
    (tmp_path / "secret").write_text("s")
    (tmp_path / "outdir").mkdir()
    os.symlink(tmp_path / "secret", root / "link")
    os.symlink(tmp_path / "outdir", root / "dirlink")
    os.symlink(root / "hello.txt", root / "inlink")
    for op in (Op.OPEN_FILE_RO, Op.CALC_FILE_CRC32, Op.REMOVE_FILE, Op.CREATE_FILE):
        assert nak(c.path(op, "/link")) == E.FILE_PROTECTED
    assert nak(c.path(Op.CREATE_FILE, "/dirlink/new")) == E.FILE_PROTECTED
    assert nak(c.path(Op.LIST_DIRECTORY, "/dirlink")) == E.FILE_PROTECTED
    assert not (tmp_path / "outdir" / "new").exists()
    assert c.one(Op.RENAME, b"/hello.txt\0/dirlink/x\0").opcode == Op.NAK
    names = listing(c, "/")
    assert "Finlink\t11" in names and not any("link\t" in n and n.startswith("Flink") for n in names)
    assert not any(n.startswith("Ddirlink") for n in names)


def test_param_pck_not_found_so_ground_stations_fall_back(c):
    for op in (Op.OPEN_FILE_RO, Op.LIST_DIRECTORY, Op.CALC_FILE_CRC32):
        assert nak(c.path(op, "@PARAM/param.pck?withdefaults=1")) == E.FILE_NOT_FOUND
    assert nak(c.path(Op.OPEN_FILE_RO, "/@PARAM/param.pck")) == E.FILE_NOT_FOUND


def test_burst_read_is_complete(c, root, srv):
    data = os.urandom(100_000)
    (root / "log" / "big.ulg").write_bytes(data)
    r = c.path(Op.OPEN_FILE_RO, "/log/big.ulg")
    got, offset, seq = bytearray(), 0, None
    while True:
        pkts = c.send(Op.BURST_READ_FILE, session=r.session, offset=offset, size=MAX_DATA)
        while pkts and pkts[-1].opcode == Op.ACK and not pkts[-1].burst_complete:
            pkts += [Payload.decode(roundtrip(o.msg).payload) for o in srv.poll(c.now)]
        for p in pkts:
            assert p.req_opcode == Op.BURST_READ_FILE
            assert seq is None or p.seq == (seq + 1) & 0xFFFF
            seq = p.seq
            if p.opcode == Op.ACK:
                assert p.offset == len(got)
                got += p.data[:p.size]
        if pkts[-1].opcode == Op.NAK:
            assert nak(pkts[-1]) == E.EOF
            break
        assert pkts[-1].burst_complete == 1
        offset = len(got)
        seq = None
    assert bytes(got) == data
    assert srv.poll(c.now) == []


def test_burst_needs_a_session(c):
    assert nak(c.one(Op.BURST_READ_FILE, session=0)) == E.INVALID_SESSION


def test_duplicate_request_gets_the_same_reply_without_rerun(c, root):
    msg = c.raw(Op.CREATE_DIRECTORY, b"/again\0")
    a = c.srv.handle(msg, 0.0, PEER)
    b = c.srv.handle(msg, 0.0, PEER)
    assert a == b and Payload.decode(a[0].msg.payload).opcode == Op.ACK     # not FileExists


def test_bad_size_unknown_opcode_and_foreign_targets(c, srv):
    assert nak(c.one(Op.LIST_DIRECTORY, b"/", size=240)) == E.INVALID_DATA_SIZE
    assert nak(c.one(99)) == E.UNKNOWN_COMMAND
    p = Payload(opcode=Op.LIST_DIRECTORY, size=2, data=b"/\0").encode()
    assert srv.handle(c.gcs.msg("file_transfer_protocol", 0, 9, 1, p), 0.0, PEER) == []
    ack = Payload(opcode=Op.ACK).encode()
    assert srv.handle(c.gcs.msg("file_transfer_protocol", 0, 1, 1, ack), 0.0, PEER) == []


def test_virtual_mount_is_listed_read_only(c, root):
    srv_fs = c.srv.files
    body = b'{"version": 1}'
    srv_fs.mount("/metadata/general.json", lambda: body)
    assert "Dmetadata" in listing(c, "/")
    assert listing(c, "/metadata") == [f"Fgeneral.json\t{len(body)}"]
    r = c.path(Op.OPEN_FILE_RO, "/metadata/general.json")
    assert struct.unpack("<I", r.data[:4])[0] == len(body)
    assert c.one(Op.READ_FILE, session=r.session).data[:len(body)] == body
    crc = c.path(Op.CALC_FILE_CRC32, "/metadata/general.json")
    assert struct.unpack("<I", crc.data[:4])[0] == px4_crc32(body)
    for op in (Op.CREATE_FILE, Op.OPEN_FILE_WO, Op.REMOVE_FILE, Op.TRUNCATE_FILE):
        assert nak(c.path(op, "/metadata/general.json")) == E.FILE_PROTECTED
    assert nak(c.path(Op.CREATE_DIRECTORY, "/metadata")) == E.FILE_PROTECTED


def test_file_size_bound(root):
    c = Client(FtpServer(SandboxFS(str(root), max_file_bytes=300), 1, 1))
    r = c.path(Op.CREATE_FILE, "/f")
    assert c.one(Op.WRITE_FILE, b"x" * 200, session=r.session, offset=0).opcode == Op.ACK
    w = c.one(Op.WRITE_FILE, b"x" * 200, session=r.session, offset=200)
    assert nak(w) == E.FAIL_ERRNO and w.data[1] == 27        # EFBIG
    assert nak(c.path(Op.TRUNCATE_FILE, "/f", offset=301)) == E.FAIL_ERRNO


def test_without_files_everything_is_not_found():
    c = Client(FtpServer(None, 1, 1))
    assert nak(c.path(Op.LIST_DIRECTORY, "/")) == E.FILE_NOT_FOUND
    assert nak(c.path(Op.OPEN_FILE_RO, "@PARAM/param.pck")) == E.FILE_NOT_FOUND


def test_remove_of_an_inside_link_removes_the_link_not_its_target(c, root):
    os.symlink(root / "hello.txt", root / "inlink")
    assert c.path(Op.REMOVE_FILE, "/inlink").opcode == Op.ACK
    assert not os.path.lexists(root / "inlink") and (root / "hello.txt").exists()
