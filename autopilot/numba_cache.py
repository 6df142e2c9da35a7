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
