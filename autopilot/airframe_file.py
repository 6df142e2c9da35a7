"""Airframe files (TOML): the vehicle's hardware description, parsed in one place.

An airframe file (``autopilot/airframes/NAME.toml``, shipped as package data) gives the mass, inertia,
geometry and rotor constants of one vehicle.  Like PX4's airframe files it is shared: the simulator
builds its physics from it (``sitl.airframe``, ``sitl.dynamics``) and the flight stack configures its
control allocation from :meth:`Airframe.geometry` (in one process, or alone in ``python -m autopilot``).
The parser lives on the autopilot side so neither side imports the other.

A file names every field below; a missing, negative or unknown field is an :class:`AirframeError` whose
message is one line naming the file and the field.  Rotor ``angle_deg`` is measured in the FRD body frame
from +x (forward) towards +y (right); ``spin`` +1 is counter-clockwise seen from above, which gives a
positive FRD yaw moment ``M_z = spin * k_m * T`` (the notes' ``M_i = (-1)^(i-1) k_m T_i`` for the hexa).
"""
from __future__ import annotations

import math
import os
import tomllib
from dataclasses import dataclass

from autopilot.messages import AirframeGeometry, RotorGeometry

#: Directory of the shipped airframe files.
AIRFRAME_DIR = os.path.join(os.path.dirname(os.path.abspath(__file__)), "airframes")

_SCALARS = ("mass_kg", "arm_length_m", "k_n", "k_m", "motor_tau_s", "rotor_speed_min_rad_s",
            "rotor_speed_max_rad_s", "angular_drag_nm_s_rad", "crash_speed_m_s")
_VECTORS = ("inertia_kg_m2", "drag_n_s_m")
_OTHER = ("name", "mav_type", "rotors")
#: Optional simulator-side fields (the plant's details the flight stack does not know), with their defaults:
#: None means "derived" (see :func:`_plant_fields`).
_PLANT_SCALARS = {"motor_tau_up_s": None, "motor_tau_down_s": None, "rotor_inertia_kg_m2": 0.0,
                  "rotor_drag_coefficient": 0.0, "rolling_moment_coefficient": 0.0,
                  "contact_stiffness_n_m": None, "contact_damping_n_s_m": None, "contact_friction": 0.5,
                  "esc_voltage_ref_v": 16.8}
_PLANT_OTHER = ("drag_quad_n_s2_m2", "contact_points_m")
_OPTIONAL = ("params",)          # [params]: the flight stack's parameter defaults for this airframe
_KNOWN = set(_SCALARS) | set(_VECTORS) | set(_OTHER) | set(_PLANT_SCALARS) | set(_PLANT_OTHER) | set(_OPTIONAL)


class AirframeError(ValueError):
    """An airframe file is missing, malformed or has an invalid field (one-line message)."""


@dataclass(frozen=True, slots=True)
class Rotor:
    """One rotor of an airframe file.

    Parameters
    ----------
    x_m, y_m : float
        Rotor hub position, FRD body frame, m.
    spin : int
        +1 counter-clockwise seen from above (positive FRD yaw moment), -1 clockwise.
    """
    x_m: float
    y_m: float
    spin: int


@dataclass(frozen=True, slots=True)
class Airframe:
    """The physical parameters of one airframe file.

    Parameters
    ----------
    name : str
        Airframe name (``hexa_x``).
    mav_type : int
        MAV_TYPE the vehicle reports in HEARTBEAT.
    mass_kg : float
        Total mass, kg.
    inertia_kg_m2 : tuple of 3 float
        Principal moments of inertia about the FRD body axes, kg m^2.
    arm_length_m : float
        Hub distance from the centre, m.
    k_n : float
        Thrust constant, ``T = k_n Omega^2``, N/(rad/s)^2.
    k_m : float
        Yaw moment per newton of thrust, m.
    motor_tau_s : float
        Motor time constant (first order), s.
    rotor_speed_min_rad_s, rotor_speed_max_rad_s : float
        Rotor speed range, rad/s.
    drag_n_s_m : tuple of 3 float
        Linear drag on the air-relative velocity, FRD body axes, N s/m.
    angular_drag_nm_s_rad : float
        Angular drag, N m s/rad.
    crash_speed_m_s : float
        Touchdown speed above which a landing is a crash, m/s.
    rotors : tuple of Rotor
        The rotors, in motor order.
    motor_tau_up_s, motor_tau_down_s : float
        Rotor speed time constants when speeding up / slowing down, s (Gazebo's ``timeConstantUp`` /
        ``timeConstantDown``, 0.0125 / 0.025 s); optional, default ``motor_tau_s``.
    rotor_inertia_kg_m2 : float
        Moment of inertia of one rotor (propeller and motor bell) about its axis, kg m^2 (reaction and
        gyroscopic torques); optional, default 0.
    drag_quad_n_s2_m2 : tuple of 3 float
        Quadratic body drag ``F_i = -c_i |v_air| v_air_i``, FRD body axes, N s^2/m^2; optional, default 0.
    rotor_drag_coefficient : float
        Gazebo's ``rotorDragCoefficient``: rotor (induced) drag ``F = -|Omega| c v_perp`` per rotor,
        N per (rad/s) per (m/s); optional, default 0.
    rolling_moment_coefficient : float
        Gazebo's ``rollingMomentCoefficient``: ``M = -|Omega| c v_perp`` per rotor, N m per (rad/s) per
        (m/s); optional, default 0.
    contact_points_m : tuple of (x, y, z) float triples
        Landing-gear contact points, FRD body frame, m (z below the centre of mass); optional, default the
        rotor hubs at z = 0.1 m.
    contact_stiffness_n_m, contact_damping_n_s_m : float
        Spring and damper of one contact point, N/m and N s/m (normal and tangential); optional, default a
        1 mm static sink and critical damping.
    contact_friction : float
        Coulomb friction coefficient of the contact points; optional, default 0.5.
    esc_voltage_ref_v : float
        Pack voltage at which ``rotor_speed_max_rad_s`` is reached: the ESC's speeds scale with the pack
        voltage under load (duty-cycle ESC, Kv-limited motor), V; optional, default 16.8 (4S full).
    params : tuple of (str, float) pairs
        The optional ``[params]`` table: flight-stack parameter defaults (PX4 airframe ``param set-default``).
    """
    name: str
    mav_type: int
    mass_kg: float
    inertia_kg_m2: tuple[float, float, float]
    arm_length_m: float
    k_n: float
    k_m: float
    motor_tau_s: float
    rotor_speed_min_rad_s: float
    rotor_speed_max_rad_s: float
    drag_n_s_m: tuple[float, float, float]
    angular_drag_nm_s_rad: float
    crash_speed_m_s: float
    rotors: tuple[Rotor, ...]
    motor_tau_up_s: float = 0.03
    motor_tau_down_s: float = 0.03
    rotor_inertia_kg_m2: float = 0.0
    drag_quad_n_s2_m2: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rotor_drag_coefficient: float = 0.0
    rolling_moment_coefficient: float = 0.0
    contact_points_m: tuple[tuple[float, float, float], ...] = ()
    contact_stiffness_n_m: float = 0.0
    contact_damping_n_s_m: float = 0.0
    contact_friction: float = 0.5
    esc_voltage_ref_v: float = 16.8
    params: tuple[tuple[str, float], ...] = ()

    @property
    def n_rotors(self) -> int:
        """Number of rotors."""
        return len(self.rotors)

    @property
    def thrust_max_n(self) -> float:
        """Thrust of one rotor at ``rotor_speed_max_rad_s``, N."""
        return self.k_n * self.rotor_speed_max_rad_s ** 2

    def geometry(self) -> AirframeGeometry:
        """The part of the airframe the flight stack's control allocation is configured with.

        Returns
        -------
        AirframeGeometry
            Name, MAV_TYPE, mass, inertia and per-rotor FRD position, spin, k_m and maximum thrust.
        """
        return AirframeGeometry(self.name, self.mav_type, self.mass_kg, self.inertia_kg_m2,
                                tuple(RotorGeometry(r.x_m, r.y_m, r.spin, self.k_m, self.thrust_max_n)
                                      for r in self.rotors), self.params)


def resolve(name_or_path: str) -> str:
    """The file an ``--airframe`` value names.

    Parameters
    ----------
    name_or_path : str
        A shipped airframe name (``hexa_x``) or, with a path separator or a ``.toml`` suffix, a path.

    Returns
    -------
    str
        The path of the airframe file.
    """
    if os.sep in name_or_path or name_or_path.endswith(".toml"):
        return name_or_path
    return os.path.join(AIRFRAME_DIR, name_or_path + ".toml")


def shipped() -> list[str]:
    """Names of the shipped airframe files, sorted."""
    return sorted(f[:-5] for f in os.listdir(AIRFRAME_DIR) if f.endswith(".toml"))


def load_airframe(name_or_path: str = "hexa_x") -> Airframe:
    """Read and check one airframe file.

    Parameters
    ----------
    name_or_path : str
        A shipped airframe name or a path (see :func:`resolve`).

    Returns
    -------
    Airframe

    Raises
    ------
    AirframeError
        The file is missing, not TOML, or a field is missing, unknown or invalid (one line naming both).
    """
    path = resolve(name_or_path)
    label = os.path.basename(path)
    try:
        with open(path, "rb") as f:
            data = tomllib.load(f)
    except FileNotFoundError:
        raise AirframeError(f"{path}: no such airframe file (shipped: {', '.join(shipped())})") from None
    except tomllib.TOMLDecodeError as e:
        raise AirframeError(f"{label}: not valid TOML: {e}") from None
    except OSError as e:               # a directory, no permission, ...
        raise AirframeError(f"{label}: cannot read airframe: {e.strerror or e}") from None
    return parse_airframe(data, label)


def parse_airframe(data: dict, label: str = "<airframe>") -> Airframe:
    """Check the decoded TOML of an airframe file and build the :class:`Airframe`.

    Parameters
    ----------
    data : dict
        The decoded TOML document.
    label : str
        The file name used in error messages.

    Returns
    -------
    Airframe

    Raises
    ------
    AirframeError
        A field is missing, unknown or invalid (one line naming ``label`` and the field).
    """
    unknown = sorted(set(data) - _KNOWN)
    if unknown:
        raise AirframeError(f"{label}: unknown field '{unknown[0]}'")
    for key in _SCALARS + _VECTORS + _OTHER:
        if key not in data:
            raise AirframeError(f"{label}: missing field '{key}'")

    def num(key, value):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise AirframeError(f"{label}: field '{key}' must be a finite number, got {value!r}")
        if value < 0:
            raise AirframeError(f"{label}: field '{key}' must not be negative, got {value!r}")
        return float(value)

    s = {k: num(k, data[k]) for k in _SCALARS}
    for k in ("mass_kg", "k_n", "k_m", "motor_tau_s", "rotor_speed_max_rad_s", "arm_length_m"):
        if s[k] <= 0:
            raise AirframeError(f"{label}: field '{k}' must be positive, got {data[k]!r}")
    if s["rotor_speed_min_rad_s"] >= s["rotor_speed_max_rad_s"]:
        raise AirframeError(f"{label}: field 'rotor_speed_min_rad_s' must be below rotor_speed_max_rad_s")
    v = {}
    for k in _VECTORS:
        vec = data[k]
        if not isinstance(vec, list) or len(vec) != 3:
            raise AirframeError(f"{label}: field '{k}' must be a list of 3 numbers")
        v[k] = tuple(num(f"{k}[{i}]", x) for i, x in enumerate(vec))
    if min(v["inertia_kg_m2"]) <= 0:
        raise AirframeError(f"{label}: field 'inertia_kg_m2' must be positive")
    name = data["name"]
    if not isinstance(name, str) or not name:
        raise AirframeError(f"{label}: field 'name' must be a non-empty string")
    mav_type = data["mav_type"]
    if not isinstance(mav_type, int) or mav_type < 0:
        raise AirframeError(f"{label}: field 'mav_type' must be a MAV_TYPE integer")
    rotors = _parse_rotors(data["rotors"], s["arm_length_m"], label)
    plant = _plant_fields(data, s, rotors, num, label)
    params = _parse_params(data.get("params", {}), label)
    return Airframe(name=name, mav_type=mav_type, inertia_kg_m2=v["inertia_kg_m2"], drag_n_s_m=v["drag_n_s_m"],
                    rotors=rotors, params=params, **s, **plant)


def _plant_fields(data: dict, s: dict, rotors, num, label: str) -> dict:
    """The optional simulator-side fields (see :class:`Airframe`), checked, with their defaults."""
    out = {}
    for k, default in _PLANT_SCALARS.items():
        out[k] = num(k, data[k]) if k in data else default
    for k in ("motor_tau_up_s", "motor_tau_down_s"):
        if out[k] is None:
            out[k] = s["motor_tau_s"]
        elif out[k] <= 0:
            raise AirframeError(f"{label}: field '{k}' must be positive, got {data[k]!r}")
    if out["esc_voltage_ref_v"] <= 0:
        raise AirframeError(f"{label}: field 'esc_voltage_ref_v' must be positive")
    quad = data.get("drag_quad_n_s2_m2", [0.0, 0.0, 0.0])
    if not isinstance(quad, list) or len(quad) != 3:
        raise AirframeError(f"{label}: field 'drag_quad_n_s2_m2' must be a list of 3 numbers")
    out["drag_quad_n_s2_m2"] = tuple(num(f"drag_quad_n_s2_m2[{i}]", c) for i, c in enumerate(quad))
    pts = data.get("contact_points_m")
    if pts is None:
        pts = [[r.x_m, r.y_m, 0.1] for r in rotors]
    if not isinstance(pts, list) or len(pts) < 3 or not all(isinstance(p, list) and len(p) == 3 for p in pts):
        raise AirframeError(f"{label}: field 'contact_points_m' must list at least 3 [x, y, z] points")
    out["contact_points_m"] = tuple(
        tuple(_finite(f"contact_points_m[{i}][{j}]", c, label) for j, c in enumerate(p)) for i, p in enumerate(pts))
    n_pts = len(pts)
    weight = s["mass_kg"] * 9.80665
    if out["contact_stiffness_n_m"] is None:          # a 1 mm static sink
        out["contact_stiffness_n_m"] = weight / (n_pts * 0.001)
    if out["contact_damping_n_s_m"] is None:          # critical damping of the vertical mode
        out["contact_damping_n_s_m"] = 2.0 * math.sqrt(out["contact_stiffness_n_m"] * s["mass_kg"] / n_pts)
    if out["contact_stiffness_n_m"] <= 0:
        raise AirframeError(f"{label}: field 'contact_stiffness_n_m' must be positive")
    return out


def _finite(key: str, value, label: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise AirframeError(f"{label}: field '{key}' must be a finite number, got {value!r}")
    return float(value)


def _parse_params(table, label: str) -> tuple[tuple[str, float], ...]:
    """The ``[params]`` table: parameter name -> finite number (checked against the registry by the stack)."""
    if not isinstance(table, dict):
        raise AirframeError(f"{label}: field 'params' must be a table of parameter = number")
    out = []
    for k, value in table.items():
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise AirframeError(f"{label}: field 'params.{k}' must be a finite number, got {value!r}")
        out.append((str(k), float(value)))
    return tuple(out)


def _parse_rotors(rotors_in, arm_length_m: float, label: str) -> tuple[Rotor, ...]:
    """The ``rotors`` list: each ``{angle_deg, spin}`` (on the arm circle) or ``{x_m, y_m, spin}``."""
    if not isinstance(rotors_in, list) or len(rotors_in) < 3:
        raise AirframeError(f"{label}: field 'rotors' must list at least 3 rotors")
    rotors = []
    for i, r in enumerate(rotors_in):
        if not isinstance(r, dict):
            raise AirframeError(f"{label}: field 'rotors[{i}]' must be a table")
        extra = sorted(set(r) - {"angle_deg", "spin", "x_m", "y_m"})
        if extra:
            raise AirframeError(f"{label}: unknown field 'rotors[{i}].{extra[0]}'")
        if "spin" not in r or r["spin"] not in (1, -1):
            raise AirframeError(f"{label}: field 'rotors[{i}].spin' must be 1 or -1")
        if "angle_deg" in r:
            a = r["angle_deg"]
            if isinstance(a, bool) or not isinstance(a, (int, float)) or not math.isfinite(a):
                raise AirframeError(f"{label}: field 'rotors[{i}].angle_deg' must be a finite number")
            ang = math.radians(a)
            x, y = arm_length_m * math.cos(ang), arm_length_m * math.sin(ang)
        elif "x_m" in r and "y_m" in r:
            x, y = float(r["x_m"]), float(r["y_m"])
        else:
            raise AirframeError(f"{label}: missing field 'rotors[{i}].angle_deg'")
        rotors.append(Rotor(x, y, int(r["spin"])))
    return tuple(rotors)
