"""Control allocation: effectiveness matrix from the airframe geometry, pseudo-inverse, desaturation.

Effectiveness (PX4 ``ActuatorEffectivenessRotors``) per unit of normalised rotor command ``u_i`` (thrust
``T_i = u_i T_max,i``): rotor i at FRD position ``(x_i, y_i)`` pushing along -z gives the moment
``r_i x (0, 0, -T_i) = (-y_i T_i, x_i T_i, 0)`` and the yaw reaction ``spin_i k_m T_i``.  Rows are
(roll torque, pitch torque, yaw torque, collective thrust up), all in N m / N.

:func:`moment_matrix` is the notes' ``m_b = M T`` matrix (moments per newton of rotor thrust); with
the notes' hexa layout (airframe ``hexa_x_notes``) its first two rows are exactly
``[l c60, l, l c60, -l c60, -l, -l c60]`` and ``[-l s60, 0, l s60, l s60, 0, -l s60]``; its yaw row is
``(-1)^(i-1) k_m``, i.e. the notes' printed
yaw row ``[-k_m, k_m, ...]`` times -1: the notes print that row in their z-up force convention, while
``M_i = (-1)^(i-1) k_m T_i`` is FRD.  The sign mapping is tested in tests/unit/test_mixer.py.

Allocation (PX4 ``ControlAllocationPseudoInverse`` + ``SequentialDesaturation``, airmode disabled):
``u = M_norm c`` with ``c = (roll, pitch, yaw, thrust)`` normalised as PX4 does (:mod:`autopilot.effectiveness`):
roll and pitch by one common scale, yaw by its largest entry, thrust so thrust 1 = all rotors at 1.
Desaturation priority roll/pitch > thrust > yaw: mix roll+pitch+thrust, reduce thrust only, then
roll, then pitch; add yaw and desaturate it (15 % widened upper bound); finally reduce thrust.
With ``MC_AIRMODE`` 1 (roll/pitch air-mode), and always once a motor has failed, the first step moves the
thrust both ways (it may rise to keep roll/pitch authority) and roll and pitch are not reduced.
The axes that could not be allocated are reported for the rate controller's anti-windup.

Motor failure (PX4 ``CA_FAILURE_MODE`` 1, :meth:`Mixer.set_failed_motors`): the first failed motor's column of
the effectiveness is zeroed, the pseudo-inverse recomputed with the normalisation of the healthy vehicle
kept (PX4 ``setHadActuatorFailure``: a unit of torque or thrust means the same newtons afterwards), and
that motor's output is 0; yaw, mixed last, is what gives way.
"""
from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from autopilot.effectiveness import (allocation_pinv, allocation_scale, effectiveness, effectiveness_6dof,  # noqa: F401
                                     geometry_from_params, moment_matrix, normalized_mix)
from autopilot.messages import AirframeGeometry
from autopilot.params import INT32, ParamDef

PARAMS = (
    ParamDef("MC_AIRMODE", 0, 0, 1, "", "Multicopter air-mode (0 disabled: thrust may only be reduced; 1 roll/pitch: "
             "thrust may also be raised to keep roll/pitch authority; yaw air-mode (2) is not implemented)", INT32,
             ((0, "Disabled"), (1, "Roll/Pitch"))),
    ParamDef("CA_FAILURE_MODE", 0, 0, 1, "", "Motor failure handling (0 ignore; 1 remove the first failed motor "
             "from the effectiveness and stop it)", INT32,
             ((0, "Ignore"), (1, "Remove first failed motor from effectiveness"))),
)


class Allocation(NamedTuple):
    """Result of one allocation: rotor commands and the axes that saturated (a NamedTuple: one per control tick).

    Attributes
    ----------
    motors : tuple of float
        Rotor commands, normalised to [0, 1] (fraction of each rotor's maximum thrust), rotor order.
    saturated_pos : tuple of 4 bool
        (roll, pitch, yaw, thrust): the achieved command is more than 1e-3 below the demand (the
        axis could not be increased; the rate controller stops integrating upwards).
    saturated_neg : tuple of 4 bool
        (roll, pitch, yaw, thrust): the achieved command is more than 1e-3 above the demand.
    unallocated : tuple of 4 float
        Demand minus achieved, normalised roll/pitch/yaw torque and thrust.
    """
    motors: tuple[float, ...]
    saturated_pos: tuple[bool, bool, bool, bool]   # (roll, pitch, yaw, thrust) could not be increased
    saturated_neg: tuple[bool, bool, bool, bool]
    unallocated: tuple[float, float, float, float]


def _desat_gain(vec, sp, lo, hi):
    k_min = 0.0
    k_max = 0.0
    for v, s in zip(vec, sp):
        if -0.2 < v < 0.2:
            continue
        if s < lo:
            k = (lo - s) / v
            if k < k_min:
                k_min = k
            if k > k_max:
                k_max = k
        if s > hi:
            k = (hi - s) / v
            if k < k_min:
                k_min = k
            if k > k_max:
                k_max = k
    return k_min + k_max


def _desaturate(sp, vec, lo=0.0, hi=1.0, reduce_only=False):
    if min(sp) >= lo and max(sp) <= hi:
        return sp
    g = _desat_gain(vec, sp, lo, hi)
    if reduce_only and g > 0.0:
        return sp
    sp = [s + g * v for s, v in zip(sp, vec)]
    # PX4 applies the half-gain second pass unconditionally: after a first pass that over-reduced the
    # collective (more violation above than below) it centres it again; skipping it can remove all thrust
    # and with it every torque (all rotors 0: no attitude control, free fall)
    g = 0.5 * _desat_gain(vec, sp, lo, hi)
    return [s + g * v for s, v in zip(sp, vec)]


_NO_SAT = (False, False, False, False)
_ZERO4 = (0.0, 0.0, 0.0, 0.0)
_new_tuple = tuple.__new__


def mix_kernel(rows):
    """A function ``(roll, pitch, yaw, thrust) -> tuple of rotor commands`` for fixed allocation rows.

    Each rotor's command is ``roll * r + pitch * p + thrust * t + yaw * y`` (this order, left to right: the
    same rounding as the generic row loop) with the row's coefficients written into the function as float
    literals (``repr`` round-trips a double exactly): no loop, no tuple unpacking, no attribute reads at
    250 Hz.  Rows with a non-finite coefficient get the generic loop.

    Parameters
    ----------
    rows : sequence of (float, float, float, float)
        Per rotor: roll, pitch, thrust, yaw coefficients of the normalised allocation matrix.

    Returns
    -------
    callable
        ``kernel(roll, pitch, yaw, thrust) -> tuple of float`` (unclipped rotor commands, rotor order).
    """
    rows = tuple(tuple(float(v) for v in row) for row in rows)
    if not rows or not all(math.isfinite(v) for row in rows for v in row):
        def kernel(roll, pitch, yaw, thrust):
            return tuple([roll * r + pitch * p + thrust * t + yaw * y for r, p, t, y in rows])
        return kernel
    terms = ", ".join(f"roll * ({r!r}) + pitch * ({p!r}) + thrust * ({t!r}) + yaw * ({y!r})" for r, p, t, y in rows)
    src = f"def kernel(roll, pitch, yaw, thrust):\n    return ({terms},)\n"
    scope: dict = {}
    exec(compile(src, "<mixer kernel>", "exec"), scope)          # noqa: S102 - our own literals only
    return scope["kernel"]


class Mixer:
    """Control allocation for any rotor layout: pseudo-inverse plus sequential desaturation.

    PX4 ``ControlAllocationPseudoInverse`` + ``SequentialDesaturation`` (airmode disabled); see the
    module docstring for the normalisation and the desaturation order.

    Parameters
    ----------
    geom : AirframeGeometry
        The airframe's rotors (positions body FRD, m; spins; k_m, m; maximum thrust, N).
    num_actuators : int, optional
        Configured rotors for the roll/pitch normalisation (PX4's ``n``); default: all of ``geom``'s.

    Attributes
    ----------
    n : int
        Number of rotors.
    B : numpy.ndarray, shape (4, n)
        Effectiveness matrix (:func:`effectiveness`), N m / N per unit command.
    mix : numpy.ndarray, shape (n, 4)
        Normalised allocation matrix: ``u = mix @ (roll, pitch, yaw, thrust)``.
    torque_per_unit : numpy.ndarray, shape (3,)
        Roll, pitch, yaw torque of one unit of normalised command, N m.
    thrust_max_n : float
        Collective thrust at normalised thrust 1, N.
    B_norm : numpy.ndarray, shape (4, n)
        Effectiveness in normalised units (``B_norm @ mix = I``).
    px4_scale : numpy.ndarray, shape (6,)
        PX4's column divisors (:func:`allocation_scale`): roll, pitch, yaw, Fx, Fy, Fz.
    """
    def __init__(self, geom: AirframeGeometry, num_actuators: int | None = None):
        self.geom = geom
        self.n = len(geom.rotors)
        self.B = effectiveness(geom)
        pinv6 = allocation_pinv(effectiveness_6dof(geom))  # n x 6
        # PX4 divides the columns by px4_scale; one unit of normalised command j is then 1/px4_scale[j] N m (N)
        self.px4_scale = allocation_scale(pinv6, num_actuators or self.n)
        self.mix = normalized_mix(pinv6, self.px4_scale)  # normalised: u = mix @ c
        eps = 1.1920929e-07
        s4 = self.px4_scale[[0, 1, 2, 5]]
        scale = np.where(s4 > eps, 1.0 / np.where(s4 > eps, s4, 1.0), 1.0)
        self.torque_per_unit = scale[:3].copy()            # N m per unit normalised torque
        self.thrust_max_n = float(scale[3])                # N at normalised thrust 1
        self.B_norm = np.diag(1.0 / scale) @ self.B
        cols = [tuple(float(v) for v in self.mix[:, j]) for j in range(4)]
        self._roll, self._pitch, self._yaw, self._thrust = cols
        self._rows = tuple(zip(self._roll, self._pitch, self._thrust, self._yaw))   # per rotor: r, p, t, y
        self._mix_rows = mix_kernel(self._rows)
        self._bn = [tuple(float(v) for v in self.B_norm[i, :]) for i in range(4)]
        self._scale = scale
        self.airmode = 0                                  # MC_AIRMODE (0 off, 1 roll/pitch)
        self.failed_index: int | None = None              # the motor removed from the allocation (0-based)

    def __getstate__(self) -> dict:
        """Pickle without the generated kernel (a function made by ``exec`` does not pickle); see ``__setstate__``."""
        state = self.__dict__.copy()
        state.pop("_mix_rows", None)
        return state

    def __setstate__(self, state: dict) -> None:
        """Restore a pickled mixer and rebuild its kernel from the rows."""
        self.__dict__.update(state)
        self._mix_rows = mix_kernel(self._rows)

    def set_failed_motors(self, mask: int) -> None:
        """Remove the first failed motor from the allocation (PX4 ``check_for_failed_motor``, CA_FAILURE_MODE 1).

        Only the lowest set bit is handled (PX4 handles the first failed motor); 0 restores the full
        allocation.  The normalisation of the healthy vehicle is kept; the removed motor's output is 0.
        Recomputed only when the removed motor changes.

        Parameters
        ----------
        mask : int
            Failed motors, bit i = rotor index i (0-based).
        """
        idx = (mask & -mask).bit_length() - 1 if mask > 0 else None
        if idx is not None and idx >= self.n:
            idx = None
        if idx == self.failed_index:
            return
        self.failed_index = idx
        B, b6 = self.B.copy(), effectiveness_6dof(self.geom)
        if idx is not None:
            B[:, idx] = 0.0
            b6[:, idx] = 0.0
        # PX4 setHadActuatorFailure: the healthy vehicle's normalisation is kept
        mix = normalized_mix(allocation_pinv(b6), self.px4_scale)
        if idx is not None:
            mix[idx, :] = 0.0
        self.mix = mix
        self._roll, self._pitch, self._yaw, self._thrust = [tuple(float(v) for v in mix[:, j]) for j in range(4)]
        self._rows = tuple(zip(self._roll, self._pitch, self._thrust, self._yaw))
        self._mix_rows = mix_kernel(self._rows)
        bn = np.diag(1.0 / np.where(self._scale > 0, self._scale, 1.0)) @ B
        self._bn = [tuple(float(v) for v in bn[i, :]) for i in range(4)]

    def allocate(self, roll: float, pitch: float, yaw: float, thrust: float) -> Allocation:
        """Normalised torque (roll, pitch, yaw in [-1, 1]) and thrust [0, 1] -> rotor commands in [0, 1].

        Parameters
        ----------
        roll, pitch, yaw : float
            Normalised torque demands about the body FRD axes (1 = ``torque_per_unit`` N m).
        thrust : float
            Normalised collective thrust, up (1 = ``thrust_max_n`` N).

        Returns
        -------
        Allocation
            Rotor commands and saturation flags; exact pseudo-inverse allocation when nothing saturates.

        Raises
        ------
        ValueError
            If any input is NaN.
        """
        if not (roll == roll and pitch == pitch and yaw == yaw and thrust == thrust):   # NaN guard
            raise ValueError(f"mixer input not finite: roll={roll} pitch={pitch} yaw={yaw} thrust={thrust}")
        sp = self._mix_rows(roll, pitch, yaw, thrust)       # roll*r + pitch*p + thrust*t + yaw*y per rotor
        if min(sp) >= 0.0 and max(sp) <= 1.0:
            # nothing saturates: the pseudo-inverse allocation is exact
            return _new_tuple(Allocation, (sp, _NO_SAT, _NO_SAT, _ZERO4))
        R, P, Y, T = self._roll, self._pitch, self._yaw, self._thrust
        sp = [roll * r + pitch * p + thrust * t for r, p, t in zip(R, P, T)]
        if self.airmode >= 1 or self.failed_index is not None:
            sp = _desaturate(sp, T)                       # air-mode roll/pitch: thrust moves both ways
        else:
            sp = _desaturate(sp, T, reduce_only=True)
            sp = _desaturate(sp, R)
            sp = _desaturate(sp, P)
        # yaw, mixed independently
        sp = [s + yaw * y for s, y in zip(sp, Y)]
        # PX4 widens the upper bound by 15 % for some yaw at full thrust; after a failure yaw gives way first
        sp = _desaturate(sp, Y, 0.0, 1.0 if self.failed_index is not None else 1.15)
        sp = _desaturate(sp, T, reduce_only=True)
        motors = tuple(0.0 if s < 0.0 else (1.0 if s > 1.0 else s) for s in sp)
        want = (roll, pitch, yaw, thrust)
        got = [sum(b * m for b, m in zip(row, motors)) for row in self._bn]
        un = tuple(w - g for w, g in zip(want, got))
        eps = 1e-3
        return _new_tuple(Allocation, (motors, tuple(u > eps for u in un), tuple(u < -eps for u in un), un))


def mixer_from_params(params, base: AirframeGeometry) -> Mixer:
    """The allocation the CA_ROTOR_COUNT / CA_ROTORn_* parameters describe (PX4 rebuilds it when they change).

    Parameters
    ----------
    params : ParamStore or mapping of str to float
        Holds ``CA_ROTOR_COUNT`` and ``CA_ROTORn_*`` (see :mod:`autopilot.effectiveness`).
    base : AirframeGeometry
        The airframe: name, MAV_TYPE, mass, inertia and the number of motor outputs.

    Returns
    -------
    Mixer
        Built from :func:`autopilot.effectiveness.geometry_from_params`; outputs at or beyond CA_ROTOR_COUNT
        have no effectiveness (always 0), the roll/pitch normalisation counts the configured rotors only.
    """
    geom = geometry_from_params(params, base)
    return Mixer(geom, max(1, min(int(params["CA_ROTOR_COUNT"]), len(geom.rotors))))
