"""The EKF's delayed-state history and IMU motion detector, kept in the strapdown's packed buffer.

Every IMU step stores ``(t, p - c_p, v - c_v)`` (time us; position NED m and velocity NED m/s minus the cumulative
corrections, :mod:`autopilot.estimation.ekf_correction`) for the delayed GNSS fusion, and updates the at-rest
detector (:class:`~autopilot.estimation.ekf_gps_checks.MotionDetector`).  Both live in the packed buffer ``S`` of
:mod:`autopilot.estimation.ekf_strapdown_kernel` (after its first :data:`S_BASE` doubles), so that the compiled
strapdown writes them in its call instead of returning them as Python values (a history entry's 7 and the
detector's 4 boxed values, the deque append and four attribute stores per tick).  The Python paths use the same
layout (:func:`push_history`, plain Python on the array).

Layout (doubles; integers are stored exactly, they are below 2^53): ``S[MO_G]``, ``S[MO_A]`` the detector's filtered
``|w|`` (rad/s) and ``| |f| - g |`` (m/s^2), ``S[MO_MOVED]`` its last time of motion (us), ``S[MO_REST]`` at rest
(0/1); ``S[H_HEAD]`` the next row to write, ``S[H_COUNT]`` the rows held (at most :data:`HISTORY_LEN`); the rows
from ``S[H_BASE]``, :data:`H_ROW` doubles each, oldest first from ``H_HEAD`` on once the ring is full.
"""
from __future__ import annotations

from bisect import bisect_right
from collections import deque
from operator import itemgetter

import numpy as np

from autopilot.estimation.ekf_constants import HISTORY_LEN

S_BASE = 34                 # (the strapdown's own part: x, rate, force, increments, corrections, accumulators)
MO_G = 34
MO_A = 35
MO_MOVED = 36
MO_REST = 37
H_HEAD = 38
H_COUNT = 39
H_BASE = 40
H_ROW = 7
#: Length of the packed buffer with the history ring.
NS = H_BASE + H_ROW * HISTORY_LEN
_entry_time = itemgetter(0)      # a history entry's time, us


def push_history(S, t):
    """Store the buffer's position and velocity minus the corrections as the newest history row (time ``t``, us).

    The entry's expressions of the propagation (``p_n - c_pn``, ...), in its order; compiled into the strapdown
    kernels (:func:`autopilot.estimation.ekf_strapdown_kernel.strapdown_outputs`), plain Python otherwise.

    Parameters
    ----------
    S : numpy.ndarray, shape (NS,)
        The packed buffer: ``S[4:10]`` velocity and position NED, ``S[25:31]`` the corrections (p n, e, d, v n, e, d).
    t : int
        Time of the state, us.
    """
    head = int(S[H_HEAD])
    o = H_BASE + H_ROW * head
    S[o] = t
    S[o + 1] = S[7] - S[25]
    S[o + 2] = S[8] - S[26]
    S[o + 3] = S[9] - S[27]
    S[o + 4] = S[4] - S[28]
    S[o + 5] = S[5] - S[29]
    S[o + 6] = S[6] - S[30]
    head += 1
    if head == HISTORY_LEN:
        head = 0
    S[H_HEAD] = head
    if S[H_COUNT] < HISTORY_LEN:
        S[H_COUNT] += 1.0


def push_entry(S, t, pn, pe, pd, vn, ve, vd):
    """Store one history row ``(t, pn, pe, pd, vn, ve, vd)`` (the Python propagation's entry, corrections already
    subtracted: m and m/s, NED).

    Parameters
    ----------
    S : numpy.ndarray, shape (NS,)
        The packed buffer.
    t : int
        Time of the state, us.
    pn, pe, pd, vn, ve, vd : float
        The entry's position (m) and velocity (m/s), NED, minus the corrections.
    """
    head = int(S[H_HEAD])
    o = H_BASE + H_ROW * head
    S[o:o + H_ROW] = (t, pn, pe, pd, vn, ve, vd)
    head += 1
    S[H_HEAD] = 0 if head == HISTORY_LEN else head
    if S[H_COUNT] < HISTORY_LEN:
        S[H_COUNT] += 1.0


def clear_history(S) -> None:
    """Drop every history row (the alignment's restart of the history).

    Parameters
    ----------
    S : numpy.ndarray, shape (NS,)
        The packed buffer.
    """
    S[H_HEAD] = 0.0
    S[H_COUNT] = 0.0


def history_rows(S) -> np.ndarray:
    """The history rows, oldest first (a copy when the ring has wrapped, else a view).

    Parameters
    ----------
    S : numpy.ndarray, shape (NS,)
        The packed buffer.

    Returns
    -------
    numpy.ndarray, shape (n, 7)
        Rows ``(t us, p_n, p_e, p_d m, v_n, v_e, v_d m/s)``, NED, corrections subtracted.
    """
    n = int(S[H_COUNT])
    ring = S[H_BASE:].reshape(HISTORY_LEN, H_ROW)
    if n < HISTORY_LEN:
        return ring[:n]
    head = int(S[H_HEAD])
    return np.concatenate((ring[head:], ring[:head])) if head else ring


def history_deque(S) -> deque:
    """The history as the former ``deque`` of entry tuples ``(t, p_n, p_e, p_d, v_n, v_e, v_d)`` (``t`` an int, us;
    the rest floats), oldest first, for tests and inspection.

    Parameters
    ----------
    S : numpy.ndarray, shape (NS,)
        The packed buffer.

    Returns
    -------
    collections.deque
        A new deque (``maxlen`` :data:`HISTORY_LEN`); changing it does not change the filter.
    """
    return deque(((int(r[0]),) + tuple(r[1:]) for r in history_rows(S).tolist()), maxlen=HISTORY_LEN)


def past_state(S, t_valid: int, cor: tuple):
    """The history ring interpolated at ``t_valid`` (us) plus the corrections ``cor``, or None when it is empty.

    The newest row at or before ``t_valid`` (bisection over the increasing times; the oldest when ``t_valid`` is
    older), interpolated towards the next row (:func:`_interpolated`), as :func:`past_state_entries` does on the
    Python path's deque: the same doubles (the times are exact in float64; ``(t_valid - t0) / span`` rounds the same
    quotient).

    Parameters
    ----------
    S : numpy.ndarray, shape (NS,)
        The packed buffer.
    t_valid : int
        Time of validity, us.
    cor : tuple of 6 float
        The cumulative corrections now (p n, e, d in m, v n, e, d in m/s).

    Returns
    -------
    tuple of 6 float or None
        ``(p_n, p_e, p_d, v_n, v_e, v_d)``, NED, m and m/s.
    """
    n = int(S[H_COUNT])
    if not n:
        return None
    ring = S[H_BASE:].reshape(HISTORY_LEN, H_ROW)
    times = ring[:, 0]
    # the logical index (0 the oldest row) of the newest row at or before t_valid, by bisection of the ring's one
    # or two increasing runs (oldest first from the head once it is full), then the physical rows
    h = int(S[H_HEAD]) if n == HISTORY_LEN else 0
    if h and t_valid >= times[0]:
        i = HISTORY_LEN - h + int(times[:h].searchsorted(t_valid, "right")) - 1
    else:
        i = int(times[h:n].searchsorted(t_valid, "right")) - 1
    if i < 0:
        i = 0       # older than the history: best available
    j = h + i
    e = ring[j - HISTORY_LEN if j >= HISTORY_LEN else j].tolist()
    if i + 1 < n:
        j += 1
        return _interpolated(e, ring[j - HISTORY_LEN if j >= HISTORY_LEN else j].tolist(), t_valid, cor)
    return _interpolated(e, None, t_valid, cor)


def past_state_entries(hist, t_valid: int, cor: tuple):
    """:func:`past_state` on the Python path's history (a deque of entry tuples, oldest first), or None when empty.

    Parameters
    ----------
    hist : collections.deque
        Entries ``(t us, p_n, p_e, p_d m, v_n, v_e, v_d m/s)``, NED, corrections subtracted.
    t_valid : int
        Time of validity, us.
    cor : tuple of 6 float
        The cumulative corrections now (p n, e, d in m, v n, e, d in m/s).

    Returns
    -------
    tuple of 6 float or None
        ``(p_n, p_e, p_d, v_n, v_e, v_d)``, NED, m and m/s.
    """
    if not hist:
        return None
    i = bisect_right(hist, t_valid, key=_entry_time) - 1
    if i < 0:
        i = 0       # older than the history: best available
    return _interpolated(hist[i], hist[i + 1] if i + 1 < len(hist) else None, t_valid, cor)


def _interpolated(e, nw, t_valid, cor):
    """Entry ``e`` interpolated towards the next entry ``nw`` (None: ``e`` itself) at ``t_valid``, plus ``cor``."""
    cpn, cpe, cpd, cvn, cve, cvd = cor
    if nw is None:
        return (e[1] + cpn, e[2] + cpe, e[3] + cpd, e[4] + cvn, e[5] + cve, e[6] + cvd)
    span = nw[0] - e[0]
    w = (t_valid - e[0]) / span if span > 0 else 0.0
    return (e[1] + w * (nw[1] - e[1]) + cpn, e[2] + w * (nw[2] - e[2]) + cpe,
            e[3] + w * (nw[3] - e[3]) + cpd, e[4] + w * (nw[4] - e[4]) + cvn,
            e[5] + w * (nw[5] - e[5]) + cve, e[6] + w * (nw[6] - e[6]) + cvd)


class HistoryMixin:
    """The filter's ``_hist`` and ``_motion`` over the packed buffer (part of the EKF,
    :class:`autopilot.estimation.ekf.EkfEstimator`).

    The motion detector is the :class:`~autopilot.estimation.ekf_gps_checks.MotionDetector` ``_mo`` or the buffer's
    four values, whichever is newer: ``_mo_buf`` True says the buffer's (the compiled step wrote them).  Reading
    ``_motion`` copies the buffer's values into the object and hands the object over (the next compiled step reloads
    the buffer from it); assigning ``_motion`` replaces the object.
    """

    @property
    def _motion(self):
        """The motion detector (:class:`~autopilot.estimation.ekf_gps_checks.MotionDetector`), up to date."""
        mo = self._mo
        if self._mo_buf:
            g, a, moved, rest = self._sbuf[MO_G:MO_REST + 1].tolist()
            mo._g = g
            mo._a = a
            mo._moved_t = int(moved)
            mo.at_rest = rest != 0.0
            self._mo_buf = False
        return mo

    @_motion.setter
    def _motion(self, mo) -> None:
        self._mo = mo
        self._mo_buf = False

    @property
    def _hist(self) -> deque:
        """The delayed-state history as entry tuples, oldest first: on the Python path its deque ``_hist_py``, on
        the compiled kernels a copy of the buffer's ring (:func:`history_deque`)."""
        hp = self._hist_py
        return hp if hp is not None else history_deque(self._sbuf)

    def _hist_reset(self) -> None:
        """An empty history in the form of the current kernels (power-on)."""
        clear_history(self._sbuf)
        self._hist_py = None if self._prop_kernel is not None else deque(maxlen=HISTORY_LEN)

    def _hist_clear(self) -> None:
        """Drop the history (both forms)."""
        clear_history(self._sbuf)
        hp = self._hist_py
        if hp is not None:
            hp.clear()

    def _hist_switch(self, compiled: bool) -> None:
        """Move the history to the form of the kernels about to run: the buffer's ring (compiled) or the deque
        ``_hist_py`` (the Python path, which appends tuples: cheaper in Python than writing the ring)."""
        hp = getattr(self, "_hist_py", None)
        S = self._sbuf
        if compiled and hp is not None:
            clear_history(S)
            for e in hp:
                push_entry(S, *e)
            self._hist_py = None
        elif not compiled and hp is None:
            self._hist_py = history_deque(S)

    def _past_state(self, t_valid: int):
        """Nominal (p_n, p_e, p_d, v_n, v_e, v_d) at t_valid (us) from the history, with the corrections
        applied since (m, m/s, NED).

        The history's times increase strictly (one entry per IMU step, ``dt_us > 0``), so the newest entry at or
        before ``t_valid`` is found by bisection; the value is interpolated towards the next entry
        (:func:`past_state` on the buffer's ring, :func:`past_state_entries` on the Python path's deque); without
        history, the current state.
        """
        cor = (self._cpn, self._cpe, self._cpd, self._cvn, self._cve, self._cvd)
        hp = self._hist_py
        p = past_state(self._sbuf, t_valid, cor) if hp is None else past_state_entries(hp, t_valid, cor)
        if p is None:
            x = self._x
            return (x[7], x[8], x[9], x[4], x[5], x[6])
        return p
