"""Parameter definitions and the registry type (design rule 4): the bottom floor, importing nothing of the project.

Each module declares ``PARAMS: tuple[ParamDef, ...]`` next to the code that reads it, with PX4 names
where PX4 has one.  A :class:`ParamStore` checks names and limits, fixes the indices (sorted by name, as
PX4 does) and serves them as the MAVLink PARAM table.  Consumers keep a cached copy of the values they
need and rebuild it when :attr:`ParamStore.version` changes.  The table of the composed flight stack
(every module's PARAMS) is :func:`autopilot.param_table.build_registry`: it imports the modules, so it
cannot live here, where those modules import :class:`ParamDef` from.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Iterable

INT32 = "INT32"
FLOAT = "FLOAT"


class ParamError(ValueError):
    """A parameter name, type or value is not acceptable."""


@dataclass(frozen=True, slots=True)
class ParamDef:
    """Definition of one parameter, declared in a module's ``PARAMS`` next to the code that reads it.

    Checked on construction (raises :class:`ParamError`): name 1..16 ASCII characters (the MAVLink
    ``param_id`` limit), type ``INT32`` or ``FLOAT``, ``min <= default <= max``, enum ``values``
    integers within the limits, each once with a label.

    Attributes
    ----------
    name : str
        Parameter name, PX4's where PX4 has one (e.g. ``"MPC_XY_P"``).
    default : float
        Value at boot, in ``unit``.
    min, max : float
        Inclusive limits accepted by :meth:`ParamStore.set`, in ``unit``.
    unit : str
        Unit shown to the ground station (``"m/s"``, ``"rad"``, ``""`` for dimensionless).
    description : str
        One-line description.
    type : str
        ``INT32`` or ``FLOAT`` (MAVLink ``MAV_PARAM_TYPE`` used on the wire).
    values : tuple of (int, str) pairs
        For an enumerated INT32 parameter, each accepted value and its label for the ground station
        (``((0, "Disabled"), (1, "Hold mode"), ...)``, PX4's ``@value`` lines); ``()`` for none.  Each
        value is an integer within ``[min, max]``, listed once.
    """
    name: str
    default: float
    min: float
    max: float
    unit: str = ""
    description: str = ""
    type: str = FLOAT
    values: tuple[tuple[int, str], ...] = ()

    def __post_init__(self) -> None:
        if not (1 <= len(self.name) <= 16) or not self.name.isascii():
            raise ParamError(f"parameter name {self.name!r} must be 1..16 ASCII characters")
        if self.type not in (INT32, FLOAT):
            raise ParamError(f"{self.name}: unknown type {self.type!r}")
        if not (self.min <= self.default <= self.max):
            raise ParamError(f"{self.name}: default {self.default} outside [{self.min}, {self.max}]")
        seen = set()
        for value, label in self.values:
            if self.type != INT32 or value != int(value) or not (self.min <= value <= self.max):
                raise ParamError(f"{self.name}: enum value {value!r} is not an INT32 within [{self.min}, {self.max}]")
            if value in seen or not label:
                raise ParamError(f"{self.name}: enum value {value} listed twice or without a label")
            seen.add(value)


class ParamStore:
    """The registry: definitions, values, indices.  Plain data, no I/O.

    Indices are fixed at construction (names sorted, as PX4 does); :attr:`version` increases on
    every change so consumers know when to rebuild cached gains.  ``store[name]`` reads a value.

    Parameters
    ----------
    defs : iterable of ParamDef
        The definitions; a name declared twice must have identical definitions.

    Raises
    ------
    ParamError
        If one name has two different definitions.
    """

    def __init__(self, defs: Iterable[ParamDef]):
        by_name: dict[str, ParamDef] = {}
        for d in defs:
            if d.name in by_name:
                if by_name[d.name] != d:
                    raise ParamError(f"parameter {d.name} declared twice with different definitions")
                continue
            by_name[d.name] = d
        self._defs = by_name
        self.names: list[str] = sorted(by_name)
        self._index = {n: i for i, n in enumerate(self.names)}
        self._values: dict[str, float] = {n: self._coerce(by_name[n], by_name[n].default) for n in self.names}
        self.version = 0

    # -- lookup
    def __contains__(self, name: str) -> bool:
        return name in self._defs

    def __len__(self) -> int:
        return len(self.names)

    def __getitem__(self, name: str) -> float:
        return self._values[name]

    def get(self, name: str, default: float | None = None) -> float | None:
        """Value of a parameter, or a default if the name is unknown.

        Parameters
        ----------
        name : str
            Parameter name.
        default : float or None
            Returned when ``name`` is not registered.

        Returns
        -------
        float or int or None
            The current value (``int`` for INT32 parameters), in the parameter's unit.
        """
        return self._values.get(name, default)

    def definition(self, name: str) -> ParamDef:
        """Definition of a parameter.

        Parameters
        ----------
        name : str
            Parameter name (must be registered; ``KeyError`` otherwise).

        Returns
        -------
        ParamDef
        """
        return self._defs[name]

    def index(self, name: str) -> int:
        """Index of a parameter in the MAVLink PARAM table (position in the sorted names).

        Parameters
        ----------
        name : str
            Parameter name (must be registered; ``KeyError`` otherwise).

        Returns
        -------
        int
            0-based ``param_index``.
        """
        return self._index[name]

    def name_at(self, index: int) -> str | None:
        """Name of the parameter at a table index.

        Parameters
        ----------
        index : int
            0-based ``param_index``.

        Returns
        -------
        str or None
            The name, or None if ``index`` is out of range.
        """
        return self.names[index] if 0 <= index < len(self.names) else None

    # -- change
    @staticmethod
    def _coerce(d: ParamDef, value: float) -> float:
        if d.type == INT32:
            return int(value)
        return float(value)

    def set(self, name: str, value: float) -> float:
        """Store ``value`` (checked against min/max); returns the stored value or raises ParamError.

        :attr:`version` increases only if the stored value changes.

        Parameters
        ----------
        name : str
            Parameter name.
        value : float
            New value in the parameter's unit; must be finite, within ``[min, max]`` and integral for
            an INT32 parameter.

        Returns
        -------
        float or int
            The stored value (``int`` for INT32).

        Raises
        ------
        ParamError
            Unknown name, non-finite, non-integer for INT32, or out of range.
        """
        d = self._defs.get(name)
        if d is None:
            raise ParamError(f"unknown parameter {name!r}")
        if value is None or not math.isfinite(value):
            raise ParamError(f"{name}: value {value!r} is not finite")
        if d.type == INT32 and value != int(value):
            raise ParamError(f"{name}: {value} is not an integer")
        if not (d.min <= value <= d.max):
            raise ParamError(f"{name}: {value} outside [{d.min:g}, {d.max:g}] {d.unit}".rstrip())
        v = self._coerce(d, value)
        if v != self._values[name]:
            self._values[name] = v
            self.version += 1
        return v

    def reset_defaults(self) -> None:
        """Set every parameter back to its default (increments :attr:`version` once)."""
        for n in self.names:
            self._values[n] = self._coerce(self._defs[n], self._defs[n].default)
        self.version += 1

    def items(self):
        """Iterate over ``(name, value)`` pairs in index order.

        Returns
        -------
        iterator of tuple of (str, float)
            Names sorted (the PARAM table order) with their current values.
        """
        return ((n, self._values[n]) for n in self.names)
