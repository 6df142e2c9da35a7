"""Choice of the physics kernel's implementation: numba-compiled (default) or the pure-Python fallback.

The compiled path runs :func:`sitl.plant_step.rk4_step`, :func:`sitl.plant_step.rk4_period` and
:func:`sitl.plant_step.specific_force` through
``numba.njit(cache=True)`` (no fastmath: IEEE arithmetic in source order) on float64 arrays; the fallback runs
the same functions on Python lists.  ``SITL_NO_NUMBA=1`` in the environment (or numba not installed) selects
the fallback; the compiled functions are built once per process and cached on disk (``__pycache__``), so a
warm start costs only their loading.
"""
from __future__ import annotations

import os

from . import plant_kernel, plant_step

_COMPILED: dict = {}


def numba_available() -> bool:
    """True if numba imports (whatever ``SITL_NO_NUMBA`` says).

    Returns
    -------
    bool
    """
    try:
        import numba  # noqa: F401
    except ImportError:
        return False
    return True


def numba_default() -> bool:
    """The default kernel choice: compiled unless ``SITL_NO_NUMBA`` is set to a non-empty value other than 0.

    Returns
    -------
    bool
        True: use the numba-compiled kernel.
    """
    off = os.environ.get("SITL_NO_NUMBA", "")
    return off in ("", "0") and plant_kernel.JITABLE


def compiled_functions():
    """The numba-compiled entry points, built on first use (``cache=True``: loaded from disk when warm).

    Returns
    -------
    tuple
        ``(rk4_step, specific_force)`` as numba dispatchers.

    Raises
    ------
    RuntimeError
        The kernel module was imported without numba (``SITL_NO_NUMBA=1`` at import, or no numba).
    """
    if not plant_kernel.JITABLE:
        raise RuntimeError("the plant kernel was imported without numba (SITL_NO_NUMBA=1 or numba missing)")
    if not _COMPILED:
        from numba import njit
        _COMPILED["rk4_step"] = njit(cache=True)(plant_step.rk4_step)
        _COMPILED["specific_force"] = njit(cache=True)(plant_step.specific_force)
        _COMPILED["rk4_period"] = njit(cache=True)(plant_step.rk4_period)
    return _COMPILED["rk4_step"], _COMPILED["specific_force"]


def compiled_steps():
    """The numba-compiled :func:`sitl.plant_step.rk4_period` (one control period of sub-steps per call).

    Returns
    -------
    numba dispatcher

    Raises
    ------
    RuntimeError
        As :func:`compiled_functions`.
    """
    compiled_functions()
    return _COMPILED["rk4_period"]



def entry_point(dispatcher, args):
    """The machine code of a numba dispatcher for the types of ``args``, callable without the dispatcher.

    A dispatcher call resolves the argument types on every call (about 0.05 us per array and 0.3-0.6 us
    per tuple of floats); the entry point only unboxes the arguments.  It checks nothing but the arrays'
    item size: the caller must pass arguments of exactly the types of ``args`` (the same dtypes, dimensions
    and tuple lengths) every call.  Compiles the specialisation now, or loads it from numba's cache.

    Parameters
    ----------
    dispatcher : numba dispatcher
        A function of this package compiled with ``njit(cache=True)``.
    args : tuple
        Example arguments of the types every call will pass.

    Returns
    -------
    callable
        The compiled function (the same arithmetic as the dispatcher's).
    """
    from numba import typeof
    from numba.core.typing.typeof import Purpose
    return dispatcher.compile(tuple(typeof(a, Purpose.argument) for a in args))
