"""What the QP of one frame needs: inverse dynamics, muscle geometry and forces, constraint rows, loads.

:class:`Setup` holds what a frame needs from a model, looked up once per model
(:func:`model_setup`); :func:`evaluate` computes a frame's :class:`FrameTerms`, and
:func:`constraint_rows` and :func:`load_wrenches` do the same for many frames at once.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from shoulder._util import per_model
from shoulder.errors import ShoulderError
from shoulder.kinematics.scapulothoracic import contact_setup, cross, ellipsoid_gradient
from shoulder.loadsharing.loads import load_application
from shoulder.model.model import Data, Model, support_mask
from shoulder.muscles import lengths_jacobian_and_lines
from shoulder.muscles.hill import force_parts

REACTION_JOINTS = ("sc", "ac", "hu", "ru")
"""Joints whose reactions are reported (GH has its own outputs)."""

PROXIMAL_FRAMES = {"sc": "thorax_isb", "ac": "clavicle_isb", "hu": "humerus_isb", "ru": "ulna"}
"""The frame each reaction is expressed in: the proximal body's ISB frame (the ulna's body axes for RU)."""

@dataclass(frozen=True)
class FrameTerms:
    """Everything the QP of one frame needs, evaluated at one configuration."""

    tau: np.ndarray  # (nv,) N·m or N
    length: np.ndarray  # (nb,) m
    R: np.ndarray  # (nb, nv)
    active: np.ndarray  # (nb,) N at a = 1, passive excluded
    passive: np.ndarray  # (nb,) N
    J_st: np.ndarray  # (2, nv) Jacobian of the contact points' displacement along the thorax's unit normal
    R_conoid: np.ndarray  # (nv,)
    conoid_length: float
    W: np.ndarray | None = None  # (nb, nbody, 6) bundle force lines, for joint reactions
    J: np.ndarray | None = None  # (6, nv) Pinocchio's WORLD joint Jacobians at the configuration
    lines: np.ndarray | None = None  # (4, 6) unit force lines: TS and AI normals, conoid at the scapula and at the clavicle
    load_wrenches: np.ndarray | None = None  # (nbody, 6) the external loads on each body (world, about the origin)


class Setup:
    """What a frame needs from a model, looked up once per model: frame look-ups cost microseconds each.

    ``joints`` are the five moving bodies' joints (sc, ac, gh, hu, ru), in the order of
    ``model.body_joint_ids[1:]``; ``col_joint`` the index in ``joints`` of the joint of each
    velocity coordinate; ``subtree`` (5, nbody) is 1 where a body is distal to a joint.
    """

    def __init__(self, model: Model):
        pm = model.pin_model
        self.contacts = contact_setup(model)
        frames = [pm.frames[model.frame_id(f"conoid_{b}")] for b in ("clavicle", "scapula")]
        self.conoid_joints = tuple(int(f.parentJoint) for f in frames)
        self.conoid_local = np.array([f.placement.translation for f in frames])
        self.body_joints = tuple(int(j) for j in model.body_joint_ids)
        self.joints = self.body_joints[1:]
        if self.joints != tuple(range(1, pm.njoints)):  # Pinocchio's per-joint vectors are read whole (tolist)
            raise ShoulderError("load sharing expects one moving body per joint, in joint order")
        self.body_of_joint = {j: b for b, j in enumerate(self.body_joints)}
        self.contact_bodies = tuple(self.body_of_joint[j] for j in self.contacts.joints)
        self.conoid_bodies = tuple(self.body_of_joint[j] for j in self.conoid_joints)
        # The points of the constraint rows: TS, AI, the conoid's scapular and clavicular ends.
        point_joints = (*self.contacts.joints, self.conoid_joints[1], self.conoid_joints[0])
        if 0 in point_joints:
            raise ShoulderError("the thorax contact points and the conoid must be fixed in moving bodies")
        self.point_joint = [self.joints.index(j) for j in point_joints]
        self.point_local = np.array([*self.contacts.local, self.conoid_local[1], self.conoid_local[0]])
        self.body_masks = model.body_support_mask
        # The rows of the conoid (scapula, clavicle) and of the contacts share one matrix product.
        self.line_masks = np.array(
            [*self.contacts.masks, support_mask(pm, self.conoid_joints[1]), support_mask(pm, self.conoid_joints[0])]
        )
        col_joint = np.full(pm.nv, -1)
        for m, j in enumerate(self.joints):
            col_joint[pm.joints[j].idx_v : pm.joints[j].idx_v + pm.joints[j].nv] = m
        if np.any(col_joint < 0):
            raise ShoulderError("every velocity coordinate must belong to the joint of one of the model's bodies")
        self.col_joint = col_joint
        self.subtree = np.array([[float(j in pm.supports[jb]) for jb in self.body_joints] for j in self.joints])
        self.reaction = tuple(self.joints.index(pm.getJointId(name)) for name in REACTION_JOINTS)
        proximal = [pm.frames[model.frame_id(PROXIMAL_FRAMES[name])] for name in REACTION_JOINTS]
        # Rotation of each proximal frame = (its joint's rotation, or I on the root) · its placement's.
        self.proximal_joint = tuple(self.joints.index(f.parentJoint) if f.parentJoint else -1 for f in proximal)
        self.proximal_local = np.array([f.placement.rotation for f in proximal])

    def loads(self, model: Model, loads) -> tuple:
        """(joint, point in its frame, force, body) of each external load."""
        out = []
        for load in loads:
            jid, p_local = load_application(model, load)
            out.append((jid, p_local, np.asarray(load.force_N, float), self.body_of_joint[jid]))
        return tuple(out)


model_setup = per_model(Setup)


def frame_terms(model: Model, data: Data, q, v, a, loads=()) -> FrameTerms:
    """Inverse dynamics, muscle geometry and forces, and constraint Jacobians at one configuration."""
    setup = model_setup(model)
    return evaluate(model, data, setup, np.asarray(q, float), np.asarray(v, float), np.asarray(a, float), setup.loads(model, loads))


def evaluate(model: Model, data: Data, setup: Setup, q, v, a, loads, constraints=None) -> FrameTerms:
    """:func:`frame_terms` with the model's setup and loads prepared.

    ``constraints`` = (J_st, R_conoid, conoid length, lines) computed for a configuration whose
    scapula and clavicle are placed alike (a Hertz iteration moves only the humerus and the bodies
    distal to it), so that they are not recomputed; the joint Jacobians are then computed only for
    the loads (``FrameTerms.J`` is None without them).
    """
    pm, pd = model.pin_model, data.pin_data
    tau = pin.rnea(pm, pd, q, v, a).copy()
    L, R, W = lengths_jacobian_and_lines(model, data, q)
    J = placements = None
    if constraints is None or loads:
        pin.computeJointJacobians(pm, pd, q)
        J = pd.J.copy()
        placements = np.array([M.homogeneous for M in pd.oMi.tolist()[1:]])
    if constraints is None:
        J_st, R_conoid, conoid_length, lines = constraint_rows(setup, placements[None], J[None])
        constraints = (J_st[0], R_conoid[0], float(conoid_length[0]), lines[0])
    wrenches = None
    if loads:
        wrenches = load_wrenches(setup, loads, placements[None])[0]
        tau -= load_torques(setup, loads, wrenches[None], J[None])[0]
    active, passive = force_parts(model.muscle_set.hill, L, R @ v)
    J_st, R_conoid, conoid_length, lines = constraints
    return FrameTerms(tau, L, R, active, passive, J_st, R_conoid, conoid_length, W, J, lines, wrenches)


def constraint_rows(setup: Setup, placements, J):
    """(J_st (n, 2, nv), R_conoid (n, nv), conoid length (n,), lines (n, 4, 6)) of n configurations
    from the moving joints' placements (n, 5, 4, 4) and the WORLD joint Jacobians J (n, 6, nv).

    The rows of J_st are the contact points' rates along the thorax's unit normals: ∇φ is along the
    normal of the ellipsoid on its surface but not of unit length, so with these rows the multipliers
    λ_ST are the normal forces in newtons. ``lines`` are the unit force lines (u, p × u) of those
    normals and of the conoid (at its scapular and clavicular ends), for the joint reactions.
    """
    c = setup.contacts
    n = len(placements)
    P = placements[:, setup.point_joint]  # (n, 4, 4, 4): TS, AI, conoid at the scapula, at the clavicle
    points = (P[..., :3, :3] @ setup.point_local[:, :, None])[..., 0] + P[..., :3, 3]
    grad = ellipsoid_gradient(points[:, :2].reshape(-1, 3), c.centre, c.inv_radii_sq)
    normals = (grad / np.sqrt(grad * grad @ ONES3)[:, None]).reshape(n, 2, 3)
    span = points[:, 2] - points[:, 3]
    length = np.sqrt(span * span @ ONES3)
    u = span / length[:, None]
    directions = np.concatenate([normals, u[:, None], u[:, None]], axis=1)
    lines = np.concatenate([directions, cross(points.reshape(-1, 3), directions.reshape(-1, 3)).reshape(n, 4, 3)], axis=2)
    rows = lines @ J
    rows *= setup.line_masks
    return rows[:, :2], rows[:, 2] - rows[:, 3], length, lines


ONES3 = np.ones(3)


def load_wrenches(setup: Setup, loads, placements) -> np.ndarray:
    """The external loads' spatial forces on each body (n, nbody, 6), world axes about the origin."""
    out = np.zeros((len(placements), len(setup.body_joints), 6))
    for jid, p_local, force, body in loads:
        if jid:
            M = placements[:, setup.joints.index(jid)]
            p = M[:, :3, :3] @ p_local + M[:, :3, 3]
        else:
            p = np.broadcast_to(p_local, (len(placements), 3))
        out[:, body, :3] += force
        out[:, body, 3:] += cross(p, np.broadcast_to(force, p.shape))
    return out


def load_torques(setup: Setup, loads, wrenches, J) -> np.ndarray:
    """Σ J_pᵀ f of the loads (n, nv): RNEA with the loads as external forces is RNEA without them minus this."""
    out = 0.0
    for body in sorted({load[3] for load in loads}):
        out = out + np.einsum("nk,nkv->nv", wrenches[:, body], J) * setup.body_masks[body]
    return out



def terms_of(tau, L, R, active, passive, J_st, R_conoid) -> FrameTerms:
    return FrameTerms(tau, L, R, active, passive, J_st, R_conoid, 0.0)
