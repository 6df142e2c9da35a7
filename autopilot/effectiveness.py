"""Control-allocation geometry: PX4's effectiveness matrix, pseudo-inverse normalisation and CA_* parameters.

Effectiveness (PX4 ``ActuatorEffectivenessRotors::computeEffectivenessMatrix``) per unit of normalised rotor
command ``u_i``: rotor i at FRD position ``p_i`` with unit thrust axis ``a_i`` (``(0, 0, -1)`` = up) and
thrust coefficient ``CT_i`` (our ``thrust_max_n``, N at command 1) gives the force ``CT_i a_i`` and the moment
``CT_i (p_i x a_i) - CT_i KM_i a_i`` (``KM_i = spin_i k_m``: KM > 0 is a counter-clockwise rotor, positive FRD
yaw).  For an upward rotor that is ``(-y_i CT_i, x_i CT_i, spin_i k_m CT_i)``.

Normalisation (PX4 ``ControlAllocationPseudoInverse::updateControlAllocationMatrixScale`` and
``normalizeControlAllocationMatrix``, multicopter): roll and pitch share one scale ``sqrt(max(|col_roll|^2,
|col_pitch|^2) / (n/2))`` (a hexa-X: unit roll moves the mid rotors by +-1 and the diagonal ones by +-0.5,
unit pitch the diagonal ones by +-0.866), yaw is scaled by its largest entry, and thrust by the mean norm of
the rotors' thrust entries, so thrust 1 = all rotors at 1; entries below 1e-3 are set to 0.

Parameters (PX4 ``control_allocator/module.yaml``): ``CA_AIRFRAME``, ``CA_ROTOR_COUNT`` and
``CA_ROTORn_PX/PY/PZ/AX/AY/AZ/CT/KM`` are set from the airframe file at boot (as PX4's airframe script does
with ``param set-default``; :func:`rotor_params`) and, as in PX4, changing them rebuilds the effectiveness and
the allocation (:func:`geometry_from_params`): they describe the vehicle to the controller, they do not change
the vehicle (a wrong geometry flies badly, as on PX4).  Units: positions m, axes unit-less (direction only),
CT = thrust at full command in N (PX4's default 6.5 is a generic value; uniform CT cancels in the normalisation),
KM = yaw moment per newton of thrust in m.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from autopilot.messages import AirframeGeometry, RotorGeometry
from autopilot.params import INT32, ParamDef

#: PX4's ``max_num_mc_motors``: CA_ROTOR0..CA_ROTOR11.
MAX_ROTORS = 12

_ROTOR_FIELDS = (  # suffix, default, min, max, unit, description (PX4 module.yaml)
    ("PX", 0.0, -100.0, 100.0, "m", "Position of rotor {i} along X body axis relative to center of gravity"),
    ("PY", 0.0, -100.0, 100.0, "m", "Position of rotor {i} along Y body axis relative to center of gravity"),
    ("PZ", 0.0, -100.0, 100.0, "m", "Position of rotor {i} along Z body axis relative to center of gravity"),
    ("AX", 0.0, -100.0, 100.0, "", "Axis of rotor {i} thrust vector, X body axis component (direction only)"),
    ("AY", 0.0, -100.0, 100.0, "", "Axis of rotor {i} thrust vector, Y body axis component (direction only)"),
    ("AZ", -1.0, -100.0, 100.0, "", "Axis of rotor {i} thrust vector, Z body axis component (direction only)"),
    ("CT", 6.5, 0.0, 100.0, "", "Thrust coefficient of rotor {i}: thrust at full command, N (Thrust = CT u^2)"),
    ("KM", 0.05, -1.0, 1.0, "", "Moment coefficient of rotor {i} (Torque = KM Thrust; > 0 CCW, < 0 CW)"),
)

PARAMS = (
    ParamDef("CA_AIRFRAME", 0, 0, 0, "", "Airframe selection (0 Multirotor; the other PX4 airframe types "
             "(fixed wing, VTOL, rover, ...) have no physics here, so only 0 is accepted)", INT32,
             ((0, "Multirotor"),)),
    ParamDef("CA_ROTOR_COUNT", 0, 0, MAX_ROTORS, "", "Total number of rotors (set from the airframe at boot)", INT32,
             tuple((k, str(k)) for k in range(MAX_ROTORS + 1))),
) + tuple(ParamDef(f"CA_ROTOR{i}_{sfx}", d, lo, hi, unit, text.format(i=i))
          for i in range(MAX_ROTORS) for sfx, d, lo, hi, unit, text in _ROTOR_FIELDS)


def rotor_params(geom: AirframeGeometry) -> dict[str, float]:
    """The CA_* parameter values that describe ``geom`` (what PX4's airframe script sets with ``param set-default``).

    Parameters
    ----------
    geom : AirframeGeometry
        Rotor positions (body FRD, m), axes, spins, moment coefficients (m) and maximum thrusts (N).

    Returns
    -------
    dict of str to float
        ``CA_AIRFRAME``, ``CA_ROTOR_COUNT`` and ``CA_ROTORn_PX/PY/PZ/AX/AY/AZ/CT/KM`` for each rotor:
        position m, axis (unit vector), CT = thrust at full command (N), KM = spin * k_m (m, > 0 CCW).
    """
    out: dict[str, float] = {"CA_AIRFRAME": 0, "CA_ROTOR_COUNT": len(geom.rotors)}
    for i, r in enumerate(geom.rotors[:MAX_ROTORS]):
        vals = (r.x_m, r.y_m, r.z_m, *r.axis, r.thrust_max_n, r.spin * r.k_m_m)
        for (sfx, *_), v in zip(_ROTOR_FIELDS, vals):
            out[f"CA_ROTOR{i}_{sfx}"] = float(v)
    return out


def geometry_from_params(params, base: AirframeGeometry) -> AirframeGeometry:
    """The geometry the CA_* parameters describe (PX4 ``ActuatorEffectivenessRotors::updateParams``).

    Parameters
    ----------
    params : ParamStore or mapping of str to float
        Holds ``CA_ROTOR_COUNT`` and ``CA_ROTORn_*``.
    base : AirframeGeometry
        The airframe (name, MAV_TYPE, mass, inertia, number of motor outputs).

    Returns
    -------
    AirframeGeometry
        One rotor per motor output of ``base``: rotors ``0..CA_ROTOR_COUNT-1`` from the parameters, outputs at
        or beyond ``CA_ROTOR_COUNT`` with no thrust (CT 0: PX4 leaves them out of the allocation, they get 0).
    """
    count = int(params["CA_ROTOR_COUNT"])
    rotors = []
    for i in range(len(base.rotors)):
        if i >= min(count, MAX_ROTORS):
            rotors.append(replace(base.rotors[i], thrust_max_n=0.0))
            continue
        g = {sfx: float(params[f"CA_ROTOR{i}_{sfx}"]) for sfx, *_ in _ROTOR_FIELDS}
        km = g["KM"]
        rotors.append(RotorGeometry(g["PX"], g["PY"], 1 if km >= 0.0 else -1, abs(km), g["CT"], g["PZ"],
                                    (g["AX"], g["AY"], g["AZ"])))
    return replace(base, rotors=tuple(rotors))


def effectiveness_6dof(geom: AirframeGeometry) -> np.ndarray:
    """6 x n effectiveness per unit rotor command (PX4 ``computeEffectivenessMatrix``), body FRD.

    Parameters
    ----------
    geom : AirframeGeometry
        Rotor positions (m), thrust axes, spins, moment coefficients (m) and maximum thrusts (N).

    Returns
    -------
    numpy.ndarray, shape (6, n)
        Rows roll, pitch, yaw torque (N m) and force x, y, z (N, FRD: an upward rotor has a negative z entry);
        a rotor with no thrust or a zero axis has a zero column.
    """
    cols = []
    for r in geom.rotors:
        ax = np.array(r.axis, dtype=float)
        norm = float(np.linalg.norm(ax))
        ct = r.thrust_max_n
        if norm <= 1e-7 or abs(ct) < 1e-7:
            cols.append(np.zeros(6))
            continue
        ax = ax / norm
        km = r.spin * r.k_m_m
        moment = ct * np.cross((r.x_m, r.y_m, r.z_m), ax) - ct * km * ax
        cols.append(np.concatenate([moment, ct * ax]))
    return np.array(cols, dtype=float).T


def effectiveness(geom: AirframeGeometry) -> np.ndarray:
    """4 x n effectiveness matrix per unit normalised rotor command (N m, N m, N m, N).

    Column i is, for an upward rotor, ``(-y_i T_max,i, x_i T_max,i, spin_i k_m,i T_max,i, T_max,i)`` (PX4
    ``ActuatorEffectivenessRotors``): roll, pitch and yaw torque about the body FRD axes and thrust
    along -z (up), for rotor i at command 1.  Tilted axes are taken into account (:func:`effectiveness_6dof`).

    Parameters
    ----------
    geom : AirframeGeometry
        Rotor positions (body FRD, m), spins, moment coefficients (m) and maximum thrusts (N).

    Returns
    -------
    numpy.ndarray, shape (4, n)
        Rows roll/pitch/yaw torque (N m) and collective thrust up (N); n = number of rotors.
    """
    b6 = effectiveness_6dof(geom)
    return np.vstack([b6[:3], -b6[5:6]])


def moment_matrix(geom: AirframeGeometry) -> np.ndarray:
    """The notes' 3 x n matrix ``M`` in ``m_b = M T``: body moments per newton of each rotor's thrust (FRD).

    Parameters
    ----------
    geom : AirframeGeometry
        Rotor positions (body FRD, m), spins and moment coefficients (m).

    Returns
    -------
    numpy.ndarray, shape (3, n)
        Column i is ``(-y_i, x_i, spin_i k_m,i)``, N m per N of rotor i's thrust.
    """
    return np.array([(-r.y_m, r.x_m, r.spin * r.k_m_m) for r in geom.rotors], dtype=float).T


def allocation_pinv(b6: np.ndarray) -> np.ndarray:
    """PX4's pseudo-inverse of the effectiveness, after ControlAllocator zeroes the rows it cannot use.

    Parameters
    ----------
    b6 : numpy.ndarray, shape (6, n)
        Effectiveness (:func:`effectiveness_6dof`); a row whose entries are all below 0.05 in magnitude
        (the Fx and Fy rows of a planar multirotor) is zeroed first, as PX4's ControlAllocator does.

    Returns
    -------
    numpy.ndarray, shape (n, 6)
        The un-normalised allocation matrix ``geninv(B)``.
    """
    b = np.array(b6, dtype=float)
    b[np.all(np.abs(b) < 0.05, axis=1)] = 0.0
    return np.linalg.pinv(b)


def allocation_scale(pinv6: np.ndarray, num_actuators: int) -> np.ndarray:
    """PX4 ``updateControlAllocationMatrixScale`` (multicopter: roll/pitch/yaw normalised).

    Parameters
    ----------
    pinv6 : numpy.ndarray, shape (n, 6)
        Un-normalised allocation (:func:`allocation_pinv`).
    num_actuators : int
        Number of configured rotors (PX4's ``_num_actuators``; a failed motor keeps its slot).

    Returns
    -------
    numpy.ndarray, shape (6,)
        Divisors of the columns: roll and pitch ``sqrt(max(|col0|^2, |col1|^2) / (n/2))``, yaw the largest
        entry of its column, the three thrust columns the mean norm of the rotors' nonzero thrust rows.
        PX4 keeps this scale when only a motor's activation changes (motor failure).
    """
    s = np.ones(6)
    rp = math.sqrt(max(float(pinv6[:, 0] @ pinv6[:, 0]), float(pinv6[:, 1] @ pinv6[:, 1])) / (num_actuators / 2.0))
    s[0] = s[1] = rp
    s[2] = float(np.max(pinv6[:, 2]))
    norms = np.linalg.norm(pinv6[:, 3:6], axis=1)
    nz = norms > 1.1920929e-07
    if np.any(nz):
        s[3:6] = float(np.sum(norms)) / int(np.count_nonzero(nz))
    return s


def normalized_mix(pinv6: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """PX4 ``normalizeControlAllocationMatrix``, reduced to the multicopter's four axes.

    Parameters
    ----------
    pinv6 : numpy.ndarray, shape (n, 6)
        Un-normalised allocation (:func:`allocation_pinv`).
    scale : numpy.ndarray, shape (6,)
        Column divisors (:func:`allocation_scale`); a divisor not above FLT_EPSILON leaves its column as is.

    Returns
    -------
    numpy.ndarray, shape (n, 4)
        Columns roll, pitch, yaw and collective thrust up (the negated Fz column), entries below 1e-3 zeroed.
    """
    mix = np.array(pinv6, dtype=float)
    eps = 1.1920929e-07
    if scale[0] > eps:
        mix[:, 0] /= scale[0]
        mix[:, 1] /= scale[1]
    if scale[2] > eps:
        mix[:, 2] /= scale[2]
    if scale[3] > eps:
        mix[:, 3:6] /= scale[3:6]
    mix[np.abs(mix) < 1e-3] = 0.0
    return np.column_stack([mix[:, 0], mix[:, 1], mix[:, 2], -mix[:, 5]])
