"""The log server's store (shell): the ``.ulg`` files under a log directory, as PX4's logger lays them out.

:class:`UlogDirectory` implements :class:`autopilot.mavlink.log_protocol.LogStore` on ``DIR/log``:
every ``*.ulg`` below it (PX4: ``log/YYYY-MM-DD/HH_MM_SS.ulg``), oldest first.  The start time comes
from the name (UTC, as PX4 names logs once it has GPS time); a name that is not a date falls back to the
file's modification time.  Links that leave the directory are skipped.
"""
from __future__ import annotations

import calendar
import os
import re

from autopilot.mavlink.log_protocol import LogInfo

_DAY = re.compile(r"^(\d{4})-(\d{2})-(\d{2})$")
_TIME = re.compile(r"^(\d{2})_(\d{2})_(\d{2})\.ulg$")


def time_from_name(rel_path: str) -> int | None:
    """UTC start time encoded in a PX4 log path ``YYYY-MM-DD/HH_MM_SS.ulg``.

    Parameters
    ----------
    rel_path : str
        Path below the log directory.

    Returns
    -------
    int or None
        Seconds since 1970 (UTC), or None when the path is not in that form.
    """
    parts = rel_path.replace(os.sep, "/").split("/")
    if len(parts) < 2:
        return None
    d, t = _DAY.match(parts[-2]), _TIME.match(parts[-1])
    if not (d and t):
        return None
    try:
        return calendar.timegm(tuple(int(v) for v in d.groups() + t.groups()) + (0, 0, 0))
    except (ValueError, OverflowError):
        return None


class UlogDirectory:
    """The ``.ulg`` logs below one directory (see the module docstring).

    Parameters
    ----------
    root : str
        The log directory (``DIR/log``); it need not exist yet.
    """

    def __init__(self, root: str):
        self.root = os.path.realpath(root)
        self._open_key = None
        self._open_file = None

    def _path(self, key: str) -> str:
        real = os.path.realpath(os.path.join(self.root, key))
        if not real.startswith(self.root + os.sep):
            raise ValueError(f"log outside the log directory: {key!r}")
        return real

    def entries(self) -> list[LogInfo]:
        """Every ``.ulg`` log, sorted by start time then path.

        Returns
        -------
        list of LogInfo
        """
        self._close()
        out = []
        if not os.path.isdir(self.root):
            return out
        for dirpath, dirnames, filenames in os.walk(self.root):
            dirnames.sort()
            for name in sorted(filenames):
                if not name.endswith(".ulg"):
                    continue
                full = os.path.join(dirpath, name)
                rel = os.path.relpath(full, self.root)
                try:
                    real = self._path(rel)
                    st = os.stat(real)
                except (OSError, ValueError):
                    continue
                t = time_from_name(rel)
                out.append(LogInfo(int(st.st_mtime) if t is None else t, st.st_size, rel))
        out.sort(key=lambda e: (e.time_utc_s, e.key))
        return out

    def read(self, key: str, offset: int, count: int) -> bytes:
        """Up to ``count`` bytes of a log from ``offset`` (the file stays open between calls).

        Parameters
        ----------
        key : str
            Path below the log directory (:attr:`LogInfo.key`).
        offset : int
            Byte offset.
        count : int
            Bytes wanted.

        Returns
        -------
        bytes
        """
        if key != self._open_key:
            self._close()
            self._open_file = open(self._path(key), "rb")
            self._open_key = key
        self._open_file.seek(offset)
        return self._open_file.read(count)

    def erase_all(self) -> int:
        """Delete every ``.ulg`` log, then the directories left empty.

        Returns
        -------
        int
            The number of logs deleted.
        """
        self._close()
        n = 0
        if not os.path.isdir(self.root):
            return 0
        for dirpath, dirnames, filenames in os.walk(self.root, topdown=False):
            for name in filenames:
                if name.endswith(".ulg"):
                    try:
                        os.unlink(os.path.join(dirpath, name))
                        n += 1
                    except OSError:
                        pass
            if dirpath != self.root:
                try:
                    os.rmdir(dirpath)
                except OSError:
                    pass
        return n

    def _close(self) -> None:
        if self._open_file is not None:
            self._open_file.close()
        self._open_file = self._open_key = None

    def close(self) -> None:
        """Close the file kept open by :meth:`read`."""
        self._close()
