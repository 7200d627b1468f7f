"""Segment coordinate systems from bony landmarks (ISB, Wu et al. 2005), and sphere fits.

The frames follow the ISB recommendations for the right side [1]_: X forward
(anterior), Y upward (superior, proximal for the humerus), Z to the right
(lateral for a right arm). Each frame function returns ``(R, origin)``, where
the columns of ``R`` are the frame's X, Y and Z axes expressed in the
coordinates of the input landmarks, so that a point ``p_local`` in the
segment frame is ``origin + R @ p_local`` in the input coordinates.

All functions are vectorised: landmarks have shape ``(..., 3)`` and broadcast
against one another; the units are those of the input (typically metres or
millimetres) and only matter for the origin and the sphere radius.

Degenerate input (NaN, coincident or collinear landmarks) raises
:class:`shoulder.errors.GeometryError` naming the landmarks involved and the
batch index of the first offender. Two landmarks count as coincident when
their distance is at most ``1e-9`` times the largest coordinate magnitude
involved, and three as collinear when the sine of the angle between the two
defining directions is at most ``1e-9``.

References
----------
.. [1] Wu G, van der Helm FCT, Veeger HEJ, et al. ISB recommendation on
   definitions of joint coordinate systems of various joints for the reporting
   of human joint motion -- Part II: shoulder, elbow, wrist and hand.
   J Biomech 38(5):981-992, 2005.
.. [2] Least quadratic method for the humeral origin (``fitSphere2``),
   appendix A.2 of "Musculoskeletal Model of the Glenohumeral Joint" (thesis;
   /work/shared/papers/001).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from shoulder.errors import GeometryError

__all__ = [
    "SphereFit",
    "clavicle_frame",
    "fit_sphere",
    "humerus_frame",
    "scapula_frame",
    "thorax_frame",
]

_DEGENERATE_RTOL = 1e-9
_COPLANAR_RTOL = 1e-9


# --------------------------------------------------------------------------- helpers


def _where(mask: np.ndarray) -> str:
    if mask.ndim == 0:
        return ""
    idx = tuple(int(n) for n in np.argwhere(mask)[0])
    more = int(mask.sum()) - 1
    return f" at batch index {idx}" + (f" (and {more} more)" if more else "")


def _landmarks(**points) -> list[np.ndarray]:
    """Check shapes and finiteness of named landmarks and broadcast them together."""
    arrays = []
    for name, p in points.items():
        p = np.asarray(p, dtype=float)
        if p.ndim < 1 or p.shape[-1] != 3:
            raise GeometryError(f"landmark {name} must have shape (..., 3), got {p.shape}")
        bad = ~np.isfinite(p).all(axis=-1)
        if bad.any():
            raise GeometryError(
                f"landmark {name} contains NaN or infinite coordinates{_where(bad)}; "
                "fill or drop the missing frames before building segment frames"
            )
        arrays.append(p)
    try:
        return list(np.broadcast_arrays(*arrays))
    except ValueError as exc:
        shapes = ", ".join(f"{n} {np.shape(a)}" for n, a in zip(points, arrays))
        raise GeometryError(f"landmark batch shapes do not broadcast: {shapes}") from exc


def _scale(*points: np.ndarray) -> np.ndarray:
    """Largest coordinate magnitude among the points, shape (...), never zero."""
    return np.maximum(np.max([np.abs(p).max(axis=-1) for p in points], axis=0), np.finfo(float).tiny)


def _direction(v: np.ndarray, scale: np.ndarray, what: str) -> np.ndarray:
    """Unit vector along ``v``; GeometryError naming ``what`` if ``v`` is (nearly) zero."""
    n = np.linalg.norm(v, axis=-1)
    bad = n <= _DEGENERATE_RTOL * scale
    if bad.any():
        raise GeometryError(f"{what}{_where(bad)}: the axis they define is undefined; check the landmark labels")
    return v / n[..., None]


def _normal(u: np.ndarray, w: np.ndarray, what: str) -> np.ndarray:
    """Unit ``u x w`` for unit ``u`` and ``w``; GeometryError naming ``what`` if they are (nearly) parallel."""
    c = np.cross(u, w)
    n = np.linalg.norm(c, axis=-1)
    bad = n <= _DEGENERATE_RTOL
    if bad.any():
        raise GeometryError(f"{what}{_where(bad)}: the plane they define is undefined; check the landmark labels")
    return c / n[..., None]


def _frame(x: np.ndarray, y: np.ndarray, z: np.ndarray, origin: np.ndarray):
    return np.stack([x, y, z], axis=-1), origin.copy()


# --------------------------------------------------------------------------- frames


def thorax_frame(IJ, C7, PX, T8):
    """ISB thorax coordinate system.

    * Origin: IJ (incisura jugularis).
    * Y: from the midpoint of PX and T8 to the midpoint of IJ and C7 (upward).
    * Z: perpendicular to the plane of IJ, C7 and the PX-T8 midpoint, pointing
      to the right; computed as ``(IJ - C7) x Y``.
    * X: ``Y x Z`` (forward).

    Parameters
    ----------
    IJ, C7, PX, T8 : array_like, shape (..., 3)
        Incisura jugularis, processus spinosus of C7, processus xiphoideus and
        processus spinosus of T8, in any common coordinates (e.g. metres).

    Returns
    -------
    R : ndarray, shape (..., 3, 3)
        Columns are the thorax X, Y, Z axes in the input coordinates.
    origin : ndarray, shape (..., 3)
        IJ.

    Raises
    ------
    GeometryError
        If a landmark is NaN, IJ and C7 coincide, the two midpoints coincide,
        or IJ, C7 and the PX-T8 midpoint are collinear.

    References
    ----------
    .. [1] Wu G, van der Helm FCT, Veeger HEJ, et al. ISB recommendation on
       definitions of joint coordinate systems of various joints for the
       reporting of human joint motion -- Part II: shoulder, elbow, wrist and
       hand. J Biomech 38(5):981-992, 2005. Section 2.3.1.
    """
    IJ, C7, PX, T8 = _landmarks(IJ=IJ, C7=C7, PX=PX, T8=T8)
    scale = _scale(IJ, C7, PX, T8)
    y = _direction(0.5 * (IJ + C7) - 0.5 * (PX + T8), scale, "the IJ-C7 midpoint and the PX-T8 midpoint coincide")
    forward = _direction(IJ - C7, scale, "landmarks IJ and C7 coincide")
    z = _normal(forward, y, "landmarks IJ, C7 and the PX-T8 midpoint are collinear")
    x = np.cross(y, z)
    return _frame(x, y, z, IJ)


def clavicle_frame(SC, AC, thorax_y):
    """ISB clavicle coordinate system.

    * Origin: SC (sternoclavicular joint).
    * Z: from SC to AC (acromioclavicular joint), pointing laterally.
    * X: ``thorax_y x Z`` normalised (forward).
    * Y: ``Z x X``.

    Parameters
    ----------
    SC, AC : array_like, shape (..., 3)
        Most ventral points of the sternoclavicular and the acromioclavicular
        joints.
    thorax_y : array_like, shape (..., 3)
        The thorax Y axis in the same coordinates (``thorax_frame(...)[0][..., :, 1]``);
        it need not be of unit length.

    Returns
    -------
    R : ndarray, shape (..., 3, 3)
        Columns are the clavicle X, Y, Z axes in the input coordinates.
    origin : ndarray, shape (..., 3)
        SC.

    Raises
    ------
    GeometryError
        If an input is NaN, SC and AC coincide, ``thorax_y`` is zero, or the
        SC-AC line is parallel to ``thorax_y``.

    References
    ----------
    .. [1] Wu G, van der Helm FCT, Veeger HEJ, et al. ISB recommendation on
       definitions of joint coordinate systems of various joints for the
       reporting of human joint motion -- Part II: shoulder, elbow, wrist and
       hand. J Biomech 38(5):981-992, 2005. Section 2.3.2.
    """
    SC, AC, thorax_y = _landmarks(SC=SC, AC=AC, thorax_y=thorax_y)
    z = _direction(AC - SC, _scale(SC, AC), "landmarks SC and AC coincide")
    yt = _direction(thorax_y, np.full(z.shape[:-1], np.finfo(float).tiny), "thorax_y is the zero vector")
    x = _normal(yt, z, "the SC-AC line (landmarks SC, AC) is parallel to thorax_y")
    y = np.cross(z, x)
    return _frame(x, y, z, SC)


def scapula_frame(AA, TS, AI):
    """ISB scapula coordinate system.

    * Origin: AA (angulus acromialis).
    * Z: from TS (trigonum spinae) to AA.
    * X: perpendicular to the plane AI, AA, TS, pointing forward:
      ``(AA - TS) x (AI - TS)`` normalised (right scapula).
    * Y: ``Z x X`` (upward).

    Parameters
    ----------
    AA, TS, AI : array_like, shape (..., 3)
        Angulus acromialis, trigonum spinae scapulae and angulus inferior.

    Returns
    -------
    R : ndarray, shape (..., 3, 3)
        Columns are the scapula X, Y, Z axes in the input coordinates.
    origin : ndarray, shape (..., 3)
        AA.

    Raises
    ------
    GeometryError
        If a landmark is NaN, two of them coincide, or the three are collinear.

    References
    ----------
    .. [1] Wu G, van der Helm FCT, Veeger HEJ, et al. ISB recommendation on
       definitions of joint coordinate systems of various joints for the
       reporting of human joint motion -- Part II: shoulder, elbow, wrist and
       hand. J Biomech 38(5):981-992, 2005. Section 2.3.3.
    """
    AA, TS, AI = _landmarks(AA=AA, TS=TS, AI=AI)
    scale = _scale(AA, TS, AI)
    z = _direction(AA - TS, scale, "landmarks TS and AA coincide")
    down = _direction(AI - TS, scale, "landmarks TS and AI coincide")
    x = _normal(z, down, "landmarks AI, AA and TS are collinear")
    y = np.cross(z, x)
    return _frame(x, y, z, AA)


def humerus_frame(GH, EL, EM):
    """ISB humerus coordinate system (the first definition of Wu et al.).

    * Origin: GH (glenohumeral rotation centre).
    * Y: from the midpoint of EL and EM to GH (proximal).
    * X: perpendicular to the plane EL, EM, GH, pointing forward:
      ``Y x (EL - EM)`` normalised.
    * Z: ``X x Y`` (lateral for a right arm).

    Parameters
    ----------
    GH, EL, EM : array_like, shape (..., 3)
        Glenohumeral rotation centre (e.g. from :func:`fit_sphere`), most
        caudal points of the lateral and of the medial epicondyle.

    Returns
    -------
    R : ndarray, shape (..., 3, 3)
        Columns are the humerus X, Y, Z axes in the input coordinates.
    origin : ndarray, shape (..., 3)
        GH.

    Raises
    ------
    GeometryError
        If a landmark is NaN, GH coincides with the epicondyle midpoint, EL and
        EM coincide, or the three are collinear.

    References
    ----------
    .. [1] Wu G, van der Helm FCT, Veeger HEJ, et al. ISB recommendation on
       definitions of joint coordinate systems of various joints for the
       reporting of human joint motion -- Part II: shoulder, elbow, wrist and
       hand. J Biomech 38(5):981-992, 2005. Section 2.3.4.
    """
    GH, EL, EM = _landmarks(GH=GH, EL=EL, EM=EM)
    scale = _scale(GH, EL, EM)
    y = _direction(GH - 0.5 * (EL + EM), scale, "landmark GH and the EL-EM midpoint coincide")
    lateral = _direction(EL - EM, scale, "landmarks EL and EM coincide")
    x = _normal(y, lateral, "landmarks EL, EM and GH are collinear")
    z = np.cross(x, y)
    return _frame(x, y, z, GH)


# --------------------------------------------------------------------------- sphere fit


@dataclass(frozen=True, eq=False)
class SphereFit:
    """Result of :func:`fit_sphere`.

    Attributes
    ----------
    centre : ndarray, shape (..., 3)
        Sphere centre, in the units of the points.
    radius : ndarray, shape (...)
        Sphere radius.
    residuals : ndarray, shape (..., n)
        Radial residuals ``radius - |p - centre|`` of each point (positive
        inside the sphere), as in the reference script.
    rms : ndarray, shape (...)
        Root mean square of the residuals.
    """

    centre: np.ndarray
    radius: np.ndarray
    residuals: np.ndarray
    rms: np.ndarray


def fit_sphere(points):
    """Least-squares (algebraic) sphere through points, e.g. a humeral head.

    Solves ``x^2 + y^2 + z^2 + a x + b y + c z + d = 0`` for ``(a, b, c, d)``
    in the least-squares sense; the centre is ``-(a, b, c) / 2`` and the
    radius ``sqrt(|centre|^2 - d)``, the method of ``fitSphere2`` [1]_. For
    accuracy the points are first shifted to their centroid and scaled to unit
    RMS distance, and the (batched) system is solved by SVD; the result is the
    same least-squares solution as the script's ``A \\ b``.

    Parameters
    ----------
    points : array_like, shape (..., n, 3)
        ``n >= 4`` points, not all (nearly) in one plane.

    Returns
    -------
    SphereFit
        ``centre`` (..., 3), ``radius`` (...), ``residuals`` (..., n) and
        ``rms`` (...), in the units of ``points``.

    Raises
    ------
    GeometryError
        If ``points`` is not of shape (..., n, 3), has fewer than four points,
        contains NaN, or the points are (nearly) coplanar, so that no unique
        sphere passes through them.

    Notes
    -----
    The algebraic fit minimises ``|p - centre|^2 - radius^2`` rather than the
    radial distance. It is exact on noise-free points, but on a narrow cap with
    noise it is biased towards a smaller sphere: about -0.2 mm in the radius,
    and a centre error of 0.2-0.5 mm, for a 60-degree cap of radius 25 mm with
    0.1 mm noise on 300 points. A geometric refinement (e.g. Gauss-Newton on
    the radial residuals, started here) removes most of the bias.

    References
    ----------
    .. [1] Least quadratic method for the humeral origin, appendix A.2 of
       "Musculoskeletal Model of the Glenohumeral Joint" (thesis;
       /work/shared/papers/001).
    .. [2] Wu G, van der Helm FCT, Veeger HEJ, et al. ISB recommendation on
       definitions of joint coordinate systems of various joints for the
       reporting of human joint motion -- Part II: shoulder, elbow, wrist and
       hand. J Biomech 38(5):981-992, 2005 (GH estimated as a centre of rotation).
    """
    P = np.asarray(points, dtype=float)
    if P.ndim < 2 or P.shape[-1] != 3:
        raise GeometryError(f"points must have shape (..., n, 3), got {P.shape}")
    n = P.shape[-2]
    if n < 4:
        raise GeometryError(
            f"a sphere needs at least four points, got {n}; digitise more points spread over the surface"
        )
    bad = ~np.isfinite(P).all(axis=(-2, -1))
    if bad.any():
        raise GeometryError(f"points contain NaN or infinite coordinates{_where(bad)}; drop those points first")

    mean = P.mean(axis=-2, keepdims=True)
    Q = P - mean
    scale = np.sqrt((Q**2).sum(axis=-1).mean(axis=-1))[..., None, None]
    magnitude = np.maximum(np.abs(P).max(axis=(-2, -1)), np.finfo(float).tiny)
    coincident = scale[..., 0, 0] <= _DEGENERATE_RTOL * magnitude
    if coincident.any():
        raise GeometryError(
            f"all points coincide{_where(coincident)}; a sphere needs points spread over a surface"
        )
    Q = Q / scale

    A = np.concatenate([Q, np.ones(Q.shape[:-1] + (1,))], axis=-1)  # (..., n, 4)
    rhs = -(Q**2).sum(axis=-1)  # (..., n)
    U, S, Vt = np.linalg.svd(A, full_matrices=False)
    flat = S[..., -1] <= _COPLANAR_RTOL * S[..., 0]
    if flat.any():
        raise GeometryError(
            f"the points are (nearly) coplanar{_where(flat)}: infinitely many spheres fit them; "
            "use points spread over a cap of the surface, not along a single plane or circle"
        )
    coef = np.einsum("...ji,...j->...i", U, rhs) / S
    sol = np.einsum("...ji,...j->...i", Vt, coef)  # (a, b, c, d) in scaled coordinates

    c_scaled = -0.5 * sol[..., :3]
    r_scaled = np.sqrt(np.maximum((c_scaled**2).sum(axis=-1) - sol[..., 3], 0.0))
    centre = mean[..., 0, :] + scale[..., 0] * c_scaled
    radius = scale[..., 0, 0] * r_scaled
    residuals = radius[..., None] - np.linalg.norm(P - centre[..., None, :], axis=-1)
    rms = np.sqrt((residuals**2).mean(axis=-1))
    return SphereFit(centre=centre, radius=radius, residuals=residuals, rms=rms)
