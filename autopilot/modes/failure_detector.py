"""Failure detector: attitude failures from the stack's own estimate (PX4 ``commander/failure_detector``).

PX4's ``FailureDetector::updateAttitudeStatus`` flags a roll (pitch) failure when ``|roll|`` (``|pitch|``)
of the estimated attitude exceeds ``FD_FAIL_R`` (``FD_FAIL_P``) continuously for ``FD_FAIL_R_TTRI``
(``FD_FAIL_P_TTRI``); a threshold of 0 disables the check; the flag clears as soon as the angle is back
within the limit (a hysteresis with a delay only on the way up).  It runs only while attitude control is
engaged (every mode here but ACRO).  What the commander does with a critical failure is PX4 v1.15's
``Failsafe::checkStateAndMode`` (:func:`critical_failure_action`): within ``COM_LKDOWN_TKO`` +
``COM_SPOOLUP_TIME`` of arming, disarm; later, flight termination unless the ``CBRK_FLIGHTTERM``
circuit breaker (121212, PX4's default) disables it, in which case only a warning.

Motor failures (:class:`MotorFailureDetector`) are PX4 v1.15's ``FailureDetector::updateMotorStatus`` on
the ESC telemetry the stack receives: a motor commanded above ``FD_ACT_MOT_THR`` whose ESC draws less than
``thrust * FD_ACT_MOT_C2T`` amperes for ``FD_ACT_MOT_TOUT`` is failed (latched until disarm), and so is an
ESC whose telemetry stops for 300 ms; ``FD_ACT_EN`` 0 disables it.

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

#: ESC telemetry older than this is a failure of that motor (PX4 ``updateMotorStatus``: 300 ms)
ESC_TIMEOUT_US = 300_000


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


class MotorFailureDetector:
    """Motor failures from ESC telemetry against the stack's own commands (PX4 v1.15 ``updateMotorStatus``).

    Per motor, once its ESC has reported a non-zero current: the telemetry is older than 300 ms
    (:data:`ESC_TIMEOUT_US`), or the commanded thrust is above ``FD_ACT_MOT_THR`` while the current is
    below ``thrust * FD_ACT_MOT_C2T`` continuously for ``FD_ACT_MOT_TOUT`` (the under-current flag is
    latched while armed, as PX4's: a stopped motor must not look healthy again).  Disarmed, every flag
    clears.

    Parameters
    ----------
    params : mapping of str to float
        ``FD_ACT_EN``, ``FD_ACT_MOT_THR`` (norm), ``FD_ACT_MOT_C2T`` (A), ``FD_ACT_MOT_TOUT`` (ms), read live.

    Attributes
    ----------
    mask : int
        Failed motors, bit i = rotor index i (0-based; PX4 ``motor_failure_mask``).
    detected_us : dict of int to int
        Rotor index -> vehicle time its failure was first flagged, us.
    """

    #: take the short path where the per-motor loop is the identity (every motor reporting at one time, no
    #: timeout, no under-current, every hysteresis cleared); False runs the loop every update (the tests compare)
    fast_path = True

    def __init__(self, params):
        self.p = params
        self.mask = 0
        self.detected_us: dict[int, int] = {}
        self._reported: set[int] = set()
        self._under: list[_Hysteresis] = []
        self._last_t_us: list[int] = []
        self._current: tuple = ()
        self._limits_version = None        # parameter version of the cached limits (None: read every update)
        self._limits = (1, 0.0, 0.0, 0)
        # fast-path bookkeeping (see :attr:`fast_path`): every hysteresis cleared and unstarted; every entry of
        # ``_last_t_us`` the same time >= 0 (the last sample had every motor reporting)
        self._clear = True
        self._uniform = False
        # the steady path (see :meth:`update`): while it holds, ``_steady_n`` is the rotor count and
        # ``_steady_v`` the registry version it was entered with, the ESC time is the scalar ``_t_uniform``
        # (``_last_t_us`` is ``[_t_uniform] * n`` then: :meth:`esc_times`); -1 when it does not hold
        self._steady_n = -1
        self._steady_v = None
        self._t_uniform = -1

    def update(self, t_us: int, armed: bool, esc, motor_cmd) -> int:
        """One detector step.

        Parameters
        ----------
        t_us : int
            Vehicle time now, us.
        armed : bool
            Outputs armed (disarmed: every flag clears).
        esc : EscSample or None
            ESC telemetry received this tick (None: none arrived; the last one ages).
        motor_cmd : sequence of float
            The stack's normalised thrust command per motor of the previous tick, [0, 1] (0 for a stopped motor).

        Returns
        -------
        int
            The failure mask (also :attr:`mask`).
        """
        n = len(motor_cmd)
        if n == self._steady_n and armed and self.p.version == self._steady_v:
            # the steady path: the last update took the short return below with the limits of this version,
            # every motor reporting at one time (kept as the scalar _t_uniform), every hysteresis cleared; the
            # same tests as there, on the same values, one call (anything else: the full update below)
            if esc is None:
                t_esc, cur = self._t_uniform, self._current
            else:
                t_esc, cur = esc.t_us, esc.current_a
            if t_esc >= 0 and len(cur) >= n and t_us <= t_esc + ESC_TIMEOUT_US:
                c2t = self._limits[2]
                for m, c in zip(motor_cmd, cur):
                    if m < 0.0 or c < m * c2t:
                        break
                else:
                    self._t_uniform, self._current = t_esc, cur
                    self.mask = 0
                    return 0
        if self._steady_n >= 0:         # leaving the steady path: the per-motor times as the full update keeps them
            self._last_t_us = [self._t_uniform] * self._steady_n
            self._steady_n = -1
        if len(self._under) != n:
            self._under = [_Hysteresis() for _ in range(n)]
            self._last_t_us = [-1] * n
            self._clear, self._uniform = True, False
        if esc is not None:
            last_t = self._last_t_us
            cur = esc.current_a
            if len(cur) >= n and (self._uniform or min(last_t, default=0) >= 0):
                t_esc = esc.t_us
                self._last_t_us = [t_esc] * n             # every motor reporting (the loop below, at once)
                self._uniform = t_esc >= 0
            else:
                for i, c in enumerate(cur[:n]):
                    if c > 1e-6 or last_t[i] >= 0:
                        last_t[i] = esc.t_us               # reporting (PX4: checks start at a non-zero current)
                self._uniform = False
            self._current = cur
        p = self.p
        version = getattr(p, "version", None)
        if version is None or version != self._limits_version:
            self._limits_version = version
            self._limits = (p["FD_ACT_EN"], p["FD_ACT_MOT_THR"], p["FD_ACT_MOT_C2T"], int(p["FD_ACT_MOT_TOUT"]) * 1000)
        enabled, thr, c2t, tout_us = self._limits
        if not armed or not enabled:
            if not (self._clear and self.fast_path):     # (update(False) on a cleared hysteresis: the identity)
                for h in self._under:
                    h.update(False, t_us, 0)
                self._clear = True
            self.mask = 0
            self.detected_us.clear()
            if not armed:
                self._last_t_us = [-1] * n
                self._uniform = False
            return 0
        if self._uniform and self._clear and self.fast_path and n and t_us <= self._last_t_us[0] + ESC_TIMEOUT_US:
            # every motor reporting at one time, none timed out, every hysteresis cleared: the loop below sets
            # no bit and moves no hysteresis unless some motor is under-current (then it runs)
            cur = self._current
            # no motor draws less than its command's current: per motor, a command >= 0 (then thrust = abs(m) = m,
            # and thrust * c2t is m * c2t; -0.0 included) or NaN (thrust 0, never under-current; both comparisons are
            # False for it) and a current not below m * c2t is not under-current whatever FD_ACT_MOT_THR is (a plain
            # loop: float compares, cheaper than min()/max() over the tuples)
            for m, c in zip(motor_cmd, cur):
                if m < 0.0 or c < m * c2t:
                    break
            else:
                self.mask = 0
                if version is not None:         # the next update may take the steady path
                    self._steady_n, self._steady_v, self._t_uniform = n, version, self._last_t_us[0]
                return 0
            for i in range(n):
                m = motor_cmd[i]
                thrust = abs(m) if m == m else 0.0
                if thrust > thr and cur[i] < thrust * c2t:
                    break
            else:
                self.mask = 0
                return 0
        return self._update_motors(t_us, n, motor_cmd, thr, c2t, tout_us)

    def esc_times(self) -> list[int]:
        """The vehicle time of each motor's last ESC report, us (-1: not reporting yet).

        Returns
        -------
        list of int
            One per rotor (the steady path keeps them as one scalar: the list is built here then).
        """
        if self._steady_n >= 0:
            return [self._t_uniform] * self._steady_n
        return list(self._last_t_us)

    def _update_motors(self, t_us: int, n: int, motor_cmd, thr: float, c2t: float, tout_us: int) -> int:
        """The per-motor timeout and under-current checks of :meth:`update` (armed, check enabled)."""
        mask = 0
        last_t, under_h, cur = self._last_t_us, self._under, self._current
        for i in range(n):
            last = last_t[i]
            if last < 0:
                continue
            timeout = t_us > last + ESC_TIMEOUT_US
            m = motor_cmd[i]
            thrust = abs(m) if m == m else 0.0
            h = under_h[i]
            if not h.state:
                under = thrust > thr and cur[i] < thrust * c2t and not timeout
                if under or h._since_us is not None:      # (a false input on a cleared hysteresis: the identity)
                    h.update(under, t_us, tout_us)
            if timeout or h.state:
                mask |= 1 << i
                self.detected_us.setdefault(i, t_us)
        self._clear = not any(h.state or h._since_us is not None for h in under_h)
        self.mask = mask
        return mask

    def newly_failed(self) -> list[int]:
        """Motors flagged since the last call (each reported once per arming), 0-based rotor indices.

        Returns
        -------
        list of int
            Rotor indices, ascending.
        """
        if not self.mask:
            self._reported.clear()
            return []
        new = [i for i in range(len(self._under)) if self.mask >> i & 1 and i not in self._reported]
        self._reported.update(new)
        if not self.mask:
            self._reported.clear()
        return new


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
