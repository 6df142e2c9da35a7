"""The one place that knows every estimator: :func:`make_estimator` and its registry.

Adding an estimator: write a class satisfying :class:`autopilot.estimation.interface.Estimator` with a
constructor ``cls(params)``, and add one line to :data:`REGISTRY`.

The registry names each class by module and attribute and imports it only when that kind is built
(:func:`estimator_class`): the EKF's module imports filterpy, and filterpy's package imports scipy.stats,
scipy.linalg and scipy.ndimage (about a second of start-up on this project's machines), which a vehicle
flying on ground truth (``--truth-control``) or on an external estimate never needs.
"""
from __future__ import annotations

import importlib

from autopilot.estimation.interface import Estimator
from autopilot.params import ParamStore

#: kind -> ``"module:Class"`` of its estimator class (constructed as ``cls(params)``)
REGISTRY: dict[str, str] = {
    "ekf": "autopilot.estimation.ekf:EkfEstimator",                 # onboard error-state EKF (filterpy)
    "external": "autopilot.estimation.external:ExternalEstimator",  # the localizer process's estimate (zenoh bus)
}

#: The kind that means "no estimator: fly on ground truth".
TRUTH = "truth"

#: Every kind :func:`make_estimator` accepts (for command-line choices).
ESTIMATOR_KINDS: tuple[str, ...] = tuple(REGISTRY) + (TRUTH,)


def make_estimator(kind: str, params: ParamStore | None, *, truth_control: bool = False) -> Estimator | None:
    """Build the estimator of the given kind.

    Parameters
    ----------
    kind : str
        A key of :data:`REGISTRY` ("ekf", "external") or "truth".
    params : ParamStore or None
        The parameter store the estimator reads (the EKF needs its ``EKF2_*`` parameters).
    truth_control : bool
        The stack will fly on ground truth (``--truth-control``): no onboard EKF is run ("ekf" gives None);
        an external estimate is still fed and reported.

    Returns
    -------
    Estimator or None
        A new estimator; None for "truth" (the flight stack flies on the simulator's ground truth).

    Raises
    ------
    ValueError
        If ``kind`` is not known; the message names it and the known kinds.
    """
    if kind == TRUTH or (truth_control and kind == "ekf"):
        return None
    return estimator_class(kind)(params)


def estimator_class(kind: str) -> type:
    """The class registered for ``kind`` (its module is imported now, once).

    Parameters
    ----------
    kind : str
        A key of :data:`REGISTRY`.

    Returns
    -------
    type
        The estimator class, constructed as ``cls(params)``.

    Raises
    ------
    ValueError
        If ``kind`` is not known; the message names it and the known kinds.
    """
    path = REGISTRY.get(kind)
    if path is None:
        raise ValueError(f"unknown estimator kind {kind!r} (known: {', '.join(ESTIMATOR_KINDS)})")
    module, _, name = path.partition(":")
    return getattr(importlib.import_module(module), name)
