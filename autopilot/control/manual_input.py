"""Manual control input: MANUAL_CONTROL sticks in PX4's convention and their liveness (pure).

* :class:`Sticks` is PX4's ``manual_control_setpoint`` (``mavlink_receiver.cpp handle_message_manual_control``:
  pitch = x, roll = y, throttle = 2 z - 1, yaw = r).
* :class:`ManualControlMonitor` (PX4 ``rcAndDataLinkCheck.cpp`` and ``failsafe.cpp``): sticks older than
  ``COM_RC_LOSS_T`` (or never received) are lost when ``COM_RC_IN_MODE`` expects them; sticks already absent
  when arming do not count as a loss until they have been seen (``_manual_control_lost_at_arming``).
"""
from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

from autopilot.mav_enums import SEV_CRITICAL, SEV_INFO
from autopilot.params import ParamDef

PARAMS = (
    ParamDef("COM_RC_LOSS_T", 0.5, 0.0, 35.0, "s", "Manual control loss time-out"),
)


class RcInMode(IntEnum):
    """``COM_RC_IN_MODE``: where manual control (sticks) may come from."""
    RC_ONLY = 0                  #: RC transmitter only (this simulator has none: MANUAL_CONTROL is ignored)
    MAVLINK_ONLY = 1             #: MANUAL_CONTROL (joystick) only
    RC_AND_MAVLINK_FALLBACK = 2  #: RC preferred, MANUAL_CONTROL as fallback
    RC_OR_MAVLINK_KEEP_FIRST = 3  #: whichever is seen first
    DISABLED = 4                 #: no stick input: stick-flown modes unavailable, no stick-loss failsafe


def sticks_expected(com_rc_in_mode: int) -> bool:
    """``COM_RC_IN_MODE`` expects sticks (anything but 4): losing them is a failsafe.

    Parameters
    ----------
    com_rc_in_mode : int
        ``COM_RC_IN_MODE`` value.

    Returns
    -------
    bool
    """
    return int(com_rc_in_mode) != RcInMode.DISABLED


def mavlink_sticks_accepted(com_rc_in_mode: int) -> bool:
    """MANUAL_CONTROL counts as stick input under this ``COM_RC_IN_MODE`` (1, 2 or 3).

    Parameters
    ----------
    com_rc_in_mode : int
        ``COM_RC_IN_MODE`` value.

    Returns
    -------
    bool
    """
    return int(com_rc_in_mode) in (RcInMode.MAVLINK_ONLY, RcInMode.RC_AND_MAVLINK_FALLBACK,
                                   RcInMode.RC_OR_MAVLINK_KEEP_FIRST)


@dataclass(frozen=True)
class Sticks:
    """Sticks in PX4's ``manual_control_setpoint`` convention.

    Attributes
    ----------
    pitch : float
        Pitch stick, [-1, 1], forward (nose down) positive (MANUAL_CONTROL ``x``).
    roll : float
        Roll stick, [-1, 1], right positive (``y``).
    throttle : float
        Throttle, [-1, 1], -1 low, 0 centred (``2 z - 1``).
    yaw : float
        Yaw stick, [-1, 1], clockwise positive (``r``).
    """
    pitch: float
    roll: float
    throttle: float
    yaw: float

    @classmethod
    def from_manual(cls, x: float, y: float, z: float, r: float) -> "Sticks":
        """Sticks from normalised MANUAL_CONTROL axes.

        Parameters
        ----------
        x, y, r : float
            Pitch, roll and yaw sticks, [-1, 1].
        z : float
            Throttle, [0, 1].

        Returns
        -------
        Sticks
        """
        return cls(x, y, 2.0 * z - 1.0, r)

    @property
    def throttle_01(self) -> float:
        """Throttle in [0, 1] (``(throttle + 1) / 2``)."""
        return (self.throttle + 1.0) * 0.5


CENTRED = Sticks(0.0, 0.0, 0.0, 0.0)


@dataclass(frozen=True)
class ManualControlStatus:
    """The manual-control state of one tick (PX4 ``manual_control_signal_lost`` and friends).

    Attributes
    ----------
    expected : bool
        ``COM_RC_IN_MODE`` expects sticks (not 4).
    present : bool
        Accepted sticks newer than ``COM_RC_LOSS_T``.
    lost : bool
        Not present (PX4 ``manual_control_signal_lost``): the stick-flown modes can be neither entered nor armed.
    loss_failsafe : bool
        Expected, armed, lost, and the loss counts: the sticks were not already absent at arming (PX4
        ``_manual_control_lost_at_arming``, cleared once sticks are seen).
    sticks : Sticks
        The sticks to fly on (:data:`CENTRED` when not present).
    """
    expected: bool
    present: bool
    lost: bool
    loss_failsafe: bool
    sticks: Sticks


class ManualControlMonitor:
    """Stick liveness (``COM_RC_IN_MODE``, ``COM_RC_LOSS_T``), the loss/regain texts and the lost-at-arming rule.

    Attributes
    ----------
    status : ManualControlStatus
        The state after the last :meth:`update`.
    """

    #: return at once from an update without sticks that would change nothing (see :meth:`update`); False runs
    #: every update in full (the tests compare)
    absent_skip = True

    def __init__(self):
        self._last_valid_us = None       # last tick the sticks were present
        self._lost_at_arming = True
        self._was_armed = False
        self._was_lost = False
        self.status = ManualControlStatus(False, False, False, False, CENTRED)
        self._pv_params = self._pv_version = None     # the parameters of _pv and their registry version
        self._pv = (False, False, 0.0)                # (sticks expected, MANUAL_CONTROL accepted, loss time-out us)
        self._sticks_of = None                        # the (x, y, z, r) tuple ``_sticks`` was made from
        self._sticks = CENTRED
        self._absent_armed = None                     # the armed flag of the last update without sticks (see update)

    def update(self, t_us: int, manual, manual_t_us: int, armed: bool, params) -> list:
        """One tick.

        Parameters
        ----------
        t_us : int
            Vehicle time, us.
        manual : tuple of 4 float or None
            Latest MANUAL_CONTROL ``(x, y, z, r)`` (x, y, r in [-1, 1], z in [0, 1]); None before any.
        manual_t_us : int
            Vehicle time it was received, us.
        armed : bool
            Armed now.
        params : mapping of str to float
            ``COM_RC_IN_MODE``, ``COM_RC_LOSS_T``.

        Returns
        -------
        list of (int, str)
            Status texts (MAV_SEVERITY, text): "Manual control lost" (critical) when sticks that were present
            time out, "Manual control regained after N s" (info) when they return.
        """
        version = getattr(params, "version", None)
        if version is None or version != self._pv_version or params is not self._pv_params:
            self._pv_params, self._pv_version = params, version      # read once per registry version
            mode = params["COM_RC_IN_MODE"]
            expected = sticks_expected(mode)
            self._pv = (expected, expected and mavlink_sticks_accepted(mode), params["COM_RC_LOSS_T"] * 1e6)
            self._absent_armed = None
        expected, accepted, loss_us = self._pv
        if (manual is None or not accepted) and armed is self._absent_armed and self.absent_skip:
            # absent sticks again after an update without sticks, armed as then, the same parameters: the update
            # below would change nothing and say nothing (no text: lost was already seen; the lost-at-arming flag
            # and the status are what they were)
            return []
        present = accepted and manual is not None and t_us - manual_t_us <= loss_us
        lost = not present
        texts = []
        if lost and expected and not self._was_lost and self._last_valid_us is not None:
            texts.append((SEV_CRITICAL, "Manual control lost"))
        elif present and self._was_lost and self._last_valid_us is not None:
            texts.append((SEV_INFO, f"Manual control regained after {(t_us - self._last_valid_us) * 1e-6:.1f} s"))
        if present:
            self._last_valid_us = t_us
        if not lost:
            self._lost_at_arming = False
        if (armed and not self._was_armed) or not armed:
            self._lost_at_arming = lost
        self._was_armed = armed
        self._was_lost = lost
        if present:
            if manual is not self._sticks_of:            # (the same tuple object: the same sticks)
                self._sticks_of, self._sticks = manual, Sticks.from_manual(*manual)
            sticks = self._sticks
        else:
            sticks = CENTRED
        loss_failsafe = expected and armed and lost and not self._lost_at_arming
        st = self.status
        if not (st.sticks is sticks and st.lost is lost and st.loss_failsafe is loss_failsafe
                and st.present is present and st.expected is expected):
            # (a frozen value: the one with these very field objects is kept)
            self.status = ManualControlStatus(expected, present, lost, loss_failsafe, sticks)
        self._absent_armed = None if present else armed
        return texts
