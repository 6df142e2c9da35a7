"""Builders of the per-tick message records (frozen, slotted dataclasses of :mod:`autopilot.messages` and
:mod:`autopilot.stack_io`) that skip the frozen dataclass's ``__init__``.

A frozen dataclass sets every field through ``object.__setattr__`` (about 0.1-0.2 us per field); the
simulator builds five to eight such records per control tick.  :func:`builder` returns a function that fills a
plain slotted object with the same slots by ordinary attribute stores, then gives it the record's class
(``__class__`` assignment: the layouts are the same).  The result is an instance of the record's class with
the same field values: equal to, hashing and printing like the one ``cls(*fields)`` builds, and as frozen
(its class's ``__setattr__`` still refuses).  A class this does not fit (not a slotted dataclass, a
``__post_init__``, a field outside ``__init__``, slots other than its fields) gets the class itself back.
"""
from __future__ import annotations

import dataclasses

from autopilot.record_build import record_builder


def builder(cls):
    """A fast positional constructor of a frozen, slotted dataclass (or the class itself, see the module).

    Parameters
    ----------
    cls : type
        A ``@dataclass(frozen=True, slots=True)`` class.

    Returns
    -------
    callable
        ``f(*values)``, one value per field in declaration order (all of them: no defaults), returning a
        ``cls`` instance with those field values; ``cls`` itself when the shortcut does not apply.
    """
    try:
        return record_builder(cls)          # (the flight stack's records use the same construction)
    except (TypeError, AttributeError):
        return cls


def replacer(cls, name: str):
    """A fast ``dataclasses.replace(record, name=value)`` for one field of a record class :func:`builder` fits.

    Parameters
    ----------
    cls : type
        A ``@dataclass(frozen=True, slots=True)`` class.
    name : str
        The field to replace.

    Returns
    -------
    callable
        ``f(record, value)``: a new ``cls`` instance with the fields of ``record`` and ``name`` = ``value``
        (``dataclasses.replace`` itself when :func:`builder` does not fit ``cls``).
    """
    build = builder(cls)
    if build is cls:
        return lambda record, value: dataclasses.replace(record, **{name: value})
    names = [f.name for f in dataclasses.fields(cls)]
    if name not in names:
        raise ValueError(f"{cls.__name__} has no field {name!r}")
    args = ", ".join("value" if n == name else f"r.{n}" for n in names)
    ns = {"_build": build}
    exec(f"def replace(r, value):\n    return _build({args})\n", ns)
    return ns["replace"]


__all__ = ["builder", "replacer"]
