"""What varies between the runs of a campaign, and how a run's seed draws it (pure: no clock, no global RNG).

A campaign's :class:`Conditions` give ranges; :func:`draw_run` turns one run seed into a :class:`RunSpec` (the
wind speed and direction, the gust strength, the simulator's seed for sensor noise and gusts, the failed motor
and the failure time).  Each quantity comes from its own stream of ``numpy.random.SeedSequence((seed, ...))``,
so the same seed draws the same wind whether or not a failure is asked for.
"""
from __future__ import annotations

import enum
import math
import re
from dataclasses import dataclass, field

import numpy as np

__all__ = ["Conditions", "FaultKind", "FaultDraw", "FaultRequest", "RunSpec", "draw_run", "parse_range",
           "parse_fault_request", "SENSOR_PRESETS"]

SENSOR_PRESETS = ("px4_gazebo", "px4_sih", "ideal")   # sitl.sensors.PRESETS keys (checked again by the run)
FAULT_EARLIEST_S = 5.0          # a random failure time is at least this long after MissionStart, s
FAULT_LATEST_FRACTION = 0.8     # ... and within this fraction of the nominal flight time
NOMINAL_SPEED_M_S = 3.0         # for the nominal flight time: polyline length / this + 10 s


class FaultKind(str, enum.Enum):
    """How a failed motor fails (the names of ``sitl.faults.FaultKind``)."""
    OFF = "off"
    STUCK = "stuck"
    PARTIAL = "partial"


@dataclass(frozen=True)
class FaultRequest:
    """The ``--fail`` option: which motor (None = drawn), how, and when (None = drawn).

    Attributes
    ----------
    motor : int or None
        Motor number, 1-based as PX4 prints it; None: drawn uniformly per run.
    kind : FaultKind
        Off, stuck or partial thrust.
    value : float
        For PARTIAL: the thrust fraction left, in [0, 1].
    after_start_s : float or None
        Seconds after MissionStart; None: drawn per run (see :func:`draw_run`).
    """
    motor: int | None
    kind: FaultKind = FaultKind.OFF
    value: float = 0.0
    after_start_s: float | None = None


@dataclass(frozen=True)
class FaultDraw:
    """One run's motor failure.

    Attributes
    ----------
    motor : int
        Motor number, 1-based.
    kind : FaultKind
        Off, stuck or partial.
    value : float
        Thrust fraction left (PARTIAL).
    after_start_s : float
        When, s after MissionStart (vehicle time).
    """
    motor: int
    kind: FaultKind
    value: float
    after_start_s: float

    def describe(self) -> str:
        """``motor3:off@+12.4s`` (for tables and JSON)."""
        v = f"={self.value:g}" if self.kind is FaultKind.PARTIAL else ""
        return f"motor{self.motor}:{self.kind.value}{v}@+{self.after_start_s:.1f}s"


@dataclass(frozen=True)
class Conditions:
    """The ranges a campaign draws from (all runs share them).

    Attributes
    ----------
    wind_m_s : tuple of 2 float
        Mean wind speed range, m/s (uniform); the direction is uniform over 360 deg, horizontal.
    gust_std_m_s : tuple of 2 float
        Gust standard deviation range, m/s (uniform; 0 = steady wind).
    gust_tau_s : float
        Gust correlation time, s.
    sensors : str
        Sensor noise preset (a ``sitl.sensors.PRESETS`` key).
    fault : FaultRequest or None
        A motor failure per run, or none.
    n_motors : int
        Motors of the airframe (a drawn motor is 1..n_motors).
    airframe : str
        Airframe name (``autopilot/airframes/<name>.toml``).
    time_limit_s : float or None
        Vehicle seconds a run may take after MissionStart; None: 60 s + 1 s per metre of the mission.
    truth_control : bool
        Fly on the true state (default False: on the EKF, as a real flight).
    params : tuple of (str, float)
        Parameter overrides for the flight stack (PX4 names).
    vehicle_radius_m : float
        Radius of the sphere about the vehicle centre that may not touch an obstacle (the simulator's crash
        test, ``SimConfig.vehicle_radius_m``), m.
    """
    wind_m_s: tuple = (0.0, 0.0)
    gust_std_m_s: tuple = (0.0, 0.0)
    gust_tau_s: float = 2.0
    sensors: str = "px4_gazebo"
    fault: FaultRequest | None = None
    n_motors: int = 6
    airframe: str = "hexa_x"
    time_limit_s: float | None = None
    truth_control: bool = False
    params: tuple = field(default_factory=tuple)
    vehicle_radius_m: float = 0.3


@dataclass(frozen=True)
class RunSpec:
    """Everything one run depends on (a pure function of the seed and the campaign's conditions).

    Attributes
    ----------
    seed : int
        The run seed.
    wind_speed_m_s : float
        Mean wind speed, m/s.
    wind_from_deg : float
        Direction the wind blows from, deg clockwise from north.
    gust_std_m_s : float
        Gust standard deviation, m/s.
    gust_tau_s : float
        Gust time constant, s.
    sim_seed : int
        Seed of the simulator's generator (sensor noise, gusts).
    fault : FaultDraw or None
        The motor failure, if any.
    time_limit_s : float
        Vehicle seconds allowed after MissionStart.
    conditions : Conditions
        The campaign's conditions (sensor preset, airframe, parameters, truth control).
    """
    seed: int
    wind_speed_m_s: float
    wind_from_deg: float
    gust_std_m_s: float
    gust_tau_s: float
    sim_seed: int
    fault: FaultDraw | None
    time_limit_s: float
    conditions: Conditions

    @property
    def wind_ned_m_s(self) -> tuple:
        """Mean wind velocity (air motion), NED, m/s."""
        rad = math.radians(self.wind_from_deg)
        return (-self.wind_speed_m_s * math.cos(rad), -self.wind_speed_m_s * math.sin(rad), 0.0)


def _uniform(rng: np.random.Generator, lo_hi) -> float:
    lo, hi = float(lo_hi[0]), float(lo_hi[1])
    return lo if hi <= lo else float(rng.uniform(lo, hi))


def draw_run(seed: int, conditions: Conditions, mission_length_m: float) -> RunSpec:
    """The run of this seed: wind, gusts, simulator seed and failure drawn from their own streams.

    Parameters
    ----------
    seed : int
        Run seed (>= 0).
    conditions : Conditions
        The campaign's ranges.
    mission_length_m : float
        Length of the mission polyline, m (nominal flight time, default time limit).

    Returns
    -------
    RunSpec
    """
    wind_rng, gust_rng, sim_rng, fault_rng = (np.random.default_rng(s) for s in
                                              np.random.SeedSequence((int(seed), 0x5EED)).spawn(4))
    speed = _uniform(wind_rng, conditions.wind_m_s)
    from_deg = float(wind_rng.uniform(0.0, 360.0))
    gust = _uniform(gust_rng, conditions.gust_std_m_s)
    sim_seed = int(sim_rng.integers(1, 2 ** 31 - 1))
    nominal_s = mission_length_m / NOMINAL_SPEED_M_S + 10.0
    fault = None
    req = conditions.fault
    if req is not None:
        motor = int(fault_rng.integers(1, conditions.n_motors + 1)) if req.motor is None else req.motor
        latest = max(FAULT_EARLIEST_S, FAULT_LATEST_FRACTION * nominal_s)
        t = float(fault_rng.uniform(FAULT_EARLIEST_S, latest)) if req.after_start_s is None else req.after_start_s
        fault = FaultDraw(motor, req.kind, req.value, t)
    limit = conditions.time_limit_s if conditions.time_limit_s is not None else 60.0 + mission_length_m
    return RunSpec(int(seed), speed, from_deg, gust, conditions.gust_tau_s, sim_seed, fault, float(limit), conditions)


def parse_range(text: str, name: str) -> tuple[float, float]:
    """``"MIN:MAX"`` or ``"V"`` -> (min, max), both finite and >= 0.

    Parameters
    ----------
    text : str
        The option's value.
    name : str
        The option (for the error).

    Returns
    -------
    tuple of 2 float

    Raises
    ------
    ValueError
        One line naming the option and the expected form.
    """
    try:
        parts = [float(s) for s in text.split(":")]
        if len(parts) == 1:
            parts *= 2
        lo, hi = parts
        if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 <= lo <= hi):
            raise ValueError
    except ValueError:
        raise ValueError(f"{name} {text!r}: expected MIN:MAX or V (m/s, 0 <= MIN <= MAX)") from None
    return lo, hi


_FAIL = re.compile(r"^motor(?P<num>\d+)?(?::(?P<which>random|\d+))?(?::(?P<kind>off|stuck|partial)(?:=(?P<v>[0-9.]+))?)?"
                   r"@(?P<when>random|[0-9.]+)$")


def parse_fault_request(text: str, n_motors: int = 6) -> FaultRequest:
    """``--fail``: ``motor:random@random``, ``motor:3@20``, ``motor:random:partial=0.5@random``, ``motor2:stuck@12``.

    The motor is 1-based (or ``random``: drawn per run); the kind is ``off`` (default), ``stuck`` or
    ``partial=F`` (thrust fraction left); the time is seconds after MissionStart (or ``random``: drawn per run
    between 5 s and 80 % of the nominal flight time).

    Parameters
    ----------
    text : str
        The option's value.
    n_motors : int
        Motors of the airframe.

    Returns
    -------
    FaultRequest

    Raises
    ------
    ValueError
        One line naming the bad spec.
    """
    m = _FAIL.match(text.strip().lower())
    bad = f"--fail {text!r}: expected motor:(N|random)[:off|stuck|partial=F]@(T|random) (N in 1..{n_motors}, T s after MissionStart)"
    if m is None or (m["num"] and m["which"]):
        raise ValueError(bad)
    which = m["num"] or m["which"] or "random"
    motor = None if which == "random" else int(which)
    if motor is not None and not 1 <= motor <= n_motors:
        raise ValueError(bad)
    kind = FaultKind(m["kind"] or "off")
    value = 0.0
    if kind is FaultKind.PARTIAL:
        if m["v"] is None or not 0.0 <= float(m["v"]) <= 1.0:
            raise ValueError(bad)
        value = float(m["v"])
    elif m["v"] is not None:
        raise ValueError(bad)
    when = None if m["when"] == "random" else float(m["when"])
    return FaultRequest(motor, kind, value, when)
