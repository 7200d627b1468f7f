"""The glenoid as a spherical cap with an elliptic rim: geometry, stability, joint presets.

The articular surface of the glenoid is a cap of the sphere of radius R = r_H + c (the
humeral head's radius plus the radial clearance of the GH law, :mod:`shoulder.joint.hertz`)
centred at the glenoid centre O, the point from which the load sharing measures the
head's displacement d. The cap is what the sphere keeps inside an elliptic rim: seen
along the glenoid axis n, the rim projects onto an ellipse of superior-inferior extent
``height`` and anterior-posterior extent ``width`` centred on the axis. In the azimuth
φ of the glenoid plane (0 anterior, π/2 superior) the rim is therefore at the polar angle

    sin α(φ) = ρ(φ) / R,   ρ(φ) = [cos²φ / b² + sin²φ / a²]^(-1/2),   a = height/2, b = width/2,

from the cap's centre as seen from O.

Axes (scapula ISB frame, Wu et al. 2005: x anterior, y superior, z lateral). The glenoid
frame G = R_y(version) R_x(−inclination) has columns e_ap (anterior), e_si (superior) and
n (the axis, out of the face, lateral): with zero version and inclination the glenoid faces
along ISB +z, the direction from TS to AA. Positive version is anteversion (n turns
anteriorly), negative is retroversion; positive inclination tilts the face superiorly. The
glenoid frame is rotated about O, the sphere's centre, so that version and inclination
change where the rim is on the sphere but not the sphere itself: the load sharing's
isotropic sphere-in-sphere law (:class:`~shoulder.joint.hertz.HertzContact`) does not see them.

Stability. A frictionless sphere in a spherical cap is pressed along the line through both
centres, so the force of the glenoid on the humerus f points from the contact point through
O. The contact point lies in the direction u_c = −f/|f| from O; it stays on the cap while
the angle θ between u_c and the cap's centre direction −n is below the rim angle α in that
azimuth. The *stability ratio* is tan θ / tan α(φ): the transverse part of f over the
largest transverse part the rim can resist at that compression, 1 at the rim (the
"stability ratio" of concavity compression, Lippitt and Matsen 1993, normalised by its
limit). A single force of normal part N along the axis and transverse part T in the
azimuth φ is stable while T ≤ N tan α(φ).

References
----------
Churchill RS, Brems JJ, Kotschi H. Glenoid size, inclination, and version: an anatomic
study. J Shoulder Elbow Surg 10(4):327-332, 2001.
Friedman RJ, Hawthorne KB, Genez BM. The use of computerized tomography in the measurement
of glenoid version. J Bone Joint Surg Am 74(7):1032-1037, 1992.
Lippitt S, Matsen F. Mechanisms of glenohumeral joint stability. Clin Orthop Relat Res
291:20-28, 1993.
Anglin C et al. 2001, the glenoid-prosthesis loading test (750 N between the centres plus a
transverse load) as quoted by (Forcades Pujol 2014, sections 3.5.2 and 4.2).
Quental C, Folgado J, Ambrósio J, Monteiro J. A new shoulder model with a biologically
inspired glenohumeral joint. Med Eng Phys 38(9):969-977, 2016 (Quental et al. 2016).
Büchler P, Ramaniraka NA, Rakotomanana LR, Iannotti JP, Farron A. A finite element model
of the shoulder: application to the comparison of normal and osteoarthritic joints.
Clin Biomech 17(9-10):630-639, 2002 (Büchler et al. 2002).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from shoulder.errors import GeometryError
from shoulder.joint.hertz import HertzContact

__all__ = [
    "GlenoidCap",
    "JointGeometry",
    "NATIVE",
    "ANATOMICAL_TSA",
    "OSTEOARTHRITIC",
    "PRESETS",
    "Stability",
    "native_rim_on",
    "stability",
    "rim_cone_generators",
    "rim_cone_rows",
    "rim_cone_shortfall",
    "rim_cone_facets_for",
    "rim_direction",
]


def _rot_x(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _rot_y(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


@dataclass(frozen=True)
class GlenoidCap:
    """A spherical glenoid cap with an elliptic rim, in the scapula's ISB frame (SI units).

    Defaults: the sphere of the joint of Quental et al. (2016) (head 25 mm + clearance 1.7 mm), the male mean
    glenoid height 37.5 mm and width 27.8 mm, version −1.2° (retroversion) and inclination
    4.2° (superior) of Churchill et al. (2001, 172 scapulae, men).

    Parameters
    ----------
    sphere_radius_m : float
        R, the radius of the glenoid sphere: head radius + radial clearance.
    height_m, width_m : float
        Superior-inferior and anterior-posterior extents of the rim's projection on the
        glenoid plane; both halves must be shorter than R.
    version_rad : float
        Rotation of the glenoid axis about ISB y: + anteversion, − retroversion.
    inclination_rad : float
        Rotation of the glenoid axis toward superior (+) about ISB x.
    """

    sphere_radius_m: float = 0.0267
    height_m: float = 0.0375
    width_m: float = 0.0278
    version_rad: float = float(np.deg2rad(-1.2))
    inclination_rad: float = float(np.deg2rad(4.2))

    def __post_init__(self):
        for name in ("sphere_radius_m", "height_m", "width_m"):
            value = getattr(self, name)
            if not np.isfinite(value) or value <= 0:
                raise GeometryError(f"GlenoidCap.{name}={value!r}: must be a positive length in metres")
        for name in ("version_rad", "inclination_rad"):
            value = getattr(self, name)
            if not np.isfinite(value) or abs(value) >= np.pi / 2:
                raise GeometryError(f"GlenoidCap.{name}={value!r}: must be an angle in radians between −π/2 and π/2")
        if max(self.height_m, self.width_m) / 2 >= self.sphere_radius_m:
            raise GeometryError(
                f"GlenoidCap: the rim (height {1e3 * self.height_m:.1f} mm, width {1e3 * self.width_m:.1f} mm) does not fit "
                f"on a sphere of radius {1e3 * self.sphere_radius_m:.1f} mm: half of each extent must be below the radius"
            )

    @classmethod
    def from_mm_deg(cls, *, sphere_radius_mm=26.7, height_mm=37.5, width_mm=27.8, version_deg=-1.2, inclination_deg=4.2) -> "GlenoidCap":
        """The cap from millimetres and degrees, as anatomical studies give them."""
        return cls(
            sphere_radius_m=1e-3 * sphere_radius_mm,
            height_m=1e-3 * height_mm,
            width_m=1e-3 * width_mm,
            version_rad=float(np.deg2rad(version_deg)),
            inclination_rad=float(np.deg2rad(inclination_deg)),
        )

    @classmethod
    def for_contact(cls, contact: HertzContact, **kwargs) -> "GlenoidCap":
        """The cap on the sphere of a GH law: radius = head radius + clearance; other fields as given."""
        return cls(sphere_radius_m=contact.head_radius_m + contact.clearance_m, **kwargs)

    @property
    def frame(self) -> np.ndarray:
        """G (3, 3): columns e_ap (anterior), e_si (superior) and the axis n, in the scapula ISB frame."""
        return _rot_y(self.version_rad) @ _rot_x(-self.inclination_rad)

    @property
    def axis(self) -> np.ndarray:
        """n (3,): the glenoid axis, out of the face (lateral), in the scapula ISB frame."""
        return self.frame[:, 2]

    @property
    def semi_axes_m(self) -> tuple[float, float]:
        """(b, a): the rim's anterior-posterior and superior-inferior half-extents, m."""
        return 0.5 * self.width_m, 0.5 * self.height_m

    def rim_radius_m(self, azimuth) -> np.ndarray:
        """ρ(φ): distance from the axis to the rim's projection in azimuth φ (rad, 0 anterior, π/2 superior), m."""
        b, a = self.semi_axes_m
        phi = np.asarray(azimuth, float)
        return 1.0 / np.sqrt((np.cos(phi) / b) ** 2 + (np.sin(phi) / a) ** 2)

    def rim_angle(self, azimuth) -> np.ndarray:
        """α(φ): polar angle of the rim from the cap's centre, seen from the sphere's centre, rad."""
        return np.arcsin(self.rim_radius_m(azimuth) / self.sphere_radius_m)

    def depth_m(self, azimuth) -> np.ndarray:
        """Depth of the cap at the rim in azimuth φ: R (1 − cos α(φ)), m."""
        return self.sphere_radius_m * (1.0 - np.cos(self.rim_angle(azimuth)))

    def polar(self, u) -> tuple[np.ndarray, np.ndarray]:
        """Polar angle θ from the cap's centre direction −n and azimuth φ of directions u (..., 3) from O.

        Returns θ (rad, in [0, π]) and φ (rad, in (−π, π], 0 anterior); u need not be unit.
        """
        local = np.asarray(u, float) @ self.frame  # components along e_ap, e_si, n
        theta = np.arctan2(np.hypot(local[..., 0], local[..., 1]), -local[..., 2])
        phi = np.arctan2(local[..., 1], local[..., 0])
        return theta, phi

    def contains(self, u) -> np.ndarray:
        """Whether the directions u (..., 3) from O meet the sphere inside the rim."""
        theta, phi = self.polar(u)
        return theta <= self.rim_angle(phi)


# ----------------------------------------------------------------------------------------------
# Stability of a force on the cap


@dataclass(frozen=True)
class Stability:
    """Per-force stability on a cap; arrays of shape (n,).

    Attributes
    ----------
    angle_rad : angle θ between the force of the glenoid on the humerus and the glenoid axis n.
    azimuth_rad : azimuth φ of the contact point (0 anterior, π/2 superior, ±π posterior, −π/2 inferior).
    rim_angle_rad : α(φ), the rim's angle in that azimuth.
    ratio : tan θ / tan α(φ); 1 at the rim, above 1 off the cap, ``inf`` for a force pulling the head out.
    on_cap : the contact point lies on the cap (ratio ≤ 1).
    contact_point_m : (n, 3) where the line of the force meets the glenoid sphere, from O, ISB frame.
    """

    angle_rad: np.ndarray
    azimuth_rad: np.ndarray
    rim_angle_rad: np.ndarray
    ratio: np.ndarray
    on_cap: np.ndarray
    contact_point_m: np.ndarray


def stability(cap: GlenoidCap, force_N) -> Stability:
    """Stability of forces of the glenoid on the humerus (n, 3) or (3,), N, scapula ISB frame.

    A zero force has no contact point: it raises :class:`~shoulder.errors.GeometryError`.
    """
    f = np.atleast_2d(np.asarray(force_N, float))
    magnitude = np.linalg.norm(f, axis=1)
    if np.any(magnitude == 0.0) or not np.all(np.isfinite(f)):
        k = int(np.argmax((magnitude == 0.0) | ~np.all(np.isfinite(f), axis=1)))
        raise GeometryError(f"force {k} is {f[k].tolist()} N: a contact point needs a finite, non-zero force")
    u = -f / magnitude[:, None]
    theta, phi = cap.polar(u)
    alpha = cap.rim_angle(phi)
    with np.errstate(divide="ignore"):
        ratio = np.where(theta < np.pi / 2, np.tan(theta) / np.tan(alpha), np.inf)
    return Stability(theta, phi, alpha, ratio, ratio <= 1.0, cap.sphere_radius_m * u)


# ----------------------------------------------------------------------------------------------
# A polyhedral rim cone for the ideal law's QP


def rim_cone_generators(cap: GlenoidCap, facets: int = 16, *, max_ratio: float = 1.0) -> np.ndarray:
    """Unit generators (facets, 3) of the polyhedral cone inscribed in the rim cone, ISB frame.

    Generator k is the direction from O to the rim point at azimuth 2πk/facets, reversed: it
    is the direction of a force of the glenoid on the humerus whose contact point is on the rim.
    The polygon through the rim points is inscribed in the rim, so a force inside the polyhedral
    cone is inside the true one (conservative). With ``max_ratio`` < 1 the cone is narrowed to
    tan α' = max_ratio · tan α: reactions then keep that stability ratio or less.
    """
    if facets < 3:
        raise ValueError(f"facets={facets!r}: a polyhedral cone needs at least 3 facets")
    if not 0.0 < max_ratio <= 1.0:
        raise ValueError(f"max_ratio={max_ratio!r}: a stability ratio in (0, 1]")
    phi = 2.0 * np.pi * np.arange(facets) / facets
    alpha = np.arctan(max_ratio * np.tan(cap.rim_angle(phi)))
    local = np.column_stack([np.sin(alpha) * np.cos(phi), np.sin(alpha) * np.sin(phi), -np.cos(alpha)])
    return -(local @ cap.frame.T)


def rim_cone_rows(cap: GlenoidCap, R_gh=None, scapula_isb=None, *, facets: int = 16, max_ratio: float = 1.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Linear inequalities l ≤ C y ≤ u that keep the ideal GH reaction inside the rim's cone.

    The cone is the polyhedral cone of :func:`rim_cone_generators` (inscribed, so conservative),
    plus the row n·f ≥ 0 (the glenoid only pushes). y are the QP's three GH variables, the force
    on the humerus in the humerus's axes, as in :mod:`shoulder.loadsharing`; f_body = R_gh y in
    the scapula's body axes and f_isb = A_sᵀ f_body in its ISB frame.

    Parameters
    ----------
    cap : GlenoidCap
    R_gh : (3, 3), optional
        Rotation of the humerus's axes in the scapula's (the GH quaternion of q); identity if omitted.
    scapula_isb : (3, 3), optional
        A_s, the rotation of the scapula's ISB frame in its body axes
        (``model.isb_frames['scapula'].rotation``); identity if omitted.
    facets : int
        Number of facets of the polyhedral cone.
    max_ratio : float
        Narrow the cone to this stability ratio (1: the rim itself).

    Returns
    -------
    C : ndarray, shape (facets + 1, 3)
    l, u : ndarray, shape (facets + 1,)
        0 and +inf: every row reads C_k · y ≥ 0.
    """
    R_gh = np.eye(3) if R_gh is None else np.asarray(R_gh, float)
    A_s = np.eye(3) if scapula_isb is None else np.asarray(scapula_isb, float)
    g = rim_cone_generators(cap, facets, max_ratio=max_ratio)
    # Facet k is spanned by g_k and g_{k+1}; its inward normal g_k × g_{k+1} (counter-clockwise
    # about n, so that the axis direction n is on the positive side).
    normals = np.cross(g, np.roll(g, -1, axis=0))
    normals *= np.sign(normals @ cap.axis)[:, None]
    normals /= np.linalg.norm(normals, axis=1)[:, None]
    rows_isb = np.vstack([normals, cap.axis])
    C = rows_isb @ A_s.T @ R_gh
    return C, np.zeros(len(C)), np.full(len(C), np.inf)


def rim_cone_shortfall(cap: GlenoidCap, facets: int, *, samples_per_facet: int = 65) -> float:
    """How far the inscribed polyhedral cone of :func:`rim_cone_generators` falls inside the rim cone.

    Both cones cut the plane one unit along −n (the cap's centre direction) in closed curves: the
    rim's, of radius tan α(φ) in azimuth φ, and the polygon through its points at the generators'
    azimuths (a facet is a plane through O, so its section is a straight segment). Along the ray
    of azimuth φ the polygon is at s(φ) = (p_k × p_k+1) / (e_φ × (p_k+1 − p_k)). The shortfall is
    1 − min_φ s(φ)/tan α(φ): one minus the smallest stability ratio on the polyhedral cone's
    boundary, i.e. the most of the rim's stability the inscribed cone gives away. For a circular
    rim it is 1 − cos(π/facets) (tested). The minimum is taken over ``samples_per_facet`` azimuths
    per facet, ends included.
    """
    if facets < 3:
        raise ValueError(f"facets={facets!r}: a polyhedral cone needs at least 3 facets")
    step = 2.0 * np.pi / facets
    phi_k = step * np.arange(facets + 1)
    p = np.tan(cap.rim_angle(phi_k))[:, None] * np.column_stack([np.cos(phi_k), np.sin(phi_k)])
    t = np.linspace(0.0, 1.0, samples_per_facet)
    phi = (phi_k[:-1, None] + step * t[None, :]).ravel()
    k = np.repeat(np.arange(facets), samples_per_facet)
    a, b = p[k], p[k + 1]
    e = np.column_stack([np.cos(phi), np.sin(phi)])
    w = b - a
    s = (a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]) / (e[:, 0] * w[:, 1] - e[:, 1] * w[:, 0])
    return float(1.0 - np.min(s / np.tan(cap.rim_angle(phi))))


def rim_cone_facets_for(cap: GlenoidCap, tolerance: float = 0.02) -> int:
    """The fewest facets whose inscribed cone's :func:`rim_cone_shortfall` is at most ``tolerance``."""
    if not 0.0 < tolerance < 1.0:
        raise ValueError(f"tolerance={tolerance!r}: a fraction in (0, 1)")
    facets = 3
    while rim_cone_shortfall(cap, facets) > tolerance:
        facets += 1
        if facets > 4096:
            raise GeometryError(f"the rim of {cap} needs more than 4096 facets to be within {tolerance:.1%}")
    return facets


_DIRECTIONS = ("anterior", "anterosuperior", "superior", "posterosuperior", "posterior", "posteroinferior", "inferior", "anteroinferior")


def rim_direction(azimuth) -> np.ndarray:
    """The part of the rim an azimuth φ (rad, 0 anterior, π/2 superior) points to, in eight sectors of 45°."""
    sector = np.round(np.asarray(azimuth, float) / (np.pi / 4)).astype(int) % 8
    return np.asarray(_DIRECTIONS, dtype=object)[sector]


# ----------------------------------------------------------------------------------------------
# Joint geometry presets


@dataclass(frozen=True)
class JointGeometry:
    """A GH joint: the contact law the load sharing uses and the glenoid cap of the same sphere.

    The cap's sphere radius is the contact's head radius + clearance; a mismatch raises.
    """

    name: str
    contact: HertzContact
    cap: GlenoidCap
    source: str = ""

    def __post_init__(self):
        radius = self.contact.head_radius_m + self.contact.clearance_m
        if abs(self.cap.sphere_radius_m - radius) > 1e-12:
            raise GeometryError(
                f"JointGeometry {self.name!r}: the cap's sphere radius {1e3 * self.cap.sphere_radius_m:.3f} mm is not the head radius + "
                f"clearance {1e3 * radius:.3f} mm; build the cap with GlenoidCap.for_contact(contact, ...)"
            )


_NATIVE_CONTACT = HertzContact()
NATIVE = JointGeometry(
    name="native",
    contact=_NATIVE_CONTACT,
    cap=GlenoidCap.for_contact(_NATIVE_CONTACT),
    source="Quental et al. 2016 (head 25 mm, clearance 1.7 mm, K = 500 N/mm^1.5, n = 1.5); rim and orientation: Churchill et al. 2001, men",
)
"""The joint of Quental et al. (2016) with a glenoid of mean male size and orientation (Churchill et al. 2001)."""

# Anatomical TSA: CoCr head 24 mm on a UHMWPE glenoid with a 5 mm radial mismatch (a
# non-conforming design; current components use mismatches of a few mm). Hertz for a sphere of
# radius R1 in a socket of radius R2: K = 4/3 E* sqrt(R1 R2 / (R2 − R1)), n = 1.5, with
# E* = E_pe / (1 − ν_pe²) for a rigid head (E_pe = 1 GPa, ν_pe = 0.46, typical UHMWPE).
_TSA_HEAD_MM, _TSA_MISMATCH_MM = 24.0, 5.0
_TSA_E_STAR = 1000.0 / (1.0 - 0.46**2)  # N/mm²
_TSA_K = 4.0 / 3.0 * _TSA_E_STAR * np.sqrt(_TSA_HEAD_MM * (_TSA_HEAD_MM + _TSA_MISMATCH_MM) / _TSA_MISMATCH_MM)
_TSA_CONTACT = HertzContact.from_mm(head_radius_mm=_TSA_HEAD_MM, clearance_mm=_TSA_MISMATCH_MM, stiffness_N_per_mm_n=float(_TSA_K), exponent=1.5)
ANATOMICAL_TSA = JointGeometry(
    name="anatomical TSA",
    contact=_TSA_CONTACT,
    cap=GlenoidCap.for_contact(_TSA_CONTACT, height_m=0.036, width_m=0.028, version_rad=0.0, inclination_rad=0.0),
    source=(
        "assumed: CoCr head 24 mm, UHMWPE glenoid 36 x 28 mm implanted at 0° version and inclination, radial mismatch 5 mm; "
        f"Hertz K = 4/3 E* sqrt(R_eff) = {_TSA_K:.0f} N/mm^1.5 with E = 1 GPa, nu = 0.46"
    ),
)
"""A non-conforming anatomical total shoulder arthroplasty (values assumed, see ``source``)."""

# Osteoarthritic-like (Büchler et al. (2002) describes a flattened head and glenoid and a changed
# retroversion without numbers): head radius of curvature 28 mm instead of 25 (flattened),
# the clearance and stiffness of Quental et al. (2016), the glenoid 11° retroverted (the OA mean of Friedman
# et al. 1992), same rim extents.
_OA_CONTACT = HertzContact.from_mm(head_radius_mm=28.0, clearance_mm=1.7, stiffness_N_per_mm_n=500.0, exponent=1.5)
OSTEOARTHRITIC = JointGeometry(
    name="osteoarthritic",
    contact=_OA_CONTACT,
    cap=GlenoidCap.for_contact(_OA_CONTACT, height_m=0.0375, width_m=0.0278, version_rad=float(np.deg2rad(-11.0)), inclination_rad=float(np.deg2rad(4.2))),
    source=(
        "Büchler et al. 2002 (flattened head and glenoid, retroversion; no values given): head 28 mm (assumed), clearance 1.7 mm and "
        "K = 500 N/mm^1.5 (Quental et al. 2016), version -11° (OA mean, Friedman et al. 1992), rim as native"
    ),
)
"""An osteoarthritic-like joint: flattened head, retroverted glenoid (values partly assumed, see ``source``)."""

PRESETS: tuple[JointGeometry, ...] = (NATIVE, ANATOMICAL_TSA, OSTEOARTHRITIC)
"""Every preset, in a fixed order."""


def native_rim_on(contact: HertzContact) -> JointGeometry:
    """The native glenoid's rim and orientation on the sphere of a contact law (head radius + clearance).

    What the analyses of a solved motion use when no joint geometry is given: the cap of
    :data:`NATIVE` carried over to the sphere of the law the solve used.
    """
    c = NATIVE.cap
    cap = GlenoidCap.for_contact(contact, height_m=c.height_m, width_m=c.width_m, version_rad=c.version_rad, inclination_rad=c.inclination_rad)
    return JointGeometry(name="native rim on the results' sphere", contact=contact, cap=cap)
