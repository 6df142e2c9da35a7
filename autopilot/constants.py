"""Physical and geodetic constants: the one place they are written (design rule 4).

Every module that needs gravity or the WGS-84 ellipsoid imports it from here; nothing else in the
tree spells ``9.80665`` or ``6378137``.
"""
from __future__ import annotations

#: Standard gravity, m/s^2 (PX4 ``CONSTANTS_ONE_G``).
GRAVITY_M_S2 = 9.80665
#: WGS-84 semi-major axis, m.
WGS84_A_M = 6378137.0
#: WGS-84 flattening.
WGS84_F = 1.0 / 298.257223563
#: WGS-84 first eccentricity squared.
WGS84_E2 = WGS84_F * (2.0 - WGS84_F)
