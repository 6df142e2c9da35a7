"""The simulated user of a sensor calibration: turns the vehicle to the side the calibration waits for.

PX4 asks the user (through QGroundControl) to put the vehicle on each pending side and, for the
magnetometer, to rotate it about the vertical.  :class:`CalibrationPoser` reads the flight stack's
``FlightStatus.calibration`` after each tick and, after ``delay_us`` of vehicle time (a user's
reaction), holds the simulated vehicle in that orientation with
:meth:`sitl.lockstep.Simulation.set_calibration_pose` (rotating at ``mag_rate_rad_s`` about the
vertical when asked); when no calibration runs it puts the vehicle back level.  It only exists where
the simulator is in the same process (``python -m sitl``): split mode cannot turn the vehicle, and an
accelerometer or magnetometer calibration there ends in PX4's "[cal] calibration failed: timeout: no
motion" once the resting side was measured.
"""
from __future__ import annotations

import math

from autopilot.calibration.types import Side
from autopilot.frames import euler_to_quat, quat_conj, quat_mul, quat_rotate_inv, quat_yaw

# roll, pitch (rad) that put each side down, heading unchanged
SIDE_TILT_RAD = {Side.DOWN: (0.0, 0.0), Side.UP: (math.pi, 0.0), Side.BACK: (0.0, math.pi / 2),
                 Side.FRONT: (0.0, -math.pi / 2), Side.LEFT: (-math.pi / 2, 0.0), Side.RIGHT: (math.pi / 2, 0.0)}


def side_pose(side: Side, yaw_rad: float) -> tuple:
    """The attitude that puts ``side`` down at heading ``yaw_rad``.

    Parameters
    ----------
    side : Side
        The side to put down.
    yaw_rad : float
        Heading, rad.

    Returns
    -------
    tuple of 4 float
        Quaternion body FRD -> NED.
    """
    roll, pitch = SIDE_TILT_RAD[side]
    return quat_mul(euler_to_quat(0.0, 0.0, yaw_rad), euler_to_quat(roll, pitch, 0.0))


class CalibrationPoser:
    """Turns the simulated vehicle as the running calibration asks (see the module docstring).

    A new side is reached by turning at ``turn_rate_rad_s`` about the shortest axis (the gyro sees the
    motion, as when a user turns the vehicle), then held; when no calibration runs the vehicle is
    turned back level and released.

    Parameters
    ----------
    delay_us : int
        Vehicle time between a new request and the start of the turn, us.
    mag_rate_rad_s : float
        Rotation rate about the vertical when the magnetometer calibration asks for rotation, rad/s.
    turn_rate_rad_s : float
        Rate at which the vehicle is turned from one side to the next, rad/s.
    """

    def __init__(self, delay_us: int = 1_000_000, mag_rate_rad_s: float = math.radians(60.0),
                 turn_rate_rad_s: float = math.radians(90.0)):
        self.delay_us = delay_us
        self.rate = mag_rate_rad_s
        self.turn_rate = turn_rate_rad_s
        self.target = None          # (side, rotate) requested
        self.since_us = 0
        self.applied = None         # (side, rotate) reached
        self._turn = None           # (end_us, q_target, target) of a turn in progress

    def update(self, sim, status) -> None:
        """Follow the status's calibration request (call after every tick).

        Parameters
        ----------
        sim : Simulation
            The simulated vehicle to turn.
        status : FlightStatus
            The flight stack's status of this tick.
        """
        cal = status.calibration
        t = status.t_us
        if status.armed or (cal is None and self.target is None):
            if sim.cal_pose is not None:
                sim.set_calibration_pose(None)
            self.target = self.applied = self._turn = None
            return
        if cal is None:
            target = (Side.DOWN, False)
        else:
            target = (Side.DOWN if cal.pose_request is None else cal.pose_request, cal.rotate)
        if self._turn is not None:
            end_us, q_to, turned_to = self._turn
            if t < end_us:
                return
            sim.set_calibration_pose(q_to)
            self._turn, self.applied = None, turned_to
        if cal is None and self.applied == target:
            sim.set_calibration_pose(None)          # back level: released
            self.target = self.applied = None
            return
        if target != self.target:
            self.target, self.since_us = target, t
        if target == self.applied or t - self.since_us < self.delay_us:
            return
        self._go(sim, target, t)

    def _go(self, sim, target, t_us: int) -> None:
        side, rotate = target
        q_now = sim.truth_state().q_wxyz
        yaw = quat_yaw(q_now)
        if self.applied is not None and self.applied[0] == side:
            # same side: start or stop turning about the vertical where it is
            rate = quat_rotate_inv(q_now, (0.0, 0.0, self.rate)) if rotate else (0.0, 0.0, 0.0)
            sim.set_calibration_pose(q_now, rate)
            self.applied = target
            return
        q_to = side_pose(side, yaw)
        dq = quat_mul(quat_conj(q_now), q_to)           # body-frame rotation from now to the target
        if dq[0] < 0.0:
            dq = tuple(-v for v in dq)
        angle = 2.0 * math.acos(max(-1.0, min(1.0, dq[0])))
        s = math.sqrt(max(1e-18, 1.0 - dq[0] * dq[0]))
        if angle < 1e-3:
            sim.set_calibration_pose(q_to)
            self.applied = target
            return
        dur_s = angle / self.turn_rate
        rate = tuple(dq[i + 1] / s * self.turn_rate for i in range(3))
        sim.set_calibration_pose(q_now, rate)
        self._turn = (t_us + int(dur_s * 1e6), q_to, target)


__all__ = ["CalibrationPoser", "side_pose", "SIDE_TILT_RAD"]
