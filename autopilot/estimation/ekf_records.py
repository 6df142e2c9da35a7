"""Quick builders of the EKF's output records (the same objects as their constructors, about half the cost).

:class:`~autopilot.messages.VehicleState`, :class:`~autopilot.messages.EstimatorStatus` and
:class:`~autopilot.messages.EkfInnovations` are frozen slotted dataclasses: their generated ``__init__`` stores
each field with ``object.__setattr__(self, name, value)`` (a global lookup, an attribute lookup and a call with the
name per field), about 150 ns a field.  The estimator builds a state and a status on every control tick (250 Hz),
so here each record is made by ``object.__new__`` and the slots' own descriptors (``member_descriptor.__set__``,
bound once): the same class, the same field values, equal (``==``) and of equal hash to the constructor's record
(``tests/unit/test_ekf_records.py``).  Nothing is validated (the dataclasses validate nothing either); no
``__post_init__`` is skipped (they have none, checked at import).
"""
from __future__ import annotations

import dataclasses

from autopilot.messages import EkfInnovations, EstimatorStatus, VehicleState


def _slot_setters(cls) -> tuple:
    """The bound ``__set__`` of each slot of the frozen dataclass ``cls``, in field order."""
    names = tuple(f.name for f in dataclasses.fields(cls))
    if names != tuple(cls.__slots__) or hasattr(cls, "__post_init__"):
        raise TypeError(f"{cls.__name__}: the slots are not the fields in order, or it has a __post_init__")
    return tuple(cls.__dict__[n].__set__ for n in names)


def _vehicle_state_builder():
    new, cls = object.__new__, VehicleState
    s0, s1, s2, s3, s4, s5 = _slot_setters(cls)

    def vehicle_state(t_us, pos_ned_m, vel_ned_m_s, q_wxyz, rate_frd_rad_s, accel_ned_m_s2):
        """``VehicleState(t_us, pos_ned_m, vel_ned_m_s, q_wxyz, rate_frd_rad_s, accel_ned_m_s2)``, built quickly.

        Parameters
        ----------
        t_us : int
            Time of validity, us.
        pos_ned_m : tuple of 3 float
            Position, NED, m.
        vel_ned_m_s : tuple of 3 float
            Velocity, NED, m/s.
        q_wxyz : tuple of 4 float
            Attitude, body FRD -> NED.
        rate_frd_rad_s : tuple of 3 float
            Angular rate, body FRD, rad/s.
        accel_ned_m_s2 : tuple of 3 float
            Acceleration, NED, m/s^2.

        Returns
        -------
        VehicleState
        """
        o = new(cls)
        s0(o, t_us)
        s1(o, pos_ned_m)
        s2(o, vel_ned_m_s)
        s3(o, q_wxyz)
        s4(o, rate_frd_rad_s)
        s5(o, accel_ned_m_s2)
        return o
    return vehicle_state


def _status_builder():
    new, cls = object.__new__, EstimatorStatus
    (s0, s1, s2, s3, s4, s5, s6, s7, s8, s9, s10, s11, s12, s13, s14, s15, s16, s17) = _slot_setters(cls)

    def estimator_status(t_us, flags, vel_ratio, pos_horiz_ratio, pos_vert_ratio, mag_ratio, pos_horiz_accuracy_m,
                         pos_vert_accuracy_m, attitude_valid, local_position_valid, global_position_valid, converged,
                         diverged, gps_rejected_count, bad_samples, innovations, gps_check_fail_flags, gps_drift_m_s):
        """``EstimatorStatus(...)`` with every field given positionally, built quickly.

        Parameters
        ----------
        t_us : int
            Time of the status, us.
        flags : int
            ``ESTIMATOR_STATUS_FLAGS`` bitmask.
        vel_ratio, pos_horiz_ratio, pos_vert_ratio, mag_ratio : float
            Innovation test ratios (dimensionless).
        pos_horiz_accuracy_m, pos_vert_accuracy_m : float
            Position accuracy (1-sigma), m.
        attitude_valid, local_position_valid, global_position_valid, converged, diverged : bool
            Validity flags.
        gps_rejected_count, bad_samples : int
            Counters.
        innovations : EkfInnovations or None
            The last innovations.
        gps_check_fail_flags : int
            Failing GNSS checks (``GpsCheckFail`` bits).
        gps_drift_m_s : tuple of 3 float
            GNSS drift figures, m/s.

        Returns
        -------
        EstimatorStatus
        """
        o = new(cls)
        s0(o, t_us)
        s1(o, flags)
        s2(o, vel_ratio)
        s3(o, pos_horiz_ratio)
        s4(o, pos_vert_ratio)
        s5(o, mag_ratio)
        s6(o, pos_horiz_accuracy_m)
        s7(o, pos_vert_accuracy_m)
        s8(o, attitude_valid)
        s9(o, local_position_valid)
        s10(o, global_position_valid)
        s11(o, converged)
        s12(o, diverged)
        s13(o, gps_rejected_count)
        s14(o, bad_samples)
        s15(o, innovations)
        s16(o, gps_check_fail_flags)
        s17(o, gps_drift_m_s)
        return o
    return estimator_status


def _innovations_updater():
    new, cls = object.__new__, EkfInnovations
    names = tuple(f.name for f in dataclasses.fields(cls))
    pairs = tuple(zip(names, _slot_setters(cls)))

    def innovations_replaced(old, changes):
        """``dataclasses.replace(old, **changes)`` for an :class:`EkfInnovations`, built quickly.

        Parameters
        ----------
        old : EkfInnovations
            The record to start from.
        changes : dict
            New values by field name (names not of the record raise ``TypeError``, as ``replace``).

        Returns
        -------
        EkfInnovations
        """
        o = new(cls)
        n = 0
        for name, s in pairs:
            if name in changes:
                s(o, changes[name])
                n += 1
            else:
                s(o, getattr(old, name))
        if n != len(changes):
            raise TypeError(f"not fields of EkfInnovations: {sorted(set(changes) - set(names))}")
        return o
    return innovations_replaced


vehicle_state = _vehicle_state_builder()
estimator_status = _status_builder()
innovations_replaced = _innovations_updater()
