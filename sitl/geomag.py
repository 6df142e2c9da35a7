"""The simulated world's magnetic field: IGRF-13 to degree 8 (the world's truth for the magnetometer).

A spherical-harmonic main-field model (Schmidt semi-normalised Gauss coefficients, nT, epoch 2020.0,
with their secular variation, nT/yr), evaluated at the vehicle's geodetic position on the WGS-84
ellipsoid.  Degree 8 keeps the declination within about a degree of the full degree-13 model away
from the magnetic poles, which is the accuracy of the autopilot's own 10 deg lookup table (PX4's
``geo_lookup`` tables are WMM sampled on a 10 deg grid).  The simulator fixes the date at the
simulated GPS epoch (2026.0) so a seed reproduces a flight.

The autopilot never imports this: its estimator has its own declination table
(:mod:`autopilot.estimation.geo_mag_table`) and parameters (``EKF2_MAG_DECL``, ``EKF2_DECL_TYPE``), so it
has to get the declination right the way PX4 does.
"""
from __future__ import annotations

import math

#: Model epoch (decimal year) and the date the simulator evaluates it at (the GPS epoch of the simulation).
MODEL_EPOCH = 2020.0
SIM_DATE = 2026.0
MAX_DEGREE = 8
_A_KM = 6371.2                       # geomagnetic reference radius
_WGS84_A_KM = 6378.137
_WGS84_B_KM = 6356.752314245

# IGRF-13 main field 2020.0, degree 1..8, order g(n,0), g(n,1), h(n,1), ..., g(n,n), h(n,n) (nT)
_GH_2020 = (
    -29404.8, -1450.9, 4652.5,
    -2499.6, 2982.0, -2991.6, 1677.0, -734.6,
    1363.2, -2381.2, -82.1, 1236.2, 241.9, 525.7, -543.4,
    903.0, 809.5, 281.9, 86.3, -158.4, -309.4, 199.7, 48.0, -349.7,
    -234.3, 363.2, 47.7, 187.8, 208.3, -140.7, -121.2, -151.2, 32.3, 13.5, 98.9,
    66.0, 65.5, -19.1, 72.9, 25.1, -121.5, 52.8, -36.2, -64.5, 13.5, 8.9, -64.7, 68.1,
    80.6, -76.7, -51.5, -8.2, -16.9, 56.5, 2.2, 15.8, 23.5, 6.4, -2.2, -7.2, -27.2, 9.8, -1.8,
    23.7, 9.7, 8.4, -17.6, -15.3, -0.5, 12.8, -21.1, -11.7, 15.3, 14.9, 13.7, 3.6, -16.5, -6.9, -0.3, 2.8,
)
# secular variation 2020-2025 (nT/yr), same order
_SV = (
    5.7, 7.4, -25.9,
    -11.0, -7.0, -30.2, -2.1, -22.4,
    2.2, -5.9, 6.0, 3.1, -1.1, -12.0, 0.5,
    -1.2, -1.6, -0.1, -5.9, 6.5, 5.2, 3.6, -5.1, -5.0,
    -0.3, 0.5, 0.0, -0.6, 2.5, 0.2, -0.6, 1.3, 3.0, 0.9, 0.3,
    -0.5, -0.3, 0.0, 0.4, -1.6, 1.3, -1.3, -1.4, 0.8, 0.0, 0.0, 0.9, 1.0,
    -0.1, -0.2, 0.6, 0.0, 0.6, 0.7, -0.8, 0.1, -0.2, -0.5, -1.1, -0.8, 0.1, 0.8, 0.3,
    0.0, 0.1, -0.2, -0.1, 0.6, 0.4, -0.2, -0.1, 0.5, 0.4, -0.3, 0.3, -0.4, -0.1, 0.5, 0.4, 0.0,
)


def _coefficients(year: float) -> tuple[list, list]:
    """g[n][m], h[n][m] (nT) at ``year`` (linear secular variation from the 2020.0 model)."""
    dt = year - MODEL_EPOCH
    g = [[0.0] * (MAX_DEGREE + 1) for _ in range(MAX_DEGREE + 1)]
    h = [[0.0] * (MAX_DEGREE + 1) for _ in range(MAX_DEGREE + 1)]
    k = 0
    for n in range(1, MAX_DEGREE + 1):
        g[n][0] = _GH_2020[k] + dt * _SV[k]
        k += 1
        for m in range(1, n + 1):
            g[n][m] = _GH_2020[k] + dt * _SV[k]
            h[n][m] = _GH_2020[k + 1] + dt * _SV[k + 1]
            k += 2
    return g, h


def field_ned_nt(lat_deg: float, lon_deg: float, alt_m: float = 0.0, year: float = SIM_DATE) -> tuple:
    """Main field at a geodetic position, in the local geodetic NED frame.

    Parameters
    ----------
    lat_deg, lon_deg : float
        Geodetic latitude and longitude, WGS-84, deg.
    alt_m : float
        Height above the ellipsoid, m.
    year : float
        Decimal year (default: the simulation's date, :data:`SIM_DATE`).

    Returns
    -------
    tuple of 3 float
        (north, east, down) field, nT.
    """
    g, h = _coefficients(year)
    phi = math.radians(lat_deg)
    lam = math.radians(lon_deg)
    hk = alt_m * 1e-3
    a2, b2 = _WGS84_A_KM ** 2, _WGS84_B_KM ** 2
    cp, sp = math.cos(phi), math.sin(phi)
    nr = a2 / math.sqrt(a2 * cp * cp + b2 * sp * sp)
    xr, zr = (nr + hk) * cp, (nr * b2 / a2 + hk) * sp
    r = math.hypot(xr, zr)
    phic = math.atan2(zr, xr)                      # geocentric latitude
    ct, st = math.sin(phic), math.cos(phic)        # cos / sin of the geocentric colatitude
    st = max(st, 1e-10)
    nmax = MAX_DEGREE
    P = [[0.0] * (nmax + 1) for _ in range(nmax + 1)]
    dP = [[0.0] * (nmax + 1) for _ in range(nmax + 1)]
    P[0][0] = 1.0
    for n in range(1, nmax + 1):
        if n == 1:
            P[1][1], dP[1][1] = st, ct
        else:
            k = math.sqrt((2 * n - 1) / (2 * n))
            P[n][n] = k * st * P[n - 1][n - 1]
            dP[n][n] = k * (ct * P[n - 1][n - 1] + st * dP[n - 1][n - 1])
        for m in range(0, n):
            den = math.sqrt(n * n - m * m)
            c2 = math.sqrt((n - 1) ** 2 - m * m) if n - 2 >= m else 0.0
            p2 = P[n - 2][m] if n - 2 >= m else 0.0
            d2 = dP[n - 2][m] if n - 2 >= m else 0.0
            P[n][m] = ((2 * n - 1) * ct * P[n - 1][m] - c2 * p2) / den
            dP[n][m] = ((2 * n - 1) * (ct * dP[n - 1][m] - st * P[n - 1][m]) - c2 * d2) / den
    x = y = z = 0.0
    ratio = _A_KM / r
    for n in range(1, nmax + 1):
        rn = ratio ** (n + 2)
        for m in range(0, n + 1):
            cm, sm = math.cos(m * lam), math.sin(m * lam)
            t = g[n][m] * cm + h[n][m] * sm
            x += rn * t * dP[n][m]
            y += rn * m * (g[n][m] * sm - h[n][m] * cm) * P[n][m] / st
            z -= rn * (n + 1) * t * P[n][m]
    # X (north) = (1/r) dV/d(theta), theta the colatitude (dP is d/d(theta)); Z (down) = dV/dr
    d = phi - phic                                  # geocentric -> geodetic frame
    return (x * math.cos(d) + z * math.sin(d), y, z * math.cos(d) - x * math.sin(d))


def field_elements(lat_deg: float, lon_deg: float, alt_m: float = 0.0, year: float = SIM_DATE) -> tuple:
    """Declination, inclination and total intensity at a geodetic position.

    Parameters
    ----------
    lat_deg, lon_deg : float
        Geodetic latitude and longitude, WGS-84, deg.
    alt_m : float
        Height above the ellipsoid, m.
    year : float
        Decimal year.

    Returns
    -------
    tuple of 3 float
        Declination (deg, east of true north), inclination (deg, positive down), intensity (gauss).
    """
    n, e, dn = field_ned_nt(lat_deg, lon_deg, alt_m, year)
    hz = math.hypot(n, e)
    return math.degrees(math.atan2(e, n)), math.degrees(math.atan2(dn, hz)), math.sqrt(hz * hz + dn * dn) * 1e-5


def field_ned_gauss(lat_deg: float, lon_deg: float, alt_m: float = 0.0, year: float = SIM_DATE) -> tuple:
    """Main field at a geodetic position, NED, gauss (1 G = 1e5 nT).

    Parameters
    ----------
    lat_deg, lon_deg : float
        Geodetic latitude and longitude, WGS-84, deg.
    alt_m : float
        Height above the ellipsoid, m.
    year : float
        Decimal year.

    Returns
    -------
    tuple of 3 float
        (north, east, down), gauss.
    """
    n, e, d = field_ned_nt(lat_deg, lon_deg, alt_m, year)
    return (n * 1e-5, e * 1e-5, d * 1e-5)


# Earth magnetic field at home as it was before the field came from sitl.geomag (kept for callers)
MAG_STRENGTH_GAUSS = 0.48
MAG_INCLINATION_DEG = 63.0
MAG_DECLINATION_DEG = 3.0


def earth_field_ned(strength=MAG_STRENGTH_GAUSS, incl_deg=MAG_INCLINATION_DEG, decl_deg=MAG_DECLINATION_DEG):
    """Earth magnetic field vector from strength, inclination and declination.

    Parameters
    ----------
    strength : float
        Field strength, gauss.
    incl_deg : float
        Inclination (dip), deg, positive pointing down.
    decl_deg : float
        Declination, deg, east of true north.

    Returns
    -------
    tuple of 3 float
        Field, NED, gauss.
    """
    i, d = math.radians(incl_deg), math.radians(decl_deg)
    return (strength * math.cos(i) * math.cos(d), strength * math.cos(i) * math.sin(d), strength * math.sin(i))
