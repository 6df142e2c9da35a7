"""The one place that knows every estimator: :func:`make_estimator` and its registry.

Adding an estimator: write a class satisfying :class:`autopilot.estimation.interface.Estimator` with a
constructor ``cls(params)``, and add one line to :data:`REGISTRY`.
"""
from __future__ import annotations

from autopilot.estimation.ekf import EkfEstimator
from autopilot.estimation.external import ExternalEstimator
from autopilot.estimation.interface import Estimator
from autopilot.params import ParamStore

#: kind -> estimator class (constructed as ``cls(params)``)
REGISTRY: dict[str, type] = {
    "ekf": EkfEstimator,            # onboard error-state EKF (filterpy)
    "external": ExternalEstimator,  # the estimate of the localizer process, fed from the zenoh bus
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
    cls = REGISTRY.get(kind)
    if cls is None:
        raise ValueError(f"unknown estimator kind {kind!r} (known: {', '.join(ESTIMATOR_KINDS)})")
    return cls(params)
