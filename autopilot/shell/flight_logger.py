"""The vehicle's ULog logger (shell): one log per arming (``SDLOG_MODE``), fed every control step.

``python -m sitl`` and ``python -m autopilot`` make one when given ``--log-dir DIR``; the files go to
``DIR/log/YYYY-MM-DD/HH_MM_SS.ulg`` (UTC of the wall clock: the simulated GNSS carries no date), PX4's
layout, so log download and MAVLink FTP can serve them as PX4's.  Each log holds PX4's topics
(:mod:`autopilot.logging.ulog_recorder`), the parameters with their defaults, PX4's info messages and a
logged message for every STATUSTEXT the vehicle sends.
"""
from __future__ import annotations

import platform
import time

from autopilot.logging.params import LogAction, LogSession
from autopilot.logging.px4_formats import FORMATS
from autopilot.logging.ulog_recorder import TOPICS, UlogRecorder
from autopilot.params import INT32, ParamStore
from autopilot.shell.ulog_writer import TopicPacker, UlogWriter, ulog_path
from autopilot.stack_io import FlightStatus

SYS_NAME = "hexa-sitl"
VERSION = (0, 1, 0)
FLUSH_PERIOD_US = 1_000_000          # hand the file buffer to the OS at least every second of vehicle time


def _version_string() -> str:
    return ".".join(str(v) for v in VERSION)


class FlightLogger:
    """Opens, feeds and closes ULog files as the flight goes.

    Parameters
    ----------
    log_dir : str
        The vehicle's log directory (the files go under ``log_dir/log/``).
    params : ParamStore
        The registry (``SDLOG_MODE``, ``SDLOG_PROFILE``, ``SDLOG_UTC_OFFSET``, ``SDLOG_UUID`` are read at
        construction; all parameters are logged, and their changes while a log is open).
    ids : tuple of 3 int
        (MAV_TYPE, system id, component id).
    truth_origin_lla : tuple of 3 float or None
        The simulator's home (lat deg, lon deg, alt AMSL m), reference of the ground-truth local frame.
    hw : str
        ``ver_hw`` info ("SITL" in process, "SITL_SPLIT" for the flight stack against a simulator).
    log : callable or None
        ``log(text)`` for one line per opened/closed file.
    wall_clock : callable
        Returns UTC, s since the Unix epoch (file names, ``time_utc_usec``).
    """

    def __init__(self, log_dir: str, params: ParamStore, ids: tuple[int, int, int], *,
                 truth_origin_lla: tuple | None = None, hw: str = "SITL", log=None, wall_clock=time.time):
        self.log_dir = log_dir
        self.params = params
        self.ids = ids
        self.truth_origin_lla = truth_origin_lla
        self.hw = hw
        self._log = log or (lambda text: None)
        self._wall = wall_clock
        self.session = LogSession(int(params.get("SDLOG_MODE", 0)))
        self.profile = int(params.get("SDLOG_PROFILE", 1))
        self.packers = {name: TopicPacker(i, FORMATS[name]) for i, name in enumerate(TOPICS)}
        self.writer: UlogWriter | None = None
        self.recorder: UlogRecorder | None = None
        self.paths: list[str] = []
        self.t_us = 0
        self._pver = params.version
        self._pvals: dict = {}
        self._next_flush = 0

    # ------------------------------------------------------------------ the session
    def boot(self, t_us: int) -> None:
        """The vehicle started: opens the first log in the boot modes of ``SDLOG_MODE``.

        Parameters
        ----------
        t_us : int
            Vehicle time, us.
        """
        self.t_us = t_us
        if self.session.boot() is LogAction.START:
            self._start(t_us)

    def step(self, st: FlightStatus, truth_fn=None) -> None:
        """One control step: open/close on arming edges, write the due records, texts and parameter changes.

        Parameters
        ----------
        st : FlightStatus
            The step's status.
        truth_fn : callable or None
            Returns the simulator's GroundTruth (called only when a ground-truth topic is due).
        """
        self.t_us = t = st.t_us
        action = self.session.update(st.armed)
        if action is LogAction.START:
            self._start(t)
        w = self.writer
        if w is not None:
            packers = self.packers
            w.data(b"".join([packers[topic].pack(rec) for topic, rec in self.recorder.step(st, truth_fn)]))
            if st.events:
                for e in st.events:
                    w.logging(e.severity, e.t_us, e.text)
            if self.params.version != self._pver:
                self._param_changes()
            if t >= self._next_flush:
                self._next_flush = t + FLUSH_PERIOD_US
                w.flush()
        if action is LogAction.STOP:
            self._stop()

    def text(self, severity: int, text: str) -> None:
        """A STATUSTEXT the shell sends (simulator events, link warnings): a logged message.

        Parameters
        ----------
        severity : int
            MAV_SEVERITY.
        text : str
            The text.
        """
        if self.writer is not None:
            self.writer.logging(severity, self.t_us, text)

    def close(self) -> None:
        """The vehicle stops: closes the open log."""
        if self.session.shutdown() is LogAction.STOP or self.writer is not None:
            self._stop()

    # ------------------------------------------------------------------ files
    def _start(self, t_us: int) -> None:
        """Open a new file and write its definitions and subscriptions."""
        if self.writer is not None:
            self._stop()
        wall = self._wall()
        for _ in range(100):         # another process (a fleet sharing DIR) may take the name first
            path = ulog_path(self.log_dir, wall)
            try:
                w = UlogWriter(path, t_us)
                break
            except FileExistsError:
                continue
        else:
            raise FileExistsError(f"no free log file name in {self.log_dir}")
        for name in TOPICS:
            w.format(name, FORMATS[name])
        self._infos(w)
        p = self.params
        self._pvals = dict(p.items())
        self._pver = p.version
        for name, value in self._pvals.items():
            d = p.definition(name)
            is_int = d.type == INT32
            w.parameter(name, value, is_int)
            w.parameter(name, d.default, is_int, default_types=1)
        for i, name in enumerate(TOPICS):
            w.add_logged(i, name)
        self.recorder = UlogRecorder(self.profile, self.ids, self.truth_origin_lla,
                                     utc_offset_us=int(wall * 1e6) - t_us)
        self.writer = w
        self._next_flush = t_us
        self.paths.append(path)
        w.logging(6, t_us, f"[logger] {path}")
        self._log(f"ULog: logging to {path}")

    def _infos(self, w: UlogWriter) -> None:
        """PX4's information messages."""
        major, minor, patch = VERSION
        p = self.params
        w.info("sys_name", SYS_NAME)
        w.info("ver_sw", _version_string())
        w.info("ver_sw_release", (major << 24) | (minor << 16) | (patch << 8) | 0xFF, "uint32_t")
        w.info("ver_hw", self.hw)
        w.info("sys_os_name", platform.system() or "unknown")
        w.info("sys_os_ver", platform.release() or "unknown")
        w.info("sys_toolchain", platform.python_implementation())
        w.info("sys_toolchain_ver", platform.python_version())
        w.info("ver_data_format", 2, "uint32_t")
        w.info("time_ref_utc", int(p.get("SDLOG_UTC_OFFSET", 0)) * 60, "int32_t")
        if int(p.get("SDLOG_UUID", 1)):
            w.info("sys_uuid", f"{SYS_NAME}-{self.ids[1]:03d}")

    def _param_changes(self) -> None:
        """Parameter changes while logging: ``P`` messages in the data section."""
        p = self.params
        self._pver = p.version
        for name, value in p.items():
            if self._pvals.get(name) != value:
                self._pvals[name] = value
                self.writer.parameter(name, value, p.definition(name).type == INT32)

    def _stop(self) -> None:
        """Close the open file."""
        w, self.writer, self.recorder = self.writer, None, None
        if w is not None:
            w.close()
            self._log(f"ULog: closed {w.path} ({w.bytes_written / 1e6:.2f} MB)")
