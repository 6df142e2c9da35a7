"""Views of a position controller's state vector (``PositionControl.vel_int`` and ``_vel_dot``).

The fused position kernel (:func:`autopilot.control.position_kernel.position_attitude_state`) reads and updates a
flat state vector in place: a float64 array when compiled, a list in the Python form.  The controller's public
``vel_int`` (and its ``_vel_dot``) stay mutable three-element sequences over that vector: numpy slices of the
array, or :class:`Slots3` over the list.  Split out of :mod:`autopilot.control.position_kernel` (moved verbatim) to
keep that file short.
"""
from __future__ import annotations

#: the state vector's first two fields (:mod:`autopilot.control.position_kernel` adds ``S_HAS_PREV``, ``S_VEL_PREV``)
S_VEL_INT, S_VEL_DOT = 0, 3


class Slots3:
    """Three consecutive slots of a list as a mutable sequence (``PositionControl.vel_int`` on a list state).

    Parameters
    ----------
    s : list of float
        The state vector.
    b : int
        The first slot.
    """

    __slots__ = ("_s", "_b")

    def __init__(self, s, b):
        self._s, self._b = s, b

    def _index(self, i):
        i = i.__index__()
        if i < 0:
            i += 3
        if not 0 <= i < 3:
            raise IndexError("index out of range")
        return self._b + i

    def __getitem__(self, i):
        if isinstance(i, slice):
            return self._s[self._b:self._b + 3][i]
        return self._s[self._index(i)]

    def __setitem__(self, i, v):
        self._s[self._index(i)] = v

    def __len__(self):
        return 3

    def __iter__(self):
        return iter(self._s[self._b:self._b + 3])

    def __eq__(self, other):
        try:
            return list(self) == list(other)
        except TypeError:
            return NotImplemented

    def __repr__(self):
        return repr(self._s[self._b:self._b + 3])


def views(s, compiled: bool) -> tuple:
    """``vel_int`` and ``_vel_dot`` over the state vector ``s``: numpy views (an array) or :class:`Slots3` (a list).

    Parameters
    ----------
    s : numpy.ndarray or list of float
        The state vector (:data:`STATE_SIZE` slots).
    compiled : bool
        True: ``s`` is a float64 array; False: a list.

    Returns
    -------
    tuple of 2 mutable sequences of 3 float
        The integrator's and the derivative's slots, NED, m/s^2.
    """
    if compiled:
        return s[S_VEL_INT:S_VEL_INT + 3], s[S_VEL_DOT:S_VEL_DOT + 3]
    return Slots3(s, S_VEL_INT), Slots3(s, S_VEL_DOT)
