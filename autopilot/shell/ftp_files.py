"""The FTP server's file-access port (shell): a directory sandbox plus mounted virtual files.

:class:`SandboxFS` implements :class:`autopilot.mavlink.ftp_payload.FileAccess` on a root directory.
FTP paths are rooted there: ``/`` and ``""`` are the root, ``/a/b`` and ``a/b`` are ``ROOT/a/b``, so an
absolute path cannot name anything outside.  Refusals, as PX4 refuses paths it cannot check:

* a ``..`` component anywhere -> FileProtected (PX4's FTP path check refuses components that name a
  directory without spelling it);
* a path whose real location (symbolic links resolved) is outside the root -> FileProtected; listings
  skip such links;
* PX4's virtual paths (``@PARAM/param.pck``, ``@MISSION/...``, ``@SYS/...``) -> FileNotFound, so QGC and
  MAVProxy fall back to PARAM_REQUEST_LIST at once;
* a missing path -> FileNotFound, an existing one on create-directory -> FileExists;
* a write past ``max_file_bytes`` (default 64 MiB) -> FailErrno EFBIG.

``mount(path, bytes_provider)`` adds a read-only virtual file (generated content: component metadata,
...): listed with its parents, opened as a snapshot of ``bytes_provider()`` taken at open time; writing,
removing or renaming it (or its virtual parent directories) -> FileProtected.
"""
from __future__ import annotations

import errno
import io
import os
from typing import Callable

from autopilot.mavlink.ftp_payload import DirEntry, EntryKind, FtpError, FtpFault, OpenMode

MAX_FILE_BYTES = 64 * 1024 * 1024


def _parts(path: str) -> tuple[str, ...]:
    """Components of an FTP path; ``..`` refused, ``@`` virtual paths not found."""
    text = path.replace("\\", "/")
    if text.lstrip("/").startswith("@"):
        raise FtpFault(FtpError.FILE_NOT_FOUND)
    parts = tuple(p for p in text.split("/") if p not in ("", "."))
    if any(p == ".." for p in parts) or any("\0" in p for p in parts):
        raise FtpFault(FtpError.FILE_PROTECTED)
    return parts


class SandboxFS:
    """Files under one root directory, reachable over MAVLink FTP (see the module docstring).

    Parameters
    ----------
    root : str
        The directory served as ``/`` (created if missing).
    max_file_bytes : int
        Largest file a write or truncate may produce, bytes.
    """

    def __init__(self, root: str, max_file_bytes: int = MAX_FILE_BYTES):
        os.makedirs(root, exist_ok=True)
        self.root = os.path.realpath(root)
        self.max_file_bytes = max_file_bytes
        self._mounts: dict[tuple[str, ...], Callable[[], bytes]] = {}

    # ------------------------------------------------------------------ virtual files
    def mount(self, path: str, bytes_provider: Callable[[], bytes]) -> None:
        """Serve generated content as a read-only file at ``path`` (e.g. ``/metadata/general.json``).

        Parameters
        ----------
        path : str
            FTP path of the virtual file.
        bytes_provider : callable () -> bytes
            Called at each open (and listing, for the size); its bytes are the file's content.
        """
        parts = _parts(path)
        if not parts:
            raise ValueError("cannot mount over the root")
        self._mounts[parts] = bytes_provider

    def unmount(self, path: str) -> None:
        """Remove a virtual file mounted with :meth:`mount` (no error if absent).

        Parameters
        ----------
        path : str
            FTP path given to :meth:`mount`.
        """
        self._mounts.pop(_parts(path), None)

    def _virtual(self, parts) -> str | None:
        """'file', 'dir' (a parent of a mount) or None."""
        if parts in self._mounts:
            return "file"
        if any(m[:len(parts)] == parts and len(m) > len(parts) for m in self._mounts):
            return "dir"
        return None

    # ------------------------------------------------------------------ paths
    def _real(self, parts, writing: bool = False, follow: bool = True) -> str:
        """The host path of an FTP path (FileProtected when it, links resolved, leaves the root).

        ``follow=False``: the last component itself (remove, rename act on a link, not its target).
        """
        if writing and self._virtual(parts) is not None:
            raise FtpFault(FtpError.FILE_PROTECTED)
        real = os.path.realpath(os.path.join(self.root, *parts))
        if not self._inside(real):
            raise FtpFault(FtpError.FILE_PROTECTED)
        if follow or not parts:
            return real
        parent = os.path.realpath(os.path.join(self.root, *parts[:-1]))
        if not self._inside(parent):
            raise FtpFault(FtpError.FILE_PROTECTED)
        return os.path.join(parent, parts[-1])

    def _inside(self, real: str) -> bool:
        r = os.path.realpath(real)
        return r == self.root or r.startswith(self.root + os.sep)

    # ------------------------------------------------------------------ FileAccess
    def list_dir(self, path: str) -> list[DirEntry]:
        """Entries of a directory: directories, then files, each sorted by name; virtual ones merged in.

        Parameters
        ----------
        path : str
            FTP path of the directory.

        Returns
        -------
        list of DirEntry
        """
        parts = _parts(path)
        found: dict[str, DirEntry] = {}
        real = self._real(parts)
        is_dir = os.path.isdir(real)
        if is_dir:
            try:
                with os.scandir(real) as it:
                    for e in it:
                        if e.is_symlink() and not self._inside(e.path):
                            continue
                        if e.is_dir():
                            found[e.name] = DirEntry(e.name, EntryKind.DIRECTORY)
                        elif e.is_file():
                            found[e.name] = DirEntry(e.name, EntryKind.FILE, e.stat().st_size)
            except OSError as ex:
                raise FtpFault.from_errno(ex.errno) from None
        virtual = self._virtual(parts)
        if not is_dir and virtual != "dir":
            raise FtpFault(FtpError.FILE_NOT_FOUND)
        n = len(parts)
        for m, provider in self._mounts.items():
            if m[:n] == parts and len(m) > n:
                name = m[n]
                found[name] = (DirEntry(name, EntryKind.FILE, len(provider())) if len(m) == n + 1
                               else DirEntry(name, EntryKind.DIRECTORY))
        return sorted(found.values(), key=lambda d: (d.kind != EntryKind.DIRECTORY, d.name))

    def open(self, path: str, mode: OpenMode):
        """Open a file (a virtual one read-only, as a snapshot).

        Parameters
        ----------
        path : str
            FTP path.
        mode : OpenMode
            READ, WRITE (created if missing) or CREATE (truncated).

        Returns
        -------
        tuple of (file object, int)
            The handle and the size at open, bytes.
        """
        parts = _parts(path)
        if parts in self._mounts:
            if mode != OpenMode.READ:
                raise FtpFault(FtpError.FILE_PROTECTED)
            data = bytes(self._mounts[parts]())
            return io.BytesIO(data), len(data)
        real = self._real(parts, writing=mode != OpenMode.READ)
        try:
            if mode == OpenMode.READ:
                if os.path.isdir(real):
                    raise FtpFault(FtpError.FAIL_ERRNO, errno.EISDIR)
                f = open(real, "rb")
            else:
                flags = os.O_WRONLY | os.O_CREAT | (os.O_TRUNC if mode == OpenMode.CREATE else 0)
                f = os.fdopen(os.open(real, flags, 0o644), "wb")
            return f, os.fstat(f.fileno()).st_size
        except OSError as ex:
            raise FtpFault.from_errno(ex.errno) from None

    def read(self, handle, offset: int, count: int) -> bytes:
        """Up to ``count`` bytes from ``offset``.

        Parameters
        ----------
        handle : file object
            From :meth:`open`.
        offset : int
            Byte offset.
        count : int
            Bytes wanted.

        Returns
        -------
        bytes
        """
        try:
            handle.seek(offset)
            return handle.read(count)
        except (OSError, ValueError) as ex:
            raise FtpFault.from_errno(getattr(ex, "errno", None) or errno.EBADF) from None

    def write(self, handle, offset: int, data: bytes) -> int:
        """Write ``data`` at ``offset`` (refused past ``max_file_bytes``).

        Parameters
        ----------
        handle : file object
            From :meth:`open` in WRITE or CREATE mode.
        offset : int
            Byte offset.
        data : bytes
            The bytes.

        Returns
        -------
        int
            Bytes written.
        """
        if offset + len(data) > self.max_file_bytes:
            raise FtpFault(FtpError.FAIL_ERRNO, errno.EFBIG)
        try:
            handle.seek(offset)
            n = handle.write(data)
            handle.flush()
            return n
        except (OSError, ValueError) as ex:
            raise FtpFault.from_errno(getattr(ex, "errno", None) or errno.EBADF) from None

    def close(self, handle) -> None:
        """Close a handle.

        Parameters
        ----------
        handle : file object
            From :meth:`open`.
        """
        handle.close()

    def _call(self, fn, *args) -> None:
        try:
            fn(*args)
        except OSError as ex:
            raise FtpFault.from_errno(ex.errno) from None

    def remove_file(self, path: str) -> None:
        """Delete a file (a directory -> FailErrno EISDIR).

        Parameters
        ----------
        path : str
            FTP path.
        """
        real = self._real(_parts(path), writing=True, follow=False)
        if os.path.isdir(real) and not os.path.islink(real):
            raise FtpFault(FtpError.FAIL_ERRNO, errno.EISDIR)
        self._call(os.unlink, real)

    def make_dir(self, path: str) -> None:
        """Create a directory.

        Parameters
        ----------
        path : str
            FTP path.
        """
        self._call(os.mkdir, self._real(_parts(path), writing=True))

    def remove_dir(self, path: str) -> None:
        """Delete an empty directory (the root is protected).

        Parameters
        ----------
        path : str
            FTP path.
        """
        parts = _parts(path)
        if not parts:
            raise FtpFault(FtpError.FILE_PROTECTED)
        self._call(os.rmdir, self._real(parts, writing=True, follow=False))

    def rename(self, src: str, dst: str) -> None:
        """Rename within the root.

        Parameters
        ----------
        src, dst : str
            FTP paths, old and new.
        """
        a, b = _parts(src), _parts(dst)
        if not a or not b:
            raise FtpFault(FtpError.FILE_PROTECTED)
        self._call(os.rename, self._real(a, writing=True, follow=False), self._real(b, writing=True, follow=False))

    def truncate(self, path: str, length: int) -> None:
        """Truncate (or extend) a file.

        Parameters
        ----------
        path : str
            FTP path.
        length : int
            New size, bytes.
        """
        if length > self.max_file_bytes:
            raise FtpFault(FtpError.FAIL_ERRNO, errno.EFBIG)
        real = self._real(_parts(path), writing=True)
        if os.path.isdir(real):
            raise FtpFault(FtpError.FAIL_ERRNO, errno.EISDIR)
        self._call(os.truncate, real, length)
