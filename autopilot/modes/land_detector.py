"""Land detector for a multicopter (PX4 ``land_detector``, its three stages folded into one 0.9 s timer).

Pure logic: :meth:`LandDetector.update` takes the time, whether the vehicle is landed now and a
:class:`LandDetectorInput`, and returns a :class:`LandEvent`; the commander owns the ``landed`` flag
and applies the event.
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
)

#: ground contact must last this long before "landed" (350 + 250 + 300 ms of PX4's three stages)
GROUND_CONTACT_TIME_US = 900_000


def _max_abs(v) -> float:
    """``max(abs(v[0]), abs(v[1]), abs(v[2]))``."""
    r0, r1, r2 = v
    return max(abs(r0), abs(r1), abs(r2))


class LandEvent(Enum):
    """What the land detector saw this tick."""
    NONE = 0
    TAKEOFF = 1      #: was landed, is flying now
    LANDED = 2       #: was flying, touched down (ground contact held for :data:`GROUND_CONTACT_TIME_US`)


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
    """
    pos_ned_m: tuple
    vel_ned_m_s: tuple
    rate_frd_rad_s: tuple
    thrust_norm: float
    hover_thrust: float
    descending: bool
    home_ned_m: tuple | None
    takeoff_allowed: bool


class LandDetector:
    """Multicopter land/takeoff detection.

    Parameters
    ----------
    params : mapping of str to float
        Parameter store (reads ``LNDMC_*``, ``MPC_THR_MIN``, ``MPC_LAND_SPEED`` at each update).
    """

    #: let the commander skip the call while flying without a descent wish (no ground contact then: the update
    #: would only clear the contact timer); False: every pass calls :meth:`update` (the tests compare)
    flight_skip = True

    def __init__(self, params):
        self.p = params
        self._ground_contact_since_us: int | None = None
        # NED down of the position where the last landing was detected, m: the takeoff check's ground reference
        # (home's altitude is another place's: landed away from home on an estimate 0.5 m off home's, a takeoff
        # was detected 2 s after the touchdown and the vehicle sat armed on the ground for a minute)
        self._touchdown_down_m: float | None = None
        self._limits_version = None        # parameter version of the cached limits (None: read every update)
        self._limits = (0.0, 0.0, 0.0, 0.0)

    def _read_limits(self) -> tuple:
        """(MPC_THR_MIN, vertical speed limit m/s, LNDMC_XY_VEL_MAX m/s, LNDMC_ROT_MAX rad/s), per parameter version."""
        p = self.p
        version = getattr(p, "version", None)
        if version is None or version != self._limits_version:
            self._limits_version = version
            self._limits = (p["MPC_THR_MIN"], min(0.5 * 0.9 * p["MPC_LAND_SPEED"], p["LNDMC_Z_VEL_MAX"]),
                            p["LNDMC_XY_VEL_MAX"], math.radians(p["LNDMC_ROT_MAX"]))
        return self._limits

    def update(self, t_us: int, landed: bool, inp: LandDetectorInput) -> LandEvent:
        """One detection step.

        While landed, a takeoff is detected when allowed and the vehicle climbs (up faster than
        0.3 m/s, or more than 0.3 m above the ground after a climb cue; the ground is where the last landing was
        detected, home's altitude before the first one).  While flying, ground contact is
        low vertical and horizontal speed, low rotation, low thrust and a descent wish; held for
        :data:`GROUND_CONTACT_TIME_US` it means landed.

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
                        return LandEvent.TAKEOFF
            return _NONE
        version = getattr(self.p, "version", None)
        if version is None or version != self._limits_version:
            self._read_limits()
        thr_min, z_vel_max, xy_vel_max, rot_max = self._limits
        # (the horizontal speed, the rotation and the low-thrust test are evaluated only where the conjunction
        # gets to them)
        ground_contact = (abs(vz) < z_vel_max and math.hypot(vel[0], vel[1]) < xy_vel_max and inp.descending
                          and _max_abs(inp.rate_frd_rad_s) < rot_max
                          and inp.thrust_norm < thr_min + 0.3 * (inp.hover_thrust - thr_min) + 0.05)
        if ground_contact:
            if self._ground_contact_since_us is None:
                self._ground_contact_since_us = t_us
            if t_us - self._ground_contact_since_us >= GROUND_CONTACT_TIME_US:
                self._ground_contact_since_us = None
                self._touchdown_down_m = inp.pos_ned_m[2]
                return LandEvent.LANDED
        else:
            self._ground_contact_since_us = None
        return _NONE
