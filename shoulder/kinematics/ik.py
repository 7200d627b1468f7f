"""Marker-based inverse kinematics with the scapulothoracic constraint held exactly.

:func:`solve_ik` turns marker trajectories, mapped to model markers by a
:class:`shoulder.kinematics.marker_map.MarkerMap`, into a :class:`shoulder.Motion`:

1. **Gaps.** A sample that is NaN (an empty cell), or exactly (0, 0, 0) for a marker that is not
   at the origin in every frame (files that write zeros for dropouts), is missing: it is left out
   of that frame's fit. Where that leaves the pose undetermined, the missing marker is
   interpolated (linearly, in the thorax frame) across gaps of at most ``max_gap_s``; longer
   gaps, or gaps at the ends, stop with an error naming marker and frames.
2. **Thorax.** Its pose in the laboratory, per frame, is the weighted rigid least-squares fit
   (Kabsch) of the mapped thorax markers onto the model's. Laboratory frames with any vertical
   axis and files already relative to the thorax (IJ at the origin) are alike to it; the
   laboratory's vertical (the thorax's y axis there, or ``up`` of the map) is recorded.
3. **Coordinates.** Per frame, the weighted least squares of the other markers (in the thorax
   frame) over the model's coordinates: SC, AC and the GH rotation (the GH translation is 0),
   elbow and forearm. Gauss-Newton steps on Pinocchio's joint Jacobians solve the KKT system of
   the linearised problem with the two scapulothoracic constraints (TS and AI on the thorax
   ellipsoid, :mod:`shoulder.scapulothoracic`) as equalities; the hinges' ranges are active-set
   bounds; then Gauss-Newton projection steps put the contact points on the ellipsoid to
   1e-12 m. Each frame starts from the last.
4. **Holds.** Coordinates that no mapped marker determines are held, with one warning naming
   them: elbow flexion and forearm pronation without forearm markers, and the clavicle's axial
   rotation (the rotation about the SC-AC joint axis, which moves nothing but clavicle markers)
   without a clavicle marker off that axis. The clavicle follows the rhythm of Ludewig et al.
   (2009) by default, as :func:`shoulder.io.motion_files.angles_from_landmarks` does.
5. **Motion.** The solution (each segment's rotation as a quaternion, and the hinge angles) is
   low-pass filtered without lag (:func:`shoulder.io.motion_files.lowpass`), turned into ISB angles and given
   to :func:`shoulder.motion_from_angles`, which holds the constraint exactly again and takes the
   rates and accelerations.

References
----------
Ludewig PM, Phadke V, Braman JP, et al. Motion of the shoulder complex during multiplanar humeral
elevation. J Bone Joint Surg Am 91(2):378-389, 2009.
Lu TW, O'Connor JJ. Bone position estimation from skin marker co-ordinates using global
optimisation with joint constraints. J Biomech 32(2):129-134, 1999.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field
from typing import Mapping

import numpy as np
import pinocchio as pin

from shoulder.errors import ConstraintError, MarkerMapError, MotionError, UndeterminedCoordinateWarning
from shoulder.kinematics.ik_motion import motion_from_solution
from shoulder.kinematics.marker_map import MarkerMap
from shoulder.kinematics.motion import ANGLE_NAMES, Motion, motion_from_angles
from shoulder.kinematics.scapulothoracic import contact_setup
from shoulder.kinematics.thorax_fit import detect_up, fill_gaps, fit_thorax, gap_error, missing_samples, thorax_pose
from shoulder.math.filters import DEFAULT_CUTOFF_HZ
from shoulder.model.markers import MarkerTerms, marker_positions, model_markers
from shoulder.model.model import Model

__all__ = ["HOLDABLE", "IKResult", "fit_thorax", "solve_ik"]

HOLDABLE = ("clavicle_axial_rotation", "elbow_flexion", "forearm_pronation")
"""Coordinates that may be held when the markers do not determine them."""

DEFAULT_HOLD = {"clavicle_axial_rotation": "rhythm", "elbow_flexion": 0.0, "forearm_pronation": np.pi / 2}
"""Their values when held: the Ludewig rhythm, the extended elbow, the neutral forearm (rad)."""

CONSTRAINT_TOLERANCE_M = 1e-10
"""Largest |scapulothoracic residual| a solved frame may keep, m (the steps' own accuracy is about 1e-15 m)."""
_RANK_TOLERANCE = 1e-4  # σ_min/σ_max below which a direction counts as undetermined
_AXIS_LEVER_M = 0.005  # a clavicle marker nearer its joint axis than this does not show axial rotation
_BLOCKS = {"sc": "clavicle", "ac": "scapula", "gh": "humerus", "hu": "elbow_flexion", "ru": "forearm_pronation"}


@dataclass(frozen=True, eq=False)
class IKResult:
    """What :func:`solve_ik` found.

    Attributes
    ----------
    t : ndarray, shape (n,)
        Times, s.
    q : ndarray, shape (n, nq)
        The per-frame solution (before filtering).
    labels, model_markers : tuple of str
        The mapped file labels and their model markers, in the order of the residual columns.
    residuals_m : ndarray, shape (n, k)
        Distance between each measured and model marker per frame, m; NaN where the marker is missing.
    filled : ndarray of bool, shape (n, k)
        Samples interpolated across a gap (their residual is NaN).
    held : dict of str to float or str
        Held coordinates and their values (rad, or ``"rhythm"``).
    thorax_rotation, thorax_origin : ndarray, shape (n, 3, 3) and (n, 3)
        The thorax frame in the laboratory (x_lab = R x_thorax + o), m.
    up, up_detected : str
        The laboratory's vertical axis used (from the map, or detected) and the one the thorax shows.
    thorax_tilt_deg : ndarray, shape (n,)
        Angle between the thorax's y axis and the laboratory vertical, degrees.
    iterations : ndarray, shape (n,)
        Gauss-Newton iterations per frame.
    constraint_m : ndarray, shape (n,)
        Largest |scapulothoracic residual| per frame after projection, m.
    motion : Motion
        The filtered motion.
    cutoff_hz : float or None
        The filter's cut-off.
    marker_map : MarkerMap
    method : str
        ``"sequential"`` or ``"batch"``.
    """

    t: np.ndarray
    q: np.ndarray
    labels: tuple[str, ...]
    model_markers: tuple[str, ...]
    residuals_m: np.ndarray
    filled: np.ndarray
    held: Mapping[str, object]
    thorax_rotation: np.ndarray
    thorax_origin: np.ndarray
    up: str
    up_detected: str
    thorax_tilt_deg: np.ndarray
    iterations: np.ndarray
    constraint_m: np.ndarray
    motion: Motion
    cutoff_hz: float | None
    marker_map: MarkerMap
    notes: tuple[str, ...] = field(default=())
    method: str = "sequential"

    @property
    def residuals_mm(self) -> np.ndarray:
        """:attr:`residuals_m` in millimetres, (n, k)."""
        return 1e3 * self.residuals_m

    def rms_mm(self) -> float:
        """Root mean square of every measured residual, mm."""
        r = self.residuals_mm[np.isfinite(self.residuals_mm)]
        return float(np.sqrt(np.mean(r**2))) if r.size else float("nan")

    def metadata(self) -> dict:
        """A JSON-ready record: map, weights, filter, holds, laboratory vertical, residual summary."""
        res = self.residuals_mm
        return {
            "marker_map": self.marker_map.describe(),
            "cutoff_hz": self.cutoff_hz,
            "method": self.method,
            "held": {k: (v if isinstance(v, str) else float(np.rad2deg(v))) for k, v in self.held.items()},
            "held_units": "degrees (or 'rhythm')",
            "up": self.up,
            "up_detected": self.up_detected,
            "rms_residual_mm": self.rms_mm(),
            "max_residual_mm": float(np.nanmax(res)) if np.isfinite(res).any() else None,
            "missing_samples": int((~np.isfinite(res)).sum()),
            "interpolated_samples": int(self.filled.sum()),
            "max_constraint_m": float(self.constraint_m.max()),
            "notes": list(self.notes),
        }


# ----------------------------------------------------------------------------------------------
# The solver


try:  # LAPACK's dgesv without numpy.linalg's per-call checks: a third of the cost for these 10 x 10 systems
    from scipy.linalg.lapack import dgesv as _dgesv

    def _solve(K, rhs):
        lu, piv, x, info = _dgesv(K, rhs)
        if info != 0:
            raise np.linalg.LinAlgError(f"singular KKT matrix (dgesv info {info})")
        return x

except ImportError:  # pragma: no cover - SciPy is optional
    _solve = np.linalg.solve


class _Solver:
    """Per-trial constants of the frame-by-frame solve: free directions, marker points, contact points.

    The markers' points and the two contact points are "terms" fixed in joints. Per linearisation,
    their world positions P come from the joints' placements, and the rows of their Jacobians from
    [I, −[p]×] times the joint's world Jacobian restricted to its support, times the free directions
    T (nv, nf), all as a few array operations.
    """

    def __init__(self, model: Model, names, weights, hold: Mapping[str, object]):
        self.model = model
        pm = self.pm = model.pin_model
        self.pd = pm.createData()
        terms = MarkerTerms(model, names)
        c = self.contacts = contact_setup(model)
        self.k = len(names)
        joint = np.concatenate([terms.joint, np.asarray(c.joints, int)])
        local = np.vstack([terms.local, c.local])
        self.nt = len(joint)
        self.joints = tuple(sorted(set(joint.tolist())))
        self.jidx = np.searchsorted(self.joints, joint)
        self.local4 = np.column_stack([local, np.ones(len(local))])
        self.mean = terms.mean  # (k, T)
        self.sw = np.sqrt(np.asarray(weights, float))
        j = model.joints
        self.j_sc, self.j_ac, self.j_gh = pm.getJointId("sc"), pm.getJointId("ac"), pm.getJointId("gh")
        t_ac = np.asarray(pm.jointPlacements[pm.getJointId("ac")].translation)
        self.u = t_ac / np.linalg.norm(t_ac)  # the clavicle's axial direction, clavicle (sc joint) frame
        cols = []  # free tangent directions, (nv,) each
        for name in ("sc", "ac", "gh", "hu", "ru"):
            jt = j[name]
            if name == "sc":
                basis = np.eye(3) if "clavicle_axial_rotation" not in hold else np.linalg.svd(self.u[None])[2][1:]
                for b in basis:
                    col = np.zeros(pm.nv)
                    col[jt.idx_v : jt.idx_v + 3] = b
                    cols.append((name, col))
            elif name in ("ac", "gh"):
                start = jt.idx_v + (3 if name == "gh" else 0)
                for i in range(3):
                    col = np.zeros(pm.nv)
                    col[start + i] = 1.0
                    cols.append((name, col))
            elif _BLOCKS[name] not in hold:
                col = np.zeros(pm.nv)
                col[jt.idx_v] = 1.0
                cols.append((name, col))
        self.col_joint = tuple(n for n, _ in cols)
        self.T = np.array([col for _, col in cols]).T  # (nv, nf)
        self.nf = self.T.shape[1]
        from shoulder.model.model import support_mask

        self.masks = np.array([support_mask(pm, jj) for jj in self.joints])  # (J, nv)
        self.bounds = []  # (free column, q index, lo, hi) of the hinges
        for kk, name in enumerate(self.col_joint):
            if name in ("hu", "ru"):
                jt = j[name]
                self.bounds.append((kk, jt.idx_q, float(jt.range_rad[0, 0]), float(jt.range_rad[0, 1])))
        self._bound_q = {col: iq for col, iq, _, _ in self.bounds}
        self.A = {b: np.asarray(f.rotation) for b, f in model.isb_frames.items()}
        U = np.array([[0.0, -self.u[2], self.u[1]], [self.u[2], 0.0, -self.u[0]], [-self.u[1], self.u[0], 0.0]])
        A2 = self.A["clavicle"][:, :2]
        self._axial_terms = np.stack([A2, U @ A2, U @ U @ A2])  # (3 terms, 3, 2)
        self._centre, self._inv = tuple(map(float, c.centre)), tuple(map(float, c.inv_radii_sq))
        self._rows0 = np.zeros((self.nt, 3, 6))
        self._rows0[:, :, :3] = np.eye(3)
        # (−[p]×)_ab = sign · p_c, placed at column 3 + b of the row block [I, −[p]×]
        self._ra, self._rb = np.array([0, 0, 1, 1, 2, 2]), 3 + np.array([1, 2, 0, 2, 0, 1])
        self._rc, self._rs = np.array([2, 1, 2, 0, 1, 0]), np.array([1.0, -1.0, -1.0, 1.0, 1.0, -1.0])
        self.T_joint = self.masks[:, :, None] * self.T[None]  # (J, nv, nf): free directions on each joint's support

    def weights(self, y, w):
        """The per-frame constants of :meth:`linearise`: (Wm (k, T_markers), s·y (k, 3)) for targets y and weights w (k,)."""
        s = self.sw * np.sqrt(w)
        return self.mean * s[:, None], s[:, None] * y

    def linearise(self, q, y, w, frame=None):
        """Weighted residual (3k,), its Jacobian (3k, nf), constraint φ (2,) and its Jacobian (2, nf).

        ``frame`` is :meth:`weights` of (y, w), computed once per frame by the caller.
        """
        pd = self.pd
        pin.computeJointJacobians(self.pm, pd, q)
        P = self._points(pd)
        rows = self._rows0.copy()
        rows[:, self._ra, self._rb] = P[:, self._rc] * self._rs  # [I, −[p]×] per point
        Jp = rows @ (np.asarray(pd.J) @ self.T_joint)[self.jidx]  # (T, 3, nf)
        nm = self.nt - 2
        Wm, sy = self.weights(y, w) if frame is None else frame
        r = (Wm @ P[:nm] - sy).ravel()
        J = (Wm @ Jp[:nm].reshape(nm, -1)).reshape(3 * self.k, self.nf)
        phi, grad = self._contact(P[nm:])
        G = np.einsum("ka,kaf->kf", grad, Jp[nm:])
        return r, J, phi, G

    def _points(self, pd) -> np.ndarray:
        """World positions (T, 3) of the marker points and the two contact points (last)."""
        oMi = pd.oMi
        M = np.array([oMi[jj].homogeneous for jj in self.joints])[self.jidx, :3]  # (T, 3, 4)
        return (M @ self.local4[:, :, None])[:, :, 0]

    def _contact(self, p):
        """φ (2,) and ∂φ/∂p (2, 3) of the two contact points p (2, 3), in scalar arithmetic (faster for two points).

        The same formulas as :func:`shoulder.kinematics.scapulothoracic.ellipsoid_gradient`.
        """
        cx, cy, cz = self._centre
        ix, iy, iz = self._inv
        phi, grad = [0.0, 0.0], []
        for i, (px, py, pz) in enumerate(p.tolist()):
            dx, dy, dz = px - cx, py - cy, pz - cz
            rho = math.sqrt(dx * dx + dy * dy + dz * dz)
            sigma = math.sqrt(dx * dx * ix + dy * dy * iy + dz * dz * iz)
            phi[i] = rho * (1.0 - 1.0 / sigma)
            alpha, beta = (1.0 - 1.0 / sigma) / rho, rho / (sigma * sigma * sigma)
            grad.append((dx * (beta * ix + alpha), dy * (beta * iy + alpha), dz * (beta * iz + alpha)))
        return np.array(phi), np.array(grad)

    def constraints(self, q) -> np.ndarray:
        """max |φ| (m) of each configuration of q (n, nq), from forward kinematics only."""
        c, pm, pd = self.contacts, self.pm, self.pd
        p = np.empty((len(q), 2, 3))
        for k, qk in enumerate(q):
            pin.forwardKinematics(pm, pd, qk)
            M = pd.oMi[c.joints[0]]
            p[k] = c.local @ M.rotation.T + M.translation
        d = p - c.centre
        phi = np.sqrt((d * d).sum(axis=2)) * (1.0 - 1.0 / np.sqrt((d * d) @ c.inv_radii_sq))
        return np.abs(phi).max(axis=1)

    def solve_frame(self, q, y, w, *, max_iterations=30, step_tol=1e-4):
        """Gauss-Newton on the markers with the linearised constraints as equalities (KKT).

        Returns (q, iterations, max |φ|). It stops when the last step was below ``step_tol`` (rad)
        and both contact points are on the ellipsoid to :data:`CONSTRAINT_TOLERANCE_M`.
        """
        pm, nf = self.pm, self.nf
        pinned: dict[int, float] = {}
        last = np.inf
        K = np.zeros((nf + 2 + len(self.bounds), nf + 2 + len(self.bounds)))
        eye = np.eye(nf)
        frame = self.weights(y, w)
        for it in range(max_iterations):
            r, J, phi, G = self.linearise(q, y, w, frame)
            err = float(np.abs(phi).max())
            if last < step_tol and err <= CONSTRAINT_TOLERANCE_M:
                return q, it, err
            m = 2 + len(pinned)
            H = J.T @ J
            H.flat[:: nf + 1] += 1e-10 * (np.trace(H) / nf + 1e-6)
            K[:nf, :nf] = H
            K[nf : nf + 2, :nf], K[:nf, nf : nf + 2] = G, G.T
            rhs = np.concatenate([-J.T @ r, -phi, np.zeros(len(pinned))])
            for i, (col, value) in enumerate(pinned.items()):
                K[nf + 2 + i, :nf], K[:nf, nf + 2 + i] = eye[col], eye[col]
                rhs[nf + 2 + i] = value - q[self._bound_q[col]]
            dx = _solve(K[: nf + m, : nf + m], rhs)[:nf]
            big = float(np.abs(dx).max())
            if big > 0.3:
                dx *= 0.3 / big
            q_new = pin.integrate(pm, q, self.T @ dx)
            hit = False
            for col, iq, lo, hi in self.bounds:
                if col not in pinned and (q_new[iq] < lo - 1e-12 or q_new[iq] > hi + 1e-12):
                    pinned[col] = min(max(q_new[iq], lo), hi)
                    hit = True
            if hit:
                K[:] = 0.0
                continue  # re-solve with the bound as an equality
            converging = big < 30.0 * step_tol and big < 0.1 * last  # the next step would be below step_tol
            q, last = q_new, big
            if big < step_tol or converging:
                # the constraint, linearised in the step, is off by O(step²): correct it with the same G
                # (a second-order correction); every frame is checked again at the end
                return self._correct(q, G), it + 1, err
        q, err = self.project(q)
        return q, max_iterations, err

    def _correct(self, q, G):
        """One minimum-norm step −Gᵀ(GGᵀ)⁻¹φ(q) with the last G, if max|φ(q)| > :data:`CONSTRAINT_TOLERANCE_M`.

        It takes the O(step²) error of the linearised constraint to O(step³); :func:`_solve_frames`
        checks every frame afterwards and projects any still above the tolerance.
        """
        pm, pd = self.pm, self.pd
        pin.forwardKinematics(pm, pd, q)
        phi = self._contact(self._points(pd)[self.nt - 2 :])[0]
        if abs(phi[0]) <= CONSTRAINT_TOLERANCE_M and abs(phi[1]) <= CONSTRAINT_TOLERANCE_M:
            return q
        (a, b), (_, d) = G @ G.T
        det = a * d - b * b
        y = np.array([d * phi[0] - b * phi[1], a * phi[1] - b * phi[0]]) / det  # (GGᵀ)⁻¹ φ
        return pin.integrate(pm, q, self.T @ (-(y @ G)))

    def project(self, q, max_iterations=20):
        """Minimum-norm Gauss-Newton steps on the free directions until both contact points are on the ellipsoid."""
        zero_y, zero_w, err = np.zeros((self.k, 3)), np.zeros(self.k), np.inf
        for _ in range(max_iterations):
            _, _, phi, G = self.linearise(q, zero_y, zero_w)
            err = float(np.abs(phi).max())
            if err <= CONSTRAINT_TOLERANCE_M:
                break
            q = pin.integrate(self.pm, q, self.T @ (-G.T @ np.linalg.solve(G @ G.T, phi)))
        return q, err

    def rank_deficiency(self, q, present):
        """None if the markers ``present`` (k,) bool determine every free direction at q, else the null direction (nv,)."""
        r, J, phi, G = self.linearise(q, np.zeros((len(present), 3)), present.astype(float))
        N = np.linalg.svd(G)[2][2:].T  # (nf, nf-2): directions that keep the constraint
        s, V = np.linalg.svd(J @ N)[1:]
        if len(s) < N.shape[1] or s[-1] < _RANK_TOLERANCE * max(s[0], 1e-12):
            return self.T @ (N @ V[-1])
        return None

    def name_direction(self, dv) -> str:
        """The coordinate a null direction (nv,) mostly turns: a block of :data:`_BLOCKS` or the clavicle's axial rotation."""
        best, name = -1.0, ""
        for jname, jt in self.model.joints.items():
            start = jt.idx_v + (3 if jname == "gh" else 0)
            part = dv[start : start + (1 if jt.kind == "revolute" else 3)]
            size = float(np.linalg.norm(part))
            label = _BLOCKS[jname]
            if jname == "sc" and size > 0 and abs(part @ self.u) > 0.9 * size:
                label = "clavicle_axial_rotation"
            if size > best:
                best, name = size, label
        return name

    def hold_clavicle_axial(self, q, value):
        """Turn the clavicle about its SC-AC joint axis to the held ISB axial rotation (``"rhythm"`` or rad).

        The AC joint turns back by as much, so the scapula, the humerus and the contact points do
        not move: only the clavicle's axial rotation changes. With U = [u]× and the turn δ, the
        clavicle's rotation is R_c (I + sin δ U + (1 − cos δ) U²), so the ISB Y-X-Z angle
        z = atan2(E10, E11) of E = A_tᵀ R_c (...) A_c reaches ``value`` where
        α + β sin δ + γ (1 − cos δ) = 0, solved in closed form.
        """
        pm, pd = self.pm, self.pd
        pin.forwardKinematics(pm, pd, q)
        if value == "rhythm":
            E = self.A["thorax"].T @ pd.oMi[self.j_gh].rotation @ self.A["humerus"]
            value = _rhythm_axial(float(np.arccos(min(max(E[1, 1], -1.0), 1.0))))
        R_c = pd.oMi[self.j_sc].rotation
        row = self.A["thorax"][:, 1] @ R_c
        (a0, b0), (a1, b1), (a2, b2) = row @ self._axial_terms  # (3, 2): E10 and E11 of I, U and U²
        c, s = np.cos(value), np.sin(value)
        alpha, beta, gamma = a0 * c - b0 * s, a1 * c - b1 * s, a2 * c - b2 * s
        rho = np.hypot(beta, gamma)
        v = -(alpha + gamma) / rho
        if not abs(v) <= 1.0:
            raise ConstraintError(f"the clavicle cannot reach the held axial rotation {np.rad2deg(value):.1f}° about its SC-AC joint axis")
        phi = np.arctan2(-gamma, beta)
        best = None
        for delta in (np.arcsin(v) - phi, np.pi - np.arcsin(v) - phi):
            delta = (delta + np.pi) % (2 * np.pi) - np.pi
            sd, cd = np.sin(delta), 1.0 - np.cos(delta)
            a, b = a0 + sd * a1 + cd * a2, b0 + sd * b1 + cd * b2
            if a * s + b * c > 0 and (best is None or abs(delta) < abs(best)):
                best = delta
        jsc, jac = self.model.joints["sc"], self.model.joints["ac"]
        dv = np.zeros(pm.nv)
        dv[jsc.idx_v : jsc.idx_v + 3] = best * self.u
        dv[jac.idx_v : jac.idx_v + 3] = -best * (pd.oMi[self.j_ac].rotation.T @ (R_c @ self.u))
        return pin.integrate(pm, q, dv)


# ----------------------------------------------------------------------------------------------
# A trial


def _initial_pose(model: Model, hold, elevation_deg=30.0, plane_deg=0.0) -> np.ndarray:
    """A configuration on the constraint: the rhythm at ``elevation_deg`` in the plane ``plane_deg``."""
    from shoulder.kinematics.rhythm import girdle_rhythm

    angles = np.zeros((1, len(ANGLE_NAMES)))
    e = np.deg2rad(elevation_deg)
    angles[0, :6] = girdle_rhythm(np.array([e]))[0][0]
    angles[0, 6], angles[0, 7] = np.deg2rad(plane_deg), -e
    angles[0, 9] = float(hold.get("elbow_flexion", DEFAULT_HOLD["elbow_flexion"]))
    angles[0, 10] = float(hold.get("forearm_pronation", DEFAULT_HOLD["forearm_pronation"]))
    zero = np.zeros_like(angles)
    return motion_from_angles(model, np.zeros(1), angles, zero, zero, source="initial pose", check_ranges=False).q[0]


def _choose_holds(model, names, weights, hold, q0, source, labels):
    """Which coordinates to hold: the user's, those no marker can move, and those the Jacobian finds undetermined."""
    table = model_markers(model)
    bodies = {p.body for n in names for p in table[n].points}
    pm = model.pin_model
    t_ac = np.asarray(pm.jointPlacements[pm.getJointId("ac")].translation)
    u = t_ac / np.linalg.norm(t_ac)
    lever = [np.linalg.norm(p.position - (p.position @ u) * u) for n in names for p in table[n].points if p.body == "clavicle"]
    auto = []
    if not ({"ulna", "radius"} & bodies):
        auto.append("elbow_flexion")
    if "radius" not in bodies:
        auto.append("forearm_pronation")
    if not any(d > _AXIS_LEVER_M for d in lever):
        auto.append("clavicle_axial_rotation")
    held = {k: hold[k] for k in hold}
    for k in auto:
        held.setdefault(k, DEFAULT_HOLD[k])
    undetermined = [k for k in auto if k not in hold]
    present = np.ones(len(names), bool)
    for _ in range(len(HOLDABLE) + 1):
        solver = _Solver(model, names, weights, held)
        dv = solver.rank_deficiency(q0, present)
        if dv is None:
            return solver, held, undetermined
        what = solver.name_direction(dv)
        if what in HOLDABLE and what not in held:
            held[what] = DEFAULT_HOLD[what]
            undetermined.append(what)
            continue
        on = [f"{lab} = {n}" for lab, n in zip(labels, names) if what.split("_")[0] in table[n].bodies or (what == "humerus" and "humerus" in table[n].bodies)]
        raise MarkerMapError(
            f"{source}: the map leaves the {what.replace('_', ' ')} undetermined (markers on it: {', '.join(on) or 'none'}); "
            "map more markers of that body, not on one line with its joint"
        )
    raise MarkerMapError(f"{source}: the map leaves the pose undetermined")


def _check_patterns(solver, q0, y, missing, max_gap, t, labels, source):
    """Fill short gaps where the markers left leave the pose undetermined; raise for long ones."""
    bad = np.zeros(len(t), bool)
    what = {}
    for pattern in {tuple(r) for r in missing}:
        if not any(pattern):
            continue
        dv = solver.rank_deficiency(q0, ~np.array(pattern))
        if dv is not None:
            rows = np.all(missing == np.array(pattern), axis=1)
            bad |= rows
            what[pattern] = solver.name_direction(dv)
    if not bad.any():
        return y, missing, np.zeros_like(missing)
    y, missing, filled, failed = fill_gaps(y, missing, bad, max_gap)
    still = np.zeros(len(t), bool)
    name = "the pose"
    for pattern in {tuple(r) for r in missing[bad]}:
        if any(pattern):
            dv = solver.rank_deficiency(q0, ~np.array(pattern))
            if dv is not None:
                still |= np.all(missing == np.array(pattern), axis=1)
                name = f"the {solver.name_direction(dv).replace('_', ' ')}"
    if still.any():
        raise gap_error(source, t, labels, failed, still, name)
    return y, missing, filled


def solve_ik(
    model: Model,
    trajectories,
    marker_map: MarkerMap,
    *,
    hold: Mapping[str, float | str] | None = None,
    cutoff_hz: float | None = DEFAULT_CUTOFF_HZ,
    max_gap_s: float = 0.1,
    method: str = "sequential",
) -> IKResult:
    """Inverse kinematics of marker trajectories (see the module's description).

    Parameters
    ----------
    model : Model
    trajectories : shoulder.io.motion_files.Markers
        From :func:`shoulder.io.motion_files.read_marker_file` (m, any laboratory axes; NaN or zeros for gaps):
        anything with ``t``, ``positions_m`` (label -> (n, 3)), ``rate_hz`` and ``source``.
    marker_map : MarkerMap
        File labels -> model markers, weights and the laboratory's vertical.
    hold : mapping, optional
        Coordinates to hold and their values: ``elbow_flexion`` and ``forearm_pronation`` in rad,
        ``clavicle_axial_rotation`` in rad (the ISB clavicle Z angle) or ``"rhythm"``. Undetermined
        ones not named here are held at :data:`DEFAULT_HOLD`, with one
        :class:`~shoulder.errors.UndeterminedCoordinateWarning`.
    cutoff_hz : float or None
        Cut-off of the zero-lag low-pass filter of the solution (None: unfiltered).
    max_gap_s : float
        Longest gap, s, interpolated where the markers left leave the pose undetermined.
    method : {"sequential", "batch"}
        Frame by frame, each from the last (the default), or key frames in order and the frames
        between them together (:mod:`shoulder.ik_batch`, faster, the same solution to the step tolerance).

    Returns
    -------
    IKResult

    Raises
    ------
    MarkerMapError
        A mapped label not in the file, or a map that leaves a body undetermined.
    MotionError
        Too few frames, units that do not fit, a gap too long where the pose is undetermined.
    """
    source = trajectories.source
    if method not in ("sequential", "batch"):
        raise ValueError(f"method={method!r}: use 'sequential' or 'batch'")
    hold = dict(hold or {})
    for k, v in hold.items():
        if k not in HOLDABLE:
            raise ValueError(f"hold: unknown coordinate {k!r}; these can be held: {', '.join(HOLDABLE)}")
        if not (v == "rhythm" and k == "clavicle_axial_rotation") and not (isinstance(v, (int, float)) and np.isfinite(v)):
            raise ValueError(f"hold: {k} = {v!r} must be an angle in rad" + (" or 'rhythm'" if k == "clavicle_axial_rotation" else ""))
    t = np.asarray(trajectories.t, float)
    if len(t) < 3:
        raise MotionError(f"{source}: {len(t)} frame(s); at least 3 are needed to differentiate the motion")
    selected = marker_map.select(trajectories)
    labels = tuple(selected)
    names = tuple(marker_map.markers[lab] for lab in labels)
    w0 = np.array([marker_map.weights[lab] for lab in labels])
    y = np.stack([selected[lab] for lab in labels], axis=1)  # (n, k, 3) lab, m
    missing = missing_samples(y)
    for j, lab in enumerate(labels):
        if missing[:, j].all():
            raise MotionError(f"{source}: marker {lab!r} (mapped to {names[j]}) is missing in every frame; remove it from the map {marker_map.source}")
    max_gap = max(0, int(round(max_gap_s * trajectories.rate_hz)))
    R, o, thorax_idx, thorax_filled = thorax_pose(model, names, y, missing, w0, max_gap, t, labels, source)
    y_th = np.einsum("nji,nkj->nki", R, y - o[:, None, :])  # thorax frame
    others = [j for j in range(len(labels)) if j not in thorax_idx]
    if not others:
        raise MarkerMapError(f"{marker_map.source}: the map has thorax markers only; map markers of the scapula and humerus")
    sub_names, sub_labels = tuple(names[j] for j in others), tuple(labels[j] for j in others)
    q0 = _initial_pose(model, hold)
    solver, held, undetermined = _choose_holds(model, sub_names, w0[others], hold, q0, marker_map.source, sub_labels)
    if undetermined:
        shown = ", ".join(f"{k} = {v if isinstance(v, str) else f'{np.rad2deg(v):g} deg'}" for k, v in held.items() if k in undetermined)
        warnings.warn(f"{source}: no mapped marker determines {shown}; held there (set them with hold=... or --hold NAME=DEG)", UndeterminedCoordinateWarning, stacklevel=2)
    q0 = _initial_pose(model, held)
    ys, miss, filled = _check_patterns(solver, q0, y_th[:, others], missing[:, others], max_gap, t, sub_labels, source)
    q, iterations, constraint = _solve_frames(solver, held, q0, ys, miss, method)
    filled_all = np.zeros_like(missing)
    filled_all[:, others], filled_all[:, thorax_idx] = filled, thorax_filled
    positions = marker_positions(model, q, names)
    residuals = np.linalg.norm(np.stack([positions[n] for n in names], axis=1) - y_th, axis=2)
    residuals[missing] = np.nan
    up_detected = detect_up(R)
    up = marker_map.up or up_detected
    tilt = np.rad2deg(np.arccos(np.clip(np.abs(R[:, "xyz".index(up), 1]), -1.0, 1.0)))
    notes = []
    if marker_map.up and marker_map.up != up_detected:
        notes.append(f"the map says up = {marker_map.up!r} but the thorax's y axis is nearest the laboratory's {up_detected} axis")
        warnings.warn(f"{source}: {notes[-1]} (median tilt {np.median(tilt):.0f} deg); check the map's up", UserWarning, stacklevel=2)
    motion = motion_from_solution(model, t, q, trajectories.rate_hz, cutoff_hz, source, notes)
    return IKResult(
        t=t, q=q, labels=labels, model_markers=names, residuals_m=residuals, filled=filled_all, held=held,
        thorax_rotation=R, thorax_origin=o, up=up, up_detected=up_detected, thorax_tilt_deg=tilt,
        iterations=iterations, constraint_m=constraint, motion=motion, cutoff_hz=cutoff_hz,
        marker_map=marker_map, notes=tuple(notes), method=method,
    )  # fmt: skip


def _solve_frames(solver: _Solver, held, q0, y, missing, method="sequential"):
    """Solve every frame; frame 0 from the best of a few starting poses. ``"sequential"``: in order, each
    frame from the last one moved on by the last frame-to-frame change (a constant-velocity prediction);
    ``"batch"``: :func:`shoulder.kinematics.ik_batch.solve_frames_batched`."""
    n = len(y)
    pm = solver.pm
    q = np.empty((n, pm.nq))
    iterations = np.zeros(n, int)
    w = (~missing).astype(float)
    yy = np.where(missing[..., None], 0.0, y)
    starts = [q0] + [_initial_pose(solver.model, held, e, p) for e in (90.0, 150.0) for p in (0.0, 90.0)]
    best = None
    for start in starts:
        qs, it, _ = solver.solve_frame(start, yy[0], w[0], max_iterations=100)
        cost = float(np.sum(solver.linearise(qs, yy[0], w[0])[0] ** 2))
        if best is None or cost < best[0]:
            best = (cost, qs, it)
    current, iterations[0] = best[1], best[2]
    axial = held.get("clavicle_axial_rotation")
    if method == "batch":
        from shoulder.kinematics.ik_batch import solve_frames_batched

        q, its = solve_frames_batched(solver, current, yy, w)
        iterations[1:] = its[1:]
        if axial is not None:
            q = np.array([solver.hold_clavicle_axial(qk, axial) for qk in q])
    for k in range(n if method != "batch" else 0):
        if k > 1:
            start = pin.integrate(pm, q[k - 1], pin.difference(pm, q[k - 2], q[k - 1]))
            current, iterations[k], _ = solver.solve_frame(start, yy[k], w[k])
        elif k == 1:
            current, iterations[k], _ = solver.solve_frame(current, yy[k], w[k])
        if axial is not None:
            current = solver.hold_clavicle_axial(current, axial)
        q[k] = current
    constraint = solver.constraints(q)
    for k in np.flatnonzero(constraint > CONSTRAINT_TOLERANCE_M):  # a frame stopped by max_iterations
        q[k], constraint[k] = solver.project(q[k])
    if constraint.max() > 1e-9:
        k = int(np.argmax(constraint))
        raise ConstraintError(f"frame {k}: the scapula could not be put on the thorax (still {1e3 * constraint[k]:.3g} mm off)")
    return q, iterations, constraint


def _rhythm_axial(elevation: float) -> float:
    """The clavicle's ISB axial rotation (rad) of the Ludewig et al. (2009) rhythm at an elevation (rad)."""
    from shoulder.kinematics.rhythm import rhythm_polynomials

    coef = rhythm_polynomials(1)["clavicle_z"].coef
    return float(coef[0] + coef[1] * elevation)
