"""Failure detector: attitude failures from the stack's own estimate (PX4 ``commander/failure_detector``).

PX4's ``FailureDetector::updateAttitudeStatus`` flags a roll (pitch) failure when ``|roll|`` (``|pitch|``)
of the estimated attitude exceeds ``FD_FAIL_R`` (``FD_FAIL_P``) continuously for ``FD_FAIL_R_TTRI``
(``FD_FAIL_P_TTRI``); a threshold of 0 disables the check; the flag clears as soon as the angle is back
within the limit (a hysteresis with a delay only on the way up).  It runs only while attitude control is
engaged (every mode here but ACRO).  What the commander does with a critical failure is PX4 v1.15's
``Failsafe::checkStateAndMode`` (:func:`critical_failure_action`): within ``COM_LKDOWN_TKO`` +
``COM_SPOOLUP_TIME`` of arming, disarm; later, flight termination unless the ``CBRK_FLIGHTTERM``
circuit breaker (121212, PX4's default) disables it, in which case only a warning.

Motor failures (PX4 v1.15's ``FailureDetector::updateMotorStatus`` on the ESC telemetry) are
:class:`autopilot.modes.motor_failure.MotorFailureDetector`; their ``FD_ACT_*`` parameters are declared here.

Pure: time, the estimate, the ESC telemetry and the stack's own motor commands in, flags out.  The
simulator's crash and fault flags are not inputs.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum

from autopilot.params import INT32, ParamDef

#: CBRK_FLIGHTTERM value that disables flight termination (PX4 ``CBRK_FLIGHTTERM_KEY``)
CBRK_FLIGHTTERM_KEY = 121212

PARAMS = (
    ParamDef("FD_FAIL_R", 60, 0, 180, "deg", "FailureDetector max roll (0: disabled)", INT32),
    ParamDef("FD_FAIL_P", 60, 0, 180, "deg", "FailureDetector max pitch (0: disabled)", INT32),
    ParamDef("FD_FAIL_R_TTRI", 0.3, 0.02, 5.0, "s", "Roll failure trigger time"),
    ParamDef("FD_FAIL_P_TTRI", 0.3, 0.02, 5.0, "s", "Pitch failure trigger time"),
    ParamDef("COM_LKDOWN_TKO", 3.0, -1.0, 5.0, "s", "Timeout for detecting a failure after takeoff (disarm)"),
    ParamDef("COM_SPOOLUP_TIME", 1.0, 0.0, 5.0, "s", "Enforced delay between arming and further navigation"),
    ParamDef("CBRK_FLIGHTTERM", CBRK_FLIGHTTERM_KEY, 0, CBRK_FLIGHTTERM_KEY, "",
             "Circuit breaker for flight termination (121212: termination disabled)", INT32),
    ParamDef("FD_ACT_EN", 1, 0, 1, "", "Enable actuator failure check (ESC current per throttle too low: motor "
             "failure)", INT32),
    ParamDef("FD_ACT_MOT_THR", 0.2, 0.0, 1.0, "norm", "Motor failure throttle threshold (triggers only above it)"),
    ParamDef("FD_ACT_MOT_C2T", 2.0, 0.0, 50.0, "A/%", "Motor failure current/throttle threshold (triggers only "
             "below thrust times this current)"),
    ParamDef("FD_ACT_MOT_TOUT", 100, 10, 10000, "ms", "Motor failure time threshold", INT32),
)

class CriticalAction(Enum):
    """What the commander does with a critical failure (PX4 failsafe actions for ``fd_critical_failure``)."""
    DISARM = "disarm"          #: right after arming (lockdown): motors off
    TERMINATE = "terminate"    #: flight termination (CBRK_FLIGHTTERM not set)
    WARN = "warn"              #: termination disabled by the circuit breaker: a warning only


@dataclass(frozen=True)
class FailureFlags:
    """The failure detector's status (PX4 ``failure_detector_status`` roll/pitch bits).

    Attributes
    ----------
    roll, pitch : bool
        Roll (pitch) beyond its limit for longer than its trigger time.
    """
    roll: bool = False
    pitch: bool = False

    @property
    def critical(self) -> bool:
        """A critical failure (PX4 ``fd_critical_failure``: roll or pitch here)."""
        return self.roll or self.pitch


#: the four possible flag values (immutable, shared)
_FLAGS = {(r, q): FailureFlags(r, q) for r in (False, True) for q in (False, True)}
#: the flags without a failure (:meth:`FailureDetector.update` returns this very object then: ``is`` tests it)
NO_FAILURE = _FLAGS[False, False]


class _Hysteresis:
    """PX4 ``systemlib::Hysteresis`` with a delay from false to true only: the state follows a false input at once."""

    def __init__(self):
        self.state = False
        self._since_us: int | None = None

    def update(self, value: bool, t_us: int, delay_us: int) -> bool:
        if not value:
            self.state = False
            self._since_us = None
        elif not self.state:
            if self._since_us is None:
                self._since_us = t_us
            if t_us - self._since_us >= delay_us:
                self.state = True
        return self.state


class FailureDetector:
    """Roll/pitch failure detection over the estimated attitude (PX4 ``FailureDetector``).

    Parameters
    ----------
    params : mapping of str to float
        Parameter store (read live): ``FD_FAIL_R``, ``FD_FAIL_P``, ``FD_FAIL_R_TTRI``, ``FD_FAIL_P_TTRI``.
    """

    #: let the commander take :data:`NO_FAILURE` without the call while :attr:`idle` and both angles are within
    #: their limits (what :meth:`update` returns there, changing nothing); False: every pass calls it (the tests
    #: compare)
    idle_skip = True

    def __init__(self, params):
        self.p = params
        self._roll = _Hysteresis()
        self._pitch = _Hysteresis()
        self.flags = FailureFlags()
        #: both hysteresis cleared and unstarted (the flags are :data:`NO_FAILURE`): an update with both angles
        #: within their limits changes nothing
        self.idle = True
        self._limits_version = None        # parameter version of the cached limits (None: read every update)
        self._limits = (0.0, 0.0, 0, 0)

    def _read_limits(self) -> tuple:
        """(max roll rad, max pitch rad, roll delay us, pitch delay us), cached per parameter version."""
        p = self.p
        version = getattr(p, "version", None)
        if version is None or version != self._limits_version:
            self._limits_version = version
            self._limits = (abs(math.radians(p["FD_FAIL_R"])), abs(math.radians(p["FD_FAIL_P"])),
                            int(p["FD_FAIL_R_TTRI"] * 1e6), int(p["FD_FAIL_P_TTRI"] * 1e6))
        return self._limits

    def update(self, t_us: int, roll_rad: float, pitch_rad: float, attitude_control: bool = True) -> FailureFlags:
        """One detector step.

        Parameters
        ----------
        t_us : int
            Time, us.
        roll_rad, pitch_rad : float
            Estimated ZYX Euler roll and pitch, rad (body FRD -> NED).
        attitude_control : bool
            Attitude control is engaged; without it the flags are cleared (PX4).

        Returns
        -------
        FailureFlags
            The flags now (also kept in :attr:`flags`; the four values are shared constants).
        """
        if not attitude_control:
            self._roll.update(False, t_us, 0)
            self._pitch.update(False, t_us, 0)
            self.flags = NO_FAILURE
            self.idle = True
            return NO_FAILURE
        p = self.p
        version = getattr(p, "version", None)
        if version is None or version != self._limits_version:
            self._read_limits()
        max_r, max_p, delay_r_us, delay_p_us = self._limits
        roll_bad = max_r > 1e-7 and abs(roll_rad) > max_r
        pitch_bad = max_p > 1e-7 and abs(pitch_rad) > max_p
        hr, hp = self._roll, self._pitch
        # _Hysteresis.update, skipped where it is the identity (a false input on a cleared, unstarted hysteresis)
        r = hr.update(roll_bad, t_us, delay_r_us) if roll_bad or hr.state or hr._since_us is not None else False
        q = hp.update(pitch_bad, t_us, delay_p_us) if pitch_bad or hp.state or hp._since_us is not None else False
        self.flags = flags = NO_FAILURE if not (r or q) else _FLAGS[r, q]
        self.idle = not (r or q or hr._since_us is not None or hp._since_us is not None)
        return flags


def critical_failure_action(params, t_us: int, t_armed_us: int) -> CriticalAction:
    """The action for a critical failure now (PX4 v1.15 ``Failsafe::checkStateAndMode``).

    Parameters
    ----------
    params : mapping of str to float
        ``COM_LKDOWN_TKO``, ``COM_SPOOLUP_TIME`` (s) and ``CBRK_FLIGHTTERM``.
    t_us : int
        Time, us.
    t_armed_us : int
        Time of the arming, us.

    Returns
    -------
    CriticalAction
        DISARM within ``COM_LKDOWN_TKO + COM_SPOOLUP_TIME`` of arming, else TERMINATE unless
        ``CBRK_FLIGHTTERM`` is 121212, else WARN.
    """
    window_us = (params["COM_LKDOWN_TKO"] + params["COM_SPOOLUP_TIME"]) * 1e6
    if t_us < t_armed_us + window_us:
        return CriticalAction.DISARM
    if int(params["CBRK_FLIGHTTERM"]) != CBRK_FLIGHTTERM_KEY:
        return CriticalAction.TERMINATE
    return CriticalAction.WARN
