"""Every public function, class, method and property of the pure core has a numpydoc docstring.

Modelled on python-control's ``control/tests/docstrings_test.py``: walk the modules, ``inspect`` each
public object defined there (not re-exported), and check that

* the module, every public function, class and method has a non-empty ``__doc__``;
* a function or method with parameters (``self``/``cls`` excluded) has a numpydoc ``Parameters``
  section that names each of them (``*args``/``**kwargs`` by their bare name);
* a class whose own ``__init__`` takes parameters names them in a ``Parameters`` section of the
  class docstring (numpydoc's convention for constructors);
* a dataclass or named tuple names each field in an ``Attributes`` or ``Parameters`` section;
* a property has at least a one-line docstring.

Private names (leading underscore), dunder methods, inherited members and the methods a dataclass,
named tuple or enum generates (and the ``__init__`` that ``typing.Protocol`` generates) are not
checked.  Modules are discovered with ``pkgutil.walk_packages`` for the ``pkg.*`` patterns, so a new
module is checked automatically.
"""
from __future__ import annotations

import dataclasses
import enum
import importlib
import inspect
import pkgutil
import re

import pytest

#: Pure-core modules whose docstrings are complete (``pkg.*`` = the package and all its submodules).
CORE_MODULES = (
    "autopilot.constants", "autopilot.mav_enums", "autopilot.frames", "autopilot.messages",
    "autopilot.params", "autopilot.param_table", "autopilot.airframe_file", "autopilot.stack_io",
    "autopilot.mixer", "autopilot.battery", "autopilot.bus_encoding", "autopilot.flight_stack",
    "autopilot.control.*", "autopilot.estimation.*", "autopilot.modes.*",
    "autopilot.mavlink.*", "autopilot.logging.*",
    "sitl.dynamics", "sitl.sensors", "sitl.environment", "sitl.world", "sitl.airframe", "sitl.battery",
    "sitl.lockstep", "sitl.vehicle", "sitl.plant_kernel", "sitl.plant_step", "sitl.plant_jit", "sitl.turbulence",
    "sitl.dynamics_views", "sitl.sim_config", "sitl.sensor_imu", "sitl.sim_physics", "sitl.sensors_aux",
    "sitl.sensor_kernel", "sitl.geomag",
    "gcs_scripts.planning.*",
)

#: Pure-core modules being rewritten in other branches: checked, but an expected failure for now.
PENDING_MODULES = ()

_HEADER = re.compile(r"^(\S[^\n]*)\n-{3,}[ \t]*$", re.MULTILINE)


def expand(patterns):
    """Module names matching a sequence of patterns.

    Parameters
    ----------
    patterns : sequence of str
        Dotted module names; ``"pkg.*"`` stands for the package ``pkg`` and every module and
        subpackage under it (found with ``pkgutil.walk_packages``).

    Returns
    -------
    list of str
        Module names, in pattern order, subpackage members sorted.
    """
    out = []
    for pat in patterns:
        if pat.endswith(".*"):
            pkg = importlib.import_module(pat[:-2])
            out.append(pkg.__name__)
            out += sorted(m.name for m in pkgutil.walk_packages(pkg.__path__, prefix=pkg.__name__ + "."))
        else:
            out.append(pat)
    return out


def sections(doc):
    """Split a numpydoc docstring into its sections.

    Parameters
    ----------
    doc : str
        A docstring (raw ``__doc__``; indentation is cleaned here).

    Returns
    -------
    dict of str to str
        Section title (e.g. ``"Parameters"``) to the section body text.
    """
    doc = inspect.cleandoc(doc)
    heads = list(_HEADER.finditer(doc))
    return {h.group(1).strip(): doc[h.end():heads[i + 1].start() if i + 1 < len(heads) else len(doc)]
            for i, h in enumerate(heads)}


def documented_names(doc, titles=("Parameters",)):
    """Names listed in the given numpydoc sections of a docstring.

    Parameters
    ----------
    doc : str
        The docstring.
    titles : tuple of str
        Section titles to read (``"Parameters"``, ``"Attributes"``, ...).

    Returns
    -------
    set of str
        Every name on an unindented ``name : type`` (or ``a, b : type``) line, ``*`` stripped.
    """
    names = set()
    for title, body in sections(doc).items():
        if title not in titles:
            continue
        for line in body.splitlines():
            if line.strip() and not line[0].isspace():
                for name in line.split(" : ")[0].split(","):
                    names.add(name.strip().lstrip("*"))
    return names


def _arg_names(func, skip_first):
    try:
        params = list(inspect.signature(func).parameters.values())
    except (TypeError, ValueError):
        return []
    if skip_first and params and params[0].name in ("self", "cls"):
        params = params[1:]
    return [p.name for p in params if p.name not in ("self", "cls")]


def _check_callable(qualname, func, skip_first, missing):
    doc = inspect.getdoc(func)
    if not doc or not doc.strip():
        missing.append(f"{qualname}: no docstring")
        return
    args = _arg_names(func, skip_first)
    if not args:
        return
    # an override without a docstring inherits its parent's (inspect.getdoc), as Sphinx shows it
    if "Parameters" not in sections(doc):
        missing.append(f"{qualname}: no Parameters section (for {', '.join(args)})")
        return
    absent = [a for a in args if a not in documented_names(doc)]
    if absent:
        missing.append(f"{qualname}: Parameters lacks {', '.join(absent)}")


def _fields(cls):
    if dataclasses.is_dataclass(cls):
        return [f.name for f in dataclasses.fields(cls)]
    if issubclass(cls, tuple) and hasattr(cls, "_fields"):
        return list(cls._fields)
    return None


def _protocol_init(cls):
    # typing.Protocol puts its own generated ``__init__(self, *args, **kwargs)`` into every protocol
    # class's __dict__ (it refuses to instantiate the protocol, or defers to a subclass's __init__).
    # A protocol has no constructor of its own, so there are no constructor parameters to document.
    # An ``__init__`` written in the protocol's body is the class's own and is still checked.
    init = cls.__dict__.get("__init__")
    return getattr(cls, "_is_protocol", False) and getattr(init, "__module__", None) == "typing"


def _check_class(name, cls, missing, counter):
    counter.append(name)
    doc = cls.__doc__ if "__doc__" in cls.__dict__ else None
    fields = _fields(cls)
    if dataclasses.is_dataclass(cls) and doc and doc.startswith(cls.__name__ + "("):
        doc = None  # the signature dataclasses writes when a class has no docstring
    if not doc or not doc.strip():
        missing.append(f"{name}: no docstring")
    elif fields is not None:
        absent = [f for f in fields if f not in documented_names(doc, ("Attributes", "Parameters"))]
        if absent:
            missing.append(f"{name}: Attributes/Parameters lacks {', '.join(absent)}")
    elif "__init__" in cls.__dict__ and not issubclass(cls, enum.Enum) and not _protocol_init(cls):
        args = _arg_names(cls.__dict__["__init__"], skip_first=True)
        if args:
            absent = [a for a in args if a not in documented_names(doc)]
            if absent:
                missing.append(f"{name}: class Parameters (constructor) lacks {', '.join(absent)}")
    for attr, obj in cls.__dict__.items():
        if attr.startswith("_"):
            continue
        qual = f"{name}.{attr}"
        if isinstance(obj, property):
            counter.append(qual)
            if not (obj.__doc__ or "").strip():
                missing.append(f"{qual}: property without docstring")
        elif isinstance(obj, (staticmethod, classmethod)):
            counter.append(qual)
            _check_callable(qual, obj.__func__, isinstance(obj, classmethod), missing)
        elif inspect.isfunction(obj):
            counter.append(qual)
            _check_callable(qual, obj, True, missing)


def audit(modname):
    """Check one module's docstrings.

    Parameters
    ----------
    modname : str
        Dotted module name.

    Returns
    -------
    checked : list of str
        Qualified names of the public objects checked (the module itself included).
    missing : list of str
        One line per problem: ``"name: what is missing"``.
    """
    mod = importlib.import_module(modname)
    checked, missing = [modname], []
    if not (mod.__doc__ or "").strip():
        missing.append(f"{modname}: no module docstring")
    for name, obj in vars(mod).items():
        if name.startswith("_") or getattr(obj, "__module__", None) != modname:
            continue
        if inspect.isclass(obj):
            _check_class(name, obj, missing, checked)
        elif inspect.isfunction(obj):
            checked.append(name)
            _check_callable(name, obj, False, missing)
    return checked, missing


_PARAMS = ([pytest.param(m, id=m) for m in expand(CORE_MODULES)]
           + [pytest.param(m, id=m, marks=pytest.mark.xfail(strict=False, reason="being rewritten"))
              for m in expand(PENDING_MODULES)])


@pytest.mark.parametrize("modname", _PARAMS)
def test_public_api_documented(modname):
    # Given a core module, When its public objects are inspected,
    # Then each has a docstring naming its parameters (or fields)
    _, missing = audit(modname)
    assert not missing, f"{modname}: {len(missing)} missing docstring(s):\n  " + "\n  ".join(missing)


def test_module_lists_disjoint():
    # Given the two lists, Then no module is both done and pending
    assert not set(expand(CORE_MODULES)) & set(expand(PENDING_MODULES))


@pytest.mark.parametrize("doc, names", [
    ("One line.\n\n    Parameters\n    ----------\n    a, *b : int\n        text\n    c : float\n\n"
     "    Returns\n    -------\n    d : int\n        not a parameter\n", {"a", "b", "c"}),
    ("No sections.", set()),
])
def test_documented_names_parser(doc, names):
    # Given a numpydoc docstring, Then the Parameters section's names are found and nothing else
    assert documented_names(doc) == names
