"""The stream schedule (autopilot.mavlink.telemetry_streams) against the dictionary walk it replaced, and the
builders' one-entry memos (autopilot.mavlink.telemetry_memo)."""
from __future__ import annotations

import random

import pytest

from autopilot.mavlink import telemetry as tm
from autopilot.mavlink.telemetry_memo import last_built, last_value
from autopilot.mavlink.telemetry_streams import IntervalTable, StreamSchedule

LINKS = ("gcs", "api")
MIN_WALL = 1.0 / 60.0


def _walk(intervals, next_due, last_wall, t_us, wall_s):
    """The loop MavlinkVehicle.poll ran before the schedule (verbatim rule)."""
    out = []
    for link in LINKS:
        due = next_due[link]
        lw = last_wall[link]
        for mid, iv in intervals[link].items():
            if iv is None:
                continue
            nxt = due.get(mid)
            if nxt is None or t_us >= nxt:
                if wall_s - lw.get(mid, -1e9) < (0.5 * iv if iv < MIN_WALL else 0.9 * MIN_WALL):
                    continue
                lw[mid] = wall_s
                due[mid] = (nxt + int(iv * 1e6)) if nxt is not None and t_us - nxt < iv * 1e6 else t_us + int(iv * 1e6)
                out.append((link, mid))
    return out


def _tables(table=dict):
    iv = {link: table({mid: (d[1] if link == "gcs" else d[2]) for mid, d in tm.STREAMS.items()}) for link in LINKS}
    return iv, {link: {} for link in LINKS}, {link: {} for link in LINKS}


@pytest.mark.parametrize("table", [dict, IntervalTable])
def test_schedule_equals_the_walk_over_random_timelines(table):
    # Given random timelines (intervals set and restarted, reboots), When the schedule and the former
    # dictionary walk run on copies of the tables, Then they send the same streams and leave the same tables;
    # plain dicts are compared with a copy, interval tables by their change counter
    rng = random.Random(7)
    for trial in range(20):
        iv_a, due_a, lw_a = _tables()
        iv_b, due_b, lw_b = _tables(table)
        sched = StreamSchedule(MIN_WALL)
        t_us, wall = 0, 100.0
        rtf = rng.choice((0.5, 1.0, 5.0, 15.0, 40.0))
        mids = list(iv_a["gcs"])
        sent = 0
        for k in range(3000):
            t_us += 4000 * rng.randint(1, 8)
            wall += 4000 * 1e-6 / rtf * rng.uniform(0.2, 3.0)
            r = rng.random()
            if r < 0.01:          # SET_MESSAGE_INTERVAL: a new interval (or off), its schedule restarted
                link, mid = rng.choice(LINKS), rng.choice(mids)
                v = rng.choice((None, 0.004, 0.02, 0.1, 1.0, iv_a[link][mid]))
                for iv, due in ((iv_a, due_a), (iv_b, due_b)):
                    iv[link][mid] = v
                    due[link].pop(mid, None)
            elif r < 0.015:       # the same interval set again: only the restart
                link, mid = rng.choice(LINKS), rng.choice(mids)
                for due in (due_a, due_b):
                    due[link].pop(mid, None)
            elif r < 0.017:       # a reboot: new tables of next-due times
                due_a = {link: {} for link in LINKS}
                due_b = {link: {} for link in LINKS}
            want = _walk(iv_a, due_a, lw_a, t_us, wall)
            got = sched.due(iv_b, due_b, lw_b, LINKS, t_us, wall)
            assert got == want, (trial, k)
            assert due_a == due_b and lw_a == lw_b
            sent += len(got)
        assert sent > 100


def test_last_built_rebuilds_for_another_status_object_or_time():
    calls = []

    def builder(status, t_us):
        calls.append((status, t_us))
        return ("msg", status["v"], t_us)

    b = last_built(builder)
    s1, s2 = {"v": 1}, {"v": 1}          # equal, but not the same object
    assert b(s1, 10) == ("msg", 1, 10) and b(s1, 10) is b(s1, 10)
    assert len(calls) == 1
    b(s2, 10)
    b(s2, 11)
    assert len(calls) == 3
    assert b.__name__ == "builder"


def test_last_value_by_identity():
    calls = []

    def f(q):
        calls.append(q)
        return sum(q)

    m = last_value(f)
    q1 = (1.0, 2.0)
    assert m(q1) == 3.0 and m(q1) == 3.0 and len(calls) == 1
    assert m((1.0, 2.0 + 0.0 * len(calls))) == 3.0 and len(calls) == 2


def test_interval_table_counts_every_change():
    t = IntervalTable({1: 0.5, 2: None})
    v = t.version
    for change in (lambda: t.__setitem__(3, 1.0), lambda: t.pop(3), lambda: t.update({4: 2.0}),
                   lambda: t.setdefault(5, 0.1), lambda: t.__delitem__(5), lambda: t.popitem(), lambda: t.clear()):
        change()
        assert t.version > v
        v = t.version
    assert t == {} and isinstance(t, dict)
