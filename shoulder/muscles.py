"""Muscle paths: lengths, lengthening velocities and the length Jacobian R of every bundle.

A bundle's path is a polyline from its origin through its via points to its
insertion, each point fixed in a body. A segment of it may wrap over one smooth
obstacle fixed in a body (sphere, cylinder, ellipsoid; :mod:`shoulder.wrapping`).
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

Evaluation is one call of the compiled kernel per pose (:mod:`shoulder.native`):
every world point, wrap, tangent point, length and force line of every bundle (or, when the
kernels are not available, :func:`shoulder.native.available`, its numpy twin below).
``_evaluate``/``_reference_evaluate`` are the same computation in numpy, array code
over all bundles with one call per obstacle type: the reference the tests compare
the kernel with.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Mapping

import numpy as np
import pinocchio as pin

from .errors import DataFileError, GeometryError
from .hill import HillParameters
from .model import per_model
from .wrapping import wrap_cylinder, wrap_ellipsoid, wrap_sphere

MUSCLE_SETS = ("quental", "delft")
"""The bundled muscle sets: ``quental`` (21 muscles, 69 bundles, paper 000) and ``delft`` (all DAS4 shoulder and elbow elements)."""

_OBSTACLE_TYPES = ("sphere", "cylinder", "ellipsoid")


@dataclass(frozen=True)
class ObstacleRows:
    """The wrapped segments over one obstacle type, one row each.

    ``segment`` (k,) indexes the set's segments; ``body`` (k,) the body the obstacle
    is fixed in; ``rotation`` (k, 3, 3) and ``translation`` (k, 3) its frame in that
    body; ``size`` (k,) radius or (k, 3) radii, metres; ``side_axis``/``side_sign`` (k,)
    the side rule (axis −1: none); ``name`` the obstacle of each row.
    """

    segment: np.ndarray
    body: np.ndarray
    rotation: np.ndarray
    translation: np.ndarray
    size: np.ndarray
    side_axis: np.ndarray
    side_sign: np.ndarray
    name: tuple[str, ...]


@dataclass(frozen=True, eq=False)
class MuscleSet:
    """Bundles of one muscle set, their Hill parameters and path geometry, scaled to the subject.

    Point ``i`` is fixed in body ``point_body[i]`` (an index into ``bodies``) at
    ``point_local[i]``; segment ``k`` joins points ``segment_start[k]`` and
    ``segment_start[k] + 1`` of bundle ``segment_bundle[k]``.
    """

    name: str
    bundles: tuple[str, ...]
    muscles: tuple[str, ...]
    bundle_muscle: tuple[str, ...]
    hill: HillParameters
    das4_hill: HillParameters
    bodies: tuple[str, ...]
    point_body: np.ndarray
    point_local: np.ndarray
    segment_start: np.ndarray
    segment_bundle: np.ndarray
    obstacles: Mapping[str, ObstacleRows]
    wrap_objects: Mapping[str, dict]
    source: Path

    @property
    def n_bundles(self) -> int:
        return len(self.bundles)


def _frozen(a, dtype=float) -> np.ndarray:
    out = np.array(a, dtype=dtype)
    out.setflags(write=False)
    return out


def read_muscle_set(path: Path, *, bodies: tuple[str, ...], length_scale: float) -> MuscleSet:
    """Read a muscle-set file written by ``tools/import_das4.py``, scaled by ``length_scale``.

    Raises
    ------
    DataFileError
        A missing or malformed file; a bundle with non-positive force or fibre
        length, a point on an unknown body, an unknown wrap object, an obstacle
        with non-positive size, or a via point inside an obstacle of its own body
        (each names the bundle).
    """
    try:
        raw = json.loads(Path(path).read_text())
    except FileNotFoundError:
        raise DataFileError(f"{path}: muscle set file not found; regenerate it with `python tools/import_das4.py`") from None
    except json.JSONDecodeError as exc:
        raise DataFileError(f"{path}: not valid JSON ({exc.msg} at line {exc.lineno})") from None
    for key in ("bundles", "muscles", "wrap_objects"):
        if key not in raw:
            raise DataFileError(f"{path}: the key {key!r} is missing")
    body_index = {b: i for i, b in enumerate(bodies)}

    wrap_objects = {}
    for name, w in raw["wrap_objects"].items():
        if w.get("type") not in _OBSTACLE_TYPES:
            raise DataFileError(f"{path}: wrap object {name!r} has type {w.get('type')!r}; expected one of {_OBSTACLE_TYPES}")
        if w.get("body") not in body_index:
            raise DataFileError(f"{path}: wrap object {name!r} is fixed in unknown body {w.get('body')!r}")
        size = np.asarray(w["radii"] if w["type"] == "ellipsoid" else w["radius"], float)
        if np.any(~np.isfinite(size)) or np.any(size <= 0):
            raise DataFileError(f"{path}: wrap object {name!r} has a non-positive size {size.tolist()}")
        R = np.asarray(w["rotation"], float)
        if R.shape != (3, 3) or not np.allclose(R.T @ R, np.eye(3), atol=1e-8) or np.linalg.det(R) < 0:
            raise DataFileError(f"{path}: wrap object {name!r} has a rotation that is not a proper rotation matrix")
        side = w.get("side")
        wrap_objects[name] = {
            "type": w["type"],
            "body": w["body"],
            "rotation": R,
            "translation": np.asarray(w["translation"], float) * length_scale,
            "size": size * length_scale,
            "side_axis": -1 if side is None else int(side["axis"]),
            "side_sign": 1 if side is None else int(side["sign"]),
        }

    names, muscle_of, force, l0, ls, penn = [], [], [], [], [], []
    point_body, point_local, seg_start, seg_bundle = [], [], [], []
    rows = {t: {"segment": [], "name": []} for t in _OBSTACLE_TYPES}
    for b, bundle in enumerate(raw["bundles"]):
        name = bundle["name"]
        where = f"{path}: bundle {name!r}"
        values = [bundle["max_isometric_force_N"], bundle["optimal_fibre_length_m"], bundle["tendon_slack_length_m"]]
        if not all(np.isfinite(values)) or values[0] <= 0 or values[1] <= 0 or values[2] < 0:
            raise DataFileError(
                f"{where}: max isometric force {values[0]} N and optimal fibre length {values[1]} m must be positive, "
                f"tendon slack length {values[2]} m non-negative"
            )
        pts = bundle["points"]
        if len(pts) < 2:
            raise DataFileError(f"{where}: a path needs at least an origin and an insertion, it has {len(pts)} point(s)")
        first = len(point_body)
        for p in pts:
            if p["body"] not in body_index:
                raise DataFileError(f"{where}: a path point is fixed in unknown body {p['body']!r} (bodies: {', '.join(bodies)})")
            point_body.append(body_index[p["body"]])
            point_local.append(np.asarray(p["position"], float) * length_scale)
        first_segment = len(seg_start)
        for k in range(len(pts) - 1):
            seg_start.append(first + k)
            seg_bundle.append(b)
        for wrap in bundle.get("wraps", []):
            obj = wrap_objects.get(wrap["object"])
            if obj is None:
                raise DataFileError(f"{where}: wraps over unknown object {wrap['object']!r}")
            if not 0 <= wrap["segment"] < len(pts) - 1:
                raise DataFileError(f"{where}: wrap over {wrap['object']!r} names segment {wrap['segment']}, the path has {len(pts) - 1}")
            rows[obj["type"]]["segment"].append(first_segment + wrap["segment"])
            rows[obj["type"]]["name"].append(wrap["object"])
        names.append(name)
        muscle_of.append(bundle["muscle"])
        force.append(values[0])
        l0.append(values[1] * length_scale)
        ls.append(values[2] * length_scale)
        penn.append(float(bundle.get("pennation_rad", 0.0)))

    obstacles = {}
    for kind, r in rows.items():
        objs = [wrap_objects[n] for n in r["name"]]
        obstacles[kind] = ObstacleRows(
            segment=_frozen(r["segment"], int),
            body=_frozen([body_index[o["body"]] for o in objs], int),
            rotation=_frozen([o["rotation"] for o in objs]).reshape(-1, 3, 3),
            translation=_frozen([o["translation"] for o in objs]).reshape(-1, 3),
            size=_frozen([o["size"] for o in objs]).reshape((-1, 3) if kind == "ellipsoid" else (-1,)),
            side_axis=_frozen([o["side_axis"] for o in objs], int),
            side_sign=_frozen([o["side_sign"] for o in objs], int),
            name=tuple(r["name"]),
        )
    if len(set(names)) != len(names):
        raise DataFileError(f"{path}: bundle names are not unique")
    muscles = tuple(m["name"] for m in raw["muscles"])
    unknown = sorted(set(muscle_of) - set(muscles))
    if unknown:
        raise DataFileError(f"{path}: bundle(s) of unknown muscle {unknown[0]!r}")
    hill = HillParameters(
        max_isometric_force_N=_frozen(force),
        optimal_fibre_length_m=_frozen(l0),
        tendon_slack_length_m=_frozen(ls),
        pennation_rad=_frozen(penn),
    )
    muscle_set = MuscleSet(
        name=str(raw.get("set", Path(path).stem)),
        bundles=tuple(names),
        muscles=muscles,
        bundle_muscle=tuple(muscle_of),
        hill=hill,
        das4_hill=hill,
        bodies=tuple(bodies),
        point_body=_frozen(point_body, int),
        point_local=_frozen(point_local).reshape(-1, 3),
        segment_start=_frozen(seg_start, int),
        segment_bundle=_frozen(seg_bundle, int),
        obstacles=MappingProxyType(obstacles),
        wrap_objects=MappingProxyType(wrap_objects),
        source=Path(path),
    )
    _check_points_outside_own_obstacles(muscle_set, path)
    return muscle_set


def _check_points_outside_own_obstacles(ms: MuscleSet, path) -> None:
    """A path point fixed in an obstacle's own body must not lie inside that obstacle."""
    for kind, rows in ms.obstacles.items():
        for k in range(len(rows.segment)):
            seg = rows.segment[k]
            for end in (ms.segment_start[seg], ms.segment_start[seg] + 1):
                if ms.point_body[end] != rows.body[k]:
                    continue
                local = rows.rotation[k].T @ (ms.point_local[end] - rows.translation[k])
                if _inside(kind, local, rows.size[k]):
                    bundle = ms.bundles[ms.segment_bundle[seg]]
                    raise DataFileError(
                        f"{path}: bundle {bundle!r}: path point {end - _first_point(ms, seg)} lies inside the {kind} "
                        f"{rows.name[k]!r} of its own body; move the point or the obstacle"
                    )


def _first_point(ms: MuscleSet, seg: int) -> int:
    b = ms.segment_bundle[seg]
    return int(ms.segment_start[np.argmax(ms.segment_bundle == b)])


def _inside(kind: str, p: np.ndarray, size) -> bool:
    if kind == "sphere":
        return bool(np.linalg.norm(p) < size * (1 - 1e-9))
    if kind == "cylinder":
        return bool(np.hypot(p[0], p[1]) < size * (1 - 1e-9))
    return bool(np.sum((p / size) ** 2) < 1 - 1e-9)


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
    """The numpy twin of ``shoulder.native.PathWorkspace``, with the same buffers, filled by :func:`_evaluate`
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
    from .native import PathKernel

    return PathKernel(ms)


def _paths_workspace(model, data):
    """The compiled paths' buffers of this workspace (made on first use; their numpy twin without the kernels)."""
    ms = _require_muscles(model, data)
    ws = data.paths
    if ws is None or ws.muscle_set is not ms:
        from . import native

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


def _evaluate_all(model, data, q, *, jacobians: bool):
    """(length, points, segment lengths, tangents, wraps, inside, W or None, J or None) at q, copied out."""
    ws = _evaluate_compiled(model, data, q, jacobians=jacobians)
    J = data.pin_data.J[None] * ws.support[:, None, :] if jacobians else None
    return (
        ws.length.copy(),
        ws.points.copy(),
        ws.segment_length.copy(),
        {k: v.copy() for k, v in ws.tangents.items()},
        {k: v.astype(bool) for k, v in ws.wraps.items()},
        {k: v.astype(bool) for k, v in ws.inside.items()},
        ws.W.copy() if jacobians else None,
        J,
    )


def path_state(model, data, q) -> PathState:
    """Every bundle's path at configuration q (lengths, points, tangent points, wrap flags)."""
    length, points, seg_len, tangents, wraps, inside, _, _ = _evaluate_all(model, data, q, jacobians=False)
    return PathState(
        length=length,
        points=points,
        tangents=MappingProxyType(tangents),
        wraps=MappingProxyType(wraps),
        inside=MappingProxyType(inside),
        segment_length=seg_len,
    )


def bundle_lengths(model, data, q) -> np.ndarray:
    """Musculotendon length of every bundle, (nb,) metres, in the order of ``model.bundles``."""
    return _evaluate_all(model, data, q, jacobians=False)[0]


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
