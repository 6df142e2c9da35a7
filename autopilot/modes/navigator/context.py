"""What the navigator modes share: the output type, the entry/tick arguments and a small context.

The :class:`NavContext` holds the state that outlives one mode (PX4 keeps it in the Navigator and
passes it to each ``NavigatorMode``): the trajectory generator, the cruise-speed override, the yaw
setpoint and the current (previous) target, plus the flying helpers every mode uses.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from autopilot.control.traj_math import TrajLimits
from autopilot.control.trajectory import Trajectory
from autopilot.modes.home import Home
from autopilot.modes.mode_table import Mode
from autopilot.modes.navigator.output import NavOutput     # (re-exported: its home before session 9)

NAN = float("nan")


class GotoTarget(NamedTuple):
    """A reposition (DO_REPOSITION) target for HOLD.

    Attributes
    ----------
    pos_ned_m : tuple of 3 float
        Target, local NED, m.
    yaw_rad : float
        Heading at the target, rad (NaN: keep).
    """
    pos_ned_m: tuple
    yaw_rad: float


@dataclass(frozen=True)
class ModeEntry:
    """The vehicle when a navigator mode is entered.

    Attributes
    ----------
    t_us : int
        Time, us.
    pos_ned_m, vel_ned_m_s : tuple of 3 float
        Position (m) and velocity (m/s), local NED.
    landed : bool
        Land detector state.
    home : Home or None
        Home.
    prev_mode : Mode or None
        The navigator's previous mode.
    prev_target_ned_m : tuple of 3 float or None
        The previous mode's target, local NED, m.
    goto : GotoTarget or None
        Reposition target (HOLD only).
    takeoff_alt_rel_m : float or None
        Takeoff altitude above home, m (TAKEOFF only; None: ``MIS_TAKEOFF_ALT``).
    """
    t_us: int
    pos_ned_m: tuple
    vel_ned_m_s: tuple
    landed: bool
    home: Home | None
    prev_mode: Mode | None = None
    prev_target_ned_m: tuple | None = None
    goto: GotoTarget | None = None
    takeoff_alt_rel_m: float | None = None


class NavTick(NamedTuple):
    """One navigator step's inputs (a NamedTuple: built at 125 Hz).

    Attributes
    ----------
    t_us : int
        Time, us.
    dt_s : float
        Step, s.
    pos_ned_m, vel_ned_m_s : tuple of 3 float
        Position (m) and velocity (m/s), local NED.
    landed : bool
        Land detector state.
    home : Home or None
        Home.
    origin_lla : tuple of 3 float or None
        Local frame origin (lat deg, lon deg, alt AMSL m), to place mission items.
    """
    t_us: int
    dt_s: float
    pos_ned_m: tuple
    vel_ned_m_s: tuple
    landed: bool
    home: Home | None
    origin_lla: tuple | None


def dist(a, b) -> float:
    """3-D distance between two NED points.

    Parameters
    ----------
    a, b : tuple of 3 float
        Points, local NED, m.

    Returns
    -------
    float
        Distance, m.
    """
    return math.sqrt((a[0] - b[0]) ** 2 + (a[1] - b[1]) ** 2 + (a[2] - b[2]) ** 2)


def hdist(a, b) -> float:
    """Horizontal distance between two NED points.

    Parameters
    ----------
    a, b : tuple of 3 float
        Points, local NED, m.

    Returns
    -------
    float
        Distance, m.
    """
    return math.hypot(a[0] - b[0], a[1] - b[1])


class NavContext:
    """State shared by the navigator modes, and their flying helpers.

    Parameters
    ----------
    params : mapping of str to float
        Parameter store (read live).

    Attributes
    ----------
    traj : Trajectory
        The jerk-limited reference generator.
    cruise_override : float or None
        Horizontal speed set by DO_CHANGE_SPEED / a reposition, m/s (None: ``MPC_XY_CRUISE``).
    yaw_sp : float
        Yaw setpoint, rad (NaN: keep the heading).
    target : tuple of 3 float or None
        Target of the current leg, local NED, m.
    can_loiter_at_target : bool
        The vehicle has reached :attr:`target` (a mission waypoint): HOLD may hold there instead of braking
        (PX4 ``set_can_loiter_at_sp``).
    defer_line_step : bool
        HOLD's line-following trajectory step is left to the caller (``NavOutput.line_step``), which runs it with
        position control in one call (the flight stack sets it; False: the navigator runs every step itself).
    """

    defer_line_step = False

    def __init__(self, params):
        self.p = params
        self.traj = Trajectory()
        self._limits_key = None            # the arguments (and parameter version) of the cached limits
        self._limits_val = None
        self._cruise_param = (None, 0.0)   # (ParamStore.version, MPC_XY_CRUISE) of the last read (see fly_to)
        self._yaw_mode_param = (None, 0)   # (ParamStore.version, MPC_YAW_MODE) of the last read (see face)
        self.cruise_override: float | None = None
        self.yaw_sp = NAN
        self.target: tuple | None = None
        self.can_loiter_at_target = False
        self._single_wps = (None, None, None)   # fly_to's last single-target waypoints
        self._line_wps = (None, None, None)     # HOLD's last goto line (see hold._fly)

    def cruise(self) -> float:
        """Horizontal cruise speed, m/s: the override, else ``MPC_XY_CRUISE``."""
        return self.cruise_override if self.cruise_override else self.p["MPC_XY_CRUISE"]

    def fly_to(self, out: NavOutput, dt_s: float, target, pos, final_speed: float = 0.0, v_up=None, v_dn=None,
               cruise=None, prev=None, nxt=None, acc_rad=None, force_stop: bool = False, acc_up=None) -> float:
        """Step the trajectory towards a target and write the setpoint (and the yaw setpoint) to ``out``.

        Without ``prev`` the reference flies straight at the target and stops there (PX4's single-waypoint
        smoothing); with ``prev`` it follows the line ``prev -> target`` and passes the target at the speed
        the turn to ``nxt`` allows (a stop when ``nxt`` is None).

        Parameters
        ----------
        out : NavOutput
            Written: pos_sp, vel_sp, acc_sp, and yaw_sp when one is set.
        dt_s : float
            Step, s.
        target, pos : tuple of 3 float
            Target and current position, local NED, m.
        final_speed : float
            Ignored (callers of the earlier signature); the speed at the target follows from ``nxt``.
        v_up, v_dn : float or None
            Vertical speed limits, m/s (None: ``MPC_Z_V_AUTO_UP`` / ``MPC_Z_V_AUTO_DN``).
        cruise : float or None
            Horizontal speed, m/s (None: :meth:`cruise`).
        prev, nxt : tuple of 3 float or None
            Previous and next waypoints, local NED, m.
        acc_rad : float or None
            Horizontal acceptance radius of the target, m (None: ``NAV_ACC_RAD``).
        force_stop : bool
            Brake to a standstill within the limits (the target is ignored).
        acc_up : float or None
            Upward acceleration limit, m/s^2 (None: ``MPC_ACC_UP_MAX``).

        Returns
        -------
        float
            Distance from ``pos`` to ``target``, m.
        """
        target = tuple(target)
        if prev is None:
            single = True
            wps = self._single_wps          # the same tuple object while the target object repeats (the trajectory's
            if wps[1] is not target:        # hold at rest recognises it)
                wps = self._single_wps = (target, target, target)
        else:
            wps, single = (tuple(prev), target, tuple(nxt) if nxt is not None else target), False
        lim = self.traj_limits(cruise, v_up, v_dn, acc_rad, acc_up)
        out.pos_sp, out.vel_sp, out.acc_sp = self.traj.update(pos, wps, dt_s, lim, single, force_stop)
        # yaw: towards the waypoint while far from it (MPC_YAW_MODE 0), else keep
        yaw_sp = self.yaw_sp
        if yaw_sp == yaw_sp:
            out.yaw_sp = yaw_sp
        # dist(pos, target), written out
        return math.sqrt((pos[0] - target[0]) ** 2 + (pos[1] - target[1]) ** 2 + (pos[2] - target[2]) ** 2)

    def traj_limits(self, cruise=None, v_up=None, v_dn=None, acc_rad=None, acc_up=None) -> TrajLimits:
        """``TrajLimits.from_params`` for these arguments, reused while they and the parameters are unchanged.

        Parameters
        ----------
        cruise : float or None
            Horizontal speed, m/s (None or 0: :meth:`cruise`, ``MPC_XY_CRUISE`` read once per registry version).
        v_up, v_dn, acc_rad, acc_up : float or None
            As :meth:`fly_to`.

        Returns
        -------
        TrajLimits
        """
        p = self.p
        version = getattr(p, "version", None)
        if not cruise:
            cruise = self.cruise_override
            if not cruise:          # MPC_XY_CRUISE, read once per registry version (a plain mapping: every call)
                pc = self._cruise_param
                if version is None or pc[0] != version:
                    pc = (version, p["MPC_XY_CRUISE"])
                    self._cruise_param = pc if version is not None else (None, 0.0)
                cruise = pc[1]
        key = (version, cruise, v_up, v_dn, acc_rad, acc_up)
        if version is None or key != self._limits_key:
            self._limits_key = key
            self._limits_val = TrajLimits.from_params(p, cruise, v_up, v_dn, acc_rad, acc_up)
        return self._limits_val

    def face(self, pos, target) -> None:
        """Point the yaw setpoint at a target more than 3 m away (``MPC_YAW_MODE`` 0).

        Parameters
        ----------
        pos, target : tuple of 3 float
            Current position and target, local NED, m.
        """
        p = self.p                  # MPC_YAW_MODE, read once per registry version (a plain mapping: every call)
        version = getattr(p, "version", None)
        ym = self._yaw_mode_param
        if version is None or ym[0] != version:
            ym = (version, p["MPC_YAW_MODE"])
            self._yaw_mode_param = ym if version is not None else (None, 0)
        if ym[1] == 0 and math.hypot(pos[0] - target[0], pos[1] - target[1]) > 3.0:   # hdist
            self.yaw_sp = math.atan2(target[1] - pos[1], target[0] - pos[0])

    def land_speed(self, alt_rel: float) -> float:
        """Descent speed at an altitude: ``MPC_Z_VEL_MAX_DN`` above ``MPC_LAND_ALT1``, ``MPC_LAND_SPEED``
        below ``MPC_LAND_ALT2``, linear in between.

        Parameters
        ----------
        alt_rel : float
            Altitude above home, m.

        Returns
        -------
        float
            Descent speed, m/s (positive down).
        """
        p = self.p
        a1, a2 = p["MPC_LAND_ALT1"], p["MPC_LAND_ALT2"]
        slow, fast = p["MPC_LAND_SPEED"], p["MPC_Z_VEL_MAX_DN"]
        if alt_rel >= a1:
            return fast
        if alt_rel <= a2 or a1 <= a2:
            return slow
        return slow + (fast - slow) * (alt_rel - a2) / (a1 - a2)

    def land_step(self, out: NavOutput, pos, home: Home | None) -> None:
        """Descend to land over the horizontal :attr:`target`: position hold in xy, velocity in z.

        Parameters
        ----------
        out : NavOutput
            Written: setpoints, yaw_sp and ``land``.
        pos : tuple of 3 float
            Position, local NED, m.
        home : Home or None
            Home (the altitude reference of the descent speed; 0 without a home).
        """
        alt_rel = (home.ned_m[2] if home else 0.0) - pos[2]
        vd = self.land_speed(alt_rel)
        x, y = self.target[0], self.target[1]
        # horizontal hold, vertical velocity only (the land detector watches the descent)
        self.traj.reset((x, y, pos[2]))
        out.pos_sp = (x, y, NAN)
        out.vel_sp = (0.0, 0.0, vd)
        out.acc_sp = (NAN, NAN, NAN)
        out.yaw_sp = self.yaw_sp
        out.land = True


class NavigatorMode:
    """Base of the navigator modes (PX4 ``NavigatorMode``).

    Parameters
    ----------
    ctx : NavContext
        The shared context.

    Attributes
    ----------
    phase : enum or None
        The mode's phase (each mode has its own enum).
    """
    phase = None

    def __init__(self, ctx: NavContext):
        self.ctx = ctx
        self.p = ctx.p

    def on_activation(self, entry: ModeEntry) -> None:
        """The mode is entered (or re-targeted).

        Parameters
        ----------
        entry : ModeEntry
            The vehicle at entry.
        """

    def on_active(self, out: NavOutput, tick: NavTick) -> None:
        """One step while the mode is active.

        Parameters
        ----------
        out : NavOutput
            Filled in.
        tick : NavTick
            This step's inputs.
        """

    def on_inactivation(self) -> None:
        """The commander leaves the mode."""
