"""The logger's parameters (PX4's ``SDLOG_*``) and its start/stop rule (``SDLOG_MODE``), pure.

The shell's ULog writer (:mod:`autopilot.shell.ulog_writer`) reads these; they are in the registry only
when the vehicle logs (``--log-dir``), as PX4 has them only when its logger module is built
(:func:`autopilot.param_table.build_registry` with ``with_logger=True``).
"""
from __future__ import annotations

from enum import Enum, IntEnum

from autopilot.params import INT32, ParamDef

PROFILE_DEFAULT = 1         # SDLOG_PROFILE bit 0: PX4's default topic set and intervals
PROFILE_HIGH_RATE = 16      # SDLOG_PROFILE bit 4: PX4's high-rate set (attitude, rates, sensors at full rate)

PARAMS = (
    ParamDef("SDLOG_MODE", 0, -1, 2, "", "Logging mode: -1 disabled, 0 from arming to disarm, "
             "1 from boot to disarm, 2 from boot to shutdown (read at boot)", INT32),
    ParamDef("SDLOG_PROFILE", PROFILE_DEFAULT, 0, 2047, "", "Logged topics (bitmask): 1 default set, "
             "16 high rate (other PX4 bits are accepted and ignored)", INT32),
    ParamDef("SDLOG_UTC_OFFSET", 0, -1000, 1000, "min", "UTC offset of the local time zone (info time_ref_utc)",
             INT32),
    ParamDef("SDLOG_UUID", 1, 0, 1, "", "Write the vehicle's UUID (info sys_uuid) into each log", INT32),
)


class LogMode(IntEnum):
    """``SDLOG_MODE``: when a log file is open."""
    DISABLED = -1
    ARM_TO_DISARM = 0
    BOOT_TO_DISARM = 1
    BOOT_TO_SHUTDOWN = 2


class LogAction(Enum):
    """What the logger must do after a :class:`LogSession` step."""
    NONE = 0
    START = 1       # open a new log file
    STOP = 2        # close the open log file


class LogSession:
    """When to open and close log files (PX4's logger ``SDLOG_MODE`` semantics), from the arming state.

    * ``ARM_TO_DISARM``: a new log at each arming, closed at disarming;
    * ``BOOT_TO_DISARM``: a log from boot, closed at the first disarming; then as ``ARM_TO_DISARM``;
    * ``BOOT_TO_SHUTDOWN``: one log from boot to shutdown;
    * ``DISABLED``: never.

    Parameters
    ----------
    mode : LogMode or int
        The ``SDLOG_MODE`` value read at boot.
    """

    def __init__(self, mode: LogMode | int):
        self.mode = LogMode(int(mode))
        self.logging = False
        self._armed = False

    def boot(self) -> LogAction:
        """The logger starts (vehicle boot).

        Returns
        -------
        LogAction
            START for the boot modes, NONE otherwise.
        """
        if self.mode in (LogMode.BOOT_TO_DISARM, LogMode.BOOT_TO_SHUTDOWN):
            self.logging = True
            return LogAction.START
        return LogAction.NONE

    def update(self, armed: bool) -> LogAction:
        """One step with the current arming state.

        Parameters
        ----------
        armed : bool
            The vehicle is armed now.

        Returns
        -------
        LogAction
            START on an arming edge with no log open, STOP on a disarming edge (except in
            BOOT_TO_SHUTDOWN), NONE otherwise.
        """
        was, self._armed = self._armed, armed
        if armed == was or self.mode == LogMode.DISABLED:
            return LogAction.NONE
        if armed and not self.logging:
            self.logging = True
            return LogAction.START
        if not armed and self.logging and self.mode != LogMode.BOOT_TO_SHUTDOWN:
            self.logging = False
            return LogAction.STOP
        return LogAction.NONE

    def shutdown(self) -> LogAction:
        """The vehicle process stops.

        Returns
        -------
        LogAction
            STOP when a log is open, NONE otherwise.
        """
        if self.logging:
            self.logging = False
            return LogAction.STOP
        return LogAction.NONE
