"""The EKF's compiled kernels as the filter calls them: through the entry point of their one overload.

A numba dispatcher call types every argument to pick its overload before it calls the compiled wrapper; the filter
(:class:`~autopilot.estimation.ekf.EkfEstimator`) always passes the same types
(:func:`~autopilot.estimation.ekf_kernel._filter_args`), so it calls that overload's wrapper itself
(:func:`loaded_entry_point`, :func:`filter_kernel`; the kernels are built by :mod:`~autopilot.estimation.ekf_kernel`).
Entry points are process-local: a pickled filter leaves them out and looks them up again (:func:`filter_state`,
:func:`restore_filter_state`).
"""
from __future__ import annotations

from autopilot.estimation.ekf_kernel import (JITABLE, _filter_args, compiled_heading, compiled_inject,
                                             compiled_propagation, compiled_strapdown)

_SIGS: dict = {}        # the filter's argument types by kernel name (numba types; built at the first lookup)


def loaded_entry_point(kernel):
    """The compiled code of one of the filter's four kernels for the filter's argument types, if already loaded.

    A numba dispatcher call types every argument to pick its overload (~0.02 us a float, ~0.1 us an array) before
    it calls the compiled wrapper; the filter always passes the same types (:func:`_filter_args`), so it calls the
    wrapper of that overload itself (``overloads[types].entry_point``, as
    :func:`autopilot.control.inner_kernel.entry_point`): the same machine code and doubles, without the typing.
    The wrapper checks an array's item size only (a transposed or 1-D array where the signature says a C-contiguous
    2-D one is read as if it were one, without an error), so every caller must pass exactly those types: the
    filter's ``kf.P`` is always a C-contiguous 15x15 float64 array (``np.eye``/``np.diag``/``copy``, filterpy's
    updates' products, the prediction's own buffers) and ``kf.x`` a C-contiguous (15, 1) one.  Nothing is compiled
    or loaded here (a cold cache stays the warm-up child's business): None until the dispatcher has that overload.

    Parameters
    ----------
    kernel : numba dispatcher
        :func:`compiled_strapdown`, :func:`compiled_propagation`, :func:`compiled_inject` or
        :func:`compiled_heading`.

    Returns
    -------
    callable or None
        The overload's entry point, or None (not compiled or loaded in this process yet).
    """
    name = kernel.py_func.__name__
    sig = _SIGS.get(name)
    if sig is None:
        from numba import typeof
        from numba.core.typing.typeof import Purpose
        sig = _SIGS[name] = tuple(typeof(a, Purpose.argument) for a in _filter_args()[name])
    cres = kernel.overloads.get(sig)
    return None if cres is None else cres.entry_point


def filter_kernel(est, attr: str, build):
    """A filter's kernel ``build()`` as the filter calls it: the entry point of its overload for the filter's
    argument types (:func:`loaded_entry_point`) when that is loaded, else a first-call function that calls the
    dispatcher (which loads it from numba's cache or compiles it, as before) and then puts the entry point into
    ``est``'s attribute ``attr``, so that the later calls skip the dispatcher's argument typing.

    Parameters
    ----------
    est : EkfEstimator
        The filter holding the kernel.
    attr : str
        Its attribute for the kernel (``"_prop_kernel"``, ...).
    build : callable
        :func:`compiled_strapdown`, :func:`compiled_propagation`, :func:`compiled_inject` or
        :func:`compiled_heading`.

    Returns
    -------
    callable
        The entry point, or the first-call function.
    """
    kernel = build()
    ep = loaded_entry_point(kernel)
    if ep is not None:
        return ep

    def first_call(*args):
        r = kernel(*args)
        if getattr(est, attr) is first_call:
            e = loaded_entry_point(kernel)
            if e is not None:
                setattr(est, attr, e)
        return r
    return first_call


#: The filter's attributes for its four kernels (None: the Python forms), and the kernels' builders.
KERNEL_ATTRS = ("_cov_kernel", "_prop_kernel", "_inj_kernel", "_hdg_kernel")
_BUILDS = (compiled_propagation, compiled_strapdown, compiled_inject, compiled_heading)


def set_filter_kernels(est, on: bool) -> None:
    """Give a filter its four kernels (:data:`KERNEL_ATTRS`) as :func:`filter_kernel` makes them, or None each.

    Parameters
    ----------
    est : EkfEstimator
        The filter.
    on : bool
        The compiled kernels; False: None (the Python forms).
    """
    for attr, build in zip(KERNEL_ATTRS, _BUILDS):
        setattr(est, attr, filter_kernel(est, attr, build) if on else None)
    est._fast = on and getattr(est, "_aligned", False)      # (update's compiled path: aligned, compiled kernels)


def filter_state(est) -> tuple:
    """A filter's pickle state: its attributes with the kernels left out (entry points and first-call functions do
    not pickle), and whether they ran compiled.

    Parameters
    ----------
    est : EkfEstimator
        The filter.

    Returns
    -------
    tuple
        ``(dict or None, slots dict, compiled)``.
    """
    st = object.__getstate__(est)
    d, slots = st if isinstance(st, tuple) else (st, {})
    slots = dict(slots)
    on = slots.get("_cov_kernel") is not None
    for a in KERNEL_ATTRS:
        slots.pop(a, None)
    return d, slots, on


def restore_filter_state(est, state: tuple) -> None:
    """Restore :func:`filter_state`'s state into ``est`` and look its kernels up again (compiled when they were and
    numba is here; else the Python forms, with the accumulated increments moved to them as a kernel switch does).

    Parameters
    ----------
    est : EkfEstimator
        The (new, empty) filter.
    state : tuple
        :func:`filter_state`'s value.
    """
    d, slots, on = state
    if d:
        est.__dict__.update(d)
    for k, v in slots.items():
        setattr(est, k, v)
    if on and not JITABLE:
        S = est._sbuf
        est._dvn, est._dve, est._dvd = S[31:34].tolist()
        S[31:34] = 0.0
        est._hist_switch(False)         # (the history moves to the Python path's deque)
        on = False
    set_filter_kernels(est, on)
    est._x_sync = None                  # (the compiled strapdown reloads its buffer from _x: the same values)
