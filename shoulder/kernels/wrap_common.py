"""What every wrap shares: the result record, the argument checks, the 2-D circle problem and straight segments.

The wraps themselves are :mod:`shoulder.kernels.wrapping` (sphere, cylinder, and the ellipsoid of
:mod:`shoulder.kernels.ellipsoid_wrap`).
"""


from __future__ import annotations

from dataclasses import dataclass

import numpy as np

SURFACE_TOL = 1e-6
"""Points within this distance (m) of the surface count as on it; only beyond it are they ``inside``."""

T_CLAMP = 1e-3
"""Where a row does not wrap, T1 = T2 = P + t (S − P) with t clamped to [T_CLAMP, 1 − T_CLAMP]."""


@dataclass(frozen=True)
class WrapResult:
    """The path of n segments over their obstacles.

    Attributes
    ----------
    length : ndarray, shape (n,)
        Path length, m: |T1 − P| + arc + |S − T2| where wrapped, |S − P| where straight.
    t1, t2 : ndarray, shape (n, 3)
        First and second tangent points, m, in the obstacle's frame. Where a row
        does not wrap, both are the point of the segment nearest the obstacle,
        strictly between P and S (unless P == S).
    arc : ndarray, shape (n,)
        Length of the path on the surface, m; 0 where straight.
    wraps : ndarray, shape (n,), bool
        The path touches the obstacle over a positive arc.
    inside : ndarray, shape (n,), bool
        P or S is inside the obstacle by more than the surface tolerance; the row is
        returned straight.
    state : object or None
        Opaque solver state to pass back as ``initial`` to the next call for the same
        rows (:func:`wrap_ellipsoid`: an :class:`EllipsoidState`); None for the closed
        forms.
    """

    length: np.ndarray
    t1: np.ndarray
    t2: np.ndarray
    arc: np.ndarray
    wraps: np.ndarray
    inside: np.ndarray
    state: object = None


# ----------------------------------------------------------------------------- helpers


def _rows(p, s):
    p = np.atleast_2d(np.asarray(p, float))
    s = np.atleast_2d(np.asarray(s, float))
    if p.shape != s.shape or p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"p and s must both have shape (n, 3); got {p.shape} and {s.shape}")
    return p, s


def _per_row(value, n, name, width=None):
    a = np.asarray(value, float)
    shape = (n,) if width is None else (n, width)
    try:
        a = np.broadcast_to(a, shape)
    except ValueError:
        raise ValueError(f"{name} must broadcast to shape {shape}; got {a.shape}") from None
    if not np.all(np.isfinite(a)) or np.any(a <= 0.0):
        raise ValueError(f"{name} must be finite and positive; rows {np.flatnonzero(~np.all(a.reshape(n, -1) > 0, axis=1)).tolist()} are not")
    return a


def _sides(side_axis, side_sign, n, allowed_axes):
    """Validated (axis, sign) arrays, (n,) int and (n,) float; axis −1 means no side."""
    if side_axis is None:
        if side_sign is not None:
            raise ValueError("side_sign was given without side_axis")
        return np.full(n, -1), np.ones(n)
    axis = np.broadcast_to(np.asarray(side_axis), (n,)).astype(int)
    bad = ~np.isin(axis, (-1, *allowed_axes))
    if bad.any():
        raise ValueError(f"side_axis must be -1 or one of {allowed_axes}; rows {np.flatnonzero(bad).tolist()} are not")
    if side_sign is None:
        if np.any(axis >= 0):
            raise ValueError("side_axis selects a side but side_sign is missing: pass +1 or -1 per row")
        return axis, np.ones(n)
    sign = np.broadcast_to(np.asarray(side_sign, float), (n,))
    bad = (axis >= 0) & ~np.isin(sign, (-1.0, 1.0))
    if bad.any():
        raise ValueError(f"side_sign must be +1 or -1 where a side is set; rows {np.flatnonzero(bad).tolist()} are not")
    return axis, sign


def _unit(v):
    """Unit vectors along the last axis and their norms; zero vectors stay zero."""
    norm = np.linalg.norm(v, axis=-1)
    return v / np.where(norm > 0.0, norm, 1.0)[..., None], norm


def _nearest_on_segment(p, s, p_metric, s_metric):
    """Point of PS nearest the origin in the metric where the segment is p_metric → s_metric, clamped inside PS."""
    d = s_metric - p_metric
    dd = np.einsum("ij,ij->i", d, d)
    t = -np.einsum("ij,ij->i", p_metric, d) / np.where(dd > 0.0, dd, 1.0)
    t = np.clip(t, T_CLAMP, 1.0 - T_CLAMP)
    return p + t[:, None] * (s - p)


def _rotate2(v, angle):
    c, s = np.cos(angle), np.sin(angle)
    return np.stack([c * v[:, 0] - s * v[:, 1], s * v[:, 0] + c * v[:, 1]], axis=-1)


def _wrap_circle(p2, s2, r, side2):
    """The 2-D problem: a cord from p2 to s2 round a circle of radius r at the origin.

    Parameters
    ----------
    p2, s2 : ndarray, shape (n, 2)
        End points, m.
    r : ndarray, shape (n,)
        Radii, m.
    side2 : ndarray, shape (n, 2)
        Unit vector toward the allowed side; the wall is the ray from the circle
        along −side2. Zero rows: no side (the shorter way round).

    Returns
    -------
    theta : ndarray, shape (n,)
        Wrap angle, rad; the cord wraps where theta > 0.
    t1, t2 : ndarray, shape (n, 2)
        Tangent points (meaningful where theta > 0).
    l1, l2 : ndarray, shape (n,)
        Lengths of the straight parts from p2 and to s2, m.
    """
    cross = lambda a, b: a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]  # noqa: E731
    dot = lambda a, b: a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1]  # noqa: E731
    dp, ds = np.linalg.norm(p2, axis=1), np.linalg.norm(s2, axis=1)
    free = np.arctan2(cross(p2, s2), dot(p2, s2))
    free = np.where(free <= -np.pi, np.pi, free)  # the tie P, S antipodal: counter-clockwise
    sided = np.arctan2(cross(side2, s2), dot(side2, s2)) - np.arctan2(cross(side2, p2), dot(side2, p2))
    has_side = np.any(side2 != 0.0, axis=1)
    delta = np.where(has_side, sided, free)  # signed angle swept from P to S
    alpha_p = np.where(dp > 0.0, np.arccos(np.clip(r / np.where(dp > 0.0, dp, 1.0), 0.0, 1.0)), 0.0)
    alpha_s = np.where(ds > 0.0, np.arccos(np.clip(r / np.where(ds > 0.0, ds, 1.0), 0.0, 1.0)), 0.0)
    theta = np.abs(delta) - alpha_p - alpha_s
    sense = np.where(delta < 0.0, -1.0, 1.0)
    p_hat, _ = _unit(p2)
    s_hat, _ = _unit(s2)
    t1 = r[:, None] * _rotate2(p_hat, sense * alpha_p)
    t2 = r[:, None] * _rotate2(s_hat, -sense * alpha_s)
    l1 = np.sqrt(np.maximum(dp**2 - r**2, 0.0))
    l2 = np.sqrt(np.maximum(ds**2 - r**2, 0.0))
    return theta, t1, t2, l1, l2


def _straight(p, s, nearest, wraps, inside):
    n = len(p)
    return WrapResult(
        length=np.linalg.norm(s - p, axis=1),
        t1=nearest.copy(),
        t2=nearest.copy(),
        arc=np.zeros(n),
        wraps=wraps,
        inside=inside,
    )


def _plane_basis(p, s, hint):
    """Orthonormal e1 = p̂ and e2 in the plane (0, p, s), toward s; e3 = e1 × e2.

    Where p, s and the origin are collinear the plane is taken to contain ``hint``
    (rows of zeros: no hint), else the coordinate axis least aligned with p.
    """
    e1, _ = _unit(p)
    s_perp = s - np.einsum("ij,ij->i", s, e1)[:, None] * e1
    e2, n_perp = _unit(s_perp)
    collinear = n_perp <= 1e-12 * np.maximum(np.linalg.norm(s, axis=1), 1e-300)
    if np.any(collinear):
        axis = np.eye(3)[np.argmin(np.abs(e1), axis=1)]
        fallback, _ = _unit(axis - np.einsum("ij,ij->i", axis, e1)[:, None] * e1)
        h_perp, n_h = _unit(hint - np.einsum("ij,ij->i", hint, e1)[:, None] * e1)
        fallback = np.where((n_h > 1e-9)[:, None], h_perp, fallback)
        e2 = np.where(collinear[:, None], fallback, e2)
    return e1, e2, np.cross(e1, e2)
