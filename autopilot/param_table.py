"""The parameter table of the composed flight stack: every module's ``PARAMS`` in one registry.

:mod:`autopilot.params` (``ParamDef``, ``ParamStore``) is the bottom floor every module imports to
declare its parameters; this module sits on top of those modules and collects them, so the import graph
has no circle.  A module that declares ``PARAMS`` is listed in :func:`collect_defs`.
"""
from __future__ import annotations

from autopilot import battery, mixer, system_params
from autopilot.calibration import correction as calibration
from autopilot.control import attitude, manual, position, rate
from autopilot.estimation import ekf_params
from autopilot.modes import commander, navigator
from autopilot.params import ParamDef, ParamStore

_MODULES = (system_params, rate, attitude, position, mixer, commander, navigator, ekf_params, battery, calibration,
            manual)


def collect_defs() -> list[ParamDef]:
    """Every PARAMS tuple of the flight stack, in module order.

    Returns
    -------
    list of ParamDef
        The definitions of every module that declares parameters.
    """
    defs: list[ParamDef] = []
    for m in _MODULES:
        defs.extend(m.PARAMS)
    return defs


def build_registry(overrides: dict[str, float] | None = None) -> ParamStore:
    """The flight stack's parameter store at its defaults, with ``overrides`` applied.

    Parameters
    ----------
    overrides : dict of str to float, optional
        Parameter name -> value, set after the defaults (each checked against its limits).

    Returns
    -------
    ParamStore

    Raises
    ------
    autopilot.params.ParamError
        An override names an unknown parameter or is out of its limits.
    """
    store = ParamStore(collect_defs())
    for k, v in (overrides or {}).items():
        store.set(k, v)
    return store
