"""What the rest of the autopilot may use of an estimator: one :class:`typing.Protocol`.

The flight stack (``update``, ``state``, ``status``, ``origin``), the MAVLink telemetry and the zenoh bus
(the three covariance getters, ``source``) and the shell (``events``) use exactly these members; an
estimator is any object that has them (:class:`autopilot.estimation.ekf.EkfEstimator`,
:class:`autopilot.estimation.external.ExternalEstimator`).  Build one with
:func:`autopilot.estimation.factory.make_estimator`.
"""
from __future__ import annotations

from typing import Protocol, runtime_checkable

from autopilot.messages import EstimatorStatus, Events, SensorFrame, VehicleState

#: The members of :class:`Estimator`, for tests and for checks of third-party estimators.
ESTIMATOR_MEMBERS: tuple[str, ...] = ("update", "state", "status", "origin", "events", "source",
                                      "position_covariance_ned", "velocity_covariance_ned",
                                      "attitude_covariance")


@runtime_checkable
class Estimator(Protocol):
    """The localizer interface of the flight stack.

    Attributes
    ----------
    events : Events
        Pilot-facing notices (STATUSTEXT) raised by the estimator; drained by the shell.
    source : int
        ``source`` field of vehicle_odometry / estimator_status (0 onboard EKF, 2 external localizer).
    """

    events: Events
    source: int

    def update(self, frame: SensorFrame) -> None:
        """Process one control tick's sensor samples.

        Parameters
        ----------
        frame : SensorFrame
            The tick's IMU sample (``frame.imu.t_us`` is the time, us; accel/gyro body FRD, m/s^2 and
            rad/s) and whichever GPS/baro/mag samples arrived (None otherwise).
        """
        ...

    @property
    def state(self) -> VehicleState:
        """The latest estimate: position/velocity NED relative to :attr:`origin` (m, m/s), attitude
        ``q_wxyz`` body FRD -> NED, body rate FRD (rad/s), acceleration NED (m/s^2)."""
        ...

    @property
    def status(self) -> EstimatorStatus:
        """Flags, test ratios, accuracies and validity of :attr:`state`."""
        ...

    @property
    def origin(self) -> tuple[float, float, float] | None:
        """Local frame origin (lat deg, lon deg, alt AMSL m), or None before it is known."""
        ...

    def position_covariance_ned(self) -> tuple[float, float, float]:
        """Variances of the position error, NED, m^2."""
        ...

    def velocity_covariance_ned(self) -> tuple[float, float, float]:
        """Variances of the velocity error, NED, (m/s)^2."""
        ...

    def attitude_covariance(self) -> tuple[float, float, float]:
        """Variances of the attitude error about the NED axes, rad^2."""
        ...
