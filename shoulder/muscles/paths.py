"""Muscle paths: lengths, lengthening velocities and the length Jacobian R of every bundle.

A bundle's path is a polyline from its origin through its via points to its
insertion, each point fixed in a body. A segment of it may wrap over one smooth
obstacle fixed in a body (sphere, cylinder, ellipsoid; :mod:`shoulder.kernels.wrapping`).
The length is the sum of the straight parts and the arcs.

Moment arms without finite differences
--------------------------------------
With the tangent points counted as points fixed on the obstacle's body at that
instant, the arc drops out of the derivative (its change cancels the tangent
points' sliding), so for straight parts from A to B with unit vector u

    dL/dq = Σ uᵀ (J_B − J_A),

J_p the Jacobian of a point p fixed on its body. With Pinocchio's WORLD-frame
Jacobian J_b (6 × nv, spatial velocity at the world origin) of the point's body,
J_p = J_v − [p]× J_ω, so uᵀ J_p = [u; p × u]ᵀ J_b: each straight part contributes
the line coordinates (u, p × u) of a unit force along it, on each of its end
bodies. R (nb × nv) is then one contraction of those 6-vectors with the six
bodies' Jacobians, and L̇ = R v.

Evaluation is one call of the compiled kernel per pose (:mod:`shoulder.kernels.native`):
every world point, wrap, tangent point, length and force line of every bundle (or, when the
kernels are not available, :func:`shoulder.kernels.native.available`, its numpy twin below).
``_evaluate``/``_reference_evaluate`` are the same computation in numpy, array code
over all bundles with one call per obstacle type: the reference the tests compare
the kernel with.
"""

from __future__ import annotations

from dataclasses import dataclass
from types import MappingProxyType
from typing import Mapping, NamedTuple

import numpy as np
import pinocchio as pin

from shoulder._util import per_model
from shoulder.errors import GeometryError
from shoulder.kernels import native
from shoulder.kernels.wrapping import wrap_cylinder, wrap_ellipsoid, wrap_sphere
from shoulder.model.muscle_set import MuscleSet

# ----------------------------------------------------------------------------------------------
# Evaluation


@dataclass(frozen=True)
class PathState:
    """Paths of all bundles at one configuration.

    ``length`` (nb,) m; ``points`` (npts, 3) world positions of the path points;
    ``tangents`` per obstacle type: (k, 2, 3) world tangent points; ``wraps`` and
    ``inside`` per obstacle type: (k,) bool.
    """

    length: np.ndarray
    points: np.ndarray
    tangents: Mapping[str, np.ndarray]
    wraps: Mapping[str, np.ndarray]
    inside: Mapping[str, np.ndarray]
    segment_length: np.ndarray


_WRAP_FUNCTIONS = {"sphere": wrap_sphere, "cylinder": wrap_cylinder, "ellipsoid": wrap_ellipsoid}


def _kinematics(model, data, q, *, jacobians: bool) -> None:
    """Pinocchio's joint placements at q in ``data`` and, if asked, its WORLD joint Jacobians ``data.J``."""
    q = np.asarray(q, float)
    if jacobians:
        pin.computeJointJacobians(model.pin_model, data.pin_data, q)
    else:
        pin.forwardKinematics(model.pin_model, data.pin_data, q)


def _body_placements(model, data, q, *, jacobians: bool):
    """Rotations (nbody, 3, 3), translations (nbody, 3) and, if asked, WORLD Jacobians (nbody, 6, nv)."""
    pm, pd = model.pin_model, data.pin_data
    _kinematics(model, data, q, jacobians=jacobians)
    joints = model.body_joint_ids
    R = np.stack([pd.oMi[j].rotation for j in joints])
    t = np.stack([pd.oMi[j].translation for j in joints])
    if not jacobians:
        return R, t, None
    J = np.stack([pin.getJointJacobian(pm, pd, j, pin.WORLD) if j else np.zeros((6, pm.nv)) for j in joints])
    return R, t, J


def _evaluate(ms: MuscleSet, R: np.ndarray, t: np.ndarray, warm: dict | None = None):
    """World points, per-segment lengths and straight parts (start, end, unit, body) of every path.

    ``warm`` (the workspace's ``wrap_state``) carries the ellipsoid solver's state from one call to
    the next: it only speeds up the iteration, the result does not depend on it beyond 1e-13 m.
    """
    P = np.einsum("nij,nj->ni", R[ms.point_body], ms.point_local) + t[ms.point_body]
    A = P[ms.segment_start]
    B = P[ms.segment_start + 1]
    seg_len = np.linalg.norm(B - A, axis=1)
    # Straight parts: (start point, end point, start body, end body) for the moment arms.
    part_a, part_b = [A], [B]
    body_a, body_b = [ms.point_body[ms.segment_start]], [ms.point_body[ms.segment_start + 1]]
    keep = np.ones(len(A), bool)  # straight segments; wrapped ones are replaced by their two parts
    part_bundle, part_keep = [ms.segment_bundle], [keep]
    tangents, wraps, inside = {}, {}, {}
    for kind, rows in ms.obstacles.items():
        if len(rows.segment) == 0:
            tangents[kind] = np.zeros((0, 2, 3))
            wraps[kind] = inside[kind] = np.zeros(0, bool)
            continue
        Rw = R[rows.body] @ rows.rotation  # obstacle frames in the world
        tw = np.einsum("nij,nj->ni", R[rows.body], rows.translation) + t[rows.body]
        a = np.einsum("nji,nj->ni", Rw, A[rows.segment] - tw)
        b = np.einsum("nji,nj->ni", Rw, B[rows.segment] - tw)
        if kind == "ellipsoid":
            initial = None if warm is None else warm.get(kind)
            res = _WRAP_FUNCTIONS[kind](a, b, rows.size, initial=initial)
            if warm is not None:
                warm[kind] = res.state
        else:
            res = _WRAP_FUNCTIONS[kind](a, b, rows.size, side_axis=rows.side_axis, side_sign=rows.side_sign)
        t1 = np.einsum("nij,nj->ni", Rw, res.t1) + tw
        t2 = np.einsum("nij,nj->ni", Rw, res.t2) + tw
        seg_len[rows.segment] = res.length
        keep[rows.segment] = False
        # A wrapped segment is two straight parts A→T1 and T2→B, the tangent points fixed on the obstacle.
        part_a += [A[rows.segment], t2]
        part_b += [t1, B[rows.segment]]
        body_a += [ms.point_body[ms.segment_start[rows.segment]], rows.body]
        body_b += [rows.body, ms.point_body[ms.segment_start[rows.segment] + 1]]
        part_bundle += [ms.segment_bundle[rows.segment]] * 2
        part_keep += [np.ones(len(rows.segment), bool)] * 2
        tangents[kind] = np.stack([t1, t2], axis=1)
        wraps[kind], inside[kind] = res.wraps, res.inside
    parts = (
        np.concatenate(part_a),
        np.concatenate(part_b),
        np.concatenate(body_a),
        np.concatenate(body_b),
        np.concatenate(part_bundle),
        np.concatenate(part_keep),
    )
    return P, seg_len, parts, tangents, wraps, inside


def _reference_evaluate(model, data, q, *, lines: bool):
    """The numpy reference of every path at q: (length, points, segment lengths, tangents, wraps, inside, W or None).

    Slow (hundreds of numpy calls) and written to be read; the compiled kernel must agree with it.
    """
    ms = _require_muscles(model, data)
    R_b, t_b, _ = _body_placements(model, data, q, jacobians=False)
    P, seg_len, parts, tangents, wraps, inside = _evaluate(ms, R_b, t_b, data.wrap_state)
    length = np.bincount(ms.segment_bundle, weights=seg_len, minlength=ms.n_bundles)
    return length, P, seg_len, tangents, wraps, inside, _force_lines(ms, parts) if lines else None


def _force_lines(ms: MuscleSet, parts) -> np.ndarray:
    """W (nb, nbody, 6) from the straight parts of :func:`_evaluate` (see :func:`line_coordinates`)."""
    a, b, body_a, body_b, bundle, keep = parts
    a, b, body_a, body_b, bundle = a[keep], b[keep], body_a[keep], body_b[keep], bundle[keep]
    d = b - a
    norm = np.linalg.norm(d, axis=1)
    u = np.divide(d, norm[:, None], out=np.zeros_like(d), where=norm[:, None] > 1e-12)
    # Line coordinates of a unit force along each part, at its end (+) and at its start (−).
    W = np.zeros((ms.n_bundles, len(ms.bodies), 6))
    np.add.at(W, (bundle, body_b), np.concatenate([u, np.cross(b, u)], axis=1))
    np.add.at(W, (bundle, body_a), -np.concatenate([u, np.cross(a, u)], axis=1))
    return W


class _ReferencePaths:
    """The numpy twin of ``shoulder.kernels.native.PathWorkspace``, with the same buffers, filled by :func:`_evaluate`
    from the placements in ``body_H``: what a workspace holds when the compiled kernels are not available."""

    def __init__(self, ms: MuscleSet):
        self.muscle_set = ms
        self.body_H = np.zeros((len(ms.bodies), 4, 4))
        self.warm = {}  # the ellipsoid's warm start
        self.W = np.zeros((ms.n_bundles, len(ms.bodies), 6))

    def evaluate(self, *, lines: bool) -> int:
        """All paths at the placements in ``body_H``; with ``lines`` also W. Returns 0 (the reference has no failed rows)."""
        ms, H = self.muscle_set, self.body_H
        P, seg_len, parts, self.tangents, self.wraps, self.inside = _evaluate(ms, H[:, :3, :3], H[:, :3, 3], self.warm)
        self.points, self.segment_length = P, seg_len
        self.length = np.bincount(ms.segment_bundle, weights=seg_len, minlength=ms.n_bundles)
        if lines:
            self.W = _force_lines(ms, parts)
        return 0


@per_model
def _kernel(ms: MuscleSet):
    """The compiled description of a muscle set's paths (one per MuscleSet)."""
    return native.PathKernel(ms)


def _paths_workspace(model, data):
    """The compiled paths' buffers of this workspace (made on first use; their numpy twin without the kernels)."""
    ms = _require_muscles(model, data)
    ws = data.paths
    if ws is None or ws.muscle_set is not ms:
        ws = data.paths = native.PathWorkspace(_kernel(ms)) if native.available() else _ReferencePaths(ms)
        ws.muscle_set = ms
        ws.joints = model.body_joint_ids
        ws.support = model.body_support_mask
        ws.oMi = data.pin_data.oMi  # a view of the workspace's placements, valid as long as data
    return ws


def _evaluate_compiled(model, data, q, *, jacobians: bool):
    """Every path at q by the compiled kernel; with ``jacobians`` also W and the bodies' Jacobians."""
    ws = _paths_workspace(model, data)
    _kinematics(model, data, q, jacobians=jacobians)
    oMi, H = ws.oMi, ws.body_H
    for i, j in enumerate(ws.joints):
        H[i] = oMi[j].homogeneous
    failed = ws.evaluate(lines=jacobians)
    if failed:
        rows = np.flatnonzero(ws.wraps["ellipsoid"])
        raise GeometryError(
            f"the ellipsoid wrap did not converge for {failed} path segment(s) at this configuration "
            f"(bundles {sorted({ws.muscle_set.bundles[ws.muscle_set.segment_bundle[ws.muscle_set.obstacles['ellipsoid'].segment[r]]] for r in rows})}); "
            "the configuration is probably far outside the model's range"
        )
    return ws


class Paths(NamedTuple):
    """Every bundle's path at one configuration (:func:`evaluate_paths`); world frame, metres.

    ``length`` (nb,); ``points`` (npts, 3) the path points; ``segment_length`` (nseg,);
    ``tangents`` per obstacle type (k, 2, 3) tangent points, ``wraps`` and ``inside`` (k,) bool;
    with ``jacobian``: ``W`` (nb, nbody, 6) each bundle's force lines (:func:`line_coordinates`)
    and ``J`` (nbody, 6, nv) the bodies' WORLD Jacobians, so that the length Jacobian is ``R``.
    """

    length: np.ndarray
    points: np.ndarray
    segment_length: np.ndarray
    tangents: Mapping[str, np.ndarray]
    wraps: Mapping[str, np.ndarray]
    inside: Mapping[str, np.ndarray]
    W: np.ndarray | None = None
    J: np.ndarray | None = None

    @property
    def R(self) -> np.ndarray:
        """The length Jacobian (nb, nv): L̇ = R·v; the moment arm about coordinate k is −R[:, k]."""
        if self.W is None:
            raise ValueError("the paths were evaluated without jacobian=True")
        return self.W.reshape(len(self.W), -1) @ self.J.reshape(-1, self.J.shape[-1])


def evaluate_paths(model, data, q, *, jacobian: bool = False, reference: bool = False) -> Paths:
    """Every bundle's path at configuration q: lengths, points, tangent points, wrap flags (and W, J).

    ``reference=True`` runs the numpy reference (:mod:`shoulder.kernels.wrapping`, hundreds of
    numpy calls, written to be read) instead of the compiled kernel; the two agree to the
    ellipsoid's Newton tolerance (tests/test_native.py). Each keeps its own warm start in ``data``.
    """
    if reference:
        length, points, seg_len, tangents, wraps, inside, W = _reference_evaluate(model, data, q, lines=jacobian)
        J = _body_placements(model, data, q, jacobians=True)[2] if jacobian else None
    else:
        ws = _evaluate_compiled(model, data, q, jacobians=jacobian)
        length, points, seg_len = ws.length.copy(), ws.points.copy(), ws.segment_length.copy()
        tangents = {k: v.copy() for k, v in ws.tangents.items()}
        wraps = {k: v.astype(bool) for k, v in ws.wraps.items()}
        inside = {k: v.astype(bool) for k, v in ws.inside.items()}
        W = ws.W.copy() if jacobian else None
        J = data.pin_data.J[None] * ws.support[:, None, :] if jacobian else None
    return Paths(length, points, seg_len, MappingProxyType(tangents), MappingProxyType(wraps), MappingProxyType(inside), W, J)


def path_state(model, data, q) -> PathState:
    """Every bundle's path at configuration q (lengths, points, tangent points, wrap flags)."""
    p = evaluate_paths(model, data, q)
    return PathState(length=p.length, points=p.points, tangents=p.tangents, wraps=p.wraps, inside=p.inside, segment_length=p.segment_length)


def bundle_lengths(model, data, q) -> np.ndarray:
    """Musculotendon length of every bundle, (nb,) metres, in the order of ``model.bundles``."""
    return _evaluate_compiled(model, data, q, jacobians=False).length.copy()


def line_coordinates(model, data, q) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Lengths (nb,), body Jacobians (nbody, 6, nv) and each bundle's force lines W (nb, nbody, 6).

    W[i, b] sums, over the straight parts of bundle i that end (+) or start (−) on body b, the
    line coordinates (u, p × u) of a unit force along the part, in the world frame with moments
    about the world origin. So R[i] = Σ_b W[i, b] J_b, and a tension F_i pulls on body b with
    the spatial force −F_i W[i, b]. Leaves Pinocchio's joint Jacobians at q in ``data``.
    """
    ws = _evaluate_compiled(model, data, q, jacobians=True)
    # A body's WORLD Jacobian is the columns of Pinocchio's data.J on the joints that support it.
    return ws.length.copy(), data.pin_data.J[None] * ws.support[:, None, :], ws.W.copy()


def lengths_and_jacobian(model, data, q) -> tuple[np.ndarray, np.ndarray]:
    """Bundle lengths (nb,) m and the length Jacobian R (nb, nv), with L̇ = R·v.

    The moment arm of bundle i about the velocity coordinate k is −R[i, k].
    """
    length, R, _ = lengths_jacobian_and_lines(model, data, q)
    return length, R


def lengths_jacobian_and_lines(model, data, q) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Bundle lengths (nb,) m, the length Jacobian R (nb, nv) and the force lines W (nb, nbody, 6).

    What load sharing needs at a configuration, in one evaluation: see :func:`line_coordinates` for W.
    """
    length, J, W = line_coordinates(model, data, q)
    return length, W.reshape(len(W), -1) @ J.reshape(-1, J.shape[-1]), W


def length_jacobian(model, data, q) -> np.ndarray:
    """The length Jacobian R (nb, nv) of every bundle, so that L̇ = R·v (m per unit of v)."""
    return lengths_and_jacobian(model, data, q)[1]


def body_wrenches(W: np.ndarray, forces_N: np.ndarray) -> np.ndarray:
    """Spatial forces (nbody, 6) that bundle tensions ``forces_N`` (nb,) apply to each body (world, about the origin)."""
    return -np.einsum("n,nbk->bk", np.asarray(forces_N, float), W)


def _require_muscles(model, data=None) -> MuscleSet:
    if data is not None and getattr(data, "model_hash", model.data_hash) != model.data_hash:
        raise ValueError("this workspace was made for another model: use model.create_data() for this one")
    ms = model.muscle_set
    if ms is None:
        raise ValueError("this model was loaded without muscles (load_model(muscles=None)); load it with muscles='quental' or 'delft'")
    return ms
