"""StickHoverThrust.update writes min/max as conditionals: the same values as the builtins' form it replaced
(random reports, NaN estimates and parameters, time going backwards), compared by ``float.hex``."""
import math
import random

from autopilot.control.manual import StickHoverThrust


class _Ref(StickHoverThrust):
    def update(self, t_us, valid, hover_thrust, thr_hover_param):
        target = max(0.05, min(0.9, hover_thrust)) if valid and hover_thrust == hover_thrust else thr_hover_param
        if self.value is None or self._t_us is None:
            self.value = thr_hover_param
        else:
            step = self.SLEW_PER_S * max(0.0, (t_us - self._t_us) * 1e-6)
            self.value += max(-step, min(step, target - self.value))
        self._t_us = t_us


def test_update_matches_the_builtins_form():
    rng = random.Random(3)
    for run in range(40):
        a, b = StickHoverThrust(), _Ref()
        t = rng.randrange(0, 10**7)
        param = rng.choice((0.5, 0.35, math.nan)) if run % 10 == 9 else 0.5
        for _ in range(500):
            t += rng.choice((8000, 8000, 0, -4000, 2_000_000))
            valid = rng.random() < 0.8
            h = rng.choice((rng.uniform(-0.2, 1.2), 0.9, 0.05, math.nan, -0.0))
            a.update(t, valid, h, param)
            b.update(t, valid, h, param)
            assert a.value.hex() == b.value.hex() and a._t_us == b._t_us
