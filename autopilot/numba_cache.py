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
