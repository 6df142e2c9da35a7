"""Airframe files (TOML): mass, inertia, geometry, rotor constants.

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

AIRFRAME_DIR = os.path.join(os.path.dirname(__file__), "airframes")

_SCALARS = ("mass_kg", "arm_length_m", "k_n", "k_m", "motor_tau_s", "rotor_speed_min_rad_s",
            "rotor_speed_max_rad_s", "angular_drag_nm_s_rad", "crash_speed_m_s")
_VECTORS = ("inertia_kg_m2", "drag_n_s_m")
_OTHER = ("name", "mav_type", "rotors")
_KNOWN = set(_SCALARS) | set(_VECTORS) | set(_OTHER)


class AirframeError(ValueError):
    """An airframe file is missing, malformed or has an invalid field (one-line message)."""


@dataclass(frozen=True, slots=True)
class Rotor:
    """One rotor of the simulated airframe.

    Attributes
    ----------
    x_m, y_m : float
        Rotor hub position relative to the centre of mass, body FRD (x forward, y right), m.
    spin : int
        +1 counter-clockwise seen from above (positive FRD yaw moment), -1 clockwise.
    """
    x_m: float
    y_m: float
    spin: int


@dataclass(frozen=True, slots=True)
class Airframe:
    """A validated airframe file (see :func:`parse_airframe`): the simulator's physical parameters.

    Attributes
    ----------
    name : str
        Airframe name.
    mav_type : int
        MAVLink ``MAV_TYPE`` (13 = hexarotor).
    mass_kg : float
        Mass, kg.
    inertia_kg_m2 : tuple of 3 float
        Principal moments of inertia ``(Jx, Jy, Jz)`` about the body FRD axes, kg m^2.
    arm_length_m : float
        Distance from the centre to each hub (used for ``angle_deg`` rotors), m.
    k_n : float
        Thrust coefficient: ``T = k_n Omega^2``, N/(rad/s)^2.
    k_m : float
        Yaw-moment coefficient: ``M = spin k_m T``, m (N m per N).
    motor_tau_s : float
        First-order motor time constant, s.
    rotor_speed_min_rad_s, rotor_speed_max_rad_s : float
        Armed idle and maximum rotor speeds, rad/s.
    drag_n_s_m : tuple of 3 float
        Linear drag coefficients along the FRD axes on the air-relative velocity, N s/m.
    angular_drag_nm_s_rad : float
        Angular drag coefficient on the body rates, N m s/rad.
    crash_speed_m_s : float
        Touchdown speed above which ground contact is a crash, m/s.
    rotors : tuple of Rotor
        The rotors in motor-output order.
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

    @property
    def n_rotors(self) -> int:
        """Number of rotors."""
        return len(self.rotors)

    @property
    def thrust_max_n(self) -> float:
        """Thrust of one rotor at maximum speed, ``k_n Omega_max^2``, N."""
        return self.k_n * self.rotor_speed_max_rad_s ** 2

    def geometry(self) -> AirframeGeometry:
        """The part of the airframe the flight stack's control allocation is configured with.

        Returns
        -------
        AirframeGeometry
            Name, MAV_TYPE, mass, inertia and per-rotor position, spin, k_m and maximum thrust.
        """
        return AirframeGeometry(self.name, self.mav_type, self.mass_kg, self.inertia_kg_m2,
                                tuple(RotorGeometry(r.x_m, r.y_m, r.spin, self.k_m, self.thrust_max_n)
                                      for r in self.rotors))


def resolve(name_or_path: str) -> str:
    """'hexa_x' -> the shipped file; anything with a slash or .toml suffix is a path.

    Parameters
    ----------
    name_or_path : str
        Shipped airframe name or a file path.

    Returns
    -------
    str
        Path of the TOML file (not checked for existence).
    """
    if os.sep in name_or_path or name_or_path.endswith(".toml"):
        return name_or_path
    return os.path.join(AIRFRAME_DIR, name_or_path + ".toml")


def shipped() -> list[str]:
    """Names of the airframe files shipped in ``sitl/airframes/``.

    Returns
    -------
    list of str
        Sorted names without the ``.toml`` suffix.
    """
    return sorted(f[:-5] for f in os.listdir(AIRFRAME_DIR) if f.endswith(".toml"))


def load_airframe(name_or_path: str = "hexa_x") -> Airframe:
    """Read and validate an airframe file.

    Parameters
    ----------
    name_or_path : str
        Shipped airframe name (``"hexa_x"``) or a path to a TOML file (see :func:`resolve`).

    Returns
    -------
    Airframe

    Raises
    ------
    AirframeError
        File missing, not TOML, or a field missing/invalid (one line naming file and field).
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
    return parse_airframe(data, label)


def parse_airframe(data: dict, label: str = "<airframe>") -> Airframe:
    """Validate an airframe's decoded TOML table.

    Every field of :class:`Airframe` except ``rotors`` is required and must be finite and not
    negative (most must be positive).  Each rotor gives ``spin`` and either ``angle_deg`` (FRD,
    from +x towards +y, at ``arm_length_m``) or ``x_m`` and ``y_m``.

    Parameters
    ----------
    data : dict
        The decoded TOML.
    label : str
        Name used in error messages (the file name).

    Returns
    -------
    Airframe

    Raises
    ------
    AirframeError
        For the first unknown, missing or invalid field.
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
    rotors_in = data["rotors"]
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
            x, y = s["arm_length_m"] * math.cos(ang), s["arm_length_m"] * math.sin(ang)
        elif "x_m" in r and "y_m" in r:
            x, y = float(r["x_m"]), float(r["y_m"])
        else:
            raise AirframeError(f"{label}: missing field 'rotors[{i}].angle_deg'")
        rotors.append(Rotor(x, y, int(r["spin"])))
    return Airframe(name=name, mav_type=mav_type, inertia_kg_m2=v["inertia_kg_m2"], drag_n_s_m=v["drag_n_s_m"],
                    rotors=tuple(rotors), **s)
