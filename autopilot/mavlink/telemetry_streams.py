"""Which telemetry streams are due: the scheduling of :meth:`MavlinkVehicle.poll`, without a dictionary walk.

Each link's streams run at their intervals in simulation time, each capped at a wall-clock rate (a stream
whose interval is shorter than the cap's period may go out at twice its rate in wall time).  The rule, per
link in link order and per stream in the order of the link's interval table::

    skip if the interval is None (off)
    due when it was never sent or t_us >= next_due
    but not before wall_s - last_wall >= (0.5 * iv if iv < min_wall else 0.9 * min_wall)
    then last_wall = wall_s and next_due = next_due + iv (catching up by whole intervals while less than
    one interval late) or t_us + iv

:class:`StreamSchedule` applies exactly that rule to the link's own tables (``intervals``, ``next_due``,
``last_wall``: it reads and writes the caller's dictionaries) but walks a flat list per link, rebuilt when
the tables were changed from outside (an interval set, a schedule restarted, new tables after a reboot).
It returns the streams due now; the caller builds them in that order.

A walk also leaves a bound for the next call: the earliest simulation time any row waiting for its
``next_due`` can be due, and the earliest wall time any row waiting for its wall-clock cap can be ready
(each row is counted under the clock it is expected to wait for longer; either is exact).  A call before
both bounds (and on unchanged tables) returns no stream without walking: every row then fails the rule
on the clock it was counted under.  The wall bound keeps a margin of :data:`WALL_MARGIN_S` so that the
rule's own ``wall_s - last_wall < thr`` is certain to hold (the two float expressions round differently).

Pure: values in, decisions out (no clocks).
"""
from __future__ import annotations

#: wall-time margin of the skip bound, s (far above the rounding of ``last_wall + thr`` at any wall clock)
WALL_MARGIN_S = 1e-6
#: rows with an interval of at least this (s) form a link's slow group: walked only once one of them can be due
SLOW_INTERVAL_S = 0.5


class IntervalTable(dict):
    """A link's interval table (message id -> interval, s, or None) that counts its own changes.

    A plain ``dict`` in every respect but one: ``version`` grows with every change made through the dict's
    own methods (item assignment and deletion, ``pop``, ``popitem``, ``update``, ``setdefault``, ``clear``),
    so :class:`StreamSchedule` recognises an unchanged table by one integer compare instead of comparing
    it with a copy on every call.  Any other mapping works too (compared with the copy).

    Parameters
    ----------
    *args, **kwargs
        As ``dict``: message id -> interval in simulation time, s, or None (off).
    """
    __slots__ = ("version",)

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.version = 0

    def __setitem__(self, key, value):
        self.version += 1
        super().__setitem__(key, value)

    def __delitem__(self, key):
        self.version += 1
        super().__delitem__(key)

    def pop(self, *args):
        """``dict.pop`` (a change).

        Parameters
        ----------
        *args
            The key and, optionally, the default.
        """
        self.version += 1
        return super().pop(*args)

    def popitem(self):
        """``dict.popitem`` (a change)."""
        self.version += 1
        return super().popitem()

    def update(self, *args, **kwargs):
        """``dict.update`` (a change).

        Parameters
        ----------
        *args, **kwargs
            As ``dict.update``.
        """
        self.version += 1
        super().update(*args, **kwargs)

    def setdefault(self, key, default=None):
        """``dict.setdefault`` (a change).

        Parameters
        ----------
        key : int
            Message id.
        default : float or None
            Interval, s, set when ``key`` is missing.
        """
        self.version += 1
        return super().setdefault(key, default)

    def clear(self):
        """``dict.clear`` (a change)."""
        self.version += 1
        super().clear()

    def __ior__(self, other):
        self.version += 1
        return super().__ior__(other)


class StreamSchedule:
    """The due streams of every link at a (simulation, wall) time, from the link's scheduling tables.

    Parameters
    ----------
    min_wall_s : float
        Shortest wall-clock period of a stream, s (``1 / STREAM_WALL_MAX_HZ``).
    """

    def __init__(self, min_wall_s: float):
        self.min_wall_s = min_wall_s
        self._src = None                   # (intervals, next_due, last_wall) the lists were built from
        self._snap: dict = {}              # link -> copy of its interval table at the build
        self._ver: dict = {}               # link -> (its interval table, its version or None) at the build
        self._due_of: dict = {}            # link -> its next_due dict at the build (identity)
        self._due_len: dict = {}           # link -> len(next_due[link]) after our last writes
        self._rows: dict = {}              # link -> list of [mid, iv, iv_us, iv_us_int, thr, next, last_wall, index]
        self._slow: dict = {}              # link -> [its slow rows, the earliest next of them (-inf: walk them)]
        self._skip = None                  # (sim us, wall s): no row can be due before both (None: walk)
        self._link_skip: dict = {}         # link -> (sim us, wall s - margin, wall s): the same for its rows alone
        self._prev = None                  # (t_us, wall_s) of the last walk: the simulation's pace

    def _current(self, intervals: dict, next_due: dict, last_wall: dict, links) -> bool:
        """Whether the flat lists still describe the tables (nothing changed them but :meth:`due`)."""
        src = self._src
        if src is None or src[0] is not intervals or src[1] is not next_due or src[2] is not last_wall:
            return False
        for link in links:
            due = next_due[link]
            if due is not self._due_of.get(link) or len(due) != self._due_len[link]:
                return False
            tab = intervals[link]
            ver = self._ver[link]
            if tab is not ver[0] or (tab != self._snap[link] if ver[1] is None else tab.version != ver[1]):
                return False
        return True

    def _rebuild(self, intervals: dict, next_due: dict, last_wall: dict, links) -> None:
        """Flat lists from the tables (the order of each link's interval table)."""
        mw = self.min_wall_s
        self._src = (intervals, next_due, last_wall)
        for link in links:
            due, lw = next_due[link], last_wall[link]
            fast, slow = [], []
            for idx, (mid, iv) in enumerate(intervals[link].items()):
                if iv is None:
                    continue
                thr = 0.5 * iv if iv < mw else 0.9 * mw
                (slow if iv >= SLOW_INTERVAL_S else fast).append(
                    [mid, iv, iv * 1e6, int(iv * 1e6), thr, due.get(mid), lw.get(mid, -1e9), idx])
            self._rows[link] = fast
            self._slow[link] = [slow, _earliest(slow)]
            self._snap[link] = dict(intervals[link])
            tab = intervals[link]
            self._ver[link] = (tab, tab.version if type(tab) is IntervalTable else None)
            self._due_of[link] = due
            self._due_len[link] = len(due)

    def due(self, intervals: dict, next_due: dict, last_wall: dict, links, t_us: int, wall_s: float) -> list:
        """The streams due now, in link order and table order; their schedules advanced in the tables.

        Parameters
        ----------
        intervals : dict
            link -> {message id: interval in simulation time, s, or None (off)}.
        next_due : dict
            link -> {message id: simulation time the stream is next due, us}; written.
        last_wall : dict
            link -> {message id: wall time of its last send, s}; written.
        links : sequence of str
            The links, in the order their streams are sent.
        t_us : int
            Simulation time now, us.
        wall_s : float
            Wall clock now, s.

        Returns
        -------
        list of (str, int)
            ``(link, message id)`` of each stream to send now.
        """
        if not self._current(intervals, next_due, last_wall, links):
            self._rebuild(intervals, next_due, last_wall, links)
            self._skip = None
            self._link_skip = {}
        else:
            skip = self._skip
            if skip is not None and t_us < skip[0] and wall_s < skip[1]:
                return []
        # the pace (sim us per wall s) of the last two walks: which clock a sent row waits for longer
        prev = self._prev
        pace = (t_us - prev[0]) / (wall_s - prev[1]) if prev is not None and wall_s > prev[1] else 1e6
        self._prev = (t_us, wall_s)
        inf = float("inf")
        sim_bound, wall_bound = inf, inf
        out = []
        link_skip = self._link_skip
        for link in links:
            ls = link_skip.get(link)
            if ls is not None and t_us < ls[0] and wall_s < ls[1]:
                # none of this link's rows can be due yet (its rows are as its last walk left them)
                if ls[0] < sim_bound:
                    sim_bound = ls[0]
                if ls[2] < wall_bound:
                    wall_bound = ls[2]
                continue
            outer_sim, outer_wall = sim_bound, wall_bound
            sim_bound = wall_bound = inf      # this link's bounds first
            sent = []
            slow = self._slow[link]
            if t_us < slow[1]:               # every slow row waits for its simulation time: nothing to walk
                if slow[1] < sim_bound:
                    sim_bound = slow[1]
                groups = (self._rows[link],)
            else:
                groups = (self._rows[link], slow[0])
            n_fast = 0
            for rows in groups:
                if rows is slow[0]:
                    n_fast = len(sent)
                for row in rows:
                    nxt = row[5]
                    if nxt is None or t_us >= nxt:
                        if wall_s - row[6] < row[4]:
                            ready = row[6] + row[4]          # waits for the wall cap
                            if ready < wall_bound:
                                wall_bound = ready
                            continue
                        row[6] = wall_s
                        nxt = (nxt + row[3]) if nxt is not None and t_us - nxt < row[2] else t_us + row[3]
                        row[5] = nxt
                        sent.append(row)
                        # sent: due again at nxt (sim) and ready again at wall_s + thr; count it under the later
                        if nxt - t_us > row[4] * pace:
                            if nxt < sim_bound:
                                sim_bound = nxt
                        elif wall_s + row[4] < wall_bound:
                            wall_bound = wall_s + row[4]
                    elif nxt < sim_bound:                    # waits for its simulation time
                        sim_bound = nxt
                if rows is slow[0]:
                    slow[1] = _earliest(rows)
            link_skip[link] = (sim_bound, wall_bound - WALL_MARGIN_S, wall_bound)
            if outer_sim < sim_bound:
                sim_bound = outer_sim
            if outer_wall < wall_bound:
                wall_bound = outer_wall
            if sent:
                if 0 < n_fast < len(sent):
                    sent.sort(key=_index)            # both groups sent: back to the table's order
                due, lw = next_due[link], last_wall[link]
                for row in sent:
                    due[row[0]] = row[5]
                    lw[row[0]] = wall_s
                    out.append((link, row[0]))
                self._due_len[link] = len(due)
        self._skip = (sim_bound, wall_bound - WALL_MARGIN_S)
        return out


def _earliest(rows) -> float:
    """The earliest next-due time (simulation us) of the rows; ``-inf`` if one was never sent (walk them)."""
    m = float("inf")
    for row in rows:
        nxt = row[5]
        if nxt is None:
            return float("-inf")
        if nxt < m:
            m = nxt
    return m


def _index(row) -> int:
    """A row's position in its link's interval table."""
    return row[7]
