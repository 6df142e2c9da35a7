"""Motor faults of the simulated plant and a schedule of them (pure: no clock, no I/O).

A :class:`MotorFault` says what is wrong with one rotor's ESC/motor; the simulator applies it to the
plant (:meth:`sitl.lockstep.Simulation.set_motor_fault`), never to the flight stack, which has to find
out from its own signals.  :func:`parse_fault_spec` reads the command line's ``--fail`` text::

    motor3:off@20            motor 3 (1-based, as PX4 and MAVSDK print it) stops at t = 20 s
    motor2:partial=0.5@12.5  motor 2 gives at most half its thrust from t = 12.5 s
    motor1:stuck@5           motor 1's speed setpoint is frozen at its value at t = 5 s
    motor1:ok@30             motor 1 works again from t = 30 s

Times are simulation (vehicle) time in seconds.  :class:`FaultSchedule` hands out each scheduled fault
once, at the first control tick at or after its time.
"""
from __future__ import annotations

import enum
import math
import re
from dataclasses import dataclass


class FaultKind(enum.Enum):
    """What a faulty rotor does (PX4 FAILURE_TYPE names where one exists)."""
    OK = "ok"             #: no fault (restores a rotor)
    OFF = "off"           #: the ESC stops driving the motor: the rotor spins down to 0
    STUCK = "stuck"       #: the rotor's speed setpoint stays at its value at injection
    PARTIAL = "partial"   #: the rotor delivers only a fraction ``value`` of its thrust (max thrust scaled)


@dataclass(frozen=True)
class MotorFault:
    """A fault of one rotor.

    Attributes
    ----------
    index0 : int
        Rotor index, 0-based, in the airframe's rotor order (motor ``index0 + 1`` as PX4 prints it).
    kind : FaultKind
        What the rotor does.
    value : float
        For :attr:`FaultKind.PARTIAL`: the thrust fraction in [0, 1] (thrust at every command scaled by it);
        ignored (1.0) otherwise.
    """
    index0: int
    kind: FaultKind
    value: float = 1.0

    def __post_init__(self):
        if self.index0 < 0:
            raise ValueError(f"motor index {self.index0}: must be >= 0")
        if self.kind is FaultKind.PARTIAL and not (0.0 <= self.value <= 1.0):
            raise ValueError(f"partial thrust fraction {self.value}: must be in [0, 1]")

    @property
    def motor(self) -> int:
        """Motor number, 1-based (as PX4 and MAVSDK print it)."""
        return self.index0 + 1

    def describe(self) -> str:
        """Short text for logs, e.g. ``"motor3 off"`` or ``"motor2 partial=0.5"``.

        Returns
        -------
        str
            The fault in the ``--fail`` spelling without its time.
        """
        if self.kind is FaultKind.PARTIAL:
            return f"motor{self.motor} partial={self.value:g}"
        return f"motor{self.motor} {self.kind.value}"


@dataclass(frozen=True)
class ScheduledFault:
    """A motor fault that starts at a given vehicle time.

    Attributes
    ----------
    t_us : int
        Vehicle (simulation) time at which the fault starts, us.
    fault : MotorFault
        The fault.
    """
    t_us: int
    fault: MotorFault


_TOKEN = re.compile(r"^motor(\d+):(off|stuck|ok|partial=([^@]+))@(.+)$", re.IGNORECASE)


def parse_fault_spec(text: str) -> list[ScheduledFault]:
    """Parse a ``--fail`` specification (one or more comma-separated tokens).

    Parameters
    ----------
    text : str
        ``motorN:KIND@T`` tokens separated by commas: N the 1-based motor number, KIND ``off``, ``stuck``,
        ``ok`` or ``partial=F`` (F the thrust fraction 0..1), T the start time in s of simulation time.

    Returns
    -------
    list of ScheduledFault
        One per token, in the given order.

    Raises
    ------
    ValueError
        One line naming the bad token.
    """
    out = []
    for token in (t.strip() for t in text.split(",")):
        m = _TOKEN.match(token)
        if not m:
            raise ValueError(f"--fail {token!r}: expected motorN:off|stuck|ok|partial=F@T (N from 1, T in s)")
        number, kind_text, frac_text, t_text = m.groups()
        try:
            t_s = float(t_text)
            frac = float(frac_text) if frac_text is not None else 1.0
        except ValueError:
            raise ValueError(f"--fail {token!r}: time and fraction must be numbers") from None
        if not (math.isfinite(t_s) and t_s >= 0.0):
            raise ValueError(f"--fail {token!r}: time must be >= 0 s")
        if int(number) < 1:
            raise ValueError(f"--fail {token!r}: motors are numbered from 1")
        if not (0.0 <= frac <= 1.0):
            raise ValueError(f"--fail {token!r}: partial thrust fraction must be in [0, 1]")
        kind = FaultKind.PARTIAL if frac_text is not None else FaultKind(kind_text.lower())
        out.append(ScheduledFault(int(round(t_s * 1e6)), MotorFault(int(number) - 1, kind, frac)))
    return out


class FaultSchedule:
    """Scheduled motor faults, each handed out once when its time has come.

    Parameters
    ----------
    faults : iterable of ScheduledFault
        The faults (any order; equal times keep their given order).
    """

    def __init__(self, faults=()):
        self._pending = sorted(faults, key=lambda f: f.t_us)

    @property
    def pending(self) -> list[ScheduledFault]:
        """The faults not yet handed out, by start time."""
        return list(self._pending)

    def add(self, fault: ScheduledFault) -> None:
        """Schedule one more fault.

        Parameters
        ----------
        fault : ScheduledFault
            The fault and its start time (vehicle time, us).
        """
        self._pending.append(fault)
        self._pending.sort(key=lambda f: f.t_us)

    def due(self, t_us: int) -> list[MotorFault]:
        """The faults whose start time is at or before ``t_us`` and that were not handed out yet.

        Parameters
        ----------
        t_us : int
            Vehicle time now, us.

        Returns
        -------
        list of MotorFault
            In start-time order; each fault is returned by exactly one call.
        """
        p = self._pending
        if not p or p[0].t_us > t_us:          # the common case: nothing due
            return []
        n = 0
        while n < len(self._pending) and self._pending[n].t_us <= t_us:
            n += 1
        due, self._pending = self._pending[:n], self._pending[n:]
        return [f.fault for f in due]


def faults_for_command(n_rotors: int, motor: int, kind: str, fraction: float = 1.0) -> list[MotorFault] | None:
    """The plant faults a MAV_CMD_INJECT_FAILURE motor command asks for (PX4 FailureInjector's instance rule).

    Parameters
    ----------
    n_rotors : int
        Number of rotors of the airframe.
    motor : int
        Motor number 1..n (1-based), 0 = every motor.
    kind : str
        A :class:`FaultKind` value: ``"ok"``, ``"off"``, ``"stuck"`` or ``"partial"``.
    fraction : float
        Thrust fraction of a partial failure, [0, 1].

    Returns
    -------
    list of MotorFault or None
        One fault per affected rotor; None if the airframe has no such motor.
    """
    if not 0 <= motor <= n_rotors:
        return None
    k = FaultKind(kind)
    value = fraction if k is FaultKind.PARTIAL else 1.0
    return [MotorFault(i, k, value) for i in (range(n_rotors) if motor == 0 else [motor - 1])]
