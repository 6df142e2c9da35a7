"""MAVLink FTP vocabulary (sans-I/O): opcodes, NAK error codes, the 251-byte payload, the file-access port.

The FILE_TRANSFER_PROTOCOL payload (https://mavlink.io/en/services/ftp.html, PX4's ``mavlink_ftp.h``) is a
12-byte header (``seq_number`` u16, ``session`` u8, ``opcode`` u8, ``size`` u8, ``req_opcode`` u8,
``burst_complete`` u8, padding u8, ``offset`` u32, little endian) and up to :data:`MAX_DATA` bytes of data.

:class:`FileAccess` is the port the FTP server talks to: the shell injects an implementation
(:class:`autopilot.shell.ftp_files.SandboxFS`), the core never touches a file itself.  A port reports a
refusal by raising :class:`FtpFault` with the NAK code to send.
"""
from __future__ import annotations

import errno as _errno
import struct
from dataclasses import dataclass
from enum import Enum, IntEnum
from typing import Any, Protocol, Sequence

PAYLOAD_LEN = 251
HEADER_LEN = 12
MAX_DATA = PAYLOAD_LEN - HEADER_LEN          # 239
_HEADER = struct.Struct("<HBBBBBBI")


class FtpOpcode(IntEnum):
    """MAVLink FTP opcodes (requests 0..15, replies 128/129), as PX4 numbers them."""
    NONE = 0
    TERMINATE_SESSION = 1
    RESET_SESSIONS = 2
    LIST_DIRECTORY = 3
    OPEN_FILE_RO = 4
    READ_FILE = 5
    CREATE_FILE = 6
    WRITE_FILE = 7
    REMOVE_FILE = 8
    CREATE_DIRECTORY = 9
    REMOVE_DIRECTORY = 10
    OPEN_FILE_WO = 11
    TRUNCATE_FILE = 12
    RENAME = 13
    CALC_FILE_CRC32 = 14
    BURST_READ_FILE = 15
    ACK = 128
    NAK = 129


class FtpError(IntEnum):
    """NAK error codes (``data[0]`` of a NAK; FAIL_ERRNO carries the errno in ``data[1]``)."""
    NONE = 0
    FAIL = 1
    FAIL_ERRNO = 2
    INVALID_DATA_SIZE = 3
    INVALID_SESSION = 4
    NO_SESSIONS_AVAILABLE = 5
    EOF = 6
    UNKNOWN_COMMAND = 7
    FILE_EXISTS = 8
    FILE_PROTECTED = 9
    FILE_NOT_FOUND = 10


class FtpFault(Exception):
    """A refused file operation: the NAK to send.

    Parameters
    ----------
    error : FtpError
        The NAK code.
    errno : int
        With :attr:`FtpError.FAIL_ERRNO`, the file-system error number sent in ``data[1]`` (0..255).
    """

    def __init__(self, error: FtpError, errno: int = 0):
        super().__init__(f"{error.name}" + (f" (errno {errno})" if errno else ""))
        self.error = FtpError(error)
        self.errno = int(errno) & 0xFF

    @classmethod
    def from_errno(cls, err: int | None) -> "FtpFault":
        """The NAK PX4 sends for a failed system call (ENOENT -> FileNotFound, EEXIST -> FileExists).

        Parameters
        ----------
        err : int or None
            The ``errno`` of the failed call (None: unknown, plain Fail).

        Returns
        -------
        FtpFault
            FILE_NOT_FOUND, FILE_EXISTS, FILE_PROTECTED (EACCES, EPERM, EROFS), FAIL (unknown) or
            FAIL_ERRNO with the number.
        """
        if err is None:
            return cls(FtpError.FAIL)
        if err == _errno.ENOENT:
            return cls(FtpError.FILE_NOT_FOUND)
        if err == _errno.EEXIST:
            return cls(FtpError.FILE_EXISTS)
        if err in (_errno.EACCES, _errno.EPERM, _errno.EROFS):
            return cls(FtpError.FILE_PROTECTED)
        return cls(FtpError.FAIL_ERRNO, err)


class EntryKind(Enum):
    """What a directory entry is (the ListDirectory type letter)."""
    FILE = "F"
    DIRECTORY = "D"


@dataclass(frozen=True)
class DirEntry:
    """One directory entry as the port reports it.

    Attributes
    ----------
    name : str
        The entry's name (no slash).
    kind : EntryKind
        File or directory.
    size_bytes : int
        File size, bytes (0 for a directory).
    """
    name: str
    kind: EntryKind
    size_bytes: int = 0


class OpenMode(Enum):
    """How a session opens its file (PX4: OpenFileRO O_RDONLY, OpenFileWO O_CREAT|O_WRONLY,
    CreateFile O_CREAT|O_TRUNC|O_WRONLY)."""
    READ = "read"
    WRITE = "write"
    CREATE = "create"


class FileAccess(Protocol):
    """The file-access port of the FTP server (paths are FTP paths: ``/`` is the port's root).

    Every method raises :class:`FtpFault` for a refused or failed operation.
    """

    def list_dir(self, path: str) -> list[DirEntry]:
        """The entries of a directory, in a stable order.

        Parameters
        ----------
        path : str
            FTP path of the directory.
        """

    def open(self, path: str, mode: OpenMode) -> tuple[Any, int]:
        """Open a file: (opaque handle, size in bytes at open time).

        Parameters
        ----------
        path : str
            FTP path of the file.
        mode : OpenMode
            Read, write (create if missing) or create (truncate).
        """

    def read(self, handle: Any, offset: int, count: int) -> bytes:
        """Up to ``count`` bytes from ``offset`` (fewer at the end of the file).

        Parameters
        ----------
        handle : object
            A handle from :meth:`open`.
        offset : int
            Byte offset.
        count : int
            Bytes wanted.
        """

    def write(self, handle: Any, offset: int, data: bytes) -> int:
        """Write ``data`` at ``offset``; the number of bytes written.

        Parameters
        ----------
        handle : object
            A handle from :meth:`open` (write or create mode).
        offset : int
            Byte offset.
        data : bytes
            The bytes to write.
        """

    def close(self, handle: Any) -> None:
        """Close a handle from :meth:`open`.

        Parameters
        ----------
        handle : object
            The handle.
        """

    def remove_file(self, path: str) -> None:
        """Delete a file.

        Parameters
        ----------
        path : str
            FTP path.
        """

    def make_dir(self, path: str) -> None:
        """Create a directory (its parent must exist).

        Parameters
        ----------
        path : str
            FTP path.
        """

    def remove_dir(self, path: str) -> None:
        """Delete an empty directory.

        Parameters
        ----------
        path : str
            FTP path.
        """

    def rename(self, src: str, dst: str) -> None:
        """Rename (move) a file or directory.

        Parameters
        ----------
        src, dst : str
            FTP paths, old and new.
        """

    def truncate(self, path: str, length: int) -> None:
        """Cut (or extend with zeros) a file to ``length`` bytes.

        Parameters
        ----------
        path : str
            FTP path.
        length : int
            New size, bytes.
        """


@dataclass
class Payload:
    """A decoded FILE_TRANSFER_PROTOCOL payload.

    Attributes
    ----------
    seq : int
        ``seq_number`` (u16).
    session : int
        Session id.
    opcode : int
        :class:`FtpOpcode` value (kept as int: unknown opcodes must survive decoding).
    size : int
        ``size`` field: bytes of ``data`` in use.
    req_opcode : int
        The request's opcode (replies).
    burst_complete : int
        1 on the last packet of a burst.
    offset : int
        ``offset`` (u32).
    data : bytes
        The data area, :data:`MAX_DATA` bytes.
    """
    seq: int = 0
    session: int = 0
    opcode: int = 0
    size: int = 0
    req_opcode: int = 0
    burst_complete: int = 0
    offset: int = 0
    data: bytes = b""

    @classmethod
    def decode(cls, raw: Sequence[int]) -> "Payload":
        """Decode a payload (shorter input is zero-padded, as MAVLink 2 truncates trailing zeros).

        Parameters
        ----------
        raw : sequence of int
            The message's ``payload`` field (bytes 0..255).

        Returns
        -------
        Payload
        """
        b = bytes(raw)[:PAYLOAD_LEN].ljust(PAYLOAD_LEN, b"\0")
        seq, session, opcode, size, req, burst, _pad, offset = _HEADER.unpack_from(b)
        return cls(seq, session, opcode, size, req, burst, offset, b[HEADER_LEN:])

    def encode(self) -> list[int]:
        """The 251 payload bytes.

        Returns
        -------
        list of int
        """
        head = _HEADER.pack(self.seq & 0xFFFF, self.session & 0xFF, self.opcode & 0xFF, self.size & 0xFF,
                            self.req_opcode & 0xFF, self.burst_complete & 0xFF, 0, self.offset & 0xFFFFFFFF)
        return list(head + bytes(self.data)[:MAX_DATA].ljust(MAX_DATA, b"\0"))

    def path(self) -> str:
        """The data area as a path: the first ``size`` bytes up to the first NUL, UTF-8.

        Returns
        -------
        str
        """
        return self.data[:min(self.size, MAX_DATA)].split(b"\0", 1)[0].decode("utf-8", "replace")

    def two_paths(self) -> tuple[str, str | None]:
        """Rename's two NUL-separated paths (the second None when missing).

        Returns
        -------
        tuple of (str, str or None)
        """
        parts = self.data[:min(self.size, MAX_DATA)].split(b"\0")
        first = parts[0].decode("utf-8", "replace")
        second = parts[1].decode("utf-8", "replace") if len(parts) > 1 and parts[1] else None
        return first, second
