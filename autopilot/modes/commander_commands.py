"""The commander's ground-station command handlers (mixed into :class:`~autopilot.modes.commander.Commander`).

TAKEOFF, LAND, RTL, DO_REPOSITION, DO_CHANGE_SPEED, DO_SET_HOME and MISSION_START: each validates its
arguments against the commander's state and ends in ``set_mode`` / ``enter_mode``.  They live here only
to keep the commander's file short; they read and write the commander's attributes.
"""
from __future__ import annotations

from autopilot.frames import lla_to_ned
from autopilot.modes.commander_types import ACCEPTED, DENIED, NAN, TEMPORARILY_REJECTED
from autopilot.modes.home import Home
from autopilot.modes.mode_table import Mode
from autopilot.modes.navigator import GotoTarget


class CommanderCommands:
    """Command handlers of the commander; every method returns ``(MAV_RESULT, text for the pilot)``."""

    def takeoff(self, t_us: int, alt_amsl_m: float = NAN) -> tuple[int, str]:
        """MAV_CMD_NAV_TAKEOFF (disarmed: select TAKEOFF, the climb starts at arming, as QGC does it).

        Parameters
        ----------
        t_us : int
            Time, us.
        alt_amsl_m : float
            Target altitude AMSL, m (NaN: ``MIS_TAKEOFF_ALT`` above home).  A value more than 100 m below
            home is taken as relative to home (MAVProxy, generic MAVSDK).

        Returns
        -------
        tuple of (int, str)
            MAV_RESULT and the text for the pilot.
        """
        inp = self._last_in
        if inp is None or not inp.local_ok:
            return DENIED, "Takeoff denied: no position estimate"
        alt_rel = None
        if alt_amsl_m == alt_amsl_m:
            home_alt = self.home.alt_amsl_m if self.home else (inp.origin_lla[2] if inp.origin_lla else 0.0)
            alt_rel = alt_amsl_m - home_alt
            if alt_amsl_m < home_alt - 100.0:          # MAVProxy / generic MAVSDK send a relative altitude
                alt_rel = alt_amsl_m
            if not (0.0 < alt_rel <= 1000.0):
                return DENIED, f"Takeoff denied: altitude {alt_rel:.1f} m above home"
        if not self.armed:
            # QGroundControl sends NAV_TAKEOFF first and arms after the ACK
            self._takeoff_pending_alt = alt_rel
            self.enter_mode(Mode.TAKEOFF, t_us, takeoff_alt_rel=alt_rel)
            return ACCEPTED, ""
        if not self.landed and self.mode not in (Mode.TAKEOFF, Mode.HOLD):
            return TEMPORARILY_REJECTED, "Takeoff denied: already flying"
        self.enter_mode(Mode.TAKEOFF, t_us, takeoff_alt_rel=alt_rel)
        return ACCEPTED, ""

    def land(self, t_us: int) -> tuple[int, str]:
        """MAV_CMD_NAV_LAND: switch to LAND (see :meth:`set_mode`).

        Parameters
        ----------
        t_us : int
            Time, us.

        Returns
        -------
        tuple of (int, str)
            MAV_RESULT and the text for the pilot.
        """
        return self.set_mode(Mode.LAND, t_us)

    def rtl(self, t_us: int) -> tuple[int, str]:
        """MAV_CMD_NAV_RETURN_TO_LAUNCH: switch to RTL (see :meth:`set_mode`).

        Parameters
        ----------
        t_us : int
            Time, us.

        Returns
        -------
        tuple of (int, str)
            MAV_RESULT and the text for the pilot.
        """
        return self.set_mode(Mode.RTL, t_us)

    def reposition(self, t_us: int, lat_deg: float, lon_deg: float, alt_amsl_m: float, yaw_rad: float,
                   speed_m_s: float = NAN) -> tuple[int, str]:
        """DO_REPOSITION: fly to a point in HOLD.  NaN lat/lon/alt keep the current value; all NaN = Hold here.

        Parameters
        ----------
        t_us : int
            Time, us.
        lat_deg, lon_deg : float
            Target latitude / longitude, deg.
        alt_amsl_m : float
            Target altitude AMSL, m.
        yaw_rad : float
            Heading at the target, rad (NaN: keep).
        speed_m_s : float
            Horizontal speed, m/s (NaN or <= 0: unchanged in HOLD, else back to ``MPC_XY_CRUISE``).

        Returns
        -------
        tuple of (int, str)
            MAV_RESULT and the text for the pilot.
        """
        inp = self._last_in
        if inp is None or not inp.global_ok or inp.origin_lla is None:
            return DENIED, "Reposition denied: no global position"
        if not self.armed or self.landed:
            return TEMPORARILY_REJECTED, "Reposition denied: not flying"
        pos = inp.pos_ned_m
        if lat_deg != lat_deg and lon_deg != lon_deg and alt_amsl_m != alt_amsl_m:
            self.enter_mode(Mode.HOLD, t_us)
            return ACCEPTED, ""
        for v, lo, hi in ((lat_deg, -90, 90), (lon_deg, -180, 180)):
            if v == v and not (lo <= v <= hi):
                return DENIED, "Reposition denied: invalid coordinates"
        o = inp.origin_lla
        n, e, d = pos
        if lat_deg == lat_deg and lon_deg == lon_deg:
            n, e, _ = lla_to_ned(lat_deg, lon_deg, o[2], *o)
        if alt_amsl_m == alt_amsl_m:
            d = -(alt_amsl_m - o[2])
        target = (n, e, d)
        if speed_m_s == speed_m_s and speed_m_s > 0:
            self.nav.set_cruise_speed(speed_m_s)
        elif self.mode != Mode.HOLD:          # PX4: entering Loiter without a speed resets it to the default
            self.nav.set_cruise_speed(None)
        self.enter_mode(Mode.HOLD, t_us, goto=GotoTarget(target, yaw_rad))
        return ACCEPTED, ""

    def change_speed(self, t_us: int, speed_m_s: float) -> tuple[int, str]:
        """DO_CHANGE_SPEED: horizontal speed in the auto modes.

        Parameters
        ----------
        t_us : int
            Time, us.
        speed_m_s : float
            Speed, m/s (<= 0: back to ``MPC_XY_CRUISE``; above 30 or NaN refused).

        Returns
        -------
        tuple of (int, str)
            MAV_RESULT and the text for the pilot.
        """
        if not (speed_m_s == speed_m_s) or speed_m_s > 30:
            return DENIED, "Speed change denied"
        if speed_m_s <= 0:            # -1: back to the default
            self.nav.set_cruise_speed(None)
        else:
            self.nav.set_cruise_speed(speed_m_s)
        return ACCEPTED, ""

    def set_home(self, t_us: int, use_current: bool, lat_deg=NAN, lon_deg=NAN, alt_amsl_m=NAN) -> tuple[int, str]:
        """DO_SET_HOME: here, or at a given point.

        Parameters
        ----------
        t_us : int
            Time, us.
        use_current : bool
            Home at the current position.
        lat_deg, lon_deg : float
            Home latitude / longitude, deg.
        alt_amsl_m : float
            Home altitude AMSL, m.

        Returns
        -------
        tuple of (int, str)
            MAV_RESULT and the text for the pilot.
        """
        inp = self._last_in
        if inp is None or inp.origin_lla is None:
            return TEMPORARILY_REJECTED, "Set home denied: no position"
        if use_current:
            self._set_home_here(inp, t_us)
            return ACCEPTED, ""
        if not (lat_deg == lat_deg and lon_deg == lon_deg and alt_amsl_m == alt_amsl_m) or abs(lat_deg) > 90 or abs(lon_deg) > 180:
            return DENIED, "Set home denied: invalid position"
        ned = lla_to_ned(lat_deg, lon_deg, alt_amsl_m, *inp.origin_lla)
        self.home = Home(lat_deg, lon_deg, alt_amsl_m, ned, inp.yaw_rad)
        self.home_version += 1
        return ACCEPTED, ""

    def mission_start(self, t_us: int, first: int = -1) -> tuple[int, str]:
        """MAV_CMD_MISSION_START: switch to MISSION, optionally from item ``first``.

        Parameters
        ----------
        t_us : int
            Time, us.
        first : int
            First item (-1: the current one).

        Returns
        -------
        tuple of (int, str)
            MAV_RESULT and the text for the pilot.
        """
        if not self.nav.has_mission:
            return DENIED, "Mission denied: no mission"
        if first >= 0:
            self.nav.set_current(first)
        return self.set_mode(Mode.MISSION, t_us)
