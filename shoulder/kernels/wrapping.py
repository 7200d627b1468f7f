"""Wrapping of a straight muscle-path segment over one smooth obstacle.

A segment from a point P to a point S either runs straight or, where the straight
segment would pass through the obstacle, wraps over it: straight from P to a first
tangent point T1, along the surface to a second tangent point T2, straight to S.
The wrapped path is the shortest path from P to S that stays outside the
obstacle (and, for a sphere or cylinder with a *side*, does not cross a wall; see
:func:`wrap_cylinder`).

Everything is expressed in the obstacle's own frame: the sphere and the ellipsoid
are centred at the origin with their semi-axes along x, y, z; the cylinder's axis
is the z axis. The caller transforms the points in and the tangent points out.

Every function is vectorised over n rows, each with its own obstacle parameters,
so that one call handles every bundle that wraps over any sphere of the model.
No function returns NaN: rows with P or S inside the obstacle are flagged
``inside`` and returned straight; P == S returns length 0.

Moment arms. Treating T1 and T2 as points fixed on the obstacle's body, the
length's derivative is

    dL/dq = u1 · (J_T1 − J_P) + u2 · (J_S − J_T2),
    u1 = (T1 − P)/|T1 − P|,   u2 = (S − T2)/|S − T2|,

exact by the envelope theorem (the path is stationary with respect to sliding
its tangent points). Where a row does not wrap, T1 = T2 = the point of the
segment nearest the obstacle (see :data:`T_CLAMP`), so u1 = u2 = (S − P)/|S − P| and
the formula reduces to u · (J_S − J_P). Where P (or S) lies on the surface,
T1 = P (or T2 = S) and the straight part has length 0: the caller must take that
term as zero (it is, when P is fixed on the obstacle's body, as insertions on the
ribs are).

The method, the formulas, the side rule and the accuracy are in docs/wrapping.md.
"""

from __future__ import annotations

import numpy as np

from shoulder.kernels.ellipsoid_wrap import WARM_MAX_STEP, EllipsoidState, wrap_ellipsoid
from shoulder.kernels.wrap_common import (
    SURFACE_TOL,
    T_CLAMP,
    WrapResult,
    _nearest_on_segment,
    _per_row,
    _plane_basis,
    _rows,
    _sides,
    _straight,
    _unit,
    _wrap_circle,
)

__all__ = ["SURFACE_TOL", "T_CLAMP", "WARM_MAX_STEP", "EllipsoidState", "WrapResult", "wrap_cylinder", "wrap_ellipsoid", "wrap_sphere"]


# ----------------------------------------------------------------------------- sphere


def wrap_sphere(p, s, radius, *, side_axis=None, side_sign=None, surface_tol=SURFACE_TOL) -> WrapResult:
    """Shortest path from P to S over a sphere centred at the origin (closed form).

    The wrapped cord lies in the plane through the centre, P and S and follows the
    great circle between the tangent points; without a side it goes the shorter
    way round and wraps only where the segment PS enters the sphere.

    Parameters
    ----------
    p, s : array_like, shape (n, 3)
        End points, m, in the sphere's frame.
    radius : array_like, shape (n,) or scalar
        Radii, m.
    side_axis : array_like of int, shape (n,), optional
        0, 1, 2 (x, y, z) to make the cord pass the σ e_i side, −1 for no side.
        In the cord's plane the wall is the ray from the sphere along the
        projection of −σ e_i (docs/wrapping.md); where e_i is normal to the cord's
        plane (projection below 1e-9) the row has no side.
    side_sign : array_like, shape (n,), optional
        σ = +1 or −1 per row, required where ``side_axis`` ≥ 0.
    surface_tol : float
        Points within this distance of the surface (m) count as on it.

    Returns
    -------
    WrapResult

    Notes
    -----
    Where P, S and the centre are collinear the plane is undefined; it is taken to
    contain the side direction e_i if a side is set, else the coordinate axis least
    aligned with P. The length does not depend on that choice.
    """
    p, s = _rows(p, s)
    n = len(p)
    r = _per_row(radius, n, "radius")
    axis, sign = _sides(side_axis, side_sign, n, (0, 1, 2))
    side3 = np.where((axis >= 0)[:, None], np.eye(3)[np.maximum(axis, 0)] * sign[:, None], 0.0)

    e1, e2, _ = _plane_basis(p, s, side3)
    p2 = np.stack([np.linalg.norm(p, axis=1), np.zeros(n)], axis=1)
    s2 = np.stack([np.einsum("ij,ij->i", s, e1), np.einsum("ij,ij->i", s, e2)], axis=1)
    side2, n_side = _unit(np.stack([np.einsum("ij,ij->i", side3, e1), np.einsum("ij,ij->i", side3, e2)], axis=1))
    side2 = np.where((n_side > 1e-9)[:, None], side2, 0.0)

    theta, t1_2, t2_2, l1, l2 = _wrap_circle(p2, s2, r, side2)
    inside = (np.linalg.norm(p, axis=1) < r - surface_tol) | (np.linalg.norm(s, axis=1) < r - surface_tol)
    wraps = (theta > 0.0) & ~inside
    out = _straight(p, s, _nearest_on_segment(p, s, p, s), wraps, inside)

    to3 = lambda v: v[:, :1] * e1 + v[:, 1:] * e2  # noqa: E731
    arc = r * theta
    w = wraps
    length = np.where(w, l1 + arc + l2, out.length)
    t1 = np.where(w[:, None], to3(t1_2), out.t1)
    t2 = np.where(w[:, None], to3(t2_2), out.t2)
    return WrapResult(length=length, t1=t1, t2=t2, arc=np.where(w, arc, 0.0), wraps=wraps, inside=inside)


# ----------------------------------------------------------------------------- cylinder


def wrap_cylinder(p, s, radius, *, side_axis=None, side_sign=None, surface_tol=SURFACE_TOL) -> WrapResult:
    """Shortest path from P to S over an infinite cylinder whose axis is z (closed form).

    In the cross-section (x, y) the problem is a cord round a circle of radius r:
    tangent points and wrap angle θ. On the surface the path is a helix, the
    straight line on the unrolled cylinder, so the whole path is straight when the
    cylinder is unrolled: with the planar lengths l1 (P to T1), rθ, l2 (T2 to S)
    and the axial rise Δz = s_z − p_z shared in proportion to them,

        arc = sqrt((rθ)² + Δz_arc²),   length = sqrt((l1 + rθ + l2)² + Δz²).

    The cylinder's length is ignored: it extends to ±∞ along z.

    Parameters
    ----------
    p, s : array_like, shape (n, 3)
        End points, m, in the cylinder's frame.
    radius : array_like, shape (n,) or scalar
        Radii, m.
    side_axis : array_like of int, shape (n,), optional
        0 or 1 (x or y) to make the cord pass the σ e_i side, −1 for no side.
    side_sign : array_like, shape (n,), optional
        σ = +1 or −1 per row, required where ``side_axis`` ≥ 0.
    surface_tol : float
        Points within this distance of the surface (m) count as on it.

    Returns
    -------
    WrapResult

    Notes
    -----
    The side rule. The wall is the half-plane that contains the axis and extends
    from the cylinder toward −σ e_i. The cord may neither enter the cylinder nor
    cross the wall: where the straight segment does neither it is straight,
    otherwise it wraps round the σ side. The length is continuous as the cord
    lifts off the cylinder on the allowed side; it jumps where P or S crosses the
    wall, from going round one way to going round the other.
    """
    p, s = _rows(p, s)
    n = len(p)
    r = _per_row(radius, n, "radius")
    axis, sign = _sides(side_axis, side_sign, n, (0, 1))
    side2 = np.where((axis >= 0)[:, None], np.eye(2)[np.maximum(axis, 0)] * sign[:, None], 0.0)

    theta, t1_2, t2_2, l1, l2 = _wrap_circle(p[:, :2], s[:, :2], r, side2)
    inside = (np.linalg.norm(p[:, :2], axis=1) < r - surface_tol) | (np.linalg.norm(s[:, :2], axis=1) < r - surface_tol)
    wraps = (theta > 0.0) & ~inside
    out = _straight(p, s, _nearest_on_segment(p, s, p[:, :2], s[:, :2]), wraps, inside)

    w = wraps
    planar_arc = r * np.where(w, theta, 0.0)
    planar = np.where(w, l1 + planar_arc + l2, 1.0)
    rise = s[:, 2] - p[:, 2]
    z1 = p[:, 2] + rise * l1 / planar
    z2 = p[:, 2] + rise * (l1 + planar_arc) / planar
    arc = np.hypot(planar_arc, z2 - z1)
    length = np.where(w, np.hypot(l1, z1 - p[:, 2]) + arc + np.hypot(l2, s[:, 2] - z2), out.length)
    t1 = np.where(w[:, None], np.column_stack([t1_2, z1]), out.t1)
    t2 = np.where(w[:, None], np.column_stack([t2_2, z2]), out.t2)
    return WrapResult(length=length, t1=t1, t2=t2, arc=np.where(w, arc, 0.0), wraps=wraps, inside=inside)
