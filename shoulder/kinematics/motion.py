"""Motions: times, configurations, velocities and accelerations of the model.

A motion is given by the ISB angles of each segment relative to the thorax
(Wu et al. 2005; the columns of :data:`ANGLE_NAMES`) and their time derivatives.
:func:`motion_from_angles` turns them into Pinocchio's (q, v, a), after making the
scapula touch the thorax: the scapula's protraction (ISB Y) and tilt (ISB Z) are
the two *dependent* angles, solved frame by frame by a damped Gauss-Newton
iteration so that the TS and AI contact points lie on the thorax ellipsoid; every
other angle is kept as given. Their rates and accelerations then follow exactly
from the first and second time derivatives of the constraint, so that the
returned v and a are the true derivatives of the returned q and satisfy
J·v = 0 and J·a + J̇·v = 0 to rounding.

All of it is array code over the frames: the girdle's kinematics is evaluated in
closed form (rotations, angular velocities and the contact points' positions,
velocities and accelerations), not by a Pinocchio call per frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from shoulder.errors import ConstraintError, JointRangeError, MotionError
from shoulder.kinematics.scapulothoracic import CONTACTS, ellipsoid_radial_distance
from shoulder.math.rotations import (
    angular_acceleration,
    angular_velocity,
    euler_to_matrix,
    matrix_to_euler,
    matrix_to_quaternion,
    quaternion_to_matrix,
)
from shoulder.model import Model

ANGLE_NAMES = (
    "clavicle_y", "clavicle_x", "clavicle_z",
    "scapula_y", "scapula_x", "scapula_z",
    "humerus_y", "humerus_x", "humerus_yy",
    "elbow_flexion", "forearm_pronation",
)  # fmt: skip
"""The angle coordinates of a motion, radians.

``clavicle_*`` and ``scapula_*``: the ISB Y-X-Z Euler angles of the clavicle and
the scapula relative to the thorax (Y: protraction +, X: depression + / elevation
−, for the scapula downward rotation + / upward rotation −, Z: posterior axial
rotation or posterior tilt +). ``humerus_*``: the ISB Y-X-Y angles of the humerus
relative to the thorax (plane of elevation, elevation as a negative rotation,
axial rotation, internal +). ``elbow_flexion`` and ``forearm_pronation``: the hu and
ru joint angles (DAS4's EL_x and PS_y; 0 is the extended elbow and the supinated
forearm, π/2 the neutral forearm).
"""

SEQUENCES = {"clavicle": "YXZ", "scapula": "YXZ", "humerus": "YXY"}
DEPENDENT = (3, 5)
"""Indices in :data:`ANGLE_NAMES` solved by the scapulothoracic constraint: scapula Y and Z."""

PROJECTION_TOLERANCE_M = 1e-12
PROJECTION_MAX_ITERATIONS = 50
_MAX_DEPENDENT_CHANGE_RAD = np.deg2rad(60.0)


@dataclass(frozen=True, eq=False)
class Motion:
    """A motion of the model.

    Attributes
    ----------
    t : ndarray, shape (n,)
        Times, s, strictly increasing.
    q : ndarray, shape (n, nq)
        Configurations.
    v, a : ndarray, shape (n, nv)
        Velocities and accelerations in Pinocchio's tangent space.
    angles, angle_rates, angle_accelerations : ndarray, shape (n, 11)
        The :data:`ANGLE_NAMES` coordinates (rad) and their derivatives, after projection.
    q_names, v_names : tuple of str
        Names of the columns of q and of v (and a).
    source : str
        Where the motion came from (generator and its arguments, or file).
    """

    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    a: np.ndarray
    angles: np.ndarray
    angle_rates: np.ndarray
    angle_accelerations: np.ndarray
    q_names: tuple[str, ...]
    v_names: tuple[str, ...]
    source: str

    @property
    def n_frames(self) -> int:
        """Number of frames."""
        return len(self.t)

    def angles_deg(self) -> dict[str, np.ndarray]:
        """The angle coordinates in degrees, by name."""
        return {name: np.rad2deg(self.angles[:, i]) for i, name in enumerate(ANGLE_NAMES)}


# ----------------------------------------------------------------------------------------------
# Closed-form girdle kinematics, vectorised over frames


@dataclass(frozen=True)
class _Chain:
    """Constant geometry of the model used by the vectorised kinematics."""

    A: dict  # body -> rotation (3, 3) of its ISB frame in the body frame
    p_sc: np.ndarray  # SC joint centre in the thorax (world), (3,)
    t_ac: np.ndarray  # AC joint centre in the clavicle frame, (3,)
    contacts: np.ndarray  # (2, 3) TS and AI contact points in the scapula frame
    centre: np.ndarray
    radii: np.ndarray

    @classmethod
    def of(cls, model: Model) -> "_Chain":
        pm = model.pin_model
        placement = {j.name: pm.jointPlacements[pm.getJointId(j.name)] for j in model.joints.values()}
        if any(model.contact_points[c].body != "scapula" for c in CONTACTS):
            raise MotionError("the scapulothoracic contact points must be fixed in the scapula")
        return cls(
            A={b: np.array(f.rotation) for b, f in model.isb_frames.items()},
            p_sc=np.array(placement["sc"].translation),
            t_ac=np.array(placement["ac"].translation),
            contacts=np.stack([model.contact_points[c].position for c in CONTACTS]),
            centre=np.asarray(model.thorax.centre),
            radii=np.asarray(model.thorax.radii),
        )


def _body_rotations(chain: _Chain, angles: np.ndarray) -> dict[str, np.ndarray]:
    """World rotations (n, 3, 3) of the clavicle, scapula and humerus body frames."""
    A_t = chain.A["thorax"]
    out = {}
    for body, cols in (("clavicle", slice(0, 3)), ("scapula", slice(3, 6)), ("humerus", slice(6, 9))):
        E = euler_to_matrix(angles[:, cols], SEQUENCES[body])
        out[body] = A_t @ E @ chain.A[body].T
    return out


def _body_spin(chain: _Chain, angles, rates, accelerations) -> tuple[dict, dict]:
    """World angular velocities and accelerations (n, 3) of the three moving girdle/arm bodies."""
    A_t = chain.A["thorax"]
    omega, omega_dot = {}, {}
    for body, cols in (("clavicle", slice(0, 3)), ("scapula", slice(3, 6)), ("humerus", slice(6, 9))):
        seq = SEQUENCES[body]
        omega[body] = angular_velocity(angles[:, cols], rates[:, cols], seq) @ A_t.T
        omega_dot[body] = angular_acceleration(angles[:, cols], rates[:, cols], accelerations[:, cols], seq) @ A_t.T
    return omega, omega_dot


def _contact_state(chain: _Chain, R: dict):
    """Contact points (n, 2, 3) and the lever arms r1 = R_c t_ac (n, 3) and r2 = R_s c (n, 2, 3)."""
    r1 = R["clavicle"] @ chain.t_ac
    r2 = np.einsum("nij,kj->nki", R["scapula"], chain.contacts)
    return chain.p_sc + r1[:, None, :] + r2, r1, r2


def _dependent_axes(chain: _Chain, angles: np.ndarray) -> np.ndarray:
    """World directions (n, 2, 3) of the rotations of the dependent scapular angles."""
    n = len(angles)
    axes = []
    for j in DEPENDENT:
        unit = np.zeros((n, 3))
        unit[:, j - 3] = 1.0
        axes.append(angular_velocity(angles[:, 3:6], unit, SEQUENCES["scapula"]) @ chain.A["thorax"].T)
    return np.stack(axes, axis=1)


def _constraint_jacobian_dependent(chain, angles, r2, grad) -> np.ndarray:
    """∂φ_k/∂y_j for the dependent angles j: (n, 2 contacts, 2 angles)."""
    u = _dependent_axes(chain, angles)  # (n, j, 3)
    dp = np.cross(u[:, None, :, :], r2[:, :, None, :])  # (n, k, j, 3)
    return np.einsum("nki,nkji->nkj", grad, dp)


def _project(chain: _Chain, t: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """Solve the dependent angles so that both contact points lie on the ellipsoid."""
    y = angles.copy()
    start = angles[:, DEPENDENT].copy()
    active = np.ones(len(y), bool)
    for _ in range(PROJECTION_MAX_ITERATIONS):
        R = _body_rotations(chain, y)
        p, _, r2 = _contact_state(chain, R)
        phi, grad, _ = ellipsoid_radial_distance(p, chain.centre, chain.radii)
        active = np.max(np.abs(phi), axis=1) > PROJECTION_TOLERANCE_M
        if not active.any():
            return y
        G = _constraint_jacobian_dependent(chain, y, r2, grad)
        # Damped Gauss-Newton (Levenberg-Marquardt with a small fixed damping).
        GtG = np.swapaxes(G, 1, 2) @ G + 1e-12 * np.eye(2)
        step = -np.linalg.solve(GtG, np.einsum("nkj,nk->nj", G, phi)[..., None])[..., 0]
        step = np.clip(step, -0.2, 0.2)  # at most about 11 degrees per iteration
        y[active, DEPENDENT[0]] += step[active, 0]
        y[active, DEPENDENT[1]] += step[active, 1]
        drift = np.max(np.abs(y[:, DEPENDENT] - start), axis=1)
        if np.any(drift > _MAX_DEPENDENT_CHANGE_RAD):
            bad = int(np.argmax(drift > _MAX_DEPENDENT_CHANGE_RAD))
            _raise_unreachable(bad, t, phi[bad], "the scapula would have to rotate more than 60° away from the given protraction and tilt")
    bad = int(np.argmax(active))
    _raise_unreachable(bad, t, phi[bad], f"no convergence in {PROJECTION_MAX_ITERATIONS} Gauss-Newton iterations")


def _raise_unreachable(frame: int, t: np.ndarray, phi: np.ndarray, why: str):
    worst = int(np.argmax(np.abs(phi)))
    raise ConstraintError(
        f"frame {frame} (t = {t[frame]:.4g} s): the scapula cannot reach the thorax: {why}; "
        f"the {CONTACTS[worst]} contact point is still {1e3 * phi[worst]:+.3g} mm from the thorax ellipsoid. "
        "Check the clavicle angles of this frame (elevation and protraction set where the AC joint is), "
        "or the scapula's upward rotation."
    )


def _solve_dependent_derivatives(chain, angles, rates, accelerations):
    """Rates and accelerations of the dependent angles from φ̇ = 0 and φ̈ = 0."""
    rates, accelerations = rates.copy(), accelerations.copy()
    R = _body_rotations(chain, angles)
    p, r1, r2 = _contact_state(chain, R)
    _, grad, hess = ellipsoid_radial_distance(p, chain.centre, chain.radii)
    G = _constraint_jacobian_dependent(chain, angles, r2, grad)
    rates[:, DEPENDENT] = 0.0
    accelerations[:, DEPENDENT] = 0.0
    omega, _ = _body_spin(chain, angles, rates, accelerations)
    p_dot = _point_velocity(omega, r1, r2)
    phi_dot = np.einsum("nki,nki->nk", grad, p_dot)
    rates[:, DEPENDENT] = -np.linalg.solve(G, phi_dot[..., None])[..., 0]
    omega, omega_dot = _body_spin(chain, angles, rates, accelerations)
    p_dot = _point_velocity(omega, r1, r2)
    p_ddot = _point_acceleration(omega, omega_dot, r1, r2)
    phi_ddot = np.einsum("nki,nkij,nkj->nk", p_dot, hess, p_dot) + np.einsum("nki,nki->nk", grad, p_ddot)
    accelerations[:, DEPENDENT] = -np.linalg.solve(G, phi_ddot[..., None])[..., 0]
    return rates, accelerations


def _point_velocity(omega, r1, r2):
    w_c, w_s = omega["clavicle"], omega["scapula"]
    return np.cross(w_c, r1)[:, None, :] + np.cross(w_s[:, None, :], r2)


def _point_acceleration(omega, omega_dot, r1, r2):
    w_c, w_s = omega["clavicle"], omega["scapula"]
    dw_c, dw_s = omega_dot["clavicle"], omega_dot["scapula"]
    clav = np.cross(dw_c, r1) + np.cross(w_c, np.cross(w_c, r1))
    w_s3 = w_s[:, None, :]
    scap = np.cross(dw_s[:, None, :], r2) + np.cross(w_s3, np.cross(w_s3, r2))
    return clav[:, None, :] + scap


# ----------------------------------------------------------------------------------------------
# From angles to Pinocchio's (q, v, a)


def _assemble(model: Model, chain: _Chain, angles, rates, accelerations):
    n = len(angles)
    R = _body_rotations(chain, angles)
    omega, omega_dot = _body_spin(chain, angles, rates, accelerations)
    R_c, R_s, R_h = R["clavicle"], R["scapula"], R["humerus"]
    w_c, w_s, w_h = omega["clavicle"], omega["scapula"], omega["humerus"]
    dw_c, dw_s, dw_h = omega_dot["clavicle"], omega_dot["scapula"], omega_dot["humerus"]

    def local(Rb, w):  # world vectors (n, 3) in the body's axes
        return np.einsum("nji,nj->ni", Rb, w)

    relative = {
        # joint: (child rotation in parent, local angular velocity, its time derivative)
        "sc": (R_c, local(R_c, w_c), local(R_c, dw_c)),
        "ac": (np.swapaxes(R_c, 1, 2) @ R_s, local(R_s, w_s - w_c), local(R_s, dw_s - dw_c - np.cross(w_s, w_s - w_c))),
        "gh": (np.swapaxes(R_s, 1, 2) @ R_h, local(R_h, w_h - w_s), local(R_h, dw_h - dw_s - np.cross(w_h, w_h - w_s))),
    }
    q = np.zeros((n, model.nq))
    v = np.zeros((n, model.nv))
    a = np.zeros((n, model.nv))
    for j in model.joints.values():
        if j.kind == "revolute":
            col = ANGLE_NAMES.index({"hu": "elbow_flexion", "ru": "forearm_pronation"}[j.name])
            q[:, j.idx_q], v[:, j.idx_v], a[:, j.idx_v] = angles[:, col], rates[:, col], accelerations[:, col]
            continue
        Rj, wj, dwj = relative[j.name]
        quat = matrix_to_quaternion(Rj)
        if j.kind == "spherical":
            q[:, j.idx_q : j.idx_q + 4] = quat
            v[:, j.idx_v : j.idx_v + 3], a[:, j.idx_v : j.idx_v + 3] = wj, dwj
        else:  # free-flyer GH: head centre at the glenoid centre, d = 0
            q[:, j.idx_q + 3 : j.idx_q + 7] = quat
            v[:, j.idx_v + 3 : j.idx_v + 6], a[:, j.idx_v + 3 : j.idx_v + 6] = wj, dwj
    return q, v, a


def motion_from_angles(
    model: Model,
    t,
    angles,
    rates=None,
    accelerations=None,
    *,
    source: str = "angles",
    check_ranges: bool = True,
) -> Motion:
    """A :class:`Motion` from angle trajectories, with the scapula on the thorax.

    Parameters
    ----------
    model : Model
    t : array_like, shape (n,)
        Times, s, strictly increasing.
    angles : array_like, shape (n, 11)
        The :data:`ANGLE_NAMES` coordinates, rad. The scapula's Y and Z angles are
        a starting guess: they are solved from the scapulothoracic constraint.
    rates, accelerations : array_like, shape (n, 11), optional
        Their first and second time derivatives (rad/s, rad/s²). Where omitted they
        are taken by second-order finite differences of the angles in time
        (``numpy.gradient`` with second-order edges), applied after projection.
    source : str
        Recorded in the motion.
    check_ranges : bool
        Raise :class:`JointRangeError` where a joint leaves its range.

    Raises
    ------
    MotionError
        NaN or infinite values, non-increasing time, wrong shapes (names the frame and column).
    ConstraintError
        A frame whose scapula cannot reach the thorax.
    JointRangeError
        A joint angle outside its range (names the joint, angle and frame).
    """
    t = np.asarray(t, float)
    angles = np.asarray(angles, float)
    if t.ndim != 1 or len(t) < 1:
        raise MotionError(f"{source}: time must be a 1-D array of at least one frame, not shape {t.shape}")
    if angles.shape != (len(t), len(ANGLE_NAMES)):
        raise MotionError(f"{source}: angles must have shape ({len(t)}, {len(ANGLE_NAMES)}) (frames × {', '.join(ANGLE_NAMES)}), not {angles.shape}")
    _check_finite(source, "time", t[:, None], ("time",))
    _check_finite(source, "angles", angles, ANGLE_NAMES)
    if len(t) > 1:
        steps = np.diff(t)
        if np.any(steps <= 0):
            k = int(np.argmax(steps <= 0)) + 1
            raise MotionError(f"{source}: time must increase strictly, but frame {k} (t = {t[k]:.6g} s) does not come after frame {k - 1} (t = {t[k - 1]:.6g} s)")
    if (rates is None) != (accelerations is None):
        raise MotionError(
            f"{source}: give both rates and accelerations, or neither (then both are taken by finite differences)"
        )
    derived = rates is None
    chain = _Chain.of(model)
    angles = _project(chain, t, angles)
    if derived:
        if len(t) < 3:
            raise MotionError(f"{source}: at least 3 frames are needed to differentiate the angles in time, got {len(t)}")
        rates = np.gradient(angles, t, axis=0, edge_order=2)
        accelerations = np.gradient(rates, t, axis=0, edge_order=2)
    else:
        rates, accelerations = np.asarray(rates, float), np.asarray(accelerations, float)
        for what, arr in (("rates", rates), ("accelerations", accelerations)):
            if arr.shape != angles.shape:
                raise MotionError(f"{source}: {what} must have shape {angles.shape}, not {arr.shape}")
            _check_finite(source, what, arr, ANGLE_NAMES)
    rates, accelerations = _solve_dependent_derivatives(chain, angles, rates, accelerations)
    q, v, a = _assemble(model, chain, angles, rates, accelerations)
    motion = Motion(
        t=t, q=q, v=v, a=a,
        angles=angles, angle_rates=rates, angle_accelerations=accelerations,
        q_names=model.q_names, v_names=model.v_names, source=source,
    )  # fmt: skip
    if check_ranges:
        check_joint_ranges(model, motion)
    return motion


def _check_finite(source: str, what: str, arr: np.ndarray, names) -> None:
    bad = ~np.isfinite(arr)
    if bad.any():
        frame, col = (int(i) for i in np.argwhere(bad)[0])
        raise MotionError(f"{source}: {what} column {names[col]!r} is {arr[frame, col]} at frame {frame}; every value must be a finite number")


# ----------------------------------------------------------------------------------------------
# Joint ranges


def joint_angles(model: Model, motion_or_q) -> dict[str, np.ndarray]:
    """Euler angles of every joint's relative rotation in its ISB sequence, (n, 3) rad (revolute: (n, 1)).

    The spherical joints' angles are those of the child body frame in the parent
    body frame, in the joint's sequence (``model.joints[name].sequence``); for GH's
    Y-X-Y sequence the middle angle is taken negative (the elevation convention).
    """
    q = np.atleast_2d(motion_or_q.q if isinstance(motion_or_q, Motion) else np.asarray(motion_or_q, float))
    out = {}
    for j in model.joints.values():
        if j.kind == "revolute":
            out[j.name] = q[:, j.idx_q : j.idx_q + 1]
            continue
        i = j.idx_q if j.kind == "spherical" else j.idx_q + 3
        R = quaternion_to_matrix(q[:, i : i + 4])
        middle = "negative" if j.sequence[0] == j.sequence[2] else "positive"
        out[j.name] = matrix_to_euler(R, j.sequence, proper_middle=middle)
    return out


def _equivalent_sets(angles: np.ndarray, sequence: str) -> list[np.ndarray]:
    """Both Euler-angle triples of the same rotation (the second one of the other branch)."""
    a1, a2, a3 = np.moveaxis(angles, -1, 0)
    if sequence[0] == sequence[2]:  # proper Euler: (a1 + π, −a2, a3 + π)
        other = np.stack([a1 + np.pi, -a2, a3 + np.pi], -1)
    else:  # Tait-Bryan: (a1 + π, π − a2, a3 + π)
        other = np.stack([a1 + np.pi, np.pi - a2, a3 + np.pi], -1)
    return [angles, other]


def _inside(angles: np.ndarray, rng: np.ndarray) -> np.ndarray:
    """Whether each triple lies in the box, allowing each angle a shift by a multiple of 2π."""
    lo, hi = rng[:, 0], rng[:, 1]
    shifted = lo + np.mod(angles - lo, 2.0 * np.pi)
    return np.all(shifted <= hi + 1e-12, axis=-1)


def check_joint_ranges(model: Model, motion: Motion) -> None:
    """Raise :class:`JointRangeError` naming the first joint, angle and frame out of range."""
    angles = joint_angles(model, motion)
    for j in model.joints.values():
        ang = angles[j.name]
        if j.kind == "revolute":
            ok = (ang[:, 0] >= j.range_rad[0, 0] - 1e-12) & (ang[:, 0] <= j.range_rad[0, 1] + 1e-12)
            labels = (j.name,)
        else:
            ok = np.zeros(len(ang), bool)
            for triple in _equivalent_sets(ang, j.sequence):
                ok |= _inside(triple, j.range_rad)
            labels = tuple(f"{j.name} {axis}" for axis in j.sequence)
        if not ok.all():
            k = int(np.argmin(ok))
            lo, hi = np.rad2deg(j.range_rad[:, 0]), np.rad2deg(j.range_rad[:, 1])
            col = _worst_axis(ang[k], j.range_rad) if j.kind != "revolute" else 0
            raise JointRangeError(
                f"{motion.source}: frame {k} (t = {motion.t[k]:.4g} s): joint {j.name} is out of its range: "
                f"angle {labels[col]} is {np.rad2deg(ang[k, col]):.2f}°, its range is {lo[col]:.1f}° to {hi[col]:.1f}° "
                f"(all of {j.name}: {np.round(np.rad2deg(ang[k]), 2).tolist()}°, sequence {j.sequence or 'revolute'}). "
                "Check that the angles are in the ISB conventions and units named in the header."
            )


def _worst_axis(triple: np.ndarray, rng: np.ndarray) -> int:
    lo, hi = rng[:, 0], rng[:, 1]
    shifted = lo + np.mod(triple - lo, 2.0 * np.pi)
    return int(np.argmax(shifted - hi))
