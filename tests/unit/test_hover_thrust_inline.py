"""The written-out hover-thrust filter computes bit for bit what its former form (main 50820ec) computes.

:meth:`ZeroOrderHoverThrustEkf.fuse_acc_z` and :meth:`HoverThrustEstimator._estimate` write ``_clamp``, ``max``
and ``_predicted_acc_z`` out (a speed measure, issue 15); the former methods are kept here verbatim as
subclasses.  Random measurement sequences (fused, gated out, variance bumps, clamps at both ends) must leave
both filters in the same state by ``float.hex`` after every step.
"""
import math
import random

import pytest

from autopilot.constants import GRAVITY_M_S2 as G
from autopilot.control import hover_kernel, inner_kernel
from autopilot.control.hover_thrust import (_LPF_TC_S, _NOISE_LEARNING_TC_S, _VALID_HYST_US, HoverThrustEstimator,
                                            HoverThrustStatus, ZeroOrderHoverThrustEkf, _clamp)
from autopilot.param_table import build_registry


class _RefEkf(ZeroOrderHoverThrustEkf):
    def fuse_acc_z(self, acc_z_up_m_s2: float, thrust_up: float) -> bool:
        """Measurement update with one vertical acceleration; returns whether it passed the gate.

        Parameters
        ----------
        acc_z_up_m_s2 : float
            Measured vertical kinematic acceleration, up positive, m/s^2.
        thrust_up : float
            Allocated collective thrust projected on the vertical, up positive, normalised.

        Returns
        -------
        bool
            True if the measurement was fused (normalised innovation squared within the gate).
        """
        th = self.hover_thrust
        h = -G * thrust_up / (th * th)
        r = self.acc_var * self.acc_var_scale
        innov_var = max(h * self.state_var * h + r, r)
        innov = acc_z_up_m_s2 - self._predicted_acc_z(thrust_up)
        k = self.state_var * h / innov_var
        ratio = innov * innov / (self.gate_size * self.gate_size * innov_var)
        residual = innov
        fused = ratio < 1.0
        if fused:
            self.hover_thrust = _clamp(th + k * innov, self.hover_thrust_min, self.hover_thrust_max)
            self.state_var = _clamp((1.0 - k * h) * self.state_var, 1e-10, 1.0)
            residual = acc_z_up_m_s2 - self._predicted_acc_z(thrust_up)
        elif abs(self._signed_ratio_lpf) > 0.2:
            # rejected for a while: the hover thrust changed suddenly (or the filter diverged)
            self.state_var += 1e3 * self.process_var * self.dt * self.dt
        signed_ratio = math.copysign(ratio, innov) if innov != 0.0 else 0.0
        alpha = self.dt / (_LPF_TC_S + self.dt)
        self._residual_lpf = (1.0 - alpha) * self._residual_lpf + alpha * residual
        self._signed_ratio_lpf = (1.0 - alpha) * self._signed_ratio_lpf + alpha * _clamp(signed_ratio, -1.0, 1.0)
        beta = self.dt / (_NOISE_LEARNING_TC_S + self.dt)
        res = residual - self._residual_lpf
        self.acc_var = _clamp((1.0 - beta) * self.acc_var + beta * (res * res + h * self.state_var * h), 1.0, 400.0)
        self.innov, self.innov_var, self.innov_test_ratio = innov, innov_var, ratio
        return fused


class _RefEstimator(HoverThrustEstimator):
    def _estimate(self, t_us, dt, vel, acc_z_up, thrust_up) -> HoverThrustStatus:
        ekf = self.ekf
        ekf.predict(dt)
        coeff_z = max(abs(vel[2]) - self.vz_thr + 1.0, 1.0)
        coeff_xy = max(math.hypot(vel[0], vel[1]) - self.vxy_thr + 1.0, 1.0)
        scale = max(coeff_xy, coeff_z)
        ekf.acc_var_scale = scale * scale
        ekf.fuse_acc_z(acc_z_up, thrust_up)
        valid = ekf.state_var < 0.001
        if not self._valid:
            valid = valid and ekf.innov_test_ratio < 1.0
        if valid:
            if self._valid_since_us is None:
                self._valid_since_us = t_us
            self._valid = t_us - self._valid_since_us >= _VALID_HYST_US
        else:
            self._valid_since_us = None
            self._valid = False
        self.status = HoverThrustStatus(t_us, ekf.hover_thrust, ekf.state_var, ekf.innov, ekf.innov_var,
                                        ekf.innov_test_ratio, ekf.acc_var, self._valid)
        return self.status


def _ekf_state(e):
    return tuple(float(v).hex() for v in (e.hover_thrust, e.state_var, e.acc_var, e.innov, e.innov_var,
                                          e.innov_test_ratio, e._residual_lpf, e._signed_ratio_lpf, e.dt,
                                          e.acc_var_scale))


_FORMS = (False, True) if inner_kernel.JITABLE else (False,)


@pytest.mark.parametrize("compiled", _FORMS)
@pytest.mark.parametrize("seed", range(3))
def test_written_out_filter_is_bit_identical(seed, compiled):
    """The filter step (:func:`autopilot.control.hover_kernel.hte_step`, Python and compiled) against the layered
    filter of main 50820ec, by ``float.hex`` after each of 20 000 random steps."""
    rng = random.Random(seed)
    p = build_registry({"HTE_THR_RANGE": (0.2, 0.05, 0.4)[seed]})
    new, ref = HoverThrustEstimator(p), _RefEstimator(p)
    new.compiled = compiled
    ref.ekf.__class__ = _RefEkf
    t = 0
    for k in range(20000):
        t += rng.choice((8000, 8000, 4000, 20000))
        if k % 3000 == 2999:                           # a payload change: the gate rejects for a while
            bias = rng.uniform(-4.0, 4.0)
        elif k % 3000 == 0:
            bias = 0.0
        vel = (rng.uniform(-12.0, 12.0), rng.uniform(-12.0, 12.0), rng.uniform(-4.0, 4.0))
        thrust = rng.uniform(0.2, 0.8)
        acc = G * thrust / 0.45 - G + bias + rng.gauss(0.0, rng.choice((0.3, 2.0, 8.0)))
        a = new._estimate(t, 0.008, vel, acc, thrust)
        b = ref._estimate(t, 0.008, vel, acc, thrust)
        assert _ekf_state(new.ekf) == _ekf_state(ref.ekf), k
        assert a == b, k
    assert hover_kernel.entry(compiled) is not hover_kernel.hte_step or not compiled
