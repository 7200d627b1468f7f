"""Rotation matrices, intrinsic Euler angles and their kinematics.

Every function is a vectorised numpy function: arrays in, arrays out, with any
number of leading batch dimensions ``...``. Angles are in radians, angular
velocities in rad/s, angular accelerations in rad/s^2 (or per unit of whatever
time the rates are given in).

Conventions
-----------
A *sequence* is a string of three upper-case axis letters from ``"XYZ"`` with
adjacent letters distinct. Two families exist:

* Tait-Bryan (all three letters distinct), e.g. ``"XYZ"``, ``"YXZ"``, ``"ZXY"``;
* proper Euler (first and last letters equal), e.g. ``"YXY"``, ``"ZYZ"``.

The rotations are *intrinsic* (about the axes of the moving frame), so that

    R = R_a1(theta1) @ R_a2(theta2) @ R_a3(theta3),

the same convention as upper-case sequences in
``scipy.spatial.transform.Rotation.from_euler``. ``R`` maps coordinates in the
rotated (moving) frame to coordinates in the fixed frame: its columns are the
moving frame's axes expressed in the fixed frame. Lower-case (extrinsic)
sequences are refused rather than silently reinterpreted.

References
----------
.. [1] Wu G, van der Helm FCT, Veeger HEJ, et al. ISB recommendation on
   definitions of joint coordinate systems of various joints for the reporting
   of human joint motion -- Part II: shoulder, elbow, wrist and hand.
   J Biomech 38(5):981-992, 2005.
.. [2] Shuster MD. A survey of attitude representations. J Astronaut Sci
   41(4):439-517, 1993.
.. [3] Diebel J. Representing attitude: Euler angles, unit quaternions, and
   rotation vectors. Technical report, Stanford University, 2006.
"""

from __future__ import annotations

import numpy as np

from shoulder.errors import GeometryError

__all__ = [
    "GIMBAL_LOCK_TOLERANCE",
    "ORTHONORMALITY_TOLERANCE",
    "SEQUENCES",
    "angular_acceleration",
    "angular_velocity",
    "euler_kinematics",
    "euler_to_matrix",
    "matrix_to_euler",
    "matrix_to_quaternion",
    "quaternion_to_matrix",
    "rotation_about",
    "skew",
    "unskew",
]

#: All twelve supported intrinsic sequences (six Tait-Bryan, six proper Euler).
SEQUENCES: tuple[str, ...] = (
    "XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX",
    "XYX", "XZX", "YXY", "YZY", "ZXZ", "ZYZ",
)

#: A matrix counts as a rotation if ``max|R^T R - I| <= tol`` and ``|det R - 1| <= tol``.
ORTHONORMALITY_TOLERANCE = 1e-6

#: Gimbal lock is declared when ``|cos theta2|`` (Tait-Bryan) or ``|sin theta2|``
#: (proper Euler), as computed from ``R``, is at most this. Forcing ``theta3 = 0``
#: there changes ``R`` by at most about twice this value, which keeps the round
#: trip ``R -> angles -> R`` within 1e-12 while catching every exactly locked
#: matrix (whose computed ``cos``/``sin`` is rounding noise, ~1e-16).
GIMBAL_LOCK_TOLERANCE = 1e-13

_AXIS_INDEX = {"X": 0, "Y": 1, "Z": 2}


# --------------------------------------------------------------------------- helpers


def _axis_index(axis: str) -> int:
    if not isinstance(axis, str) or axis.upper() not in _AXIS_INDEX:
        raise GeometryError(f"axis must be one of 'X', 'Y', 'Z', got {axis!r}")
    return _AXIS_INDEX[axis.upper()]


def _parse_sequence(sequence: str) -> tuple[int, int, int, bool]:
    """Return the axis indices (i, j, last) and whether the sequence is proper Euler."""
    if not isinstance(sequence, str) or len(sequence) != 3:
        raise GeometryError(
            f"sequence must be a string of three axis letters such as 'YXZ' or 'YXY', got {sequence!r}"
        )
    if sequence != sequence.upper() and set(sequence.upper()) <= set("XYZ"):
        raise GeometryError(
            f"sequence {sequence!r} is lower-case; only intrinsic sequences are supported and they "
            f"are written in upper case (use {sequence.upper()!r} for rotations about the moving axes)"
        )
    if not set(sequence) <= set("XYZ"):
        raise GeometryError(f"sequence {sequence!r} may contain only the letters X, Y and Z")
    if sequence[0] == sequence[1] or sequence[1] == sequence[2]:
        raise GeometryError(
            f"sequence {sequence!r} repeats an axis in adjacent positions; choose one of {', '.join(SEQUENCES)}"
        )
    i, j, last = (_AXIS_INDEX[c] for c in sequence)
    return i, j, last, i == last


def _first_index(mask: np.ndarray) -> tuple[int, ...]:
    """Batch index (a tuple) of the first True element of ``mask``."""
    return tuple(int(n) for n in np.argwhere(mask)[0])


def _batch_label(mask: np.ndarray) -> str:
    if mask.ndim == 0:
        return ""
    idx = _first_index(mask)
    return f" at batch index {idx}" + (f" (and {int(mask.sum()) - 1} more)" if mask.sum() > 1 else "")


def _validate_rotation(R: np.ndarray, *, name: str = "R") -> np.ndarray:
    R = np.asarray(R, dtype=float)
    if R.ndim < 2 or R.shape[-2:] != (3, 3):
        raise GeometryError(f"{name} must have shape (..., 3, 3), got {R.shape}")
    finite = np.isfinite(R).all(axis=(-2, -1))
    if not finite.all():
        raise GeometryError(f"{name} contains NaN or infinite entries{_batch_label(~finite)}")
    gram_err = np.abs(np.swapaxes(R, -1, -2) @ R - np.eye(3)).max(axis=(-2, -1))
    bad = gram_err > ORTHONORMALITY_TOLERANCE
    if bad.any():
        worst = float(gram_err[_first_index(bad)] if bad.ndim else gram_err)
        raise GeometryError(
            f"{name} is not orthonormal{_batch_label(bad)}: max |R^T R - I| = {worst:.3g} exceeds "
            f"{ORTHONORMALITY_TOLERANCE:g}; re-orthonormalise it (e.g. by SVD) before converting"
        )
    det = np.linalg.det(R)
    bad = np.abs(det - 1.0) > ORTHONORMALITY_TOLERANCE
    if bad.any():
        d = float(det[_first_index(bad)] if bad.ndim else det)
        raise GeometryError(
            f"{name} has determinant {d:.6g}{_batch_label(bad)} instead of +1: it is a reflection, "
            "not a rotation (check the handedness of the axes that built it)"
        )
    return R


# --------------------------------------------------------------------------- skew


def skew(v):
    """Skew-symmetric cross-product matrix of a vector.

    Parameters
    ----------
    v : array_like, shape (..., 3)
        Vectors.

    Returns
    -------
    S : ndarray, shape (..., 3, 3)
        ``S @ w == np.cross(v, w)`` for every ``w``.

    Raises
    ------
    GeometryError
        If the last dimension of ``v`` is not 3.

    References
    ----------
    .. [1] Shuster MD. A survey of attitude representations. J Astronaut Sci
       41(4):439-517, 1993.
    """
    v = np.asarray(v, dtype=float)
    if v.ndim < 1 or v.shape[-1] != 3:
        raise GeometryError(f"v must have shape (..., 3), got {v.shape}")
    S = np.zeros(v.shape[:-1] + (3, 3))
    x, y, z = v[..., 0], v[..., 1], v[..., 2]
    S[..., 0, 1], S[..., 0, 2] = -z, y
    S[..., 1, 0], S[..., 1, 2] = z, -x
    S[..., 2, 0], S[..., 2, 1] = -y, x
    return S


def unskew(S):
    """Vector of a (nearly) skew-symmetric matrix, the inverse of :func:`skew`.

    The skew-symmetric part ``(S - S^T) / 2`` is used, so a matrix that is skew
    only up to rounding (such as a finite-difference ``dR/dt @ R^T``) gives the
    best vector.

    Parameters
    ----------
    S : array_like, shape (..., 3, 3)
        Matrices.

    Returns
    -------
    v : ndarray, shape (..., 3)
        ``v`` such that ``skew(v) == (S - S^T) / 2``.

    Raises
    ------
    GeometryError
        If ``S`` does not have shape (..., 3, 3).

    References
    ----------
    .. [1] Shuster MD. A survey of attitude representations. J Astronaut Sci
       41(4):439-517, 1993.
    """
    S = np.asarray(S, dtype=float)
    if S.ndim < 2 or S.shape[-2:] != (3, 3):
        raise GeometryError(f"S must have shape (..., 3, 3), got {S.shape}")
    return 0.5 * np.stack(
        [S[..., 2, 1] - S[..., 1, 2], S[..., 0, 2] - S[..., 2, 0], S[..., 1, 0] - S[..., 0, 1]],
        axis=-1,
    )


# --------------------------------------------------------------------------- matrices


def _rotation_index(n: int, angle: np.ndarray) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    p, q = (n + 1) % 3, (n + 2) % 3
    R = np.zeros(np.shape(angle) + (3, 3))
    R[..., n, n] = 1.0
    R[..., p, p] = c
    R[..., q, q] = c
    R[..., p, q] = -s
    R[..., q, p] = s
    return R


def rotation_about(axis, angle):
    """Elementary rotation matrix about a coordinate axis.

    Parameters
    ----------
    axis : {"X", "Y", "Z"}
        Axis letter (lower case is accepted too).
    angle : array_like, shape (...)
        Rotation angle in radians, right-hand rule about the axis.

    Returns
    -------
    R : ndarray, shape (..., 3, 3)
        For ``"Z"``: ``[[c, -s, 0], [s, c, 0], [0, 0, 1]]``.

    Raises
    ------
    GeometryError
        If ``axis`` is not one of the three letters.

    References
    ----------
    .. [1] Diebel J. Representing attitude: Euler angles, unit quaternions, and
       rotation vectors. Technical report, Stanford University, 2006.
    """
    return _rotation_index(_axis_index(axis), np.asarray(angle, dtype=float))


def _check_vector(a, name: str) -> np.ndarray:
    a = np.asarray(a, dtype=float)
    if a.ndim < 1 or a.shape[-1] != 3:
        raise GeometryError(f"{name} must have shape (..., 3), got {a.shape}")
    return a


def euler_to_matrix(angles, sequence):
    """Rotation matrix of intrinsic Euler angles.

    Parameters
    ----------
    angles : array_like, shape (..., 3)
        ``(theta1, theta2, theta3)`` in radians.
    sequence : str
        Three upper-case axis letters, e.g. ``"YXZ"`` or ``"YXY"`` (see the
        module docstring).

    Returns
    -------
    R : ndarray, shape (..., 3, 3)
        ``R_a1(theta1) @ R_a2(theta2) @ R_a3(theta3)``.

    Raises
    ------
    GeometryError
        If the sequence is not supported or ``angles`` has the wrong shape.

    References
    ----------
    .. [1] Wu G, van der Helm FCT, Veeger HEJ, et al. ISB recommendation on
       definitions of joint coordinate systems of various joints for the
       reporting of human joint motion -- Part II: shoulder, elbow, wrist and
       hand. J Biomech 38(5):981-992, 2005.
    .. [2] Shuster MD. A survey of attitude representations. J Astronaut Sci
       41(4):439-517, 1993.
    """
    i, j, last, _ = _parse_sequence(sequence)
    angles = _check_vector(angles, "angles")
    return (
        _rotation_index(i, angles[..., 0])
        @ _rotation_index(j, angles[..., 1])
        @ _rotation_index(last, angles[..., 2])
    )


def matrix_to_euler(R, sequence, *, proper_middle="positive"):
    """Intrinsic Euler angles of a rotation matrix.

    The angles are chosen so that ``euler_to_matrix(angles, sequence)``
    reproduces ``R`` to rounding everywhere, gimbal lock included:

    * Tait-Bryan sequences: ``theta2`` in [-pi/2, pi/2], ``theta1`` and
      ``theta3`` in [-pi, pi];
    * proper Euler sequences: ``theta2`` in [0, pi] (``proper_middle="positive"``)
      or in [-pi, 0] (``"negative"``), ``theta1`` and ``theta3`` in [-pi, pi].

    At gimbal lock (``|cos theta2|`` for Tait-Bryan or ``|sin theta2|`` for
    proper Euler at most :data:`GIMBAL_LOCK_TOLERANCE`) only a combination of
    ``theta1`` and ``theta3`` is defined; then ``theta3 = 0`` and the whole
    remaining rotation is put in ``theta1``.

    ``theta2`` comes from an ``atan2`` of a sine and a cosine, ``theta3`` from
    the row of ``R`` that depends on ``theta2`` and ``theta3`` only, and
    ``theta1`` from the column ``R @ R_a3(theta3)^T e_a2 = R_a1(theta1) e_a2``.
    This last step makes the reconstructed matrix exact even where ``theta3``
    itself is poorly conditioned (just off gimbal lock): any error in
    ``theta3`` is absorbed by ``theta1``, and what is left is of the order of
    the rounding error times ``1/cos`` times ``cos``.

    Parameters
    ----------
    R : array_like, shape (..., 3, 3)
        Rotation matrices (orthonormal, determinant +1, within
        :data:`ORTHONORMALITY_TOLERANCE`).
    sequence : str
        Three upper-case axis letters, e.g. ``"YXZ"`` (ISB thorax, clavicle and
        scapula) or ``"YXY"`` (ISB humerus).
    proper_middle : {"positive", "negative"}, keyword-only
        Range of ``theta2`` for proper Euler sequences. ``"negative"`` is the
        ISB humerus convention, where elevation is a negative rotation about
        the floating X axis. Ignored for Tait-Bryan sequences.

    Returns
    -------
    angles : ndarray, shape (..., 3)
        ``(theta1, theta2, theta3)`` in radians.

    Raises
    ------
    GeometryError
        If ``R`` has the wrong shape, contains NaN, is not orthonormal or is a
        reflection (the message gives the batch index of the first offender),
        or if ``sequence`` or ``proper_middle`` is not supported.

    References
    ----------
    .. [1] Wu G, van der Helm FCT, Veeger HEJ, et al. ISB recommendation on
       definitions of joint coordinate systems of various joints for the
       reporting of human joint motion -- Part II: shoulder, elbow, wrist and
       hand. J Biomech 38(5):981-992, 2005.
    .. [2] Shuster MD. A survey of attitude representations. J Astronaut Sci
       41(4):439-517, 1993.
    .. [3] Diebel J. Representing attitude: Euler angles, unit quaternions, and
       rotation vectors. Technical report, Stanford University, 2006.
    """
    i, j, last, proper = _parse_sequence(sequence)
    if proper_middle not in ("positive", "negative"):
        raise GeometryError(f"proper_middle must be 'positive' or 'negative', got {proper_middle!r}")
    R = _validate_rotation(R)
    k = 3 - i - j  # the axis not among the first two
    s = 1.0 if (j - i) % 3 == 1 else -1.0  # parity of (i, j, k)

    if proper:
        # Row i of R_i(a) R_j(b) R_i(c) is (cos b, sin b sin c, s sin b cos c) in (i, j, k).
        sin_b = np.hypot(R[..., i, j], R[..., i, k])
        lock = sin_b <= GIMBAL_LOCK_TOLERANCE
        if proper_middle == "positive":
            b = np.arctan2(sin_b, R[..., i, i])
            c = np.arctan2(R[..., i, j], s * R[..., i, k])
        else:
            b = -np.arctan2(sin_b, R[..., i, i]) + 0.0  # + 0.0 turns -0.0 into 0.0
            c = np.arctan2(-R[..., i, j], -s * R[..., i, k])
    else:
        # Row i of R_i(a) R_j(b) R_k(c) is (cos b cos c, -s cos b sin c, s sin b) in (i, j, k).
        cos_b = np.hypot(R[..., i, i], R[..., i, j])
        lock = cos_b <= GIMBAL_LOCK_TOLERANCE
        b = np.arctan2(s * R[..., i, k], cos_b)
        c = np.arctan2(-s * R[..., i, j], R[..., i, i])
    c = np.where(lock, 0.0, c)

    # R_a1(a) e_j = cos a e_j + s sin a e_k  equals  R @ R_last(c)^T e_j = R @ R_last(-c) e_j.
    col = _rotation_index(last, -c)[..., :, j]
    m = np.einsum("...ab,...b->...a", R, col)
    a = np.arctan2(s * m[..., k], m[..., j])
    return np.stack([a, b, c], axis=-1)


# --------------------------------------------------------------------------- kinematics


def euler_kinematics(angles, rates, accelerations, sequence):
    """Rotation, angular velocity and angular acceleration of Euler-angle motion.

    With ``u1 = e_a1``, ``u2 = R_a1 e_a2`` and ``u3 = R_a1 R_a2 e_a3`` (the
    three rotation axes expressed in the fixed frame),

    * ``omega = theta1' u1 + theta2' u2 + theta3' u3``,
    * ``omega' = theta1'' u1 + theta2'' u2 + theta3'' u3
      + theta2' (omega1 x u2) + theta3' (omega12 x u3)``,

    where ``omega1 = theta1' u1`` is the angular velocity of ``R_a1`` and
    ``omega12 = omega1 + theta2' u2`` that of ``R_a1 R_a2`` (so that
    ``du2/dt = omega1 x u2`` and ``du3/dt = omega12 x u3``).

    Parameters
    ----------
    angles : array_like, shape (..., 3)
        Euler angles ``(theta1, theta2, theta3)``, radians.
    rates : array_like, shape (..., 3)
        Their time derivatives, rad/s.
    accelerations : array_like, shape (..., 3)
        Their second time derivatives, rad/s^2.
    sequence : str
        Three upper-case axis letters (intrinsic), e.g. ``"YXZ"``.

    Returns
    -------
    R : ndarray, shape (..., 3, 3)
        ``euler_to_matrix(angles, sequence)``.
    omega : ndarray, shape (..., 3)
        Angular velocity of the rotated frame relative to the fixed frame,
        expressed in the FIXED frame, rad/s: ``dR/dt = skew(omega) @ R``.
    omega_dot : ndarray, shape (..., 3)
        ``d omega / dt`` in the fixed frame, rad/s^2.

    ``...`` is the broadcast of the three inputs' batch shapes.

    Raises
    ------
    GeometryError
        If the sequence is not supported or an input has the wrong shape.

    References
    ----------
    .. [1] Diebel J. Representing attitude: Euler angles, unit quaternions, and
       rotation vectors. Technical report, Stanford University, 2006.
    .. [2] Shuster MD. A survey of attitude representations. J Astronaut Sci
       41(4):439-517, 1993.
    """
    i, j, last, _ = _parse_sequence(sequence)
    angles = _check_vector(angles, "angles")
    rates = _check_vector(rates, "rates")
    accelerations = _check_vector(accelerations, "accelerations")
    angles, rates, accelerations = np.broadcast_arrays(angles, rates, accelerations)

    R1 = _rotation_index(i, angles[..., 0])
    R12 = R1 @ _rotation_index(j, angles[..., 1])
    R = R12 @ _rotation_index(last, angles[..., 2])
    u1 = np.zeros(angles.shape)
    u1[..., i] = 1.0
    u2 = R1[..., :, j]
    u3 = R12[..., :, last]

    d1, d2, d3 = (rates[..., n, None] for n in range(3))
    dd1, dd2, dd3 = (accelerations[..., n, None] for n in range(3))
    omega1 = d1 * u1
    omega12 = omega1 + d2 * u2
    omega = omega12 + d3 * u3
    omega_dot = (
        dd1 * u1 + dd2 * u2 + dd3 * u3
        + d2 * np.cross(omega1, u2)
        + d3 * np.cross(omega12, u3)
    )
    return R, omega, omega_dot


def angular_velocity(angles, rates, sequence):
    """Angular velocity, in the fixed frame, of a frame moving by Euler angles.

    ``omega = theta1' e_a1 + theta2' R_a1 e_a2 + theta3' R_a1 R_a2 e_a3``; see
    :func:`euler_kinematics`.

    Parameters
    ----------
    angles : array_like, shape (..., 3)
        Euler angles, radians.
    rates : array_like, shape (..., 3)
        Angle rates, rad/s.
    sequence : str
        Three upper-case axis letters (intrinsic).

    Returns
    -------
    omega : ndarray, shape (..., 3)
        Angular velocity of the rotated frame relative to the fixed frame,
        expressed in the fixed frame, rad/s.

    Raises
    ------
    GeometryError
        If the sequence is not supported or an input has the wrong shape.

    References
    ----------
    .. [1] Diebel J. Representing attitude: Euler angles, unit quaternions, and
       rotation vectors. Technical report, Stanford University, 2006.
    """
    rates = _check_vector(rates, "rates")
    return euler_kinematics(angles, rates, np.zeros(rates.shape), sequence)[1]


def angular_acceleration(angles, rates, accelerations, sequence):
    """Angular acceleration, in the fixed frame, of a frame moving by Euler angles.

    The time derivative of :func:`angular_velocity`; see
    :func:`euler_kinematics` for the formula.

    Parameters
    ----------
    angles : array_like, shape (..., 3)
        Euler angles, radians.
    rates : array_like, shape (..., 3)
        Angle rates, rad/s.
    accelerations : array_like, shape (..., 3)
        Angle accelerations, rad/s^2.
    sequence : str
        Three upper-case axis letters (intrinsic).

    Returns
    -------
    omega_dot : ndarray, shape (..., 3)
        ``d omega / dt`` in the fixed frame, rad/s^2.

    Raises
    ------
    GeometryError
        If the sequence is not supported or an input has the wrong shape.

    References
    ----------
    .. [1] Diebel J. Representing attitude: Euler angles, unit quaternions, and
       rotation vectors. Technical report, Stanford University, 2006.
    """
    return euler_kinematics(angles, rates, accelerations, sequence)[2]


# ----------------------------------------------------------------------------------------------
# Quaternions, in Pinocchio's (x, y, z, w) order: the one conversion each way


def quaternion_to_matrix(quaternions) -> np.ndarray:
    """Rotation matrices (n, 3, 3) of quaternions (n, 4) in Pinocchio's (x, y, z, w) order.

    The quaternions are normalised first; Eigen's formula (the one Pinocchio uses).
    """
    x, y, z, w = (np.asarray(quaternions, float) / np.linalg.norm(quaternions, axis=-1, keepdims=True)).T
    tx, ty, tz = 2.0 * x, 2.0 * y, 2.0 * z
    twx, twy, twz = tx * w, ty * w, tz * w
    txx, txy, txz = tx * x, ty * x, tz * x
    tyy, tyz, tzz = ty * y, tz * y, tz * z
    out = np.empty((len(x), 3, 3))
    out[:, 0, 0], out[:, 0, 1], out[:, 0, 2] = 1.0 - (tyy + tzz), txy - twz, txz + twy
    out[:, 1, 0], out[:, 1, 1], out[:, 1, 2] = txy + twz, 1.0 - (txx + tzz), tyz - twx
    out[:, 2, 0], out[:, 2, 1], out[:, 2, 2] = txz - twy, tyz + twx, 1.0 - (txx + tyy)
    return out


def matrix_to_quaternion(R) -> np.ndarray:
    """Unit quaternions (n, 4) in Pinocchio's (x, y, z, w) order, with w ≥ 0, of rotation matrices (n, 3, 3).

    The largest of the four components is found first from the trace and the diagonal, and the
    others follow from it (Shepperd's method), so the result is accurate for every rotation.
    """
    R = np.asarray(R, float)
    m00, m11, m22 = R[:, 0, 0], R[:, 1, 1], R[:, 2, 2]
    trace = m00 + m11 + m22
    cand = np.stack([trace, m00, m11, m22], axis=1)
    k = np.argmax(cand, axis=1)
    q = np.empty((len(R), 4))
    s = np.sqrt(np.maximum(1.0 + 2.0 * cand[np.arange(len(R)), k] - trace, 0.0)) * 2.0  # 4 * |component|
    for case in range(4):
        i = k == case
        if not i.any():
            continue
        Ri, si = R[i], s[i]
        if case == 0:
            q[i] = np.stack([(Ri[:, 2, 1] - Ri[:, 1, 2]) / si, (Ri[:, 0, 2] - Ri[:, 2, 0]) / si, (Ri[:, 1, 0] - Ri[:, 0, 1]) / si, 0.25 * si], 1)
        elif case == 1:
            q[i] = np.stack([0.25 * si, (Ri[:, 0, 1] + Ri[:, 1, 0]) / si, (Ri[:, 0, 2] + Ri[:, 2, 0]) / si, (Ri[:, 2, 1] - Ri[:, 1, 2]) / si], 1)
        elif case == 2:
            q[i] = np.stack([(Ri[:, 0, 1] + Ri[:, 1, 0]) / si, 0.25 * si, (Ri[:, 1, 2] + Ri[:, 2, 1]) / si, (Ri[:, 0, 2] - Ri[:, 2, 0]) / si], 1)
        else:
            q[i] = np.stack([(Ri[:, 0, 2] + Ri[:, 2, 0]) / si, (Ri[:, 1, 2] + Ri[:, 2, 1]) / si, 0.25 * si, (Ri[:, 1, 0] - Ri[:, 0, 1]) / si], 1)
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    return np.where(q[:, 3:4] < 0.0, -q, q)
