"""Estimators of the flight stack (pure core; nothing here imports :mod:`autopilot.shell`).

:mod:`~autopilot.estimation.interface` (the ``Estimator`` Protocol), :mod:`~autopilot.estimation.factory`
(``make_estimator(kind, params)``), :mod:`~autopilot.estimation.ekf` (the onboard EKF and its
``ekf_*`` parts), :mod:`~autopilot.estimation.external` (the estimate of the localizer process),
:mod:`~autopilot.estimation.histogram` (the notes' grid Bayes filter).
"""
