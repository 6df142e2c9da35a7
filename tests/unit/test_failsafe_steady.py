"""The failsafe state machine's fixed-point skip gives exactly what the full update gives.

:meth:`Failsafe.update` skips its checks when the inputs repeat at a fixed point (a speed measure, issue 15).
Two machines, one with the skip and one without (``steady_skip = False``), are fed the same random input
timelines (long runs of equal inputs, flag flips, mode selections, stick takeovers, arming changes and a
parameter change in the middle of a run); every decision and every text must be equal.
"""
import random

import pytest

from autopilot.modes.failsafe import Failsafe, FailsafeFlags, FailsafeState
from autopilot.modes.mode_table import Mode
from autopilot.param_table import build_registry

MODES = (Mode.HOLD, Mode.MISSION, Mode.RTL, Mode.LAND, Mode.OFFBOARD, Mode.POSCTL, Mode.ALTCTL, Mode.TAKEOFF)


def _inputs(rng):
    flags = FailsafeFlags(gcs_link_lost=rng.random() < 0.3, manual_control_lost=rng.random() < 0.5,
                          local_position_invalid=rng.random() < 0.1, home_invalid=rng.random() < 0.1,
                          offboard_lost=rng.random() < 0.5, battery_warning=rng.choice((0, 0, 0, 1, 2, 3)),
                          geofence_breached=rng.random() < 0.2, mission_failure=rng.random() < 0.1)
    state = FailsafeState(armed=rng.random() < 0.85, user_mode=rng.choice(MODES), mission_finished=rng.random() < 0.2)
    return state, flags


@pytest.mark.parametrize("seed", range(12))
def test_skip_agrees_with_full_update(seed):
    rng = random.Random(seed)
    settings = {"NAV_DLL_ACT": rng.choice((0, 1, 2, 3)), "NAV_RCL_ACT": rng.choice((0, 1, 2, 3)),
                "COM_RC_IN_MODE": rng.choice((1, 4)), "GF_ACTION": rng.choice((0, 1, 2, 3, 5)),
                "COM_LOW_BAT_ACT": rng.choice((0, 1, 2, 3)), "COM_FAIL_ACT_T": rng.choice((0.0, 2.0, 5.0))}
    p_fast, p_full = build_registry(settings), build_registry(settings)
    fast, full = Failsafe(p_fast), Failsafe(p_full)
    full.steady_skip = False
    n_full = [0]
    run_full = fast._update

    def counted(*a):
        n_full[0] += 1
        return run_full(*a)
    fast._update = counted
    t_us = 0
    n = 0
    for _segment in range(150):
        state, flags = _inputs(rng)
        for k in range(rng.choice((1, 2, 5, 40, 400))):       # runs of equal inputs: where the skip acts
            t_us += rng.choice((4000, 4000, 8000, 20_000))
            upd = k == 0 and rng.random() < 0.2
            sticks = rng.random() < 0.01
            if rng.random() < 0.002:                           # a parameter changes mid-run
                value = rng.choice((0.0, 1.0, 3.0))
                p_fast.set("COM_FAIL_ACT_T", value)
                p_full.set("COM_FAIL_ACT_T", value)
            a = fast.update(t_us, state, flags, upd, sticks)
            b = full.update(t_us, state, flags, upd, sticks)
            n += 1
            assert a == b, (seed, t_us)
    skipped = n - n_full[0]
    print(f"seed {seed}: {skipped} of {n} updates skipped at a fixed point")
    assert skipped > n // 4      # the skip was exercised
