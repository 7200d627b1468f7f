"""Joint reactions at SC, AC, HU and RU from the solved forces, by RNEA's backward pass."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from shoulder.kinematics.scapulothoracic import cross
from shoulder.loadsharing.terms import (
    FrameTerms,
    Setup,
    constraint_rows,
    load_wrenches,
    model_setup,
)
from shoulder.model.model import Data, Model


def external_wrenches(setup: Setup, forces_W, thorax_N, conoid_N, lines, load_wrenches, out=None) -> np.ndarray:
    """Spatial forces (n, nbody, 6) of every solved force on each body of n frames (world axes, about the origin).

    The bundle tensions along their force lines (``forces_W`` = Σ F_i W_i, (n, nbody, 6), which pull with
    its opposite), the thorax's normal forces on the scapula (n, 2), the conoid tension (n,) on the clavicle
    and the scapula, along the frames' unit force ``lines`` (n, 4, 6), and the external loads (or None).
    """
    out = np.negative(forces_W, out=out)
    (ts, ai), (clavicle, scapula), T = setup.contact_bodies, setup.conoid_bodies, conoid_N[:, None]
    out[:, ts] += thorax_N[:, :1] * lines[:, 0]
    out[:, ai] += thorax_N[:, 1:] * lines[:, 1]
    out[:, scapula] -= T * lines[:, 2]
    out[:, clavicle] += T * lines[:, 3]
    if load_wrenches is not None:
        out += load_wrenches
    return out


def reactions(setup: Setup, ext, J, placements, joint_forces):
    """The joint reactions and RNEA's generalised forces of n frames at once, from their final evaluations.

    RNEA's joint force of joint j is the spatial force its parent exerts on the bodies distal to it;
    with external forces it is the one without them (``joint_forces``, local axes) minus the external
    forces on those bodies (``ext``, world axes about the origin). Its projection on the joint's
    motion subspace (the columns of the WORLD Jacobian J) is the joint's τ.

    Returns forces (n, 4, 3) and moments about the joint centres (n, 4, 3) on the distal body, in the
    proximal body's ISB frame, and the generalised forces (n, nv).
    """
    n, m = joint_forces.shape[:2]
    R, t = placements[:, :, :3, :3], placements[:, :, :3, 3]
    # (R f_lin, R f_ang) of every joint at once: the rows of F (2, 3) times Rᵀ.
    world = joint_forces.reshape(n, m, 2, 3) @ R.transpose(0, 1, 3, 2)
    f_lin = world[:, :, 0]
    moment_origin = world[:, :, 1] + cross(t.reshape(-1, 3), f_lin.reshape(-1, 3)).reshape(n, m, 3)
    total = np.concatenate([f_lin, moment_origin], axis=2) - setup.subtree @ ext
    tau = (J.transpose(0, 2, 1) * total[:, setup.col_joint]).sum(axis=2)
    rx = list(setup.reaction)
    force = total[:, rx, :3]
    moment = total[:, rx, 3:] - cross(t[:, rx].reshape(-1, 3), force.reshape(-1, 3)).reshape(force.shape)
    # The proximal frames' rotations: their joint's (I for the root) times their placement's.
    rotations = np.concatenate([np.broadcast_to(np.eye(3), (n, 1, 3, 3)), R], axis=1)
    proximal = rotations[:, [pj + 1 for pj in setup.proximal_joint]] @ setup.proximal_local
    local = np.stack([force, moment], axis=2) @ proximal  # rows: (R_pᵀ f, R_pᵀ m)
    return local[:, :, 0], local[:, :, 1], tau


def joint_reactions(model: Model, data: Data, q, v, a, terms: FrameTerms, forces_N, thorax_N, conoid_N, loads=()):
    """Reaction force and moment at SC, AC, HU, RU, and the generalised-force residual.

    RNEA is run with every solved force applied to the bodies as an external force (bundle
    tensions along their paths, the thorax's normal forces on the scapula, the conoid tension
    on the clavicle and scapula, and the external loads); RNEA's internal force of joint j
    is then what the proximal body exerts on the distal one through the joint. (Pinocchio's RNEA
    runs without external forces; they enter its backward pass, which is linear in them.)

    ``terms`` are those of this configuration (:func:`frame_terms` at q): their force lines W, and
    their contact and conoid lines when they have them. :func:`solve` does not call this function: it
    does the same for all frames at once after its frame loop.

    Returns
    -------
    forces, moments : ndarray, shape (4, 3)
        Force (N) and moment about the joint centre (N·m) on the distal body, in the proximal
        body's ISB frame (the ulna's body axes for RU, which has no ISB frame here).
    tau_residual : ndarray, shape (nv,)
        RNEA's generalised force with all of that applied: zero but on the GH translational rows
        (the GH force) and where reserves act.
    """
    pm, pd = model.pin_model, data.pin_data
    setup = model_setup(model)
    q, v, a = np.asarray(q, float), np.asarray(v, float), np.asarray(a, float)
    pin.rnea(pm, pd, q, v, a)
    joint_forces = np.array([[f.vector for f in pd.f.tolist()[1:]]])
    pin.computeJointJacobians(pm, pd, q)
    J = pd.J.copy()[None]
    placements = np.array([[M.homogeneous for M in pd.oMi.tolist()[1:]]])
    lines = terms.lines if terms.lines is not None else constraint_rows(setup, placements, J)[3][0]
    loads = setup.loads(model, loads)
    W = terms.W
    forces_W = (np.asarray(forces_N, float) @ W.reshape(len(W), -1)).reshape(1, *W.shape[1:])
    ext = external_wrenches(
        setup, forces_W, np.asarray(thorax_N, float).reshape(1, 2), np.array([float(conoid_N)]),
        lines[None], load_wrenches(setup, loads, placements) if loads else None,
    )
    forces, moments, tau = reactions(setup, ext, J, placements, joint_forces)
    return forces[0], moments[0], tau[0]

