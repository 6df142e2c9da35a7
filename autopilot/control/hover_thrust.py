"""Hover-thrust estimator: PX4's ``mc_hover_thrust_estimator`` (zero-order Kalman filter on the vertical acceleration).

PX4 ``src/modules/mc_hover_thrust_estimator`` (``zero_order_hover_thrust_ekf.cpp`` and
``MulticopterHoverThrustEstimator.cpp``, v1.14/v1.15): one state, the hover thrust ``Th`` (normalised
collective thrust at which the vehicle holds its altitude), modelled as a random walk.  The measurement is
the vertical acceleration (up positive, m/s^2) with the model

    a_z = g T / Th - g,      H = dh/dTh = -g T / Th^2

where ``T`` is the allocated collective thrust projected on the vertical (up positive).  Per update:

* predict ``P += Q dt^2`` (``Q = HTE_HT_NOISE^2``);
* innovation variance ``S = max(H P H + R s, R s)`` with the measurement variance ``R`` learnt from the
  residuals (time constant 2 s, clamped to [1, 400] (m/s^2)^2) and ``s`` the speed scale (squared
  ``max(1, |v_z| - HTE_VZ_THR + 1, |v_xy| - HTE_VXY_THR + 1)``, fast climbs/descents and fast horizontal
  flight count less);
* gate: the normalised innovation squared over ``HTE_ACC_GATE^2`` must be below 1; a rejected measurement
  while the low-passed signed test ratio (1 s) exceeds 0.2 bumps the state variance (``P += 1000 Q dt^2``)
  so a sudden change (payload, motor) is re-learnt;
* state clamped to ``MPC_THR_HOVER +- HTE_THR_RANGE`` (within [0, 0.8] / [0.2, 0.9]), variance to
  [1e-10, 1].

Validity (PX4): ``P < 0.001`` and, to become valid, the test ratio below 1, held for 2 s (false -> true
hysteresis; true -> false at once).  The estimator runs only armed and in the air (not landed and more than
1 m above the take-off point: PX4 uses ``dist_bottom > 1 m``); disarmed it resets to ``MPC_THR_HOVER`` with
``HTE_HT_ERR_INIT``.  The position controller takes a valid estimate (``MPC_USE_HTE`` = 1, PX4's default)
through :meth:`autopilot.control.position.PositionControl.update_hover_thrust`.
"""
from __future__ import annotations

import math
from typing import NamedTuple

from autopilot.constants import GRAVITY_M_S2 as G
from autopilot.control import hover_kernel, inner_kernel
from autopilot.control.inner_kernel import _DEFAULT as _KDEFAULT
from autopilot.params import INT32, ParamDef

PARAMS = (
    ParamDef("MPC_USE_HTE", 1, 0, 1, "", "Hover thrust source selector", INT32,
             ((0, "MPC_THR_HOVER"), (1, "Hover thrust estimator"))),
    ParamDef("HTE_HT_NOISE", 0.0036, 0.0001, 1.0, "normalized_thrust/s", "Hover thrust process noise"),
    ParamDef("HTE_ACC_GATE", 3.0, 1.0, 10.0, "SD", "Gate size for acceleration fusion"),
    ParamDef("HTE_HT_ERR_INIT", 0.1, 0.0, 1.0, "normalized_thrust", "1-sigma initial hover thrust uncertainty"),
    ParamDef("HTE_VXY_THR", 10.0, 1.0, 20.0, "m/s", "Horizontal velocity threshold for sensitivity reduction"),
    ParamDef("HTE_VZ_THR", 2.0, 1.0, 10.0, "m/s", "Vertical velocity threshold for sensitivity reduction"),
    ParamDef("HTE_THR_RANGE", 0.2, 0.01, 0.4, "normalized_thrust", "Max deviation from MPC_THR_HOVER"),
)

_NOISE_LEARNING_TC_S = 2.0      # measurement-variance learning time constant, s
_LPF_TC_S = 1.0                 # residual / signed test-ratio low-pass time constant, s
_VALID_HYST_US = 2_000_000      # false -> true hysteresis of the validity flag, us
_IN_AIR_HEIGHT_M = 1.0          # PX4: dist_bottom > 1 m


def _clamp(v: float, lo: float, hi: float) -> float:
    return lo if v < lo else (hi if v > hi else v)


class ZeroOrderHoverThrustEkf:
    """PX4's single-state hover-thrust Kalman filter (``ZeroOrderHoverThrustEkf``), pure.

    Attributes
    ----------
    hover_thrust : float
        The estimate, normalised collective thrust.
    state_var : float
        Its variance, normalised thrust^2.
    acc_var : float
        Learnt measurement (vertical acceleration) variance, (m/s^2)^2.
    innov, innov_var, innov_test_ratio : float
        Last innovation (m/s^2), its variance ((m/s^2)^2) and normalised-innovation-squared test ratio.
    """

    def __init__(self):
        self.hover_thrust = 0.5
        self.hover_thrust_min = 0.1
        self.hover_thrust_max = 0.9
        self.gate_size = 3.0
        self.state_var = 0.01
        self.process_var = 12.5e-6
        self.acc_var = 5.0
        self.acc_var_scale = 1.0
        self.dt = 0.02
        self.innov = 0.0
        self.innov_var = 0.0
        self.innov_test_ratio = 0.0
        self._residual_lpf = 0.0
        self._signed_ratio_lpf = 0.0

    def set_hover_thrust(self, hover_thrust: float) -> None:
        """Reset the state.

        Parameters
        ----------
        hover_thrust : float
            New estimate, normalised thrust (clamped to [0.1, 0.9]).
        """
        self.hover_thrust = _clamp(hover_thrust, 0.1, 0.9)

    def reset_accel_noise(self) -> None:
        """Reset the learnt measurement variance to its initial 5 (m/s^2)^2."""
        self.acc_var = 5.0

    def predict(self, dt_s: float) -> None:
        """Random-walk prediction: the state is constant, its variance grows by ``Q dt^2``.

        Parameters
        ----------
        dt_s : float
            Time since the previous prediction, s.
        """
        self.state_var += self.process_var * dt_s * dt_s
        self.dt = dt_s

    def _predicted_acc_z(self, thrust: float) -> float:
        return G * thrust / self.hover_thrust - G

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
        # _clamp, max and _predicted_acc_z written out (the same expressions; max(a, b) keeps a unless b > a)
        th = self.hover_thrust
        h = -G * thrust_up / (th * th)
        r = self.acc_var * self.acc_var_scale
        sv = self.state_var
        v = h * sv * h + r
        innov_var = r if r > v else v
        innov = acc_z_up_m_s2 - (G * thrust_up / th - G)
        k = sv * h / innov_var
        gate = self.gate_size
        ratio = innov * innov / (gate * gate * innov_var)
        residual = innov
        fused = ratio < 1.0
        if fused:
            v = th + k * innov
            lo, hi = self.hover_thrust_min, self.hover_thrust_max
            self.hover_thrust = th = lo if v < lo else (hi if v > hi else v)
            v = (1.0 - k * h) * sv
            self.state_var = sv = 1e-10 if v < 1e-10 else (1.0 if v > 1.0 else v)
            residual = acc_z_up_m_s2 - (G * thrust_up / th - G)
        elif abs(self._signed_ratio_lpf) > 0.2:
            # rejected for a while: the hover thrust changed suddenly (or the filter diverged)
            self.state_var = sv = sv + 1e3 * self.process_var * self.dt * self.dt
        signed_ratio = math.copysign(ratio, innov) if innov != 0.0 else 0.0
        dt = self.dt
        alpha = dt / (_LPF_TC_S + dt)
        self._residual_lpf = lpf = (1.0 - alpha) * self._residual_lpf + alpha * residual
        c = -1.0 if signed_ratio < -1.0 else (1.0 if signed_ratio > 1.0 else signed_ratio)
        self._signed_ratio_lpf = (1.0 - alpha) * self._signed_ratio_lpf + alpha * c
        beta = dt / (_NOISE_LEARNING_TC_S + dt)
        res = residual - lpf
        v = (1.0 - beta) * self.acc_var + beta * (res * res + h * sv * h)
        self.acc_var = 1.0 if v < 1.0 else (400.0 if v > 400.0 else v)
        self.innov, self.innov_var, self.innov_test_ratio = innov, innov_var, ratio
        return fused


class HoverThrustStatus(NamedTuple):
    """PX4 ``hover_thrust_estimate``: what the estimator reports (FlightStatus, ULog).

    A NamedTuple (built at 125 Hz with ``tuple.__new__``): immutable, equal, hashing, pickling and printing field
    by field as the frozen dataclass it was (``_replace`` for a changed copy).

    Attributes
    ----------
    t_us : int
        Time of the last update, us.
    hover_thrust : float
        Estimate, normalised collective thrust (NaN while inactive).
    hover_thrust_var : float
        Its variance, normalised thrust^2 (NaN while inactive).
    accel_innov : float
        Last vertical-acceleration innovation, m/s^2.
    accel_innov_var : float
        Its variance, (m/s^2)^2.
    accel_innov_test_ratio : float
        Normalised innovation squared over the gate squared (< 1: fused).
    accel_noise_var : float
        Learnt measurement variance, (m/s^2)^2.
    valid : bool
        PX4's validity (variance < 0.001, held 2 s): the position controller uses the estimate.
    """
    t_us: int
    hover_thrust: float
    hover_thrust_var: float
    accel_innov: float
    accel_innov_var: float
    accel_innov_test_ratio: float
    accel_noise_var: float
    valid: bool


_NAN = float("nan")
INVALID = HoverThrustStatus(0, _NAN, _NAN, _NAN, _NAN, _NAN, _NAN, False)
#: ``HoverThrustStatus(*fields)``; ``_estimate`` builds it with ``tuple.__new__`` (every field, in order)
_hover_thrust_status = HoverThrustStatus
_tuple_new = tuple.__new__
_STEP: dict = {}                # hover_kernel.entry(compiled) by the flag


class HoverThrustEstimator:
    """PX4 ``MulticopterHoverThrustEstimator``: runs the filter in the air, its validity and resets.

    Parameters
    ----------
    params : ParamStore or mapping of str to float
        Reads ``MPC_THR_HOVER``, ``HTE_*`` (call :meth:`load` again when they change).

    Attributes
    ----------
    ekf : ZeroOrderHoverThrustEkf
        The filter.
    status : HoverThrustStatus
        The last published status (:data:`INVALID` while not estimating).
    """

    #: the filter step's form: True compiled, False Python (the same doubles); None:
    #: :func:`~autopilot.control.inner_kernel.compiled_default` at each step
    compiled = None

    def __init__(self, params):
        self.ekf = ZeroOrderHoverThrustEkf()
        self._err_init = None
        self._valid = False
        self._valid_since_us = None
        self._last_t_us = None
        self._in_air = False
        self._z_takeoff_m = None
        self.status = INVALID
        self.load(params)
        self.reset()

    def load(self, p) -> None:
        """Take the parameters (PX4 ``updateParams``: the state variance is reset only if HTE_HT_ERR_INIT changed).

        Parameters
        ----------
        p : ParamStore or mapping of str to float
            ``MPC_THR_HOVER``, ``HTE_HT_NOISE``, ``HTE_HT_ERR_INIT``, ``HTE_ACC_GATE``, ``HTE_THR_RANGE``,
            ``HTE_VXY_THR``, ``HTE_VZ_THR``.
        """
        self.p_hover = p["MPC_THR_HOVER"]
        self.ekf.process_var = p["HTE_HT_NOISE"] ** 2
        err = p["HTE_HT_ERR_INIT"]
        if self._err_init is not None and abs(err - self._err_init) > 1.2e-7:
            self.ekf.state_var = err * err
        self._err_init = err
        self.ekf.gate_size = p["HTE_ACC_GATE"]
        rng = p["HTE_THR_RANGE"]
        self.ekf.hover_thrust_min = _clamp(self.p_hover - rng, 0.0, 0.8)
        self.ekf.hover_thrust_max = _clamp(self.p_hover + rng, 0.2, 0.9)
        self.vxy_thr = p["HTE_VXY_THR"]
        self.vz_thr = p["HTE_VZ_THR"]

    def reset(self) -> None:
        """PX4 ``reset``: back to ``MPC_THR_HOVER`` with the initial uncertainty and measurement noise."""
        self.ekf.set_hover_thrust(self.p_hover)
        self.ekf.state_var = self._err_init * self._err_init
        self.ekf.reset_accel_noise()

    def update(self, t_us: int, armed: bool, landed: bool, pos_ned_m, vel_ned_m_s, acc_z_up_m_s2: float,
               thrust_up: float) -> HoverThrustStatus:
        """One estimator step (PX4 runs it on each local-position update).

        Parameters
        ----------
        t_us : int
            Time of the local-position estimate, us.
        armed, landed : bool
            Arming state and the land detector's landed flag.
        pos_ned_m : sequence of 3 float
            Position estimate, local NED, m (its height above the take-off point stands in for
            PX4's ``dist_bottom``).
        vel_ned_m_s : sequence of 3 float
            Velocity estimate, NED, m/s.
        acc_z_up_m_s2 : float
            Vertical kinematic acceleration estimate, up positive, m/s^2 (PX4 ``-local_pos.az``).
        thrust_up : float
            Allocated collective thrust of the last output, rotated to the vertical, up positive, normalised.

        Returns
        -------
        HoverThrustStatus
            The new status (also in :attr:`status`).
        """
        if landed or not armed:
            self._in_air = False
            self._z_takeoff_m = None
        if armed and self._z_takeoff_m is None:
            self._z_takeoff_m = pos_ned_m[2]
        if not landed and armed and self._z_takeoff_m - pos_ned_m[2] > _IN_AIR_HEIGHT_M:
            self._in_air = True
        last = self._last_t_us
        dt = 0.0 if last is None else (t_us - last) * 1e-6
        self._last_t_us = t_us
        # math.isfinite(x) as x - x == 0.0 (inf - inf and NaN - NaN are NaN; a finite x gives 0.0)
        if (armed and self._in_air and 0.001 < dt < 1.0 and acc_z_up_m_s2 - acc_z_up_m_s2 == 0.0
                and thrust_up - thrust_up == 0.0):
            return self._estimate(t_us, dt, vel_ned_m_s, acc_z_up_m_s2, thrust_up)
        self._valid_since_us = None
        if not armed:
            self.reset()
        if self._valid or self.status is not INVALID:
            self.status = INVALID
        self._valid = False
        return self.status

    def _estimate(self, t_us, dt, vel, acc_z_up, thrust_up) -> HoverThrustStatus:
        """Predict, fuse one vertical acceleration, the validity and the status (``update`` in the air).

        ``ekf.predict`` and ``ekf.fuse_acc_z`` are :func:`autopilot.control.hover_kernel.hte_step` (the same
        expressions in the same order, compiled with the control kernels: :attr:`compiled`;
        tests/unit/test_hover_thrust_inline.py compares with the layered form by ``float.hex``, both forms).
        """
        ekf = self.ekf
        c = self.compiled
        if c is None:               # compiled_default(), its list read here once it is set
            c = _KDEFAULT[0] if _KDEFAULT else inner_kernel.compiled_default()
        k = _STEP.get(c)
        if k is None:
            k = _STEP[c] = hover_kernel.entry(c)
        th, sv, ekf.acc_var_scale, innov, innov_var, ratio, ekf._residual_lpf, ekf._signed_ratio_lpf, acc_var = k(
            dt, vel[0], vel[1], vel[2], acc_z_up, thrust_up, ekf.process_var, ekf.state_var, self.vz_thr,
            self.vxy_thr, ekf.hover_thrust, ekf.acc_var, ekf.gate_size, ekf.hover_thrust_min, ekf.hover_thrust_max,
            ekf._signed_ratio_lpf, ekf._residual_lpf)
        ekf.dt = dt
        ekf.hover_thrust, ekf.state_var, ekf.acc_var = th, sv, acc_var
        ekf.innov, ekf.innov_var, ekf.innov_test_ratio = innov, innov_var, ratio
        valid = sv < 0.001
        if not self._valid:
            valid = valid and ratio < 1.0
        if valid:
            if self._valid_since_us is None:
                self._valid_since_us = t_us
            self._valid = t_us - self._valid_since_us >= _VALID_HYST_US
        else:
            self._valid_since_us = None
            self._valid = False
        self.status = st = _tuple_new(HoverThrustStatus, (t_us, th, sv, innov, innov_var, ratio, acc_var, self._valid))
        return st
