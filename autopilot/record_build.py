"""A fast positional constructor for the flight stack's per-tick frozen, slotted dataclass records.

A frozen dataclass's generated ``__init__`` stores every field through ``object.__setattr__`` by name (about
0.15 us a field).  :func:`record_builder` returns a function that fills a plain object with the same slots by
ordinary attribute stores and then gives it the record's class (``__class__`` assignment; the layouts are the
same): an instance of the record's class with the same field values, equal to, hashing, pickling and printing
like the one ``cls(*fields)`` builds, and as frozen (the class's ``__setattr__`` still refuses).  The same
technique as :func:`sitl.records.builder` on the simulator side (``autopilot`` does not import ``sitl``).
"""
from __future__ import annotations

import dataclasses


def record_builder(cls):
    """``f(*values)`` building a ``cls`` record without the frozen dataclass's ``__init__``.

    Parameters
    ----------
    cls : type
        A ``@dataclass(frozen=True, slots=True)`` class with no base class, no ``__post_init__`` and every field in
        ``__init__`` (slots = fields, in order).

    Returns
    -------
    callable
        ``f(*values)``, one value per field in declaration order (all of them: no defaults), returning a ``cls``
        instance with those field values.

    Raises
    ------
    TypeError
        ``cls`` does not fit (the caller then keeps the class itself).
    """
    if not dataclasses.is_dataclass(cls) or "__slots__" not in cls.__dict__ or hasattr(cls, "__post_init__"):
        raise TypeError(f"{cls!r}: not a slotted dataclass without __post_init__")
    fields = dataclasses.fields(cls)
    names = tuple(f.name for f in fields)
    if not all(f.init for f in fields) or tuple(cls.__slots__) != names or len(cls.__mro__) != 2:
        raise TypeError(f"{cls.__name__}: the slots are not the __init__ fields in order, or it has a base class")
    twin = type(f"_{cls.__name__}Twin", (), {"__slots__": names})
    args = ", ".join(f"v{i}" for i in range(len(names)))
    body = "".join(f"    o.{n} = v{i}\n" for i, n in enumerate(names))
    ns = {"_twin": twin, "_cls": cls}
    exec(f"def build({args}):\n    o = _twin()\n{body}    o.__class__ = _cls\n    return o\n", ns)
    build = ns["build"]
    probe = tuple(object() for _ in names)
    made = build(*probe)                        # the layouts must agree (TypeError otherwise)
    if type(made) is not cls or any(getattr(made, n) is not v for n, v in zip(names, probe)):
        raise TypeError(f"{cls.__name__}: the built record does not carry the values")
    build.__doc__ = f"``{cls.__name__}(*values)`` without the frozen dataclass's ``__init__`` (autopilot.record_build)."
    return build


__all__ = ["record_builder"]
