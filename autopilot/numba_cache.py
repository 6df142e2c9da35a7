"""Whether numba's disk cache already holds a kernel: the ``cache_warm`` checks of the flight stack's kernel modules.

A vehicle shell that starts on a cold cache flies the Python forms of these kernels while a child process compiles
them (``sitl/kernel_warm_up.py``); it asks each family's ``cache_warm``, which asks this module about each of its
``njit(cache=True)`` dispatchers.
"""
from __future__ import annotations

import os


def cache_index_exists(dispatcher) -> bool:
    """True when numba's on-disk index file of ``dispatcher`` exists (a previous run compiled it: loading is quick).

    Parameters
    ----------
    dispatcher : numba.core.registry.CPUDispatcher
        An ``njit(cache=True)`` dispatcher (building it compiles nothing).

    Returns
    -------
    bool
        False when the index is missing, or when this numba's cache internals are not the known ones.
    """
    try:
        return os.path.exists(dispatcher._cache._cache_file._index_path)
    except AttributeError:
        return False


def lazy_njit(store: dict, fn, jitable: bool, what: str, signature, helpers=(), before=None):
    """``fn``'s ``njit(signature(), cache=True)`` form, built once per process and kept in ``store`` by name.

    The one construction behind the control kernels' ``kernel`` / ``fused`` / ``compiled`` factories.

    Parameters
    ----------
    store : dict
        The module's table of built kernels (key: ``fn.__name__``).
    fn : callable
        The Python kernel.
    jitable : bool
        Whether numba is there and allowed (the module's ``JITABLE``).
    what : str
        The kernel's name in the error ("inner-loop", "trajectory", "position").
    signature : callable
        ``signature()`` returns the numba signature (called only when building, after numba is imported).
    helpers : sequence of callable
        Plain functions ``fn`` calls, registered with ``register_jitable`` before it is built.
    before : callable or None
        Called once before building (e.g. :func:`autopilot.control.exact_hypot.install`).

    Returns
    -------
    numba dispatcher

    Raises
    ------
    RuntimeError
        ``jitable`` is False.
    """
    f = store.get(fn.__name__)
    if f is None:
        if not jitable:
            raise RuntimeError(f"the {what} kernel was imported without numba (SITL_NO_NUMBA=1 or numba missing)")
        from numba import njit
        from numba.extending import register_jitable
        if before is not None:
            before()
        for g in helpers:
            register_jitable(g)
        f = store[fn.__name__] = njit(signature(), cache=True)(fn)
    return f


def entry_point(kernel):
    """The compiled code of a one-signature ``njit`` kernel, called without the dispatcher's type resolution.

    A numba dispatcher call types every argument (an array's fingerprint ~0.11 us, a float ~0.02 us) to pick the
    overload, then calls its compiled wrapper; with one explicit signature the pick is known, and the wrapper
    (``overloads[signature].entry_point``) unboxes the arguments by that signature itself: the same machine code,
    the same doubles, ~0.4-0.8 us less per call of the 35-argument kernels.  The wrapper checks an array's item
    size only, so the caller must pass the signature's types (C-contiguous float64 arrays where it says so; floats
    and bools convert as for the dispatcher).  A Python function (the fallback) comes back unchanged.

    Parameters
    ----------
    kernel : numba dispatcher or callable
        A kernel built by :func:`lazy_njit` (exactly one signature), or a Python function.

    Returns
    -------
    callable
        The entry point, or ``kernel`` itself when it is not a one-signature dispatcher.
    """
    sigs = getattr(kernel, "signatures", None)
    if not sigs or len(sigs) != 1:
        return kernel
    try:
        return kernel.overloads[sigs[0]].entry_point
    except (AttributeError, KeyError):
        return kernel
