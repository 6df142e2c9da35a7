"""Battery monitoring: PX4's ``lib/battery`` (``battery.cpp``) on the measured voltage and current.

The simulator's pack (``sitl/battery.py``) sags under load; this module turns its voltage and current into
PX4's ``battery_status``: filtered voltage (1 s) and current (0.5 s), discharged charge, a voltage-based
state of charge with load compensation, fused with coulomb counting when the capacity is known, the
warning level, and the thrust scale ``MC_BAT_SCALE_EN`` applies.

* Load compensation (``estimateStateOfCharge``): the cell voltage under load is raised by
  ``BAT1_R_INTERNAL * I`` (per cell, Ohm) or, with ``BAT1_R_INTERNAL`` < 0, by ``throttle * BAT1_V_LOAD_DROP``.
  The voltage-based charge is linear between ``BAT1_V_EMPTY`` and ``BAT1_V_CHARGED`` (``math::gradual``).
* ``BAT1_CAPACITY`` > 0: the estimate starts at the voltage-based value, then follows the charge drawn
  (``- dmAh / capacity`` per update), pulled towards the voltage-based value with the weight
  ``3e-4 (1 - soc_v)`` (more as the pack empties), and never above ``1 - mAh / capacity``.  Otherwise the
  voltage-based value alone (PX4's default: capacity -1).
* Scale (``computeScale``): ``V_CHARGED / (V_EMPTY + (V_CHARGED - V_EMPTY) soc_v)`` in [1, 1.3]; the rate
  controller multiplies torque and thrust by it when ``MC_BAT_SCALE_EN`` = 1 (PX4 ``mc_rate_control``).
* Warning levels against ``BAT_LOW_THR``, ``BAT_CRIT_THR``, ``BAT_EMERGEN_THR``, latched (the highest since boot).
"""
from __future__ import annotations

from autopilot.messages import BatteryStatus
from autopilot.params import INT32, ParamDef

PARAMS = (
    ParamDef("BAT1_N_CELLS", 4, 1, 14, "", "Number of cells", INT32),
    ParamDef("BAT1_V_CHARGED", 4.05, 3.5, 4.4, "V", "Full cell voltage (under 5C load)"),
    ParamDef("BAT1_V_EMPTY", 3.6, 2.5, 4.0, "V", "Empty cell voltage (under 5C load)"),
    ParamDef("BAT1_CAPACITY", -1.0, -1.0, 100000.0, "mAh", "Battery capacity (-1: unknown, voltage-based only)"),
    ParamDef("BAT1_R_INTERNAL", 0.005, -1.0, 0.2, "Ohm",
             "Explicitly defines the per cell internal resistance (-1: use BAT1_V_LOAD_DROP)"),
    ParamDef("BAT1_V_LOAD_DROP", 0.1, 0.07, 0.5, "V",
             "Voltage drop per cell on full throttle (used when BAT1_R_INTERNAL < 0)"),
    ParamDef("BAT_LOW_THR", 0.15, 0.12, 0.5, "", "Low battery threshold"),
    ParamDef("BAT_CRIT_THR", 0.07, 0.05, 0.5, "", "Critical battery threshold"),
    ParamDef("BAT_EMERGEN_THR", 0.05, 0.03, 0.5, "", "Emergency battery threshold"),
    ParamDef("MC_BAT_SCALE_EN", 0, 0, 1, "", "Battery power level scaler (thrust and torque scaled by the "
             "battery's voltage-based scale)", INT32, ((0, "Disabled"), (1, "Enabled"))),
)

#: ``BatteryStatus(*fields)`` (a NamedTuple): ``update`` builds it with ``tuple.__new__`` (every field, in order; no
#: Python-level ``__new__``), kept under this name for the tests
_battery_status = BatteryStatus
_tuple_new = tuple.__new__

_VOLTAGE_TC_S = 1.0
_CURRENT_TC_S = 0.5
_THROTTLE_TC_S = 1.0


class BatteryMonitor:
    """PX4 ``Battery``: state of charge, warning level and thrust scale from the measured voltage and current.

    Parameters
    ----------
    params : ParamStore or mapping of str to float
        Parameter values (read on every update, so changes apply at once).

    Attributes
    ----------
    consumed_mah : float
        Charge drawn since boot, mAh.
    soc_voltage : float
        Load-compensated voltage-based state of charge, fraction.
    scale : float
        PX4 ``battery_status.scale`` in [1, 1.3].
    voltage_filtered_v, current_filtered_a : float
        Low-passed voltage (V) and current (A).
    status : BatteryStatus
        The latest estimate.
    warning : int
        Highest warning level reached since boot (latched): 0 none, 1 low, 2 critical, 3 emergency.
    """
    def __init__(self, params):
        self.p = params
        self.consumed_mah = 0.0
        self.soc_voltage = 1.0
        self.scale = 1.0
        self.voltage_filtered_v = 0.0
        self.current_filtered_a = 0.0
        self._throttle_f = 0.0
        self._soc = 1.0
        self._initialized = False
        self.status = BatteryStatus(0, 0.0, 0.0, 1.0, 0.0, int(params["BAT1_N_CELLS"]))
        self.warning = 0   # 0 none, 1 low, 2 critical, 3 emergency
        self._pv_version = None
        self._versioned = hasattr(params, "version")    # a ParamStore (else a plain mapping: read every update)
        self._pv = ()
        self._dt_k = (None, 0.0, 0.0, 0.0)     # (dt_s, the three filters' dt / (dt + tc)) of the last update

    def update(self, t_us: int, voltage_v: float, current_a: float, dt_s: float,
               throttle: float = 0.0) -> BatteryStatus:
        """Integrate one measurement and update :attr:`status`, :attr:`scale` and :attr:`warning`.

        Parameters
        ----------
        t_us : int
            Measurement time, simulation time, us.
        voltage_v : float
            Pack voltage, V.  A NaN voltage or current leaves the state unchanged.
        current_a : float
            Pack current, positive discharging, A (negative: no valid current, not integrated).
        dt_s : float
            Time since the previous update, s (filters and coulomb counting).
        throttle : float
            Collective thrust command, normalised [0, 1] (load compensation with ``BAT1_V_LOAD_DROP``).

        Returns
        -------
        BatteryStatus
            The new (or, on NaN input, the previous) status.

        Notes
        -----
        One function on purpose (about 70 lines): PX4's ``estimateStateOfCharge``, ``computeScale`` and
        ``math::gradual`` are written out on locals, as this runs every control tick (250 Hz) and each call layer
        costs more than the arithmetic; ``tests/unit/test_battery.py`` compares it with the layered form bit for bit.
        """
        if not (voltage_v == voltage_v and current_a == current_a):
            return self.status
        pv = self._pv
        if not self._versioned or self.p.version != self._pv_version:
            pv = self._param_values()       # (read once per registry version)
        cells, emergency, critical, low, r, v_load_drop, full, empty, cap = pv
        # (locals instead of attribute round trips; the same operations in the same order)
        initialized = self._initialized
        if not initialized:
            vf, cf, tf = voltage_v, current_a, throttle
        else:
            dk = self._dt_k              # the filter gains dt / (dt + tc), computed once per dt value (250 Hz: one)
            if dk[0] != dt_s:
                self._dt_k = dk = (dt_s, dt_s / (dt_s + _VOLTAGE_TC_S), dt_s / (dt_s + _CURRENT_TC_S),
                                   dt_s / (dt_s + _THROTTLE_TC_S))
            vf = self.voltage_filtered_v
            vf += dk[1] * (voltage_v - vf)
            cf = self.current_filtered_a
            cf += dk[2] * (current_a - cf)
            tf = self._throttle_f
            tf += dk[3] * (throttle - tf)
        self.voltage_filtered_v, self.current_filtered_a, self._throttle_f = vf, cf, tf
        loop_mah = current_a * 1e3 * dt_s / 3600.0 if current_a >= 0.0 else 0.0
        self.consumed_mah = consumed = self.consumed_mah + loop_mah
        # PX4 estimateStateOfCharge and computeScale on the filtered cell voltage and current (written out)
        cell_v = vf / cells
        if r >= 0.0:
            cell_v += r * cf
        else:
            cell_v += tf * v_load_drop
        # PX4 math::gradual(cell_v, empty, full, 0, 1): 0 below empty, 1 above full, linear between
        if cell_v <= empty:
            soc_v = 0.0
        elif cell_v >= full:
            soc_v = 1.0
        else:
            soc_v = (cell_v - empty) / (full - empty)
        self.soc_voltage = soc_v
        if cap > 0.0:
            if not initialized:
                soc = soc_v
            else:
                w = 3e-4 * (1.0 - soc_v)
                soc = max((1.0 - w) * self._soc + w * soc_v - loop_mah / cap, 0.0)
                soc = min(max(1.0 - consumed / cap, 0.0), soc)
        else:
            soc = soc_v
        self._soc = soc
        bat_v = empty + (full - empty) * soc_v
        scale = full / bat_v if bat_v > 0.0 else 1.0
        self.scale = 1.3 if scale > 1.3 else (scale if scale >= 1.0 else 1.0)
        if not initialized and vf > 2.1:      # (latched: stored once)
            self._initialized = True
        self.status = status = _tuple_new(BatteryStatus, (t_us, voltage_v, current_a, soc, consumed, cells))
        if soc < emergency:
            lvl = 3
        elif soc < critical:
            lvl = 2
        elif soc < low:
            lvl = 1
        else:
            lvl = 0
        if lvl > self.warning:            # (max(warning, lvl))
            self.warning = lvl
        return status

    def _param_values(self) -> tuple:
        """The parameters an update reads, cached per registry version (None: a plain mapping, read each time).

        Returns
        -------
        tuple
            (int BAT1_N_CELLS, BAT_EMERGEN_THR, BAT_CRIT_THR, BAT_LOW_THR, BAT1_R_INTERNAL, BAT1_V_LOAD_DROP,
            BAT1_V_CHARGED, BAT1_V_EMPTY, BAT1_CAPACITY).
        """
        p = self.p
        version = getattr(p, "version", None)
        if version is None or version != self._pv_version:
            self._pv_version = version
            self._pv = (int(p["BAT1_N_CELLS"]), p["BAT_EMERGEN_THR"], p["BAT_CRIT_THR"], p["BAT_LOW_THR"],
                        p["BAT1_R_INTERNAL"], p["BAT1_V_LOAD_DROP"], p["BAT1_V_CHARGED"], p["BAT1_V_EMPTY"],
                        p["BAT1_CAPACITY"])
        return self._pv
