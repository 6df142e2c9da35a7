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
    """The notes' frame rotation about i: R_0^1 (rotates the frame, not the vector)."""
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    return ((1.0, 0.0, 0.0), (0.0, c, s), (0.0, -s, c))


def rot_y(angle_rad: float):
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    return ((c, 0.0, -s), (0.0, 1.0, 0.0), (s, 0.0, c))


def rot_z(angle_rad: float):
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    return ((c, s, 0.0), (-s, c, 0.0), (0.0, 0.0, 1.0))


def mat_mul(a, b):
    return tuple(tuple(sum(a[i][k] * b[k][j] for k in range(3)) for j in range(3)) for i in range(3))


def mat_t(a):
    return tuple(tuple(a[j][i] for j in range(3)) for i in range(3))


def mat_vec(a, v):
    return (a[0][0] * v[0] + a[0][1] * v[1] + a[0][2] * v[2],
            a[1][0] * v[0] + a[1][1] * v[1] + a[1][2] * v[2],
            a[2][0] * v[0] + a[2][1] * v[1] + a[2][2] * v[2])


def rot_v_to_b(phi: float, theta: float, psi: float):
    """The notes' R_v^b(phi, theta, psi) = R_x(phi) R_y(theta) R_z(psi), in closed form."""
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    cp, sp = math.cos(psi), math.sin(psi)
    return ((ct * cp, ct * sp, -st),
            (sf * st * cp - cf * sp, sf * st * sp + cf * cp, sf * ct),
            (cf * st * cp + sf * sp, cf * st * sp - sf * cp, cf * ct))


def rot_b_to_v(phi: float, theta: float, psi: float):
    """R_b^v = (R_v^b)^T: body velocities to NED position rates (the notes' kinematics)."""
    return mat_t(rot_v_to_b(phi, theta, psi))


def body_rates_from_euler_rates(phi: float, theta: float, dphi: float, dtheta: float, dpsi: float):
    """[p, q, r] = [[1, 0, -s_theta], [0, c_phi, s_phi c_theta], [0, -s_phi, c_phi c_theta]] [dphi, dtheta, dpsi]."""
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    return (dphi - st * dpsi, cf * dtheta + sf * ct * dpsi, -sf * dtheta + cf * ct * dpsi)


def euler_rate_matrix(phi: float, theta: float):
    """The notes' inverse map W(phi, theta): [dphi, dtheta, dpsi] = W [p, q, r].

    Raises SingularityError at theta = +-pi/2 (cos theta = 0), where sec and tan are undefined:
    the Euler angles' gimbal lock.
    """
    ct = math.cos(theta)
    if abs(ct) < 1e-9:
        raise SingularityError(f"Euler-rate map singular at pitch {math.degrees(theta):.1f} deg")
    cf, sf, tt = math.cos(phi), math.sin(phi), math.tan(theta)
    return ((1.0, sf * tt, cf * tt), (0.0, cf, -sf), (0.0, sf / ct, cf / ct))


def euler_rates_from_body_rates(phi: float, theta: float, p: float, q: float, r: float):
    return mat_vec(euler_rate_matrix(phi, theta), (p, q, r))


# ----------------------------------------------------------------------------- quaternions
def quat_mul(a, b):
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw)


def quat_conj(q):
    return (q[0], -q[1], -q[2], -q[3])


def quat_normalize(q):
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    if not n > 0.0 or not math.isfinite(n):
        raise ValueError(f"cannot normalise quaternion {q}")
    return (q[0] / n, q[1] / n, q[2] / n, q[3] / n)


def quat_rotate(q, v):
    """R(q) v: body FRD vector into NED."""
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
    """R(q)^T v: NED vector into body FRD."""
    return quat_rotate((q[0], -q[1], -q[2], -q[3]), v)


def quat_to_dcm(q):
    w, x, y, z = q
    return ((1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)),
            (2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)),
            (2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)))


def euler_to_quat(phi: float, theta: float, psi: float):
    cf, sf = math.cos(phi / 2), math.sin(phi / 2)
    ct, st = math.cos(theta / 2), math.sin(theta / 2)
    cp, sp = math.cos(psi / 2), math.sin(psi / 2)
    return (cf * ct * cp + sf * st * sp,
            sf * ct * cp - cf * st * sp,
            cf * st * cp + sf * ct * sp,
            cf * ct * sp - sf * st * cp)


def quat_to_euler(q):
    """(roll, pitch, yaw) in rad, ZYX; pitch clamped at +-pi/2."""
    w, x, y, z = q
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    s = 2 * (w * y - z * x)
    pitch = math.asin(max(-1.0, min(1.0, s)))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return roll, pitch, yaw


def quat_yaw(q) -> float:
    w, x, y, z = q
    return math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def quat_from_axis_angle(axis, angle_rad: float):
    n = math.sqrt(axis[0] ** 2 + axis[1] ** 2 + axis[2] ** 2)
    if n < 1e-12:
        return (1.0, 0.0, 0.0, 0.0)
    s = math.sin(angle_rad / 2) / n
    return (math.cos(angle_rad / 2), axis[0] * s, axis[1] * s, axis[2] * s)


def quat_from_two_vectors(u, v):
    """Shortest rotation taking unit vector u onto unit vector v."""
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
    return (a + math.pi) % (2 * math.pi) - math.pi


# ----------------------------------------------------------------------------- geodetic <-> NED
def lla_to_ned(lat_deg: float, lon_deg: float, alt_m: float,
               lat0_deg: float, lon0_deg: float, alt0_m: float):
    """Geodetic point to local NED about a reference point (WGS-84 tangent plane, curvature radii).

    Exact at the origin, errors below 1 cm within ~1 km: what a SITL flying near home needs.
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
    lat0 = math.radians(lat0_deg)
    s = math.sin(lat0)
    rn = WGS84_A_M / math.sqrt(1 - WGS84_E2 * s * s)
    rm = rn * (1 - WGS84_E2) / (1 - WGS84_E2 * s * s)
    lat = lat0_deg + math.degrees(north_m / rm)
    lon = lon0_deg + math.degrees(east_m / (rn * math.cos(lat0)))
    return lat, lon, alt0_m - down_m


def enu_to_ned(e: float, n: float, u: float):
    return n, e, -u


def ned_to_enu(n: float, e: float, d: float):
    return e, n, -d


def pressure_from_alt(alt_amsl_m: float) -> float:
    """ISA barometric formula (troposphere), Pa."""
    return 101325.0 * (1.0 - 2.25577e-5 * alt_amsl_m) ** 5.25588


def alt_from_pressure(pressure_pa: float) -> float:
    return (1.0 - (pressure_pa / 101325.0) ** (1.0 / 5.25588)) / 2.25577e-5
