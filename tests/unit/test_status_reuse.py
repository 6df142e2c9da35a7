"""The status build's reuse between commander passes (issue 15, session 7) changes no value.

Between two commander passes (every ``pos_div``-th control tick) the status's commander, navigator, geofence,
stick-monitor and hover-thrust fields are reused from the previous status (``FlightStack._status``) unless a
command, a new offboard setpoint, a new truth origin or a parameter change came in between.  Two vehicles with
the same seed and commands, one with :attr:`FlightStack.glue_skips`, one without: every ``FlightStatus`` equal to
the last bit (``repr``) on every tick, on the EKF, through arming, takeoff, a goto, a ground-link loss and its
Return, a ``GF_MAX_HOR_DIST`` breach with ``GF_ACTION`` switched off and on between passes, a landing and the
auto-disarm; every command and parameter change lands between two passes (on a tick right after a pass), where
a reuse would otherwise show the stale fields.
"""
from __future__ import annotations

from autopilot.flight_stack import FlightStack
from autopilot.frames import ned_to_lla
from autopilot.modes.mode_table import Mode
from autopilot.param_table import build_registry
from autopilot.stack_io import Arm, FlightStatus, Land, LinkState, Reposition, SetMode, Takeoff
from sitl.lockstep import SimConfig
from sitl.vehicle import make_vehicle


def test_the_reused_slices_name_the_fields_a_pass_changes():
    names = FlightStatus._fields
    assert names[1:14] == ("armed", "mode", "mode_version", "landed", "in_takeoff", "took_off", "crashed",
                           "failsafe", "prearm_ok", "prearm_reason", "t_armed_us", "home", "home_version")
    assert names[27] == "nav"
    assert names[33:40] == ("geofence_breached", "manual", "orbit", "hover_thrust", "motor_failure_mask",
                            "ground_contact", "maybe_landed")
    assert len(names) == 40


def test_the_status_reuse_between_passes_agrees_with_the_full_build(monkeypatch):
    vehicles, registries = [], []
    for _ in range(2):
        p = build_registry({"MIS_TAKEOFF_ALT": 6.0, "NAV_DLL_ACT": 2, "COM_DISARM_LAND": 1.0})
        registries.append(p)
        vehicles.append(make_vehicle(SimConfig(seed=7), p))          # on the EKF
    home = vehicles[0].sim.cfg.home_lla
    lat, lon, _ = ned_to_lla(10.0, 4.0, 0.0, *home)
    script = {0.1: lambda v, p: v.command(Takeoff()),
              7.0: lambda v, p: v.command(Reposition(lat, lon, home[2] + 7.0, float("nan"))),
              12.0: lambda v, p: v.stack.set_link_state(LinkState(gcs_link_lost=True)),
              16.0: lambda v, p: v.stack.set_link_state(LinkState(gcs_link_lost=False)),
              16.5: lambda v, p: v.command(SetMode(Mode.HOLD)),
              18.0: lambda v, p: p.set("GF_MAX_HOR_DIST", 5.0),
              19.0: lambda v, p: p.set("GF_ACTION", 0),
              19.5: lambda v, p: p.set("GF_ACTION", 1),
              21.0: lambda v, p: p.set("GF_MAX_HOR_DIST", 0.0),
              21.5: lambda v, p: v.command(SetMode(Mode.HOLD)),
              23.0: lambda v, p: v.command(Land())}
    period_us = vehicles[0].sim.control_period_us
    pos_div = 8000 // period_us                 # a commander pass every 8 ms (125 Hz), on the stack's k-th step
    t_armed = []
    modes, reused, off_pass, breached, disarmed_after = set(), 0, 0, 0, False
    last_nav = {True: None, False: None}
    done = set()                                # (skips, script time) run
    for k in range(int(45.0 * 1e6 / period_us)):
        t_s = round(k * period_us * 1e-6, 6)
        out = []
        for v, p, skips in ((vehicles[0], registries[0], True), (vehicles[1], registries[1], False)):
            monkeypatch.setattr(FlightStack, "glue_skips", skips)
            between = k % pos_div != 0          # the next step (the stack's k-th) is not a pass
            if (not t_armed and t_s >= 2.0 and between and v.command(Arm()).result == 0 and skips is False):
                t_armed.append(t_s)
            # the script's times, moved to the first tick between two passes
            rel = round(t_s - t_armed[0], 6) if t_armed else None
            due = [key for key in script if rel is not None and key <= rel and (skips, key) not in done]
            if due and between:
                for key in due:
                    script[key](v, p)
                    done.add((skips, key))
                    off_pass += skips
            st = v.tick()
            if skips and st.nav is last_nav[True]:
                reused += 1
            last_nav[skips] = st.nav
            out.append(st)
        a, b = out
        assert repr(a) == repr(b), (t_s, a, b)
        modes.add(a.mode)
        breached += a.geofence_breached
        if t_armed and t_s > t_armed[0] + 23.0 and not a.armed:
            disarmed_after = True
    ticks = int(45.0 * 1e6 / period_us)
    print(f"\n[status reuse] modes {sorted(m.name for m in modes)}, reused on {reused} of {ticks} ticks, "
          f"{off_pass} script steps between passes, geofence breached on {breached} ticks, "
          f"disarmed after the landing: {disarmed_after}")
    assert t_armed and {Mode.TAKEOFF, Mode.HOLD, Mode.RTL, Mode.LAND} <= modes
    assert off_pass == len(script) and breached > 50 and disarmed_after
    assert reused > ticks // 3          # the reuse did run (about every second tick)

