"""Motor failures from ESC telemetry (PX4 v1.15 ``FailureDetector::updateMotorStatus``).

A motor commanded above ``FD_ACT_MOT_THR`` whose ESC draws less than ``thrust * FD_ACT_MOT_C2T`` amperes for
``FD_ACT_MOT_TOUT`` is failed (latched until disarm), and so is an ESC whose telemetry stops for 300 ms;
``FD_ACT_EN`` 0 disables it (the parameters are declared with the attitude checks in
:mod:`autopilot.modes.failure_detector`).  Split out of that module (moved verbatim) to keep it short.

Pure: time, the ESC telemetry and the stack's own motor commands in, a failure mask out.
"""
from __future__ import annotations

from autopilot.modes.failure_detector import _Hysteresis

#: ESC telemetry older than this is a failure of that motor (PX4 ``updateMotorStatus``: 300 ms)
ESC_TIMEOUT_US = 300_000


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
