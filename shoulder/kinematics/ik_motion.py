"""From a per-frame inverse-kinematics solution to a filtered :class:`shoulder.Motion` (for :mod:`shoulder.ik`).

Each segment's rotation relative to the thorax, as a quaternion kept in one hemisphere along the
trial, and the two hinge angles are low-pass filtered without lag (:func:`shoulder.io.motion_files.lowpass`),
then turned into the ISB angles of :data:`shoulder.ANGLE_NAMES` and given to
:func:`shoulder.motion_from_angles`, which puts the scapula on the thorax again (exactly) and takes
the rates and accelerations. A joint out of its range is a warning: the markers put it there.
"""

from __future__ import annotations

import warnings

import numpy as np
import pinocchio as pin

from shoulder.errors import JointRangeError, MotionError
from shoulder.kinematics.motion import (
    ANGLE_NAMES,
    Motion,
    check_joint_ranges,
    motion_from_angles,
)
from shoulder.math.filters import lowpass
from shoulder.math.rotations import (
    matrix_to_euler,
    matrix_to_quaternion,
    quaternion_to_matrix,
)
from shoulder.model.model import Model

__all__ = ["motion_from_solution"]


def motion_from_solution(model: Model, t, q, rate_hz, cutoff_hz, source, notes: list) -> Motion:
    """The filtered Motion of configurations q (n, nq) at times t; a range warning is also appended to ``notes``."""
    pm = model.pin_model
    pd = pm.createData()
    bodies = ("clavicle", "scapula", "humerus")
    jid = {b: pm.getJointId(j) for b, j in zip(bodies, ("sc", "ac", "gh"))}
    R = {b: np.empty((len(q), 3, 3)) for b in bodies}
    for k, qk in enumerate(q):
        pin.forwardKinematics(pm, pd, qk)
        for b in bodies:
            R[b][k] = pd.oMi[jid[b]].rotation
    hinges = np.column_stack([q[:, model.joints["hu"].idx_q], q[:, model.joints["ru"].idx_q]])
    note = "unfiltered"
    if cutoff_hz is not None and cutoff_hz < 0.5 * rate_hz:
        steps = np.diff(t)
        if np.ptp(steps) > 1e-6 * np.mean(steps):
            raise MotionError(f"{source}: the frames are not evenly spaced in time, so the solution cannot be filtered; resample them or pass cutoff_hz=None")
        for b in bodies:
            quat = matrix_to_quaternion(R[b])
            flip = np.concatenate([[1.0], np.sign(np.einsum("ni,ni->n", quat[1:], quat[:-1]))])
            quat *= np.cumprod(np.where(flip == 0, 1.0, flip))[:, None]  # one hemisphere along the trial
            quat = lowpass(quat, rate_hz=rate_hz, cutoff_hz=cutoff_hz)
            R[b] = quaternion_to_matrix(quat)
        hinges = lowpass(hinges, rate_hz=rate_hz, cutoff_hz=cutoff_hz)
        note = f"low-pass {cutoff_hz:g} Hz"
    A = {b: np.asarray(f.rotation) for b, f in model.isb_frames.items()}
    angles = np.empty((len(q), len(ANGLE_NAMES)))
    for i, (b, seq) in enumerate((("clavicle", "YXZ"), ("scapula", "YXZ"), ("humerus", "YXY"))):
        E = A["thorax"].T @ R[b] @ A[b]
        angles[:, 3 * i : 3 * i + 3] = matrix_to_euler(E, seq, proper_middle="negative" if seq == "YXY" else "positive")
    angles[:, :9] = np.unwrap(angles[:, :9], axis=0)
    angles[:, 9:] = hinges
    motion = motion_from_angles(model, t, angles, source=f"{source} (inverse kinematics, {note})", check_ranges=False)
    try:
        check_joint_ranges(model, motion)
    except JointRangeError as exc:
        notes.append(str(exc))
        warnings.warn(f"{exc} (kept: the markers put it there)", UserWarning, stacklevel=4)
    return motion
