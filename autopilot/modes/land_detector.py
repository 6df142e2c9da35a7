"""Land detector for a multicopter (PX4 v1.15 ``land_detector``: ground contact, maybe landed, landed).

Pure logic: :meth:`LandDetector.update` takes the time, whether the vehicle is landed now and a
:class:`LandDetectorInput`, and returns a :class:`LandEvent`; the commander owns the ``landed`` flag
and applies the event.  While flying, the detector goes through PX4's three hysteresis stages, each
``LNDMC_TRIG_TIME`` / 3 long (PX4 ``MulticopterLandDetector::_set_hysteresis_factor``):

1. **ground contact**: low thrust (at most ``MPC_THR_MIN`` + 60 % of the range up to the hover thrust while the
   hover-thrust estimate is valid, 30 % otherwise), a commanded descent (until maybe landed), horizontal speed at
   most ``LNDMC_XY_VEL_MAX`` and vertical speed at most min(0.5 * 0.9 * ``MPC_LAND_SPEED``, ``LNDMC_Z_VEL_MAX``)
   (2.5 times that while maybe landed).  The flight stack then cuts the thrust to ``MPC_THR_MIN`` with the
   attitude level (PX4 ``MulticopterPositionControl``: ``flying_but_ground_contact``), which is what lets the next
   stage see minimal thrust;
2. **maybe landed**: thrust at most ``MPC_THR_MIN`` + 10 % of the range, roll/pitch rate at most ``LNDMC_ROT_MAX``
   (2.5 times while maybe landed), and ground contact;
3. **landed**: maybe landed.

A stage turns on when its condition held for the stage time and off at once when it fails; each stage reads
the previous update's state of the one before it, as PX4's ``LandDetector::Run`` does.  With the defaults the
vehicle is landed 1.0 s after the ground-contact conditions start to hold (the PX4 v1.15.3 reference ULog of
flow 3: ground contact, maybe landed and landed 0.336 s apart).
"""
from __future__ import annotations

import math
from typing import NamedTuple
from enum import Enum

from autopilot.params import ParamDef

PARAMS = (
    ParamDef("LNDMC_Z_VEL_MAX", 0.25, 0.1, 10.0, "m/s", "Land detector: max vertical speed"),
    ParamDef("LNDMC_XY_VEL_MAX", 1.5, 0.1, 10.0, "m/s", "Land detector: max horizontal speed"),
    ParamDef("LNDMC_ROT_MAX", 20.0, 5.0, 360.0, "deg/s", "Land detector: max rotation rate"),
    ParamDef("LNDMC_TRIG_TIME", 1.0, 0.1, 10.0, "s",
             "Land detector: total time of its three stages (ground contact, maybe landed, landed)"),
)

#: PX4's thresholds, as fractions of the thrust range from MPC_THR_MIN to the hover thrust
LOW_THRUST_FRACTION = 0.3            #: ground contact: low thrust without a valid hover-thrust estimate
LOW_THRUST_FRACTION_HTE = 0.6        #: ... with one
MIN_THRUST_FRACTION = 0.1            #: maybe landed: minimal thrust
WIDEN = 2.5                          #: the vertical speed and rotation limits while maybe landed


class LandEvent(Enum):
    """What the land detector saw this tick."""
    NONE = 0
    TAKEOFF = 1      #: was landed, is flying now
    LANDED = 2       #: was flying, went through ground contact and maybe landed to landed


_NONE = LandEvent.NONE        # (a global: returned every tick)


class LandDetectorInput(NamedTuple):
    """What the land detector looks at.

    Attributes
    ----------
    pos_ned_m : tuple of 3 float
        Position, local NED, m.
    vel_ned_m_s : tuple of 3 float
        Velocity, local NED, m/s.
    rate_frd_rad_s : tuple of 3 float
        Body rates, FRD, rad/s.
    thrust_norm : float
        Collective thrust commanded last tick, normalised [0, 1].
    hover_thrust : float
        Hover thrust, normalised [0, 1].
    descending : bool
        The vehicle is trying to descend (landing, or thrust below 0.2).
    home_ned_m : tuple of 3 float or None
        Home position, local NED, m (None: no home; the origin's altitude is the reference).
    takeoff_allowed : bool
        Armed in a mode where a takeoff may be detected (or flying a reposition).
    hover_thrust_valid : bool
        The hover-thrust estimate is valid (PX4: the low-thrust test allows 60 % of the range instead of 30 %).
    """
    pos_ned_m: tuple
    vel_ned_m_s: tuple
    rate_frd_rad_s: tuple
    thrust_norm: float
    hover_thrust: float
    descending: bool
    home_ned_m: tuple | None
    takeoff_allowed: bool
    hover_thrust_valid: bool = False


class _Stage:
    """One PX4 ``systemlib::Hysteresis`` that turns on after its condition held ``on_us`` and off at once."""

    __slots__ = ("state", "_since_us")

    def __init__(self):
        self.state = False
        self._since_us: int | None = None       # when the condition began to hold while off (None: it does not)

    def update(self, condition: bool, t_us: int, on_us: int) -> None:
        """Feed this update's condition at ``t_us`` (us); ``on_us``: how long it must hold to turn on, us."""
        if not condition:
            self.state = False
            self._since_us = None
        elif not self.state:
            if self._since_us is None:
                self._since_us = t_us
            if t_us - self._since_us >= on_us:
                self.state = True
                self._since_us = None

    def clear(self) -> None:
        """Off, with no condition pending."""
        self.state = False
        self._since_us = None


class LandDetector:
    """Multicopter land/takeoff detection (PX4's three stages while flying; takeoff detection while landed).

    Parameters
    ----------
    params : mapping of str to float
        Parameter store (reads ``LNDMC_*``, ``MPC_THR_MIN``, ``MPC_LAND_SPEED``, once per parameter version).

    Attributes
    ----------
    ground_contact, maybe_landed : bool
        The first two stages' states (read by the commander; ``ground_contact`` makes the flight stack cut
        the thrust in flight, as PX4's position controller does).
    """

    #: let the commander skip the call while flying without a descent wish and no stage :attr:`active` (the update
    #: would only :meth:`clear` the stages); False: every pass calls :meth:`update`
    flight_skip = True

    def __init__(self, params):
        self.p = params
        self._contact = _Stage()
        self._maybe = _Stage()
        self._landed = _Stage()
        # NED down of the position where the last landing was detected, m: the takeoff check's ground reference
        # (home's altitude is another place's: landed away from home on an estimate 0.5 m off home's, a takeoff
        # was detected 2 s after the touchdown and the vehicle sat armed on the ground for a minute)
        self._touchdown_down_m: float | None = None
        self._limits_version = None        # parameter version of the cached limits (None: read every update)
        self._limits = (0.0, 0.0, 0.0, 0.0, 0)
        self._hte_valid = False            # the hover-thrust estimate's validity the low-thrust test uses

    @property
    def ground_contact(self) -> bool:
        """Stage 1, ground contact, is on."""
        return self._contact.state

    @property
    def maybe_landed(self) -> bool:
        """Stage 2, maybe landed, is on."""
        return self._maybe.state

    @property
    def active(self) -> bool:
        """Ground contact or maybe landed is on: an update without a descent wish may still move a stage (while
        neither is on, it turns every stage off: :meth:`clear` is the same)."""
        return self._contact.state or self._maybe.state

    def clear(self) -> None:
        """All three stages off (flying without a descent wish, or a takeoff)."""
        self._contact.clear()
        self._maybe.clear()
        self._landed.clear()

    def _read_limits(self) -> tuple:
        """(MPC_THR_MIN, vertical speed limit m/s, LNDMC_XY_VEL_MAX m/s, LNDMC_ROT_MAX rad/s, stage time us)."""
        p = self.p
        version = getattr(p, "version", None)
        if version is None or version != self._limits_version:
            self._limits_version = version
            self._limits = (p["MPC_THR_MIN"], min(0.5 * 0.9 * p["MPC_LAND_SPEED"], p["LNDMC_Z_VEL_MAX"]),
                            p["LNDMC_XY_VEL_MAX"], math.radians(p["LNDMC_ROT_MAX"]),
                            int(round(p["LNDMC_TRIG_TIME"] * 1e6 / 3)))
        return self._limits

    def update(self, t_us: int, landed: bool, inp: LandDetectorInput) -> LandEvent:
        """One detection step.

        While landed, a takeoff is detected when allowed and the vehicle climbs (up faster than
        0.3 m/s, or more than 0.3 m above the ground after a climb cue; the ground is where the last landing was
        detected, home's altitude before the first one).  While flying, the three stages of the module
        docstring; the third one on means landed.

        Parameters
        ----------
        t_us : int
            Time, us.
        landed : bool
            Whether the vehicle is landed now.
        inp : LandDetectorInput
            This tick's state.

        Returns
        -------
        LandEvent
            TAKEOFF, LANDED or NONE.
        """
        vel = inp.vel_ned_m_s
        vz = vel[2]
        if landed:
            if inp.takeoff_allowed:
                if self._touchdown_down_m is not None:
                    alt = self._touchdown_down_m - inp.pos_ned_m[2]
                else:
                    alt = (inp.home_ned_m[2] - inp.pos_ned_m[2]) if inp.home_ned_m is not None else -inp.pos_ned_m[2]
                if vz < -0.3 or alt > 0.5 or inp.thrust_norm > inp.hover_thrust * 1.05:
                    if alt > 0.3 or vz < -0.3:
                        self.clear()
                        return LandEvent.TAKEOFF
            return _NONE
        thr_min, z_vel_max, xy_vel_max, rot_max, stage_us = self._read_limits()
        if not inp.descending or inp.hover_thrust_valid:
            # PX4: an estimate that turns invalid during the descent is still taken as valid
            self._hte_valid = inp.hover_thrust_valid
        contact, maybe = self._contact, self._maybe
        was_maybe = maybe.state
        span = inp.hover_thrust - thr_min
        thrust = inp.thrust_norm
        widen = WIDEN if was_maybe else 1.0
        # each stage on the previous update's state of the one before it (PX4 LandDetector::Run)
        contact_now = (thrust <= thr_min + span * (LOW_THRUST_FRACTION_HTE if self._hte_valid
                                                   else LOW_THRUST_FRACTION)
                       and (inp.descending or was_maybe or self._landed.state)
                       and math.hypot(vel[0], vel[1]) <= xy_vel_max and abs(vz) <= z_vel_max * widen)
        rate = inp.rate_frd_rad_s
        maybe_now = (thrust <= thr_min + span * MIN_THRUST_FRACTION
                     and math.hypot(rate[0], rate[1]) <= rot_max * widen and contact.state)
        landed_now = was_maybe
        contact.update(contact_now, t_us, stage_us)
        maybe.update(maybe_now, t_us, stage_us)
        self._landed.update(landed_now, t_us, stage_us)
        if self._landed.state:
            self.clear()
            self._touchdown_down_m = inp.pos_ned_m[2]
            return LandEvent.LANDED
        return _NONE
