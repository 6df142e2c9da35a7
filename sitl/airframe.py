"""The simulator's view of the airframe files.

The files (``autopilot/airframes/*.toml``) and their one parser live in :mod:`autopilot.airframe_file`:
an airframe file is the vehicle's hardware description, read by the simulator (physics) and by the
flight stack (control allocation) alike, as PX4's airframe files are shared by its SITL and its firmware.
This module re-exports the parser's names for the simulator (``sitl.dynamics``, ``sitl.lockstep``,
``python -m sitl``); everything simulator-specific about an airframe (rotor dynamics, drag, ground contact)
is in :mod:`sitl.dynamics`.
"""
from __future__ import annotations

from autopilot.airframe_file import (AIRFRAME_DIR, Airframe, AirframeError, Rotor,  # noqa: F401
                                     load_airframe, parse_airframe, resolve, shipped)

__all__ = ["AIRFRAME_DIR", "Airframe", "AirframeError", "Rotor", "load_airframe", "parse_airframe", "resolve",
           "shipped"]
