"""Anatomical angles of a configuration, in the ISB conventions (Wu et al. 2005)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from shoulder.math.rotations import matrix_to_euler
from shoulder.model import Data, Model

_SEQUENCES = {"clavicle": ("YXZ", "positive"), "scapula": ("YXZ", "positive"), "humerus": ("YXY", "negative")}


def _isb_rotations(model: Model, data: Data, q) -> dict[str, np.ndarray]:
    """Rotations (n, 3, 3) of each segment's ISB frame relative to the thorax's ISB frame."""
    qs = np.atleast_2d(np.asarray(q, float))
    if qs.shape[-1] != model.nq:
        raise ValueError(f"q must have {model.nq} columns (nq), not shape {np.shape(q)}")
    pm, pd = model.pin_model, data.pin_data
    ids = {b: model.frame_id(f"{b}_isb") for b in ("thorax", *_SEQUENCES)}
    out = {b: np.empty((len(qs), 3, 3)) for b in _SEQUENCES}
    for k, qk in enumerate(qs):
        pin.forwardKinematics(pm, pd, qk)
        R_t = pin.updateFramePlacement(pm, pd, ids["thorax"]).rotation
        for b in _SEQUENCES:
            out[b][k] = R_t.T @ pin.updateFramePlacement(pm, pd, ids[b]).rotation
    return out


def isb_angles_deg(model: Model, data: Data, q) -> dict[str, np.ndarray]:
    """ISB Euler angles of the clavicle, scapula (Y-X-Z) and humerus (Y-X-Y) relative to the thorax.

    Parameters
    ----------
    q : array_like, shape (nq,) or (n, nq)

    Returns
    -------
    dict of ndarray, shape (3,) or (n, 3)
        Degrees, raw ISB signs (the humerus's middle angle is negative when elevated).
    """
    R = _isb_rotations(model, data, q)
    out = {b: np.rad2deg(matrix_to_euler(R[b], seq, proper_middle=mid)) for b, (seq, mid) in _SEQUENCES.items()}
    return {b: a[0] for b, a in out.items()} if np.ndim(q) == 1 else out


def humerothoracic_angles_deg(model: Model, data: Data, q) -> np.ndarray:
    """Plane of elevation, elevation and axial rotation of the humerus relative to the thorax.

    The ISB Y-X-Y sequence (Wu et al. 2005) with the middle rotation taken
    negative: the plane of elevation is 0° for abduction in the frontal plane and
    90° for forward flexion; the elevation is reported positive when the arm is
    raised (it is minus the X rotation, which ISB notes is negative); axial
    rotation is positive internally. At zero elevation the plane and the axial
    rotation are not separable and the whole rotation about Y is reported as plane.

    Parameters
    ----------
    q : array_like, shape (nq,) or (n, nq)

    Returns
    -------
    ndarray, shape (3,) or (n, 3)
        (plane of elevation, elevation, axial rotation), degrees.
    """
    R = _isb_rotations(model, data, q)["humerus"]
    a = np.rad2deg(matrix_to_euler(R, "YXY", proper_middle="negative"))
    a[:, 1] *= -1.0
    return a[0] if np.ndim(q) == 1 else a
