"""Frames and conversions: the one module for rotations, quaternions and geodetic <-> local NED.

Conventions (design rule 3):

* world frame NED (north, east, down), body frame FRD (forward, right, down);
* quaternions ``q = (w, x, y, z)``, Hamilton product, rotating body vectors into the world:
  ``v_ned = R(q) v_frd`` (PX4's ``vehicle_attitude.q``);
* Euler angles ZYX (yaw psi, pitch theta, roll phi), used only for the notes' formulas and telemetry.

The notes' matrix ``R_v^b(phi, theta, psi)`` (vehicle -> body) is :func:`rot_v_to_b`; its transpose
``R_b^v`` is :func:`rot_b_to_v`, which equals ``quat_to_dcm(euler_to_quat(phi, theta, psi))``.

Everything here works on plain floats/tuples (fast for 3-vectors); the matrix forms return nested
tuples that numpy accepts directly.
"""
from __future__ import annotations

import math

# re-exported for callers that import them from here; written once in autopilot.constants
from autopilot.constants import GRAVITY_M_S2, WGS84_A_M, WGS84_E2, WGS84_F  # noqa: F401


class SingularityError(ValueError):
    """The Euler-rate map is singular (pitch at +-90 degrees)."""


# ----------------------------------------------------------------------------- rotation matrices
def rot_x(angle_rad: float):
    """The notes' frame rotation about the first axis ``i``: ``R_0^1`` (rotates the frame, not the vector).

    Parameters
    ----------
    angle_rad : float
        Rotation angle, rad.

    Returns
    -------
    tuple of 3 tuple of 3 float
        3x3 rotation matrix (rows), ``((1, 0, 0), (0, c, s), (0, -s, c))``.
    """
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    return ((1.0, 0.0, 0.0), (0.0, c, s), (0.0, -s, c))


def rot_y(angle_rad: float):
    """The notes' frame rotation about the second axis ``j`` (rotates the frame, not the vector).

    Parameters
    ----------
    angle_rad : float
        Rotation angle, rad.

    Returns
    -------
    tuple of 3 tuple of 3 float
        3x3 rotation matrix (rows), ``((c, 0, -s), (0, 1, 0), (s, 0, c))``.
    """
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    return ((c, 0.0, -s), (0.0, 1.0, 0.0), (s, 0.0, c))


def rot_z(angle_rad: float):
    """The notes' frame rotation about the third axis ``k`` (rotates the frame, not the vector).

    Parameters
    ----------
    angle_rad : float
        Rotation angle, rad.

    Returns
    -------
    tuple of 3 tuple of 3 float
        3x3 rotation matrix (rows), ``((c, s, 0), (-s, c, 0), (0, 0, 1))``.
    """
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    return ((c, s, 0.0), (-s, c, 0.0), (0.0, 0.0, 1.0))


def mat_mul(a, b):
    """Product ``a b`` of two 3x3 matrices given as nested tuples.

    Parameters
    ----------
    a, b : sequence of 3 sequence of 3 float
        Matrices, row-major.

    Returns
    -------
    tuple of 3 tuple of 3 float
        The product, row-major.
    """
    return tuple(tuple(sum(a[i][k] * b[k][j] for k in range(3)) for j in range(3)) for i in range(3))


def mat_t(a):
    """Transpose of a 3x3 matrix given as nested tuples.

    Parameters
    ----------
    a : sequence of 3 sequence of 3 float
        Matrix, row-major.

    Returns
    -------
    tuple of 3 tuple of 3 float
        ``a`` transposed.
    """
    return tuple(tuple(a[j][i] for j in range(3)) for i in range(3))


def mat_vec(a, v):
    """Matrix-vector product ``a v`` for a 3x3 matrix and a 3-vector.

    Parameters
    ----------
    a : sequence of 3 sequence of 3 float
        Matrix, row-major.
    v : sequence of 3 float
        Vector (any unit; the result has the same unit).

    Returns
    -------
    tuple of 3 float
        ``a v``.
    """
    return (a[0][0] * v[0] + a[0][1] * v[1] + a[0][2] * v[2],
            a[1][0] * v[0] + a[1][1] * v[1] + a[1][2] * v[2],
            a[2][0] * v[0] + a[2][1] * v[1] + a[2][2] * v[2])


def rot_v_to_b(phi: float, theta: float, psi: float):
    """The notes' ``R_v^b(phi, theta, psi) = R_x(phi) R_y(theta) R_z(psi)``, in closed form.

    Maps a vector's vehicle-frame (NED) coordinates to body (FRD) coordinates, ZYX Euler angles.

    Parameters
    ----------
    phi : float
        Roll angle, rad.
    theta : float
        Pitch angle, rad.
    psi : float
        Yaw angle (heading from north, clockwise seen from above), rad.

    Returns
    -------
    tuple of 3 tuple of 3 float
        3x3 rotation matrix NED -> FRD, row-major.
    """
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    cp, sp = math.cos(psi), math.sin(psi)
    return ((ct * cp, ct * sp, -st),
            (sf * st * cp - cf * sp, sf * st * sp + cf * cp, sf * ct),
            (cf * st * cp + sf * sp, cf * st * sp - sf * cp, cf * ct))


def rot_b_to_v(phi: float, theta: float, psi: float):
    """``R_b^v = (R_v^b)^T``: body velocities to NED position rates (the notes' kinematics).

    Equals ``quat_to_dcm(euler_to_quat(phi, theta, psi))``.

    Parameters
    ----------
    phi : float
        Roll angle, rad.
    theta : float
        Pitch angle, rad.
    psi : float
        Yaw angle (heading from north, clockwise seen from above), rad.

    Returns
    -------
    tuple of 3 tuple of 3 float
        3x3 rotation matrix FRD -> NED, row-major.
    """
    return mat_t(rot_v_to_b(phi, theta, psi))


def body_rates_from_euler_rates(phi: float, theta: float, dphi: float, dtheta: float, dpsi: float):
    """Body rates from Euler-angle rates (the notes' kinematics, ZYX).

    ``[p, q, r] = [[1, 0, -s_theta], [0, c_phi, s_phi c_theta], [0, -s_phi, c_phi c_theta]] [dphi, dtheta, dpsi]``.

    Parameters
    ----------
    phi : float
        Roll angle, rad.
    theta : float
        Pitch angle, rad.
    dphi, dtheta, dpsi : float
        Roll, pitch and yaw angle rates, rad/s.

    Returns
    -------
    tuple of 3 float
        Body rates ``(p, q, r)`` about the FRD axes, rad/s.
    """
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    return (dphi - st * dpsi, cf * dtheta + sf * ct * dpsi, -sf * dtheta + cf * ct * dpsi)


def euler_rate_matrix(phi: float, theta: float):
    """The notes' inverse map ``W(phi, theta)``: ``[dphi, dtheta, dpsi] = W [p, q, r]``.

    Parameters
    ----------
    phi : float
        Roll angle, rad.
    theta : float
        Pitch angle, rad.

    Returns
    -------
    tuple of 3 tuple of 3 float
        3x3 matrix, row-major, from FRD body rates (rad/s) to ZYX Euler-angle rates (rad/s).

    Raises
    ------
    SingularityError
        At ``theta = +-pi/2`` (``|cos theta| < 1e-9``), where sec and tan are undefined: the Euler
        angles' gimbal lock.
    """
    ct = math.cos(theta)
    if abs(ct) < 1e-9:
        raise SingularityError(f"Euler-rate map singular at pitch {math.degrees(theta):.1f} deg")
    cf, sf, tt = math.cos(phi), math.sin(phi), math.tan(theta)
    return ((1.0, sf * tt, cf * tt), (0.0, cf, -sf), (0.0, sf / ct, cf / ct))


def euler_rates_from_body_rates(phi: float, theta: float, p: float, q: float, r: float):
    """Euler-angle rates from body rates: ``W(phi, theta) [p, q, r]`` (see :func:`euler_rate_matrix`).

    Parameters
    ----------
    phi : float
        Roll angle, rad.
    theta : float
        Pitch angle, rad.
    p, q, r : float
        Body rates about the FRD axes, rad/s.

    Returns
    -------
    tuple of 3 float
        ``(dphi, dtheta, dpsi)``, rad/s.

    Raises
    ------
    SingularityError
        At pitch +-90 degrees.
    """
    return mat_vec(euler_rate_matrix(phi, theta), (p, q, r))


# ----------------------------------------------------------------------------- quaternions
def quat_mul(a, b):
    """Hamilton product ``a * b`` of two quaternions.

    With this module's convention (``R(q)`` takes body to world), ``quat_mul(q_wb, q_bc)`` is the
    attitude of frame ``c`` in the world.

    Parameters
    ----------
    a, b : sequence of 4 float
        Quaternions ``(w, x, y, z)``.

    Returns
    -------
    tuple of 4 float
        ``a * b``, ``(w, x, y, z)`` (not renormalised).
    """
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw)


def quat_conj(q):
    """Conjugate ``(w, -x, -y, -z)``; the inverse rotation for a unit quaternion.

    Parameters
    ----------
    q : sequence of 4 float
        Quaternion ``(w, x, y, z)``.

    Returns
    -------
    tuple of 4 float
        The conjugate, ``(w, x, y, z)``.
    """
    return (q[0], -q[1], -q[2], -q[3])


def quat_normalize(q):
    """Scale a quaternion to unit norm.

    Parameters
    ----------
    q : sequence of 4 float
        Quaternion ``(w, x, y, z)``, any non-zero finite norm.

    Returns
    -------
    tuple of 4 float
        ``q / |q|``.

    Raises
    ------
    ValueError
        If the norm is zero or not finite.
    """
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    if not n > 0.0 or not math.isfinite(n):
        raise ValueError(f"cannot normalise quaternion {q}")
    return (q[0] / n, q[1] / n, q[2] / n, q[3] / n)


def quat_rotate(q, v):
    """``R(q) v``: a body FRD vector into NED.

    Uses ``v + w t + q_vec x t`` with ``t = 2 q_vec x v`` (no matrix is formed).

    Parameters
    ----------
    q : sequence of 4 float
        Attitude ``(w, x, y, z)``, unit norm, body FRD -> NED.
    v : sequence of 3 float
        Vector in body FRD coordinates (any unit).

    Returns
    -------
    tuple of 3 float
        The same vector in NED coordinates, same unit.
    """
    w, x, y, z = q
    vx, vy, vz = v
    # t = 2 * cross(q_vec, v)
    tx = 2.0 * (y * vz - z * vy)
    ty = 2.0 * (z * vx - x * vz)
    tz = 2.0 * (x * vy - y * vx)
    return (vx + w * tx + (y * tz - z * ty),
            vy + w * ty + (z * tx - x * tz),
            vz + w * tz + (x * ty - y * tx))


def quat_rotate_inv(q, v):
    """``R(q)^T v``: a NED vector into body FRD.

    Parameters
    ----------
    q : sequence of 4 float
        Attitude ``(w, x, y, z)``, unit norm, body FRD -> NED.
    v : sequence of 3 float
        Vector in NED coordinates (any unit).

    Returns
    -------
    tuple of 3 float
        The same vector in body FRD coordinates, same unit.
    """
    return quat_rotate((q[0], -q[1], -q[2], -q[3]), v)


def quat_to_dcm(q):
    """Rotation matrix ``R(q)`` of a unit quaternion (``v_ned = R v_frd``).

    Parameters
    ----------
    q : sequence of 4 float
        Attitude ``(w, x, y, z)``, unit norm.

    Returns
    -------
    tuple of 3 tuple of 3 float
        3x3 direction-cosine matrix FRD -> NED, row-major.
    """
    w, x, y, z = q
    return ((1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)),
            (2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)),
            (2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)))


def euler_to_quat(phi: float, theta: float, psi: float):
    """Quaternion of ZYX Euler angles (yaw, then pitch, then roll).

    Parameters
    ----------
    phi : float
        Roll angle, rad.
    theta : float
        Pitch angle, rad.
    psi : float
        Yaw angle, rad.

    Returns
    -------
    tuple of 4 float
        Attitude ``(w, x, y, z)``, body FRD -> NED, unit norm.
    """
    cf, sf = math.cos(phi / 2), math.sin(phi / 2)
    ct, st = math.cos(theta / 2), math.sin(theta / 2)
    cp, sp = math.cos(psi / 2), math.sin(psi / 2)
    return (cf * ct * cp + sf * st * sp,
            sf * ct * cp - cf * st * sp,
            cf * st * cp + sf * ct * sp,
            cf * ct * sp - sf * st * cp)


def quat_to_euler(q):
    """ZYX Euler angles of a quaternion.

    Parameters
    ----------
    q : sequence of 4 float
        Attitude ``(w, x, y, z)``, unit norm, body FRD -> NED.

    Returns
    -------
    roll, pitch, yaw : float
        rad; pitch in ``[-pi/2, pi/2]`` (the ``asin`` argument is clamped), roll and yaw in
        ``(-pi, pi]``.
    """
    w, x, y, z = q
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    s = 2 * (w * y - z * x)
    pitch = math.asin(max(-1.0, min(1.0, s)))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return roll, pitch, yaw


def quat_yaw(q) -> float:
    """Yaw (heading) of a quaternion, the ZYX Euler ``psi``.

    Parameters
    ----------
    q : sequence of 4 float
        Attitude ``(w, x, y, z)``, unit norm, body FRD -> NED.

    Returns
    -------
    float
        Yaw, rad, in ``(-pi, pi]``, clockwise from north seen from above.
    """
    w, x, y, z = q
    return math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def quat_from_axis_angle(axis, angle_rad: float):
    """Quaternion of a rotation by an angle about an axis.

    Parameters
    ----------
    axis : sequence of 3 float
        Rotation axis (any frame; normalised here, need not be unit).
    angle_rad : float
        Rotation angle, rad, right-handed about ``axis``.

    Returns
    -------
    tuple of 4 float
        ``(w, x, y, z)``; the identity if ``|axis| < 1e-12``.
    """
    n = math.sqrt(axis[0] ** 2 + axis[1] ** 2 + axis[2] ** 2)
    if n < 1e-12:
        return (1.0, 0.0, 0.0, 0.0)
    s = math.sin(angle_rad / 2) / n
    return (math.cos(angle_rad / 2), axis[0] * s, axis[1] * s, axis[2] * s)


def quat_from_two_vectors(u, v):
    """Shortest rotation taking unit vector ``u`` onto unit vector ``v``.

    Parameters
    ----------
    u, v : sequence of 3 float
        Unit vectors in the same frame.

    Returns
    -------
    tuple of 4 float
        Unit quaternion ``(w, x, y, z)`` with ``quat_rotate(q, u) == v``; for opposite vectors
        (``u . v < -0.999999``) a half turn about an axis orthogonal to ``u``.
    """
    d = u[0] * v[0] + u[1] * v[1] + u[2] * v[2]
    cx = u[1] * v[2] - u[2] * v[1]
    cy = u[2] * v[0] - u[0] * v[2]
    cz = u[0] * v[1] - u[1] * v[0]
    if d < -0.999999:
        # opposite: rotate pi about any axis orthogonal to u
        ax = (0.0, -u[2], u[1]) if abs(u[0]) < 0.9 else (-u[2], 0.0, u[0])
        return quat_from_axis_angle(ax, math.pi)
    q = (1.0 + d, cx, cy, cz)
    return quat_normalize(q)


def wrap_pi(a: float) -> float:
    """Wrap an angle into ``[-pi, pi)``.

    Parameters
    ----------
    a : float
        Angle, rad.

    Returns
    -------
    float
        The same angle modulo 2 pi, rad, in ``[-pi, pi)``.
    """
    return (a + math.pi) % (2 * math.pi) - math.pi


# ----------------------------------------------------------------------------- geodetic <-> NED
def lla_to_ned(lat_deg: float, lon_deg: float, alt_m: float,
               lat0_deg: float, lon0_deg: float, alt0_m: float):
    """Geodetic point to local NED about a reference point (WGS-84 tangent plane, curvature radii).

    Exact at the origin, errors below 1 cm within ~1 km: what a SITL flying near home needs.
    Inverse of :func:`ned_to_lla`.

    Parameters
    ----------
    lat_deg, lon_deg : float
        Point latitude and longitude, WGS-84, deg.
    alt_m : float
        Point altitude, m (same datum as ``alt0_m``, e.g. AMSL).
    lat0_deg, lon0_deg : float
        Reference (local origin) latitude and longitude, WGS-84, deg.
    alt0_m : float
        Reference altitude, m.

    Returns
    -------
    north_m, east_m, down_m : float
        Position relative to the reference, local NED, m.
    """
    lat0 = math.radians(lat0_deg)
    s = math.sin(lat0)
    rn = WGS84_A_M / math.sqrt(1 - WGS84_E2 * s * s)          # prime vertical radius
    rm = rn * (1 - WGS84_E2) / (1 - WGS84_E2 * s * s)          # meridian radius
    north = math.radians(lat_deg - lat0_deg) * rm
    east = math.radians(lon_deg - lon0_deg) * rn * math.cos(lat0)
    return north, east, -(alt_m - alt0_m)


def ned_to_lla(north_m: float, east_m: float, down_m: float,
               lat0_deg: float, lon0_deg: float, alt0_m: float):
    """Local NED about a reference point to geodetic (inverse of :func:`lla_to_ned`).

    Parameters
    ----------
    north_m, east_m, down_m : float
        Position relative to the reference, local NED, m.
    lat0_deg, lon0_deg : float
        Reference (local origin) latitude and longitude, WGS-84, deg.
    alt0_m : float
        Reference altitude, m.

    Returns
    -------
    lat_deg, lon_deg, alt_m : float
        Latitude and longitude (deg) and altitude (m, the reference's datum).
    """
    lat0 = math.radians(lat0_deg)
    s = math.sin(lat0)
    rn = WGS84_A_M / math.sqrt(1 - WGS84_E2 * s * s)
    rm = rn * (1 - WGS84_E2) / (1 - WGS84_E2 * s * s)
    lat = lat0_deg + math.degrees(north_m / rm)
    lon = lon0_deg + math.degrees(east_m / (rn * math.cos(lat0)))
    return lat, lon, alt0_m - down_m


def enu_to_ned(e: float, n: float, u: float):
    """Swap a vector from ENU (east, north, up) to NED (north, east, down) coordinates.

    Parameters
    ----------
    e, n, u : float
        East, north, up components (any unit).

    Returns
    -------
    tuple of 3 float
        ``(north, east, down)``, same unit.
    """
    return n, e, -u


def ned_to_enu(n: float, e: float, d: float):
    """Swap a vector from NED (north, east, down) to ENU (east, north, up) coordinates.

    Parameters
    ----------
    n, e, d : float
        North, east, down components (any unit).

    Returns
    -------
    tuple of 3 float
        ``(east, north, up)``, same unit.
    """
    return e, n, -d


def pressure_from_alt(alt_amsl_m: float) -> float:
    """ISA barometric formula (troposphere): static pressure at an altitude.

    ``p = 101325 (1 - 2.25577e-5 h)^5.25588``; inverse of :func:`alt_from_pressure`.

    Parameters
    ----------
    alt_amsl_m : float
        Altitude above mean sea level, m.

    Returns
    -------
    float
        Static pressure, Pa.
    """
    return 101325.0 * (1.0 - 2.25577e-5 * alt_amsl_m) ** 5.25588


def alt_from_pressure(pressure_pa: float) -> float:
    """Altitude of a static pressure in the ISA troposphere (inverse of :func:`pressure_from_alt`).

    Parameters
    ----------
    pressure_pa : float
        Static pressure, Pa.

    Returns
    -------
    float
        Altitude above mean sea level, m.
    """
    return (1.0 - (pressure_pa / 101325.0) ** (1.0 / 5.25588)) / 2.25577e-5
