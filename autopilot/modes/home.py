"""The home position (PX4 ``home_position``): where RTL returns to and altitudes are measured from."""
from __future__ import annotations

from dataclasses import dataclass


@dataclass
class Home:
    """Home position.

    Attributes
    ----------
    lat_deg, lon_deg : float
        Geodetic latitude and longitude, deg (WGS-84).
    alt_amsl_m : float
        Altitude above mean sea level, m.
    ned_m : tuple of 3 float
        The same point in the local NED frame of the estimator's origin, m.
    yaw_rad : float
        Heading when home was set, rad.
    """
    lat_deg: float
    lon_deg: float
    alt_amsl_m: float
    ned_m: tuple
    yaw_rad: float = 0.0
