"""The glenoid fitted to a scapula mesh: articular patch, sphere, rim, ellipse and orientation.

:func:`fit_glenoid` is a pure function of a triangle mesh, the scapula's ISB frame (Wu et al.
2005: x anterior, y superior, z lateral) and a guess of the glenoid centre; it returns a
:class:`GlenoidFit` in that ISB frame. :func:`fit_bundled_glenoid` runs it on the bundled DAS4
scapula (``meshes/scapula.stl``), scaled with the model's subject.

Selection rule
--------------
The articular surface is grown over the mesh's triangles, across shared edges, from a seed:

1. *Orientation.* Triangle normals follow the winding; a closed mesh with a negative signed
   volume has its normals reversed, so that they point out of the bone.
2. *Seed.* Among the triangles that face the centre guess c₀ (n_t · (c₀ − g_t) > 0, g_t the
   centroid), the one whose centroid is nearest c₀.
3. *Growth.* A neighbour u of a patch triangle t joins the patch when both hold:
   the dihedral angle between n_t and n_u is below ``crease_deg`` (the glenoid's bony rim is a
   fold of the surface toward the neck: the patch stops at it), and n_u is within
   ``max_normal_deg`` of a reference normal: the patch's area-weighted mean normal in the first
   pass, then the fitted sphere's inward radial direction at the centroid of u, (c − g_u)/|c − g_u|.
   Growth proceeds ring by ring, the reference fixed within a ring, so the result does not
   depend on the order of the faces.
4. *Iteration.* The sphere is fitted to the patch's vertices and step 3 is repeated with the
   sphere's normals until the patch no longer changes.

The rim is the boundary of the patch (edges with one patch triangle), walked into a closed loop.

Fitted quantities
-----------------
* Sphere: least squares in the radial distance, Σ(|p − c| − R)², by Gauss-Newton from the
  algebraic fit of :func:`shoulder.math.landmarks.fit_sphere`; ``fit_rms_mm`` is its rms residual
  over the patch's vertices, ``sphere_radius_se_m`` its linearised standard error.
* Axis n: the normal of the rim's total-least-squares plane, pointing from the face toward the
  sphere's centre (out of the face). Anatomical version and inclination are measured on the
  glenoid face's rim (Churchill et al. 2001; Friedman et al. 1992), hence the rim plane.
* Version and inclination in the conventions of :class:`shoulder.joint.glenoid.GlenoidCap`:
  n = (cos i sin v, sin i, cos i cos v) in the ISB frame, + version anteversion, + inclination
  superior tilt; the glenoid frame is G = R_y(v) R_x(−i) with columns e_ap, e_si, n.
* Height and width: extents of the rim along e_si and e_ap, projected on the rim plane (the
  largest superior-inferior and anterior-posterior dimensions of Churchill et al. 2001).
* Ellipse: the direct least-squares ellipse (Fitzgibbon et al. 1999, in the numerically stable
  form of Halir and Flusser 1998) of the rim projected on the rim plane.

References
----------
Churchill RS, Brems JJ, Kotschi H. Glenoid size, inclination, and version: an anatomic study.
J Shoulder Elbow Surg 10(4):327-332, 2001.
Fitzgibbon A, Pilu M, Fisher RB. Direct least square fitting of ellipses. IEEE Trans Pattern
Anal Mach Intell 21(5):476-480, 1999.
Friedman RJ, Hawthorne KB, Genez BM. The use of computerized tomography in the measurement of
glenoid version. J Bone Joint Surg Am 74(7):1032-1037, 1992.
Halir R, Flusser J. Numerically stable direct least squares fitting of ellipses. WSCG 1998.
Wu G et al. ISB recommendation on definitions of joint coordinate systems ... Part II: shoulder,
elbow, wrist and hand. J Biomech 38(5):981-992, 2005.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from shoulder import _resources
from shoulder.errors import GeometryError
from shoulder.joint.glenoid import GlenoidCap
from shoulder.joint.hertz import HertzContact
from shoulder.math.landmarks import fit_sphere
from shoulder.math.meshes import index_triangles
from shoulder.math.meshes import read_stl as read_triangles

__all__ = [
    "GLENOID_CARTILAGE_THICKNESS_M",
    "GlenoidEllipse",
    "GlenoidFit",
    "GlenoidFitOptions",
    "fit_bundled_glenoid",
    "fit_glenoid",
    "read_stl",
]

GLENOID_CARTILAGE_THICKNESS_M = 0.002
"""Glenoid cartilage thickness of the FE model of Forcades Pujol (2014, section 3.1.5), m."""


@dataclass(frozen=True)
class GlenoidFitOptions:
    """Thresholds of the selection rule (see the module docstring).

    Parameters
    ----------
    crease_deg : float
        Largest dihedral angle between two adjacent articular triangles, degrees.
    max_normal_deg : float
        Largest angle between an articular triangle's normal and the reference normal (patch
        mean, then the sphere's radial direction), degrees.
    max_iterations : int
        Largest number of sphere-based re-selections before giving up.
    """

    crease_deg: float = 35.0
    max_normal_deg: float = 40.0
    max_iterations: int = 10

    def __post_init__(self):
        for name in ("crease_deg", "max_normal_deg"):
            value = getattr(self, name)
            if not np.isfinite(value) or not 0.0 < value < 90.0:
                raise ValueError(f"GlenoidFitOptions.{name}={value!r}: an angle in degrees between 0 and 90")
        if int(self.max_iterations) < 1:
            raise ValueError(f"GlenoidFitOptions.max_iterations={self.max_iterations!r}: at least 1")


@dataclass(frozen=True, eq=False)
class GlenoidEllipse:
    """The least-squares ellipse of the rim, on the rim plane, in the scapula ISB frame (m, rad).

    Attributes
    ----------
    centre_m : (3,) centre, on the rim plane.
    semi_axes_m : (2,) major and minor semi-axes, major first.
    orientation_rad : angle of the major axis from e_si (superior) toward e_ap (anterior), in (−π/2, π/2].
    major_axis : (3,) unit direction of the major axis (its superior half).
    """

    centre_m: np.ndarray
    semi_axes_m: np.ndarray
    orientation_rad: float
    major_axis: np.ndarray


@dataclass(frozen=True, eq=False)
class GlenoidFit:
    """The glenoid fitted to a mesh; positions and directions in the scapula ISB frame (SI units).

    Attributes
    ----------
    centre_m : (3,) centre of the least-squares sphere of the articular (bone) surface.
    sphere_radius_m, sphere_radius_se_m : its radius and the radius's linearised standard error.
    axis : (3,) unit glenoid axis n, normal to the rim plane, out of the face (lateral).
    height_m, width_m : extents of the rim along e_si and e_ap.
    ellipse : GlenoidEllipse of the rim.
    version_rad, inclination_rad : orientation of n, conventions of :class:`~shoulder.joint.glenoid.GlenoidCap`.
    fit_rms_mm : rms radial residual of the sphere over the patch's vertices, mm.
    n_vertices : number of articular vertices.
    rim_points_m : (k, 3) the rim's vertices in loop order (counter-clockwise about n).
    surface_centre_m : (3,) where the line through the ellipse's centre along n meets the sphere:
        the centre of the glenoid's bone surface.
    vertex_indices, face_indices : the articular vertices and triangles in the input mesh.
    iterations : number of sphere-based re-selections that were run.
    """

    centre_m: np.ndarray
    sphere_radius_m: float
    sphere_radius_se_m: float
    axis: np.ndarray
    height_m: float
    width_m: float
    ellipse: GlenoidEllipse
    version_rad: float
    inclination_rad: float
    fit_rms_mm: float
    n_vertices: int
    rim_points_m: np.ndarray
    surface_centre_m: np.ndarray
    vertex_indices: np.ndarray
    face_indices: np.ndarray
    iterations: int

    @property
    def frame(self) -> np.ndarray:
        """G (3, 3): columns e_ap, e_si and n in the ISB frame, G = R_y(version) R_x(−inclination)."""
        return _glenoid_frame(self.version_rad, self.inclination_rad)

    @property
    def depth_m(self) -> float:
        """Depth of the bone surface's centre below the rim plane, along n, m."""
        return float((self.ellipse.centre_m - self.surface_centre_m) @ self.axis)

    def to_cap(self, contact: HertzContact | None = None) -> GlenoidCap:
        """The :class:`~shoulder.joint.glenoid.GlenoidCap` of this rim and orientation on a GH law's sphere.

        The cap keeps the fitted height, width, version and inclination; its sphere is the
        articular (cartilage) surface of the GH law, radius head + clearance, not the bone's
        sphere: the glenoid cartilage makes the articular surface more conforming to the head
        than the bone under it (the bone's radius is larger than the cartilage's, Zumstein et
        al. 2014), and it is the articular surface that the contact law describes.

        Parameters
        ----------
        contact : HertzContact, optional
            The GH law; :class:`~shoulder.joint.hertz.HertzContact` () (the values of Quental et al. 2016) by default.
        """
        contact = HertzContact() if contact is None else contact
        return GlenoidCap.for_contact(
            contact, height_m=self.height_m, width_m=self.width_m, version_rad=self.version_rad, inclination_rad=self.inclination_rad
        )

    def cap_centre_m(self, contact: HertzContact | None = None, cartilage_thickness_m: float = GLENOID_CARTILAGE_THICKNESS_M) -> np.ndarray:
        """Where the cap's sphere centre O would sit on this bone, ISB frame (3,), m.

        The articular surface's deepest point is the bone surface's centre lifted by the
        cartilage thickness along n, and O lies one cap radius (head + clearance) further out
        along n: O = surface_centre + (t_c + r_H + c) n.
        """
        contact = HertzContact() if contact is None else contact
        if not np.isfinite(cartilage_thickness_m) or cartilage_thickness_m < 0:
            raise ValueError(f"cartilage_thickness_m={cartilage_thickness_m!r}: a non-negative thickness in metres")
        radius = contact.head_radius_m + contact.clearance_m
        return self.surface_centre_m + (cartilage_thickness_m + radius) * self.axis

    def angles_from(self, point_m) -> tuple[float, float]:
        """Version and inclination (rad) of the axis relative to the line from a point to the glenoid's centre.

        Anatomical studies measure version and inclination against the scapular axis, the line
        from the root of the scapular spine (the trigonum spinae) to the glenoid's centre
        (Friedman et al. 1992). Here that line, from ``point_m`` (3,) in the ISB frame to the
        ellipse's centre, takes the place of ISB z: the axis is expressed in the frame whose z is
        the line and whose y is ISB y made normal to it, and decomposed as in
        :class:`~shoulder.joint.glenoid.GlenoidCap` (+ version anterior, + inclination superior).
        """
        line = self.ellipse.centre_m - np.asarray(point_m, float)
        z = line / np.linalg.norm(line)
        y = np.array([0.0, 1.0, 0.0]) - z[1] * z
        y /= np.linalg.norm(y)
        n = np.array([np.cross(y, z) @ self.axis, y @ self.axis, z @ self.axis])
        return float(np.arctan2(n[0], n[2])), float(np.arcsin(np.clip(n[1], -1.0, 1.0)))

    def summary(self) -> dict[str, float]:
        """The fit in millimetres and degrees, for reports."""
        a, b = (float(x) for x in self.ellipse.semi_axes_m)
        return {
            "sphere_radius_mm": 1e3 * self.sphere_radius_m,
            "sphere_radius_se_mm": 1e3 * self.sphere_radius_se_m,
            "fit_rms_mm": self.fit_rms_mm,
            "n_vertices": float(self.n_vertices),
            "height_mm": 1e3 * self.height_m,
            "width_mm": 1e3 * self.width_m,
            "ellipse_major_mm": 2e3 * a,
            "ellipse_minor_mm": 2e3 * b,
            "ellipse_orientation_deg": float(np.rad2deg(self.ellipse.orientation_rad)),
            "version_deg": float(np.rad2deg(self.version_rad)),
            "inclination_deg": float(np.rad2deg(self.inclination_rad)),
            "depth_mm": 1e3 * self.depth_m,
        }


# ----------------------------------------------------------------------------------------------
# Mesh input


def read_stl(path) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (n, 3) and triangles (m, 3) of a binary STL file, shared corners merged.

    The units are the file's (metres for the bundled meshes). Corners with identical
    coordinates become one vertex, so that triangles share edges.
    """
    return index_triangles(read_triangles(path))


def _mesh_arrays(vertices, faces) -> tuple[np.ndarray, np.ndarray]:
    V = np.asarray(vertices, float)
    Fc = np.asarray(faces)
    if V.ndim != 2 or V.shape[1] != 3 or not np.all(np.isfinite(V)):
        raise GeometryError(f"vertices must be a finite (n, 3) array, got shape {V.shape}")
    if Fc.ndim != 2 or Fc.shape[1] != 3 or not np.issubdtype(Fc.dtype, np.integer):
        raise GeometryError(f"faces must be an (m, 3) integer array of vertex indices, got {Fc.dtype} {Fc.shape}")
    if Fc.size == 0 or Fc.min() < 0 or Fc.max() >= len(V):
        raise GeometryError(f"faces refer to vertices outside 0..{len(V) - 1}")
    return V, Fc.astype(np.int64)


def _triangles(V: np.ndarray, F: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Unit normals (m, 3) by the winding (right-hand rule), areas (m,) and centroids (m, 3)."""
    a, b, c = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    cross = np.cross(b - a, c - a)
    double_area = np.linalg.norm(cross, axis=1)
    if np.any(double_area <= 0.0):
        raise GeometryError(f"face {int(np.argmin(double_area))} of the mesh has zero area; remove degenerate triangles")
    return cross / double_area[:, None], 0.5 * double_area, (a + b + c) / 3.0


def _edges(F: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Unique edges (e, 2), each face's three edge ids (m, 3), and the faces of each edge (e, 2; −1 if one)."""
    half = np.sort(F[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 3, 2), axis=2).reshape(-1, 2)
    edges, inverse, counts = np.unique(half, axis=0, return_inverse=True, return_counts=True)
    inverse = inverse.reshape(-1)
    if np.any(counts > 2):
        raise GeometryError(f"the mesh has {int(np.sum(counts > 2))} edges shared by more than two faces; repair it to a manifold surface")
    face_of_half = np.repeat(np.arange(len(F)), 3)
    order = np.argsort(inverse, kind="stable")
    first = np.searchsorted(inverse[order], np.arange(len(edges)))
    edge_faces = np.full((len(edges), 2), -1, np.int64)
    edge_faces[:, 0] = face_of_half[order[first]]
    two = counts == 2
    edge_faces[two, 1] = face_of_half[order[first[two] + 1]]
    return edges, inverse.reshape(-1, 3), edge_faces


# ----------------------------------------------------------------------------------------------
# Selection


def _grow(seed: int, normals, pairs, cos_crease, cos_normal, reference) -> np.ndarray:
    """Faces reachable from ``seed`` under the selection rule; ``reference(in_patch, faces)`` gives unit normals."""
    src, dst = pairs
    dihedral_ok = np.einsum("ij,ij->i", normals[src], normals[dst]) > cos_crease
    in_patch = np.zeros(len(normals), bool)
    in_patch[seed] = True
    front = in_patch.copy()
    while front.any():
        candidate = front[src] & ~in_patch[dst] & dihedral_ok
        faces = np.unique(dst[candidate])
        if faces.size == 0:
            break
        ok = np.einsum("ij,ij->i", normals[faces], reference(in_patch, faces)) > cos_normal
        front = np.zeros_like(in_patch)
        front[faces[ok]] = True
        in_patch |= front
    return np.flatnonzero(in_patch)


def _rim_loop(face_edges, edges, patch: np.ndarray, P: np.ndarray) -> np.ndarray:
    """Vertex indices of the longest closed boundary loop of the patch, in walking order."""
    count = np.bincount(face_edges[patch].reshape(-1), minlength=len(edges))
    boundary = edges[count == 1]
    if len(boundary) < 3:
        raise GeometryError("the articular patch has no boundary: it covers a closed part of the mesh; lower crease_deg or max_normal_deg")
    remaining = {i: True for i in range(len(boundary))}
    at_vertex: dict[int, list[int]] = {}
    for k, (i, j) in enumerate(boundary):
        at_vertex.setdefault(int(i), []).append(k)
        at_vertex.setdefault(int(j), []).append(k)
    loops = []
    while remaining:
        k = next(iter(remaining))
        start, v = int(boundary[k][0]), int(boundary[k][1])
        del remaining[k]
        loop = [start]
        while v != start:
            loop.append(v)
            nxt = [e for e in at_vertex[v] if e in remaining]
            if not nxt:
                raise GeometryError("the boundary of the articular patch is not a closed loop; check that the mesh is manifold")
            k = nxt[0]
            del remaining[k]
            i, j = boundary[k]
            v = int(j) if int(i) == v else int(i)
        loops.append(np.array(loop))
    length = [np.linalg.norm(np.diff(P[np.r_[lp, lp[:1]]], axis=0), axis=1).sum() for lp in loops]
    return loops[int(np.argmax(length))]


# ----------------------------------------------------------------------------------------------
# Fits


def _fit_sphere_geometric(points: np.ndarray) -> tuple[np.ndarray, float, np.ndarray, np.ndarray]:
    """Radial least-squares sphere: centre (3,), radius, residuals (n,), standard errors (4,) of (c, R)."""
    algebraic = fit_sphere(points)
    x = np.r_[np.asarray(algebraic.centre, float), float(algebraic.radius)]
    scale = float(algebraic.radius)
    for _ in range(100):
        d = points - x[:3]
        L = np.linalg.norm(d, axis=1)
        J = np.column_stack([-d / L[:, None], -np.ones(len(points))])
        step = np.linalg.lstsq(J, -(L - x[3]), rcond=None)[0]
        x = x + step
        if np.linalg.norm(step) <= 1e-12 * scale:
            break
    else:
        raise GeometryError("the sphere fit of the articular vertices did not converge; the patch may be (nearly) flat")
    d = points - x[:3]
    L = np.linalg.norm(d, axis=1)
    residuals = L - x[3]
    J = np.column_stack([-d / L[:, None], -np.ones(len(points))])
    dof = max(len(points) - 4, 1)
    cov = (residuals @ residuals / dof) * np.linalg.inv(J.T @ J)
    return x[:3], float(x[3]), residuals, np.sqrt(np.diag(cov))


def _fit_ellipse(uv: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Direct least-squares ellipse of 2-D points (k, 2): centre (2,), semi-axes (2,) major first, major direction (2,)."""
    mean = uv.mean(axis=0)
    s = np.sqrt(((uv - mean) ** 2).sum(axis=1).mean())
    x, y = ((uv - mean) / s).T
    D1 = np.column_stack([x * x, x * y, y * y])
    D2 = np.column_stack([x, y, np.ones_like(x)])
    S1, S2, S3 = D1.T @ D1, D1.T @ D2, D2.T @ D2
    T = -np.linalg.solve(S3, S2.T)
    M = S1 + S2 @ T
    M = np.vstack([M[2] / 2.0, -M[1], M[0] / 2.0])
    vec = np.linalg.eig(M)[1]
    vec = np.real(vec)
    cond = 4.0 * vec[0] * vec[2] - vec[1] ** 2
    if not np.any(cond > 0):
        raise GeometryError("no ellipse fits the rim: its projected points do not surround a convex region")
    a1 = vec[:, int(np.argmax(cond > 0))]
    A, B, C = a1
    D, E, F0 = T @ a1
    Q = np.array([[A, B / 2.0], [B / 2.0, C]])
    centre = np.linalg.solve(2.0 * Q, -np.array([D, E]))
    f = F0 + 0.5 * (D * centre[0] + E * centre[1])
    if f > 0:  # the conic's sign is arbitrary: make its quadratic form positive inside
        Q, f = -Q, -f
    lam, axes = np.linalg.eigh(Q)  # ascending: the smaller eigenvalue is the major axis
    if not (f < 0 and lam[0] > 0):
        raise GeometryError("the rim's least-squares conic is not an ellipse")
    semi = np.sqrt(-f / lam)
    return mean + s * centre, s * semi, axes[:, 0]


def _glenoid_frame(version: float, inclination: float) -> np.ndarray:
    """G = R_y(version) R_x(−inclination), :attr:`shoulder.joint.glenoid.GlenoidCap.frame`'s convention."""
    cv, sv, ci, si = np.cos(version), np.sin(version), np.cos(inclination), np.sin(inclination)
    return np.array([[cv, -sv * si, sv * ci], [0.0, ci, si], [-sv, -cv * si, cv * ci]])


def _as_frame(scapula_isb) -> tuple[np.ndarray, np.ndarray]:
    if hasattr(scapula_isb, "rotation") and hasattr(scapula_isb, "translation"):
        R, o = scapula_isb.rotation, scapula_isb.translation
    else:
        R, o = scapula_isb
    R, o = np.asarray(R, float), np.asarray(o, float).reshape(-1)
    if R.shape != (3, 3) or o.shape != (3,) or not np.allclose(R.T @ R, np.eye(3), atol=1e-9) or np.linalg.det(R) <= 0:
        raise GeometryError("scapula_isb must be a rotation (3, 3) and an origin (3,) (or a pin.SE3): the ISB frame in mesh coordinates")
    return R, o


# ----------------------------------------------------------------------------------------------
# The fit


def fit_glenoid(vertices, faces, scapula_isb, centre_guess, *, options: GlenoidFitOptions | None = None) -> GlenoidFit:
    """Fit the glenoid of a scapula mesh: articular patch, sphere, rim, ellipse and orientation.

    Parameters
    ----------
    vertices : array_like, shape (n, 3)
        Mesh vertices, m, in any frame (the mesh's).
    faces : array_like of int, shape (m, 3)
        Triangles, wound so that their normals point out of the bone (a closed mesh wound the
        other way is turned round). The surface must be manifold (an edge has at most two faces).
    scapula_isb : pin.SE3 or (R (3, 3), origin (3,))
        The scapula's ISB frame in the mesh's coordinates: its axes as columns of R and its
        origin, so that p_mesh = origin + R p_isb (``model.isb_frames['scapula']`` for the
        scapula body frame).
    centre_guess : array_like, shape (3,)
        A point on the humeral side of the glenoid, near its centre (the GH joint centre), in the
        mesh's coordinates, m. It chooses the seed triangle, nothing else.
    options : GlenoidFitOptions, optional
        Thresholds of the selection rule.

    Returns
    -------
    GlenoidFit
        In the scapula ISB frame; see the module docstring for each quantity.

    Raises
    ------
    GeometryError
        Bad arrays, a degenerate triangle, a non-manifold mesh, no triangle facing the guess, a
        patch too small for a sphere, or a selection that does not settle within
        ``options.max_iterations``.
    """
    options = GlenoidFitOptions() if options is None else options
    V, F = _mesh_arrays(vertices, faces)
    R, o = _as_frame(scapula_isb)
    c0 = np.asarray(centre_guess, float).reshape(-1)
    if c0.shape != (3,) or not np.all(np.isfinite(c0)):
        raise GeometryError(f"centre_guess must be a finite 3-vector in the mesh's coordinates, got {centre_guess!r}")
    P = (V - o) @ R  # ISB coordinates
    c0 = (c0 - o) @ R
    normals, areas, centroids = _triangles(P, F)
    edges, face_edges, edge_faces = _edges(F)
    closed = bool(np.all(edge_faces[:, 1] >= 0))
    if closed and np.einsum("ij,ij->", P[F[:, 0]], np.cross(P[F[:, 1]], P[F[:, 2]])) < 0:
        normals = -normals
    inner = edge_faces[edge_faces[:, 1] >= 0]
    pairs = (np.r_[inner[:, 0], inner[:, 1]], np.r_[inner[:, 1], inner[:, 0]])

    to_guess = c0 - centroids
    facing = np.einsum("ij,ij->i", normals, to_guess) > 0
    if not facing.any():
        raise GeometryError("no triangle of the mesh faces centre_guess: give a point on the humeral side of the glenoid")
    seed = int(np.argmin(np.where(facing, np.linalg.norm(to_guess, axis=1), np.inf)))
    cos_crease, cos_normal = np.cos(np.deg2rad(options.crease_deg)), np.cos(np.deg2rad(options.max_normal_deg))

    def mean_normal(in_patch, faces):
        m = (normals[in_patch] * areas[in_patch, None]).sum(axis=0)
        return np.broadcast_to(m / np.linalg.norm(m), (len(faces), 3))

    patch = _grow(seed, normals, pairs, cos_crease, cos_normal, mean_normal)
    for iteration in range(1, options.max_iterations + 1):
        vertex_indices = np.unique(F[patch])
        if len(vertex_indices) < 5:
            raise GeometryError(
                f"the articular patch grown from face {seed} has {len(vertex_indices)} vertices, too few for a sphere; "
                "check centre_guess or raise crease_deg and max_normal_deg"
            )
        centre, radius, residuals, se = _fit_sphere_geometric(P[vertex_indices])

        def radial(in_patch, faces, centre=centre):
            d = centre - centroids[faces]
            return d / np.linalg.norm(d, axis=1)[:, None]

        again = _grow(seed, normals, pairs, cos_crease, cos_normal, radial)
        if np.array_equal(again, patch):
            break
        patch = again
    else:
        raise GeometryError(f"the articular patch did not settle in {options.max_iterations} sphere-based re-selections; change GlenoidFitOptions")
    return _describe(P, patch, vertex_indices, centre, radius, residuals, se, face_edges, edges, iteration)


def _describe(P, patch, vertex_indices, centre, radius, residuals, se, face_edges, edges, iterations) -> GlenoidFit:
    """The GlenoidFit of a settled patch and its sphere (every array in the ISB frame)."""
    loop = _rim_loop(face_edges, edges, patch, P)
    rim = P[loop]
    mean = rim.mean(axis=0)
    n = np.linalg.svd(rim - mean)[2][2]
    if n @ (centre - mean) < 0:
        n = -n
    inclination = float(np.arcsin(np.clip(n[1], -1.0, 1.0)))
    version = float(np.arctan2(n[0], n[2]))
    G = _glenoid_frame(version, inclination)
    uv = (rim - mean) @ G[:, :2]  # (anterior, superior) on the rim plane
    nxt = np.roll(uv, -1, axis=0)
    if np.sum(uv[:, 0] * nxt[:, 1] - uv[:, 1] * nxt[:, 0]) < 0:  # shoelace: clockwise about n
        loop, rim, uv = loop[::-1], rim[::-1], uv[::-1]
    ellipse_centre, semi, major = _fit_ellipse(uv)
    if major[1] < 0:
        major = -major
    orientation = float(np.arctan2(major[0], major[1]))
    e_centre = mean + G[:, :2] @ ellipse_centre
    w = e_centre - centre
    disc = (w @ n) ** 2 - w @ w + radius**2
    if disc < 0:
        raise GeometryError("the glenoid axis through the rim's centre misses the fitted sphere; the patch is not a cap")
    surface = e_centre + (-(w @ n) - np.sqrt(disc)) * n
    return GlenoidFit(
        centre_m=centre, sphere_radius_m=radius, sphere_radius_se_m=float(se[3]), axis=n,
        height_m=float(np.ptp(uv[:, 1])), width_m=float(np.ptp(uv[:, 0])),
        ellipse=GlenoidEllipse(e_centre, semi, orientation, G[:, :2] @ major),
        version_rad=version, inclination_rad=inclination,
        fit_rms_mm=float(1e3 * np.sqrt(np.mean(residuals**2))), n_vertices=int(len(vertex_indices)),
        rim_points_m=rim, surface_centre_m=surface, vertex_indices=vertex_indices, face_indices=patch, iterations=iterations,
    )  # fmt: skip


def fit_bundled_glenoid(model, *, options: GlenoidFitOptions | None = None, mesh=None) -> GlenoidFit:
    """Fit the glenoid of the bundled DAS4 scapula, scaled with the model's subject.

    The mesh (``meshes/scapula.stl``, in the scapula body frame at the DAS4 subject's size) is
    scaled by ``model.length_scale``, as every other length of the model; the ISB frame is
    ``model.isb_frames['scapula']`` and the seed's guess is the GH joint centre (the ``gh``
    joint's placement on the scapula). Angles do not change with the subject, lengths scale.

    Parameters
    ----------
    model : shoulder.Model
    options : GlenoidFitOptions, optional
    mesh : path, optional
        Another scapula mesh in the same frame and units.
    """

    path = Path(mesh) if mesh is not None else _resources.meshes_dir() / "scapula.stl"
    vertices, faces = read_stl(path)
    pm = model.pin_model
    guess = np.asarray(pm.jointPlacements[pm.getJointId("gh")].translation, float)
    return fit_glenoid(vertices * model.length_scale, faces, model.isb_frames["scapula"], guess, options=options)
