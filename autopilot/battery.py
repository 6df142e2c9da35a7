"""Battery monitoring: state of charge from voltage and consumed charge (PX4 battery.cpp, simplified).

The simulator's battery model (sitl/battery.py) produces voltage and current; this module turns them into
BATTERY_STATUS-style values and the low-battery levels the commander acts on.
"""
from __future__ import annotations

from autopilot.messages import BatteryStatus
from autopilot.params import INT32, ParamDef

PARAMS = (
    ParamDef("BAT1_N_CELLS", 4, 1, 14, "", "Number of cells", INT32),
    ParamDef("BAT1_V_CHARGED", 4.2, 3.5, 4.4, "V", "Full cell voltage"),
    ParamDef("BAT1_V_EMPTY", 3.5, 2.5, 4.0, "V", "Empty cell voltage"),
    ParamDef("BAT1_CAPACITY", 5000.0, -1.0, 100000.0, "mAh", "Battery capacity"),
    ParamDef("BAT1_R_INTERNAL", 0.005, -1.0, 0.2, "Ohm", "Internal resistance per cell"),
    ParamDef("BAT_LOW_THR", 0.15, 0.12, 0.5, "", "Low battery threshold"),
    ParamDef("BAT_CRIT_THR", 0.07, 0.05, 0.5, "", "Critical battery threshold"),
    ParamDef("BAT_EMERGEN_THR", 0.05, 0.03, 0.5, "", "Emergency battery threshold"),
)


class BatteryMonitor:
    """State of charge and low-battery level from measured voltage and current (PX4 ``battery.cpp``).

    The state of charge blends a load-compensated voltage estimate with coulomb counting (30/70;
    below 10 % voltage-SOC the lower of the two).  Reads ``BAT1_*`` and ``BAT_*_THR`` parameters.

    Parameters
    ----------
    params : ParamStore or mapping of str to float
        Parameter values (read on every update, so changes apply at once).

    Attributes
    ----------
    consumed_mah : float
        Charge drawn since boot, mAh.
    status : BatteryStatus
        The latest estimate.
    warning : int
        Highest warning level reached since boot (latched): 0 none, 1 low, 2 critical, 3 emergency.
    """
    def __init__(self, params):
        self.p = params
        self.consumed_mah = 0.0
        self.status = BatteryStatus(0, 0.0, 0.0, 1.0, 0.0, int(params["BAT1_N_CELLS"]))
        self.warning = 0   # 0 none, 1 low, 2 critical, 3 emergency

    def update(self, t_us: int, voltage_v: float, current_a: float, dt_s: float) -> BatteryStatus:
        """Integrate one measurement and update :attr:`status` and :attr:`warning`.

        Parameters
        ----------
        t_us : int
            Measurement time, simulation time, us.
        voltage_v : float
            Pack voltage, V.  A NaN voltage or current leaves the state unchanged.
        current_a : float
            Pack current, positive discharging, A.
        dt_s : float
            Time since the previous update, s (for coulomb counting).

        Returns
        -------
        BatteryStatus
            The new (or, on NaN input, the previous) status.
        """
        p = self.p
        if not (voltage_v == voltage_v and current_a == current_a):
            return self.status
        cells = int(p["BAT1_N_CELLS"])
        self.consumed_mah += current_a * dt_s / 3.6
        # load-compensated cell voltage -> state of charge, blended with coulomb counting
        v_cell = voltage_v / cells + current_a * max(p["BAT1_R_INTERNAL"], 0.0)
        full, empty = p["BAT1_V_CHARGED"], p["BAT1_V_EMPTY"]
        if full != empty:
            soc_v = min(1.0, max(0.0, (v_cell - empty) / (full - empty)))
        else:       # BAT1_V_CHARGED == BAT1_V_EMPTY (both settable to one value): full or empty, no division
            soc_v = 1.0 if v_cell >= full else 0.0
        cap = p["BAT1_CAPACITY"]
        if cap > 0:
            soc_c = max(0.0, 1.0 - self.consumed_mah / cap)
            soc = min(soc_v, soc_c) if soc_v < 0.1 else 0.3 * soc_v + 0.7 * soc_c
        else:
            soc = soc_v
        self.status = BatteryStatus(t_us, voltage_v, current_a, soc, self.consumed_mah, cells)
        lvl = 0
        if soc < p["BAT_EMERGEN_THR"]:
            lvl = 3
        elif soc < p["BAT_CRIT_THR"]:
            lvl = 2
        elif soc < p["BAT_LOW_THR"]:
            lvl = 1
        self.warning = max(self.warning, lvl)
        return self.status
