"""The parameter table of the composed flight stack: every module's ``PARAMS`` in one registry.

:mod:`autopilot.params` (``ParamDef``, ``ParamStore``) is the bottom floor every module imports to
declare its parameters; this module sits on top of those modules and collects them, so the import graph
has no circle.  A module that declares ``PARAMS`` is listed in :func:`collect_defs`.

The logger's ``SDLOG_*`` (:mod:`autopilot.logging.params`) are in the table only when the vehicle logs
(``with_logger=True``: the shell was given a log directory), as PX4 has them only with its logger module.
"""
from __future__ import annotations

from autopilot import battery, effectiveness, mixer, system_params
from autopilot.calibration import correction as calibration
from autopilot.control import attitude, manual, position, rate
from autopilot.estimation import ekf_params
from autopilot.logging import params as logger_params
from autopilot.modes import commander, geofence, navigator
from autopilot.params import ParamDef, ParamStore

_MODULES = (system_params, rate, attitude, position, mixer, commander, navigator, ekf_params, battery, calibration,
            geofence, manual, effectiveness)


def collect_defs(with_logger: bool = False) -> list[ParamDef]:
    """Every PARAMS tuple of the flight stack, in module order.

    Parameters
    ----------
    with_logger : bool
        Add the logger's ``SDLOG_*`` parameters (the vehicle writes ULog files).

    Returns
    -------
    list of ParamDef
        The definitions of every module that declares parameters.
    """
    defs: list[ParamDef] = []
    for m in _MODULES + ((logger_params,) if with_logger else ()):
        defs.extend(m.PARAMS)
    return defs


def build_registry(overrides: dict[str, float] | None = None, *, with_logger: bool = False) -> ParamStore:
    """The flight stack's parameter store at its defaults, with ``overrides`` applied.

    Parameters
    ----------
    overrides : dict of str to float, optional
        Parameter name -> value, set after the defaults (each checked against its limits).
    with_logger : bool
        Include the logger's ``SDLOG_*`` parameters (the shell writes ULog files).

    Returns
    -------
    ParamStore

    Raises
    ------
    autopilot.params.ParamError
        An override names an unknown parameter or is out of its limits.
    """
    store = ParamStore(collect_defs(with_logger))
    for k, v in (overrides or {}).items():
        store.set(k, v)
    return store
