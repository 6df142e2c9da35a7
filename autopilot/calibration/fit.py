"""The numerical part of calibration: PX4's six-side accelerometer solution and a hard-iron sphere fit.

Pure functions of the collected samples (no state).
"""
from __future__ import annotations

import numpy as np

from autopilot.frames import mat_mul, mat_t, mat_vec


def mat_inv3(a) -> tuple | None:
    """Inverse of a 3x3 matrix (adjugate / determinant), None when singular.

    Parameters
    ----------
    a : sequence of 3 sequence of 3 float
        Row-major matrix.

    Returns
    -------
    tuple of 3 tuple of 3 float or None
    """
    det = (a[0][0] * (a[1][1] * a[2][2] - a[1][2] * a[2][1]) - a[0][1] * (a[1][0] * a[2][2] - a[1][2] * a[2][0])
           + a[0][2] * (a[1][0] * a[2][1] - a[1][1] * a[2][0]))
    if det == 0.0 or det != det:
        return None
    return (((a[1][1] * a[2][2] - a[1][2] * a[2][1]) / det, (a[0][2] * a[2][1] - a[0][1] * a[2][2]) / det,
             (a[0][1] * a[1][2] - a[0][2] * a[1][1]) / det),
            ((a[1][2] * a[2][0] - a[1][0] * a[2][2]) / det, (a[0][0] * a[2][2] - a[0][2] * a[2][0]) / det,
             (a[0][2] * a[1][0] - a[0][0] * a[1][2]) / det),
            ((a[1][0] * a[2][1] - a[1][1] * a[2][0]) / det, (a[0][1] * a[2][0] - a[0][0] * a[2][1]) / det,
             (a[0][0] * a[1][1] - a[0][1] * a[1][0]) / det))


def accel_calibration_values(accel_ref, g_m_s2: float, board_rot) -> tuple | None:
    """PX4's ``calculate_calibration_values`` then the rotation back to the sensor frame.

    Parameters
    ----------
    accel_ref : sequence of 6 sequence of 3 float
        Mean specific force on each side, indexed by :class:`~autopilot.calibration.types.Side`
        (back, front, left, right, up, down), body FRD (raw samples rotated by ``board_rot``), m/s^2.
    g_m_s2 : float
        Gravity, m/s^2.
    board_rot : sequence of 3 sequence of 3 float
        Board rotation sensor -> body in use while measuring.

    Returns
    -------
    tuple or None
        ``(offset, scale)``: offset, sensor frame, m/s^2, and the diagonal scale factors (3 float each),
        for ``corrected = R_board ((raw - offset) * scale)``; None if the sides are degenerate.
    """
    off = [(accel_ref[2 * i][i] + accel_ref[2 * i + 1][i]) / 2 for i in range(3)]
    mat_a = [[accel_ref[2 * i][j] - off[j] for j in range(3)] for i in range(3)]
    inv = mat_inv3(mat_a)
    if inv is None:
        return None
    accel_t = tuple(tuple(v * g_m_s2 for v in row) for row in inv)
    rt = mat_t(board_rot)
    off_s = mat_vec(rt, off)
    t_s = mat_mul(mat_mul(rt, accel_t), board_rot)
    return tuple(off_s), (t_s[0][0], t_s[1][1], t_s[2][2])


def sphere_fit(points) -> tuple:
    """Least-squares sphere through 3-D points (algebraic fit: ``|p|^2 = 2 p.c + r^2 - |c|^2``).

    Parameters
    ----------
    points : sequence of sequence of 3 float
        Samples (e.g. magnetometer, gauss); at least 4 not coplanar.

    Returns
    -------
    tuple
        ``(centre, radius)``: centre (3 float) and radius, in the points' unit.
    """
    p = np.asarray(points, dtype=float)
    a = np.column_stack((2.0 * p, np.ones(len(p))))
    b = (p * p).sum(axis=1)
    sol, *_ = np.linalg.lstsq(a, b, rcond=None)
    c = sol[:3]
    r2 = sol[3] + float(c @ c)
    return (float(c[0]), float(c[1]), float(c[2])), float(np.sqrt(max(r2, 0.0)))


__all__ = ["mat_inv3", "accel_calibration_values", "sphere_fit"]
