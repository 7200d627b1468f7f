"""The scapulothoracic constraint: two scapular points on the thorax ellipsoid.

Two holonomic constraints hold the scapula on the thoracic wall: the contact
points under the trigonum spinae (TS) and the angulus inferior (AI), fixed in the
scapula, lie on an ellipsoid fixed in the thorax (DAS4's thoracic wall; contact
points of DAS3, Chadwick et al. 2014).

The residual of each point is its *radial distance* to the ellipsoid, in metres:
along the ray from the ellipsoid's centre c through the point p, the distance
from the surface to p,

    φ(p) = ρ (1 − 1/σ),   ρ = |p − c|,   σ = |D⁻¹ (p − c)|,   D = diag(radii),

positive outside, negative inside, zero exactly on the surface, and smooth away
from the centre. Its gradient and Hessian are closed-form, which gives the
constraint Jacobian J (2 × nv) and the acceleration term J̇·v exactly:

    J = ∇φᵀ J_p,    J̇·v = ṗᵀ H ṗ + ∇φᵀ (J̇_p v),

with J_p the contact point's 3 × nv Jacobian and J̇_p v its classical acceleration
at zero generalised acceleration.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from shoulder._util import per_model
from shoulder.model.model import Data, Model, support_mask

CONTACTS = ("TS", "AI")
"""Order of the constraint rows."""

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


def ellipsoid_radial_distance(p, centre, radii):
    """Radial distance of points to an axis-aligned ellipsoid, with its derivatives.

    Parameters
    ----------
    p : array_like, shape (..., 3)
        Points, metres, in the ellipsoid's frame.
    centre, radii : array_like, shape (3,)
        Centre and semi-axes of the ellipsoid, metres.

    Returns
    -------
    phi : ndarray, shape (...)
        Signed distance from the surface to p along the ray from the centre, metres.
    grad : ndarray, shape (..., 3)
        ∂φ/∂p, dimensionless.
    hess : ndarray, shape (..., 3, 3)
        ∂²φ/∂p², 1/m.
    """
    w = np.asarray(p, float) - np.asarray(centre, float)
    d2 = 1.0 / np.asarray(radii, float) ** 2
    rho = np.linalg.norm(w, axis=-1)
    sigma = np.sqrt(np.sum(d2 * w * w, axis=-1))
    rho_, sigma_ = rho[..., None], sigma[..., None]
    g_rho = w / rho_
    g_sigma = d2 * w / sigma_
    f = rho / sigma  # φ = ρ − f
    g_f = g_rho / sigma_ - rho_ * g_sigma / sigma_**2
    eye = np.eye(3)
    h_rho = (eye - g_rho[..., :, None] * g_rho[..., None, :]) / rho_[..., None]
    h_sigma = (np.diag(d2) - g_sigma[..., :, None] * g_sigma[..., None, :]) / sigma_[..., None]
    outer = g_rho[..., :, None] * g_sigma[..., None, :]
    s = sigma_[..., None]
    h_f = (
        h_rho / s
        - (outer + np.swapaxes(outer, -1, -2)) / s**2
        - rho_[..., None] * h_sigma / s**2
        + 2.0 * rho_[..., None] * g_sigma[..., :, None] * g_sigma[..., None, :] / s**3
    )
    return rho - f, g_rho - g_f, h_rho - h_f


def contact_positions(model: Model, data: Data, q) -> np.ndarray:
    """World (thorax) positions of the TS and AI contact points, (2, 3) metres."""
    pm, pd = model.pin_model, data.pin_data
    pin.forwardKinematics(pm, pd, np.asarray(q, float))
    return np.stack([pin.updateFramePlacement(pm, pd, model.frame_id(f"{c}_contact")).translation for c in CONTACTS])


def scapulothoracic_residual(model: Model, data: Data, q) -> np.ndarray:
    """Radial distances of the TS and AI contact points to the thorax ellipsoid.

    Parameters
    ----------
    model, data
        The model and a workspace of it.
    q : array_like, shape (nq,)
        Configuration.

    Returns
    -------
    ndarray, shape (2,)
        Residuals (TS, AI), metres; positive where the point is outside the thorax.
    """
    phi, _, _ = ellipsoid_radial_distance(contact_positions(model, data, q), model.thorax.centre, model.thorax.radii)
    return phi


def scapulothoracic_jacobian(model: Model, data: Data, q) -> np.ndarray:
    """Jacobian of :func:`scapulothoracic_residual` in the tangent space, (2, nv), m per unit of v."""
    pm, pd = model.pin_model, data.pin_data
    pin.computeJointJacobians(pm, pd, np.asarray(q, float))
    pin.updateFramePlacements(pm, pd)
    return jacobian_rows(model, data)


def jacobian_rows(model: Model, data: Data) -> np.ndarray:
    """The rows of :func:`scapulothoracic_jacobian` from ``data``'s joint Jacobians and placements.

    For callers that have just run ``pin.computeJointJacobians`` at the configuration (load sharing
    does), so that the tree is not walked again; everyone else calls :func:`scapulothoracic_jacobian`.
    The frame placements are not needed: the contact points are placed from their joints'.
    """
    c = contact_setup(model)
    pd = data.pin_data
    p = contact_points_from_joints(c, pd)
    grad = ellipsoid_gradient(p, c.centre, c.inv_radii_sq)
    return point_rows(pd.J, p, grad, c.masks)


class ContactSetup:
    """What the contact rows need from a model, looked up once (frame look-ups cost microseconds).

    ``joints`` (2,) the joint each contact point is fixed to, ``local`` (2, 3) the points in those
    joints' frames, ``masks`` (2, nv) 1.0 on the velocity coordinates that move each point (its
    joint's support) and 0.0 elsewhere, ``centre`` and ``inv_radii_sq`` the thorax ellipsoid.
    """

    def __init__(self, model: Model):
        pm = model.pin_model
        frames = [pm.frames[model.frame_id(f"{c}_contact")] for c in CONTACTS]
        self.joints = tuple(int(f.parentJoint) for f in frames)
        self.local = np.array([f.placement.translation for f in frames])
        self.masks = np.array([support_mask(pm, j) for j in self.joints])
        self.centre = np.asarray(model.thorax.centre, float)
        self.inv_radii_sq = 1.0 / np.asarray(model.thorax.radii, float) ** 2


@per_model
def contact_setup(model: Model) -> ContactSetup:
    """The :class:`ContactSetup` of ``model``, built on first use and kept while the model lives."""
    return ContactSetup(model)


def contact_points_from_joints(setup: ContactSetup, pd) -> np.ndarray:
    """World positions (2, 3) of the contact points from ``pd``'s joint placements."""
    if setup.joints[0] == setup.joints[1]:
        M = pd.oMi[setup.joints[0]]
        return setup.local @ M.rotation.T + M.translation
    return np.array([pd.oMi[j].act(p) for j, p in zip(setup.joints, setup.local)])


_ONES3 = np.ones(3)


def ellipsoid_gradient(p, centre, inv_radii_sq) -> np.ndarray:
    """∂φ/∂p (k, 3) of :func:`ellipsoid_radial_distance` at points p (k, 3), without φ and its Hessian.

    ∇φ = ∇ρ − ∇(ρ/σ) = (w/ρ)(1 − 1/σ) + ρ D⁻² w / σ³, with w = p − c.
    """
    w = p - centre
    ww = w * w
    rho = np.sqrt(ww @ _ONES3)
    sigma = np.sqrt(ww @ inv_radii_sq)
    alpha = (1.0 - 1.0 / sigma) / rho
    beta = rho / (sigma * sigma * sigma)
    return w * (np.multiply.outer(beta, inv_radii_sq) + alpha[:, None])


_EPS9 = np.zeros((9, 3))
for _i, _j, _k in ((0, 1, 2), (1, 2, 0), (2, 0, 1)):
    _EPS9[3 * _j + _k, _i], _EPS9[3 * _k + _j, _i] = 1.0, -1.0
del _i, _j, _k


def cross(a, b) -> np.ndarray:
    """Row-wise a × b of (k, 3) arrays, exactly as ``np.cross`` but in two array operations."""
    return (a[:, :, None] * b[:, None, :]).reshape(-1, 9) @ _EPS9


def point_rows(J, points, directions, masks) -> np.ndarray:
    """Rows dᵀ J_p (k, nv): the rate of each point p (k, 3) along its direction d (k, 3).

    With J (6, nv) Pinocchio's WORLD joint Jacobians (spatial velocity at the world origin), the
    point's velocity is J_v + ω × p, so dᵀ J_p = [d; p × d]ᵀ J on the point's support (``masks``).
    """
    return (np.concatenate([directions, cross(points, directions)], axis=1) @ J) * masks


def scapulothoracic_bias(model: Model, data: Data, q, v) -> np.ndarray:
    """The term J̇·v of the constraint's second time derivative, (2,), m/s².

    Along a motion, d²φ/dt² = J·a + J̇·v, so a consistent acceleration satisfies
    J·a = −J̇·v.
    """
    pm, pd = model.pin_model, data.pin_data
    q, v = np.asarray(q, float), np.asarray(v, float)
    pin.forwardKinematics(pm, pd, q, v, np.zeros(pm.nv))
    out = np.empty(len(CONTACTS))
    for i, c in enumerate(CONTACTS):
        fid = model.frame_id(f"{c}_contact")
        p = pin.updateFramePlacement(pm, pd, fid).translation
        p_dot = pin.getFrameVelocity(pm, pd, fid, _LWA).linear
        jdot_v = pin.getFrameClassicalAcceleration(pm, pd, fid, _LWA).linear
        _, grad, hess = ellipsoid_radial_distance(p, model.thorax.centre, model.thorax.radii)
        out[i] = p_dot @ hess @ p_dot + grad @ jdot_v
    return out
