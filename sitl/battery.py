"""Battery physics: open-circuit voltage curve, internal resistance sag, charge drawn by the rotors.

The simulator steps it every control period with the rotors' electrical power (``sitl.lockstep``) and reports
its voltage under load and current to the flight stack (``StackInput``, BATTERY_STATUS) and to the ESC model
(:meth:`sitl.dynamics.Dynamics.rotor_command`: the rotors' speeds scale with the sagging voltage).
"""
from __future__ import annotations

from bisect import bisect_left
from dataclasses import dataclass

from .plant_kernel import _jitable

# open-circuit cell voltage against state of charge (LiPo, typical)
_OCV = ((0.0, 3.3), (0.05, 3.5), (0.1, 3.65), (0.2, 3.73), (0.4, 3.8), (0.6, 3.87), (0.8, 4.0), (1.0, 4.2))
_OCV_SEGMENTS = tuple(zip(_OCV, _OCV[1:]))
_OCV_TOPS = tuple(s1 for _, (s1, _) in _OCV_SEGMENTS)
_OCV_FULL_V = _OCV[-1][1]


@dataclass
class BatteryModel:
    """A LiPo pack: open-circuit voltage from state of charge, internal-resistance sag, coulomb drain.

    Attributes
    ----------
    cells : int
        Cells in series.
    capacity_mah : float
        Capacity, mAh.
    r_internal_ohm_per_cell : float
        Internal resistance per cell, Ohm.
    avionics_current_a : float
        Constant current drawn besides the rotors, A.
    soc : float
        State of charge, fraction in [0, 1].
    energy_wh : float
        Energy drawn from the pack so far, Wh.
    """
    cells: int = 4
    capacity_mah: float = 5000.0
    r_internal_ohm_per_cell: float = 0.005
    avionics_current_a: float = 0.5
    soc: float = 1.0
    energy_wh: float = 0.0

    @staticmethod
    def ocv(soc: float) -> float:
        """Open-circuit cell voltage at a state of charge (piecewise-linear typical LiPo curve).

        Parameters
        ----------
        soc : float
            State of charge, fraction in [0, 1].

        Returns
        -------
        float
            Cell voltage, V (3.3 V empty .. 4.2 V full).
        """
        if not soc <= 1.0:                               # above full (or NaN): the full-charge voltage
            return _OCV[-1][1]
        (s0, v0), (s1, v1) = _OCV_SEGMENTS[bisect_left(_OCV_TOPS, soc)]      # the first with soc <= s1
        return v0 + (v1 - v0) * (soc - s0) / (s1 - s0)

    def step(self, rotor_power_w: float, dt_s: float) -> tuple[float, float]:
        """Draw ``rotor_power_w`` (electrical) plus the avionics for ``dt_s``; returns (voltage_v, current_a).

        The rotors' current solves ``P = (V_oc - I R) I`` (the power is drawn at the terminal voltage under
        load), ``I = (V_oc - sqrt(V_oc^2 - 4 R P)) / (2 R)``, limited to the pack's maximum-power current
        ``V_oc / (2 R)``; the avionics draw a constant current; the charge drawn lowers the state of charge.

        Parameters
        ----------
        rotor_power_w : float
            Electrical power drawn by the rotors' ESCs, W.
        dt_s : float
            Step length, s.

        Returns
        -------
        voltage_v : float
            Pack voltage under load, V.
        current_a : float
            Pack current (rotors + avionics), A.
        """
        soc = self.soc
        cells = self.cells
        # max(a, b) written out (the same value, NaN included: max returns its first argument unless the
        # second is larger); the open-circuit curve inlined from ocv()
        s = 0.0 if 0.0 > soc else soc
        if not s <= 1.0:
            v_cell = _OCV[-1][1]
        else:
            (s0, v0), (s1, v1) = _OCV_SEGMENTS[bisect_left(_OCV_TOPS, s)]
            v_cell = v0 + (v1 - v0) * (s - s0) / (s1 - s0)
        v_oc = v_cell * cells
        r = self.r_internal_ohm_per_cell * cells
        disc = v_oc * v_oc - 4.0 * r * (0.0 if 0.0 > rotor_power_w else rotor_power_w)
        i_rotors = (v_oc - disc ** 0.5) / (2.0 * r) if disc > 0.0 else v_oc / (2.0 * r)
        current = i_rotors + self.avionics_current_a
        voltage = v_oc - current * r
        soc = soc - current * dt_s / 3.6 / self.capacity_mah
        self.soc = soc if soc > 0.0 else 0.0
        self.energy_wh += voltage * current * dt_s / 3600.0
        return voltage, current


@_jitable
def battery_step(bat, power_w, OUT, o):
    """:meth:`BatteryModel.step` on plain values, for a compiled caller (the same arithmetic in the same order).

    ``bat[7]`` is 0.5 read at run time, so that the compiled ``disc ** bat[7]`` calls the C library's ``pow`` as
    CPython's ``disc ** 0.5`` does (a constant 0.5 would be compiled as ``sqrt``, which differs from ``pow`` in
    about one case in a thousand).

    Parameters
    ----------
    bat : tuple of 8 float
        ``soc`` (fraction), ``energy_wh`` (Wh), ``cells``, ``r_internal_ohm_per_cell`` (Ohm),
        ``avionics_current_a`` (A), ``capacity_mah`` (mAh), the step ``dt_s`` (s), 0.5.
    power_w : float
        Electrical power drawn by the rotors' ESCs, W.
    OUT : float array
        Output at ``o``: voltage under load (V), current (A), the new ``soc`` and ``energy_wh``.
    o : int
        Offset in ``OUT``.
    """
    soc, energy_wh, cells, r_cell, i_av, capacity, dt_s, half = bat
    s = 0.0 if 0.0 > soc else soc
    if not s <= 1.0:
        v_cell = _OCV_FULL_V
    else:
        i = 0
        while _OCV_TOPS[i] < s:              # bisect_left(_OCV_TOPS, s): the first with s <= s1
            i += 1
        (s0, v0), (s1, v1) = _OCV_SEGMENTS[i]
        v_cell = v0 + (v1 - v0) * (s - s0) / (s1 - s0)
    v_oc = v_cell * cells
    r = r_cell * cells
    disc = v_oc * v_oc - 4.0 * r * (0.0 if 0.0 > power_w else power_w)
    i_rotors = (v_oc - disc ** half) / (2.0 * r) if disc > 0.0 else v_oc / (2.0 * r)
    current = i_rotors + i_av
    voltage = v_oc - current * r
    soc = soc - current * dt_s / 3.6 / capacity
    OUT[o] = voltage
    OUT[o + 1] = current
    OUT[o + 2] = soc if soc > 0.0 else 0.0
    OUT[o + 3] = energy_wh + voltage * current * dt_s / 3600.0
