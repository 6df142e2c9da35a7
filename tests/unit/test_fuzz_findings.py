"""Regressions for what bench/fuzz_mavlink.py found (issue 12 item 4)."""
from __future__ import annotations

from autopilot.battery import BatteryMonitor
from autopilot.param_table import build_registry
from autopilot.shell.endpoint import UdpLink


def test_equal_charged_and_empty_cell_voltages_do_not_divide_by_zero():
    # PARAM_SET can make BAT1_V_CHARGED == BAT1_V_EMPTY (their ranges overlap): the flight stack crashed
    p = build_registry({"BAT1_V_CHARGED": 3.8, "BAT1_V_EMPTY": 3.8})
    assert BatteryMonitor(p).update(1000, 16.8, 1.0, 0.001).remaining > 0.0     # a fresh monitor per reading:
    assert BatteryMonitor(p).update(1000, 12.0, 1.0, 0.001).remaining < 0.5     # PX4 filters the voltage (1 s)


def test_link_parser_counters_survive_forgotten_peers():
    link = UdpLink("gcs", ("127.0.0.1", 0), None)
    try:
        link._forget(("127.0.0.1", 1))           # an unknown peer: nothing to fold
        from autopilot.mavlink.codec import Parser
        p = link.parsers[("127.0.0.1", 2)] = Parser()
        p.feed(b"\xfd\x09\x00\x00")                # cut short: truncated
        link._forget(("127.0.0.1", 2))
        assert link.parser_stats().truncated == 1 and not link.parsers
    finally:
        link.close()
