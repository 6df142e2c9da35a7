"""Deprecated import path: the mode table lives in :mod:`autopilot.modes.mode_table`.

Kept only so callers outside ``autopilot/modes`` keep working until their imports are updated;
delete once nothing imports ``autopilot.modes.modes``.
"""
from autopilot.modes.mode_table import (AUTO_MODES, PX4_MODES, SUPPORTED, Mode, custom_mode,  # noqa: F401
                                        mode_from_custom, mode_from_main_sub)
