"""STATUSTEXT rate limit (issue 12): each text at most once per second of wall time, on a fake wall clock.

Sans-I/O: :class:`~autopilot.mavlink.text_limit.TextRateLimiter` alone, then through
:meth:`MavlinkVehicle.statustext` (handler texts, the shell's texts) and :meth:`MavlinkVehicle.poll`
(flight-stack events), and the bound of the pending-event queues.
"""
from types import SimpleNamespace

import pytest

from autopilot.mavlink.outbox import StatusEvent
from autopilot.mavlink.text_limit import MAX_TEXTS, TextRateLimiter
from autopilot.mavlink.vehicle_link import PENDING_MAX, MavlinkVehicle
from autopilot.param_table import build_registry
from sitl.lockstep import SimConfig
from sitl.vehicle import make_vehicle


def texts(outs):
    return [bytes(o.msg.text).rstrip(b"\0") if not isinstance(o.msg.text, str) else o.msg.text.encode()
            for o in outs if o.msg.get_type() == "STATUSTEXT"]


def test_limiter_once_per_second_per_text():
    lim = TextRateLimiter()
    assert lim.allow(b"Arming denied", 10.0)
    assert not lim.allow(b"Arming denied", 10.2)
    assert not lim.allow(b"Arming denied", 10.999)
    assert lim.allow(b"Other text", 10.5)          # different texts unaffected
    assert lim.allow(b"Arming denied", 11.0)       # one second after the last send
    assert not lim.allow(b"Arming denied", 11.5)
    assert lim.dropped == 3


def test_limiter_window_counts_from_the_last_send_not_the_last_attempt():
    lim = TextRateLimiter()
    sent = [w / 10 for w in range(0, 35) if lim.allow(b"x", w / 10)]     # a repeat every 0.1 s for 3.5 s
    assert sent == [0.0, 1.0, 2.0, 3.0]
    assert lim.dropped == 35 - 4


def test_limiter_memory_is_bounded():
    lim = TextRateLimiter()
    for k in range(10 * MAX_TEXTS):
        assert lim.allow(f"text {k}".encode(), 5.0)        # all distinct: all sent
        assert len(lim) <= MAX_TEXTS
    assert lim.dropped == 0


@pytest.fixture()
def bare_vehicle():
    return MavlinkVehicle(None, build_registry(), 1, 1, 13)


def test_vehicle_statustext_repeats_dropped_and_counted(bare_vehicle):
    v = bare_vehicle
    outs = []
    for k in range(135):                                   # the 135 refusals, 10 ms apart
        outs += v.statustext(4, "Command refused", 100.0 + k * 0.01)
    assert len(texts(outs)) == 2                           # at 100.0 s and 101.0 s
    assert v.text_limit.dropped == 133


def test_chunked_long_text_counts_as_one(bare_vehicle):
    v = bare_vehicle
    long = "Insecure: links bound to 192.168.100.200 without signing, really quite long"
    first = v.statustext(4, long, 5.0)
    assert len(first) == 2 and [o.msg.chunk_seq for o in first] == [0, 1]
    assert v.statustext(4, long, 5.5) == []                # no chunk of the repeat goes out
    assert v.text_limit.dropped == 1
    assert len(v.statustext(4, long, 6.0)) == 2


def test_default_wall_is_the_last_handle_or_poll(bare_vehicle):
    v = bare_vehicle
    v.wall_s = 50.0
    assert len(v.statustext(6, "hello")) == 1
    v.wall_s = 50.5
    assert v.statustext(6, "hello") == []
    v.wall_s = 51.0
    assert len(v.statustext(6, "hello")) == 1


@pytest.fixture(scope="module")
def flying():
    params = build_registry()
    sim = make_vehicle(SimConfig(seed=3), params, truth_control=True)
    v = MavlinkVehicle(sim.stack, params, 1, 1, 13)
    sim.run_for(1.0)
    v.truth = sim.sim.ground_truth()
    return sim, v


def test_flight_stack_events_limited_in_poll(flying):
    sim, v = flying
    ev = StatusEvent(4, "Preflight Fail: baro")
    got = []
    for k in range(20):                                    # the same event every 0.1 s of wall time
        v.on_status(SimpleNamespace(events=(ev, ev), reached=()))
        got += texts(v.poll(sim.t_us, 200.0 + 0.1 * k))
    assert got.count(b"Preflight Fail: baro") == 2         # at 200.0 and 201.0


def test_pending_queues_bounded(flying):
    sim, v = flying
    before = v.pending_dropped
    evs = tuple(StatusEvent(6, f"event {k}") for k in range(PENDING_MAX + 50))
    v.on_status(SimpleNamespace(events=evs, reached=tuple(range(PENDING_MAX + 10))))
    assert len(v._pending_texts) == PENDING_MAX and len(v._pending_reached) == PENDING_MAX
    assert v.pending_dropped - before == 60
    outs = v.poll(sim.t_us, 300.0)
    assert texts(outs)[0] == b"event 50"                  # the oldest were dropped, order kept
    assert sum(o.msg.get_type() == "MISSION_ITEM_REACHED" for o in outs) == PENDING_MAX
    assert len(v._pending_texts) == 0 and len(v._pending_reached) == 0
