"""The Pinocchio tree of the model, built from the URDF and its companion data file, scaled to a subject.

URDF has no spherical joint type, so the file declares sc, ac and gh ``floating``; the tree is
rebuilt here with spherical SC and AC joints and a free-flyer GH (:func:`build_pin_model`), and
the landmarks, contact points, hand point and ISB frames are added as frames.
"""

from __future__ import annotations

from pathlib import Path
from typing import Mapping

import numpy as np
import pinocchio as pin

from shoulder._util import frozen
from shoulder.errors import DataFileError
from shoulder.math.landmarks import (
    clavicle_frame,
    humerus_frame,
    scapula_frame,
    thorax_frame,
)
from shoulder.model.model import (
    BODIES,
    GRAVITY_M_S2,
    JOINT_RANGE_MARGIN_RAD,
    Joint,
    Point,
)

_JOINT_KINDS = {"spherical", "free_flyer", "revolute"}
_GH_TRANSLATION_BOUND_M = 0.05  # finite bounds so that pin.randomConfiguration works


def build_pin_model(urdf_file: Path, data_file: Path, joint_data: dict, s_len: float, s_mass: float):
    """Rebuild the URDF's tree with spherical SC and AC joints, scaled to the subject.

    URDF has no spherical joint type, so the file declares sc, ac and gh ``floating``;
    here sc and ac become ``JointModelSpherical`` (nq 4, nv 3) and gh stays a free-flyer.
    """
    if not urdf_file.is_file():
        raise DataFileError(f"{urdf_file}: URDF file not found; regenerate it with `python tools/import_das4.py`")
    try:
        src = pin.buildModelFromUrdf(str(urdf_file))
    except (RuntimeError, ValueError) as exc:
        raise DataFileError(f"{urdf_file}: Pinocchio cannot read it ({exc})") from None
    links = {f.name for f in src.frames if f.type == pin.FrameType.BODY}
    missing = [b for b in BODIES if b not in links]
    if missing:
        raise DataFileError(f"{urdf_file}: link {missing[0]!r} is missing (the model needs {', '.join(BODIES)})")

    model = pin.Model()
    model.name = "shoulder"
    model.gravity = pin.Motion(np.array([0.0, -GRAVITY_M_S2, 0.0]), np.zeros(3))
    model.addBodyFrame("thorax", 0, pin.SE3.Identity(), 0)
    joint_map = {0: 0}
    joints: dict[str, Joint] = {}
    for jid in range(1, src.njoints):
        name = src.names[jid]
        info = joint_data.get(name)
        if info is None:
            raise DataFileError(f"{data_file}: joint {name!r} of {urdf_file.name} has no entry in 'joints'")
        kind = info["type"]
        if kind not in _JOINT_KINDS:
            raise DataFileError(f"{data_file}: joint {name!r} has unknown type {kind!r} (one of {sorted(_JOINT_KINDS)})")
        if kind == "spherical":
            jmodel = pin.JointModelSpherical()
        elif kind == "free_flyer":
            jmodel = pin.JointModelFreeFlyer()
        else:
            jmodel = src.joints[jid]
            if jmodel.nv != 1:
                raise DataFileError(f"{urdf_file}: joint {name!r} should be revolute (1 DOF), not {jmodel.shortname()}")
        placement = pin.SE3(src.jointPlacements[jid].rotation, src.jointPlacements[jid].translation * s_len)
        new_id = model.addJoint(joint_map[src.parents[jid]], jmodel, placement, name)
        joint_map[jid] = new_id
        inertia = src.inertias[jid]
        model.appendBodyToJoint(
            new_id,
            pin.Inertia(inertia.mass * s_mass, inertia.lever * s_len, inertia.inertia * (s_mass * s_len**2)),
            pin.SE3.Identity(),
        )
        child = info["child"]
        model.addBodyFrame(child, new_id, pin.SE3.Identity(), model.getFrameId(info["parent"]))
        range_rad = np.atleast_2d(np.asarray(info["range_rad"], float)) + [-JOINT_RANGE_MARGIN_RAD, JOINT_RANGE_MARGIN_RAD]
        default = np.atleast_1d(np.asarray(info["default_rad"], float))
        jm = model.joints[new_id]
        joints[name] = Joint(
            name=name,
            parent=info["parent"],
            child=child,
            kind=kind,
            sequence=info.get("sequence"),
            range_rad=frozen(range_rad),
            default_rad=frozen(default),
            idx_q=jm.idx_q,
            idx_v=jm.idx_v,
            nq=jm.nq,
            nv=jm.nv,
        )
    lower, upper = model.lowerPositionLimit.copy(), model.upperPositionLimit.copy()
    for j in joints.values():
        if j.kind == "spherical":
            lower[j.idx_q : j.idx_q + 4], upper[j.idx_q : j.idx_q + 4] = -1.0, 1.0
        elif j.kind == "free_flyer":
            lower[j.idx_q : j.idx_q + 3], upper[j.idx_q : j.idx_q + 3] = -_GH_TRANSLATION_BOUND_M, _GH_TRANSLATION_BOUND_M
            lower[j.idx_q + 3 : j.idx_q + 7], upper[j.idx_q + 3 : j.idx_q + 7] = -1.0, 1.0
        else:
            lower[j.idx_q], upper[j.idx_q] = j.range_rad[0]
    model.lowerPositionLimit, model.upperPositionLimit = lower, upper
    return model, joints


HAND_OFFSET_M = 0.08
"""Distance from the styloids' midpoint to where a held mass acts, along the forearm (m, before scaling)."""


def hand_point(model: pin.Model, raw: dict, data_file: Path, s_len: float) -> np.ndarray:
    """Mid-palm point in the radius frame: the styloids' midpoint, moved 8 cm (scaled) along the
    forearm, then projected onto the pronation-supination (ru) axis (see dynamics.hand_point)."""
    for name in ("RS", "US"):
        if name not in raw["markers"]:
            raise DataFileError(f"{data_file}: marker {name!r} (a wrist styloid) is missing from 'markers'")
    data = model.createData()
    pin.forwardKinematics(model, data, pin.neutral(model))

    def world(name):
        m = raw["markers"][name]
        jid = model.frames[model.getFrameId(m["body"])].parentJoint
        return data.oMi[jid].act(np.asarray(m["position"], float) * s_len)

    wrist = 0.5 * (world("RS") + world("US"))
    elbow = data.oMi[model.getJointId("hu")].translation
    axis = (wrist - elbow) / np.linalg.norm(wrist - elbow)
    palm = wrist + HAND_OFFSET_M * s_len * axis
    ru = data.oMi[model.getJointId("ru")]
    ps_axis = ru.rotation @ np.asarray(model.joints[model.getJointId("ru")].extract().axis, float)
    ps_axis /= np.linalg.norm(ps_axis)
    on_axis = ru.translation + ((palm - ru.translation) @ ps_axis) * ps_axis
    return ru.actInv(on_axis)


def add_point_frame(model: pin.Model, name: str, body: str, placement: pin.SE3) -> int:
    body_frame = model.frames[model.getFrameId(body)]
    return model.addFrame(
        pin.Frame(name, body_frame.parentJoint, model.getFrameId(body), body_frame.placement * placement, pin.FrameType.OP_FRAME)
    )


def isb_frames(model: pin.Model, landmarks: Mapping[str, Point]) -> dict[str, pin.SE3]:
    """Body-fixed anatomical frames of Wu et al. (2005) from the landmarks.

    The clavicle's frame needs the thorax's y axis and the AC landmark (on the
    scapula): both are taken in the neutral configuration, where every body frame
    is parallel to the thorax, so the clavicle's frame is fixed in the clavicle.
    """
    data = model.createData()
    pin.framesForwardKinematics(model, data, pin.neutral(model))

    def world(name: str) -> np.ndarray:
        p = landmarks[name]
        return data.oMf[model.getFrameId(name)].translation if model.existFrame(name) else p.position

    lm = {name: world(name) for name in landmarks}
    R_t, o_t = thorax_frame(lm["IJ"], lm["C7"], lm["PX"], lm["T8"])
    R_c, o_c = clavicle_frame(lm["SC"], lm["AC"], R_t[:, 1])
    p = {name: pt.position for name, pt in landmarks.items()}
    R_s, o_s = scapula_frame(p["AA"], p["TS"], p["AI"])
    R_h, o_h = humerus_frame(p["GH"], p["EL"], p["EM"])
    # Thorax and clavicle landmarks were taken in world coordinates at the neutral pose,
    # where the clavicle frame is a pure translation of the world frame.
    clavicle_origin = data.oMf[model.getFrameId("clavicle")].translation
    return {
        "thorax": pin.SE3(R_t, o_t),
        "clavicle": pin.SE3(R_c, o_c - clavicle_origin),
        "scapula": pin.SE3(R_s, o_s),
        "humerus": pin.SE3(R_h, o_h),
    }
