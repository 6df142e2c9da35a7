"""Quick builders of the EKF's output records (the same objects as their constructors, a third to half the cost).

:class:`~autopilot.messages.VehicleState`, :class:`~autopilot.messages.EstimatorStatus` and
:class:`~autopilot.messages.EkfInnovations` are frozen slotted dataclasses: their generated ``__init__`` stores
each field with ``object.__setattr__(self, name, value)`` (a global lookup, an attribute lookup and a call with the
name per field), about 150 ns a field.  The estimator builds a state and a status on every control tick (250 Hz),
so these two are :func:`autopilot.record_build.record_builder` functions (plain attribute stores into a twin of the
same slots, then ``__class__`` assignment: 0.66 us for the 18-field status against 2.0 us by the slots'
descriptors, 0.46 against 0.86 us for the state); the rarer :class:`EkfInnovations` replace (fusion ticks) is one
generated call of such a builder with each field taken from the changes or the old record.  Each gives the same
class, the same field values, equal (``==``) and of equal hash to the constructor's record
(``tests/unit/test_ekf_fast.py``).  Nothing is validated (the dataclasses validate nothing either); no
``__post_init__`` is skipped (they have none, checked at import).
"""
from __future__ import annotations

import dataclasses
import inspect

from autopilot.messages import EkfInnovations, EstimatorStatus, VehicleState
from autopilot.record_build import record_builder


def _documented(build, spec):
    """``build`` (a :func:`~autopilot.record_build.record_builder` function, parameters ``v0, v1, ...``) with the
    name, docstring and signature of ``spec``, the documented signature it stands for (same arity, same order)."""
    sig = inspect.signature(spec)
    if len(sig.parameters) != len(inspect.signature(build).parameters):
        raise TypeError(f"{spec.__name__}: not the record's arity")
    build.__doc__ = spec.__doc__
    build.__name__ = build.__qualname__ = spec.__name__
    build.__signature__ = sig
    return build


def _vehicle_state_builder():
    build = record_builder(VehicleState)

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
    return _documented(build, vehicle_state)


def _status_builder():
    build = record_builder(EstimatorStatus)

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
    return _documented(build, estimator_status)


def _innovations_updater():
    cls = EkfInnovations
    build = record_builder(cls)
    names = tuple(f.name for f in dataclasses.fields(cls))
    known = frozenset(names)
    # build(g("f0", old.f0), g("f1", old.f1), ...): each field from ``changes`` when there, else from ``old``
    args = ", ".join(f"g({n!r}, old.{n})" for n in names)
    ns = {"_build": build}
    exec(f"def fill(old, g):\n    return _build({args})\n", ns)
    fill = ns["fill"]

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
        if not changes.keys() <= known:
            raise TypeError(f"not fields of EkfInnovations: {sorted(set(changes) - known)}")
        return fill(old, changes.get)
    return innovations_replaced


def record_twin(cls):
    """A plain class with the slots of the frozen slotted record ``cls``, for building ``cls`` records in line.

    ``o = twin(); o.<field> = value ...; o.__class__ = cls`` gives what :func:`~autopilot.record_build.record_builder`
    gives (the same technique, written out where a per-tick build wants no call and no argument passing); every
    field must be stored before the class assignment.  ``cls`` is checked as ``record_builder`` checks it (a
    ``TypeError`` if it does not fit), and a probe record is built and compared field by field.

    Parameters
    ----------
    cls : type
        A ``@dataclass(frozen=True, slots=True)`` record without base class or ``__post_init__``.

    Returns
    -------
    type
        The twin class (its ``__slots__`` are the record's fields, in order).
    """
    record_builder(cls)                         # (raises TypeError when cls does not fit)
    names = tuple(f.name for f in dataclasses.fields(cls))
    twin = type(f"_{cls.__name__}InlineTwin", (), {"__slots__": names})
    probe = tuple(object() for _ in names)
    made = twin()
    for n, v in zip(names, probe):
        setattr(made, n, v)
    made.__class__ = cls
    if type(made) is not cls or any(getattr(made, n) is not v for n, v in zip(names, probe)):
        raise TypeError(f"{cls.__name__}: the twin's layout is not the record's")
    return twin


vehicle_state = _vehicle_state_builder()
estimator_status = _status_builder()
innovations_replaced = _innovations_updater()
