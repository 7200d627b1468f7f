"""Cartilage contact pressure on the glenoid: an elastic-foundation model of two layers.

The humeral head (a sphere of radius r_H centred at H = O + d) presses on the glenoid cap
(:mod:`shoulder.joint.glenoid`, the sphere of radius R = r_H + c about O). Each element i of a
mesh of the cap, at x_i with unit direction u_i = x_i / R from O, is a column of the two
cartilage layers in series, of total thickness h = h_humeral + h_glenoid, compressed by the
overlap of the two surfaces

    δ_i = r_H − |x_i − H|     (> 0 in contact; at the deepest point δ = |d| − c),

a strain ε_i = δ_i / h (both layers of one material share the strain) and a pressure
p_i = p(ε_i) by the layer law. The element pushes the head along −u_i, through O (no
friction), so the resultant F = Σ p_i A_i (−u_i) is the force of the glenoid on the humerus.

Layer laws (:class:`LayerLaw`):

* ``LINEAR`` (default): p = M ε with the confined-compression modulus of a thin bonded layer,
  M = E (1 − ν) / ((1 + ν)(1 − 2ν)) (the elastic foundation of An et al. 1990, Blankevoort
  et al. 1991); E = 10 MPa and ν = 0.4 (Forcades Pujol 2014, section 2.3.2) give M = 21.4 MPa.
* ``NEO_HOOKEAN``: the incompressible neo-Hookean uniaxial law of Forcades Pujol (2014), eq. 2.2,
  P_zz = 2 C10 (λ − 1/λ²), C10 = 1.79 MPa (= E / (4 (1 + ν)), eq. 2.3), with λ = 1 − ε and
  p = −P_zz.
* ``EXPONENTIAL``: the exponential hyperelastic law of Forcades Pujol (2014), eq. 2.5 (Fuentes and
  Terrier 2005), P_zz = 2 [(λ − 1/λ²) α β e^{β (2/λ + λ² − 3)} − (λ − 1/λ³) α β / 2],
  α = 1.1485 MPa, β = 1.7333, as printed in the thesis.

The two hyperelastic laws are uniaxial (unconfined) stress-stretch curves; used as a
foundation they are softer than a confined layer (small-strain moduli 6 C10 = 10.7 MPa and
2αβ = 4.0 MPa against M = 21.4 MPa). That is a limitation of the surrogate, stated in
docs/stability_and_pressure.md.

:func:`contact_pressure` either takes the head's displacement as given or solves for the
head position that makes the integrated pressure equal a given contact force (Newton on the
3 coordinates of H, with the exact Jacobian). The centroid is G = Σ p_i A_i x_i / Σ p_i A_i,
the Σ P_i x_i / Σ P_i of Büchler et al. (2002) with area weights (the two agree on a uniform mesh).

Computation. :func:`contact_pressure` runs compiled (``shoulder/kernels/csrc/pressure.c``, through
:mod:`shoulder.kernels.native`): one call per force does the whole match, the bracket, the 1-D and the 3-D
Newton, with the same constants and stopping rules as the numpy functions here. Those,
``foundation`` (the foundation at one head position), ``_newton`` and ``_record``, stay as the
readable reference; ``reference_contact_pressure`` runs it whole, and the tests require the two to
agree (the same outcome, error message and iteration count, the head position to rounding; see
``tests/test_native_pressure.py``, and docs/stability_and_pressure.md, "Speed", for the times).
Without the compiled kernels (:func:`shoulder.kernels.native.available`), the reference runs instead.

References
----------
An KN, Himeno S, Tsumura H, Kawai T, Chao EYS. Pressure distribution on articular surfaces:
application to joint stability evaluation. J Biomech 23(10):1013-1020, 1990.
Blankevoort L, Kuiper JH, Huiskes R, Grootenboer HJ. Articular contact in a three-dimensional
model of the knee. J Biomech 24(11):1019-1031, 1991.
Bei Y, Fregly BJ. Multibody dynamic simulation of knee contact mechanics. Med Eng Phys
26(9):777-789, 2004.
Forcades Pujol F et al. Musculoskeletal model of the glenohumeral joint: modeling the contact
pressure in the glenohumeral joint. Degree thesis, UPC / EPFL, 2014 : cartilage
1.2 mm humeral and 2.0 mm glenoid (section 3.1.5), eqs. 2.2-2.5.
Büchler P et al. A finite element model of the shoulder: application to the comparison of
normal and osteoarthritic joints. Clin Biomech 17:630-639, 2002: the centroid.
"""

from __future__ import annotations

import enum
import functools
import math
import weakref
from dataclasses import dataclass

import numpy as np

from shoulder.errors import GeometryError, InfeasibleFrame
from shoulder.joint.glenoid import GlenoidCap, stability
from shoulder.kernels import native

__all__ = [
    "LayerLaw",
    "CartilageLayers",
    "CapMesh",
    "cap_mesh",
    "Pressure",
    "contact_pressure",
    "reference_contact_pressure",
    "foundation",
    "foundation_compiled",
    "OffCap",
    "pressure_rows",
]


class LayerLaw(enum.Enum):
    """Pressure-strain law of the cartilage layers."""

    LINEAR = "linear"
    NEO_HOOKEAN = "neo-Hookean"
    EXPONENTIAL = "exponential"


_MAX_STRAIN = 0.9  # beyond this the hyperelastic curves are extrapolated far from their data
_TOLERANCE = 1e-5  # contact_pressure's relative force tolerance (the per-frame tables use it too)
_MAX_ITERATIONS = 60  # and its Newton iterations


@dataclass(frozen=True)
class CartilageLayers:
    """The two cartilage layers and their law (SI units). Defaults: Forcades Pujol (2014).

    Parameters
    ----------
    humeral_thickness_m, glenoid_thickness_m : float
        1.2 mm and 2.0 mm (Forcades Pujol 2014, section 3.1.5; its table 2.1 quotes 1.07-1.4 mm and 1.7-2.2 mm).
    youngs_modulus_Pa, poisson_ratio : float
        E = 10 MPa, ν = 0.4 (Forcades Pujol 2014, section 2.3.2, from which C10 = 1.79 MPa): the linear law.
    law : LayerLaw
    c10_Pa : float
        Neo-Hookean C10 = 1.79 MPa (Forcades Pujol 2014, eq. 2.2-2.3).
    alpha_Pa, beta : float
        Exponential law, α = 1.1485 MPa, β = 1.7333 (Forcades Pujol 2014, eq. 2.5).
    """

    humeral_thickness_m: float = 1.2e-3
    glenoid_thickness_m: float = 2.0e-3
    youngs_modulus_Pa: float = 10e6
    poisson_ratio: float = 0.4
    law: LayerLaw = LayerLaw.LINEAR
    c10_Pa: float = 1.79e6
    alpha_Pa: float = 1.1485e6
    beta: float = 1.7333

    def __post_init__(self):
        for name in ("glenoid_thickness_m", "youngs_modulus_Pa", "c10_Pa", "alpha_Pa", "beta"):
            value = getattr(self, name)
            if not np.isfinite(value) or value <= 0:
                raise ValueError(f"CartilageLayers.{name}={value!r}: must be a positive number")
        if not np.isfinite(self.humeral_thickness_m) or self.humeral_thickness_m < 0:
            raise ValueError(f"CartilageLayers.humeral_thickness_m={self.humeral_thickness_m!r}: must be ≥ 0 (0 for a rigid head)")
        if not -1.0 < self.poisson_ratio < 0.5:
            raise ValueError(f"CartilageLayers.poisson_ratio={self.poisson_ratio!r}: must lie in (−1, 0.5) for the linear law")
        if not isinstance(self.law, LayerLaw):
            raise TypeError(f"CartilageLayers.law={self.law!r}: use shoulder.analysis.pressure.LayerLaw")

    @property
    def thickness_m(self) -> float:
        """h, the two layers together, m."""
        return self.humeral_thickness_m + self.glenoid_thickness_m

    @property
    def confined_modulus_Pa(self) -> float:
        """M = E (1 − ν) / ((1 + ν)(1 − 2ν)), Pa."""
        nu = self.poisson_ratio
        return self.youngs_modulus_Pa * (1.0 - nu) / ((1.0 + nu) * (1.0 - 2.0 * nu))

    def pressure(self, strain) -> tuple[np.ndarray, np.ndarray]:
        """Pressure p(ε) (Pa) and dp/dε of compressive strains ε ≥ 0 (array); 0 where ε ≤ 0."""
        e = np.asarray(strain, float)
        on = e > 0.0
        ec = np.where(on, np.minimum(e, _MAX_STRAIN), 0.0)
        if self.law is LayerLaw.LINEAR:
            M = self.confined_modulus_Pa
            p, dp = M * ec, np.full_like(ec, M)
        else:
            lam = 1.0 - ec
            if self.law is LayerLaw.NEO_HOOKEAN:
                c = self.c10_Pa
                p = 2.0 * c * (lam**-2 - lam)
                dp = 2.0 * c * (2.0 * lam**-3 + 1.0)
            else:
                ab = self.alpha_Pa * self.beta
                A, dA = lam - lam**-2, 1.0 + 2.0 * lam**-3
                E = np.exp(self.beta * (2.0 / lam + lam**2 - 3.0))
                dE = E * self.beta * (-2.0 / lam**2 + 2.0 * lam)
                B, dB = lam - lam**-3, 1.0 + 3.0 * lam**-4
                p = -2.0 * (A * ab * E - B * ab / 2.0)
                dp = 2.0 * ab * (dA * E + A * dE - dB / 2.0)  # dp/dε = dP/dλ
        return np.where(on, p, 0.0), np.where(on, dp, 0.0)


# ----------------------------------------------------------------------------------------------
# The mesh of the cap


@dataclass(frozen=True, eq=False)
class CapMesh:
    """Element centres of a cap mesh and their areas (midpoint rule).

    Attributes
    ----------
    points_m : (m, 3) element centres on the glenoid sphere, from O, scapula ISB frame.
    normals : (m, 3) unit directions from O (u_i = x_i / R).
    areas_m2 : (m,) element areas on the sphere.
    plane_m : (m, 2) the centres' anterior and superior coordinates in the glenoid plane, m.
    outer : (m,) the elements of the outermost ring (at the rim).
    """

    cap: GlenoidCap
    points_m: np.ndarray
    normals: np.ndarray
    areas_m2: np.ndarray
    plane_m: np.ndarray
    outer: np.ndarray


def cap_mesh(cap: GlenoidCap, *, rings: int = 24, sectors: int = 72) -> CapMesh:
    """A mesh of the cap: ``rings`` × ``sectors`` elements, elliptic-polar in the glenoid plane.

    A point (s, φ), s ∈ [0, 1], of the plane is (b s cos φ, a s sin φ) along (e_ap, e_si),
    lifted onto the sphere; the plane's area element a b s ds dφ is scaled by R / √(R² − ρ²).
    The area sum converges to the cap's area as O(1/rings²) (checked in the tests).
    """
    if rings < 1 or sectors < 3:
        raise ValueError(f"rings={rings!r}, sectors={sectors!r}: need at least 1 ring and 3 sectors")
    b, a = cap.semi_axes_m
    R = cap.sphere_radius_m
    s = (np.arange(rings) + 0.5) / rings
    phi = 2.0 * np.pi * (np.arange(sectors) + 0.5) / sectors
    S, P = np.meshgrid(s, phi, indexing="ij")
    X, Y = b * S * np.cos(P), a * S * np.sin(P)
    rho2 = X**2 + Y**2
    Z = np.sqrt(R**2 - rho2)
    dA = a * b * S * (1.0 / rings) * (2.0 * np.pi / sectors) * R / Z
    G = cap.frame
    local = np.stack([X, Y, -Z], axis=-1).reshape(-1, 3)
    points = local @ G.T
    outer = np.zeros_like(S, bool)
    outer[-1] = True
    return CapMesh(cap, points, points / R, dA.ravel(), np.column_stack([X.ravel(), Y.ravel()]), outer.ravel())


# ----------------------------------------------------------------------------------------------
# Pressure for a head position, or for a contact force


@dataclass(frozen=True, eq=False)
class Pressure:
    """Pressure over a cap mesh for one head position (SI; see :func:`contact_pressure`).

    Attributes
    ----------
    pressure_Pa : (m,) per element of ``mesh``.
    displacement_m : (3,) the head-centre position H − O used, ISB frame.
    force_N : (3,) Σ p A (−u): the force of the glenoid on the humerus the pressure integrates to.
    peak_Pa, area_m2 : the largest pressure and the area in contact.
    centroid_m : (3,) G = Σ p A x / Σ p A from O, ISB frame (zeros without contact).
    centroid_plane_m : (2,) G's anterior and superior coordinates in the glenoid plane.
    approach_m : |d| − c, the deepest overlap.
    edge_loaded : the outermost ring carries pressure (the patch reaches the rim).
    iterations : Newton iterations of the force match (0 when the position was given).
    """

    mesh: CapMesh
    pressure_Pa: np.ndarray
    displacement_m: np.ndarray
    force_N: np.ndarray
    peak_Pa: float
    area_m2: float
    centroid_m: np.ndarray
    centroid_plane_m: np.ndarray
    approach_m: float
    edge_loaded: bool
    iterations: int


def foundation(mesh: CapMesh, layers: CartilageLayers, head_radius_m: float, H: np.ndarray):
    """Pressure (m,), force (3,) and ∂force/∂H (3, 3) at head centre H: the numpy reference of ``sh_pressure_evaluate``.

    Only the nodes the head overlaps carry pressure (p = p' = 0 elsewhere), so the sums run over
    those alone: a few hundred of the mesh's nodes at most.
    """
    r = mesh.points_m - H
    dist = np.sqrt(np.einsum("ij,ij->i", r, r))
    delta = head_radius_m - dist
    on = np.flatnonzero(delta > 0.0)
    p = np.zeros(len(delta))
    if on.size == 0:
        return p, np.zeros(3), np.zeros((3, 3))
    p_on, dp = layers.pressure(delta[on] / layers.thickness_m)
    p[on] = p_on
    normals, areas = mesh.normals[on], mesh.areas_m2[on]
    force = -((p_on * areas) @ normals)
    # ∂δ_i/∂H = (x_i − H)/|x_i − H|; ∂F/∂H = −Σ A_i p'_i / h u_i (∂δ_i/∂H)ᵀ
    k = areas * dp / (layers.thickness_m * dist[on])
    J = -(normals.T @ (r[on] * k[:, None]))
    return p, force, J


# ----------------------------------------------------------------------------------------------
# The compiled kernels (shoulder/kernels/csrc/pressure.c): the same computations as foundation, _newton and _record


def _kernels() -> bool:
    """Whether the compiled kernels run (else the numpy reference does: :func:`shoulder.kernels.native.available`)."""
    return native.available()


@dataclass(frozen=True, eq=False)
class _Compiled:
    """What the kernels need of a mesh: its nodes laid out for them, and the cap's frame G."""

    nodes: object  # shoulder.kernels.native.PressureMesh
    frame: np.ndarray


_COMPILED: "weakref.WeakKeyDictionary[CapMesh, _Compiled]" = weakref.WeakKeyDictionary()


def _compiled(mesh: CapMesh) -> _Compiled:
    """The kernels' copy of a mesh (made on first use; a CapMesh is not to be changed in place)."""
    found = _COMPILED.get(mesh)
    if found is None:
        found = _COMPILED[mesh] = _Compiled(native.PressureMesh(mesh.points_m, mesh.normals, mesh.areas_m2, mesh.outer), mesh.cap.frame)
    return found


def _law(layers: CartilageLayers) -> tuple[int, float, float]:
    """The kernels' code of the layer law and its two parameters (k1, k2)."""
    if layers.law is LayerLaw.LINEAR:
        return native.LAWS["linear"], layers.confined_modulus_Pa, 0.0
    if layers.law is LayerLaw.NEO_HOOKEAN:
        return native.LAWS["neo-Hookean"], layers.c10_Pa, 0.0
    return native.LAWS["exponential"], layers.alpha_Pa, layers.beta


def foundation_compiled(mesh: CapMesh, layers: CartilageLayers, head_radius_m: float, H: np.ndarray):
    """:func:`foundation` by the compiled kernel: the same pressure, force and ∂force/∂H, to rounding."""
    return native.pressure_evaluate(_compiled(mesh).nodes, head_radius_m, layers.thickness_m, *_law(layers), H)


def _record_compiled(mesh, head_radius_m, H, p, force, iterations, summary=None) -> Pressure:
    """:func:`_record` with the kernel's sums (``summary``: ``shoulder.kernels.native.pressure_summary`` of p, computed if not given)."""
    compiled = _compiled(mesh)
    if summary is None:
        summary = native.pressure_summary(compiled.nodes, p)
    total, moment, peak, area, edge = summary
    G = moment / total if total > 0 else np.zeros(3)
    local = compiled.frame.T @ G
    clearance = mesh.cap.sphere_radius_m - head_radius_m
    return Pressure(
        mesh=mesh, pressure_Pa=p, displacement_m=H, force_N=force, peak_Pa=peak, area_m2=area,
        centroid_m=G, centroid_plane_m=local[:2], approach_m=math.sqrt(H.dot(H)) - clearance,  # = np.linalg.norm(H) - clearance
        edge_loaded=edge, iterations=iterations,
    )  # fmt: skip


def _matcher(mesh, layers, head_radius_m, tolerance, max_iterations):
    """The compiled force match of a mesh, layers and head (``shoulder.kernels.native.PressureMatcher``)."""
    clearance = mesh.cap.sphere_radius_m - head_radius_m
    return native.PressureMatcher(_compiled(mesh).nodes, head_radius_m, layers.thickness_m, *_law(layers), clearance, tolerance, max_iterations)


def _match_compiled(mesh, layers, head_radius_m, F, tolerance, max_iterations, matcher=None) -> Pressure:
    """The force match of :func:`contact_pressure` after its off-cap check, compiled (``sh_pressure_match``).

    ``matcher``: :func:`_matcher` of the same arguments, to reuse for many forces.
    """
    matcher = _matcher(mesh, layers, head_radius_m, tolerance, max_iterations) if matcher is None else matcher
    res = matcher(F, summary=True)
    if res.status == native.PRESSURE_STRAIN:
        raise GeometryError(_strain_message(float(np.linalg.norm(F)), layers.thickness_m))
    if res.status != native.PRESSURE_CONVERGED:
        raise GeometryError(_stalled_message(F, max_iterations))
    return _record_compiled(mesh, head_radius_m, res.H, res.p, res.force, res.iterations, res.summary)


# ----------------------------------------------------------------------------------------------
# The numpy reference (and the part the two implementations share)


def _off_cap_message(F, angle_rad, rim_angle_rad) -> str:
    return (
        f"the force {np.round(F, 2).tolist()} N points {np.rad2deg(angle_rad):.1f}° from the glenoid axis, beyond the rim "
        f"({np.rad2deg(rim_angle_rad):.1f}° in that direction): the head leaves the glenoid, no pressure carries it"
    )


def _strain_message(magnitude, h) -> str:
    return (
        f"a contact force of {magnitude:.1f} N needs more than {100 * _MAX_STRAIN:.0f} % strain of the "
        f"{1e3 * h:.2f} mm of cartilage on this cap: the layer law is outside its range"
    )


def _stalled_message(F, max_iterations) -> str:
    return (
        f"the pressure did not match the contact force {np.round(F, 2).tolist()} N in {max_iterations} Newton iterations"
        "; the contact is probably at the rim: check the stability ratio"
    )


def _record(mesh, layers, head_radius_m, H, p, force, iterations) -> Pressure:
    """The :class:`Pressure` of head centre H and its pressure p (numpy; the reference of :func:`_record_compiled`)."""
    pa = p * mesh.areas_m2
    total = float(pa.sum())
    G = (pa @ mesh.points_m) / total if total > 0 else np.zeros(3)
    local = mesh.cap.frame.T @ G
    clearance = mesh.cap.sphere_radius_m - head_radius_m
    return Pressure(
        mesh=mesh, pressure_Pa=p, displacement_m=H.copy(), force_N=force,
        peak_Pa=float(p.max(initial=0.0)), area_m2=float(mesh.areas_m2[p > 0].sum()),
        centroid_m=G, centroid_plane_m=local[:2], approach_m=float(np.linalg.norm(H) - clearance),
        edge_loaded=bool(np.any(p[mesh.outer] > 0)), iterations=iterations,
    )  # fmt: skip


def contact_pressure(
    mesh: CapMesh,
    layers: CartilageLayers | None = None,
    *,
    head_radius_m: float,
    displacement_m=None,
    force_N=None,
    tolerance: float = _TOLERANCE,
    max_iterations: int = _MAX_ITERATIONS,
) -> Pressure:
    """Pressure on the glenoid for a head position, or for the contact force it must carry.

    Give exactly one of:

    displacement_m : (3,)
        The head centre's displacement d from O, scapula ISB frame, m: the pressure follows
        from the overlap (its resultant is whatever the layers give).
    force_N : (3,)
        The force of the glenoid on the humerus, ISB frame, N: the head centre is solved
        (Newton, exact Jacobian, from the centred guess along −F) so that Σ p A (−u) = F to
        ``tolerance`` relative.

    Raises
    ------
    GeometryError
        When the force points outside the cap (the head would leave the glenoid) or the
        match needs more than 90 % strain.
    """
    return _contact_pressure(mesh, layers, head_radius_m, displacement_m, force_N, tolerance, max_iterations, compiled=_kernels())


def reference_contact_pressure(
    mesh: CapMesh,
    layers: CartilageLayers | None = None,
    *,
    head_radius_m: float,
    displacement_m=None,
    force_N=None,
    tolerance: float = _TOLERANCE,
    max_iterations: int = _MAX_ITERATIONS,
) -> Pressure:
    """:func:`contact_pressure` by the numpy reference (``foundation``, ``_newton``, ``_record``): slow, written to be read.

    The compiled kernel must agree with it (tests/test_native_pressure.py).
    """
    return _contact_pressure(mesh, layers, head_radius_m, displacement_m, force_N, tolerance, max_iterations, compiled=False)


def _contact_pressure(mesh, layers, head_radius_m, displacement_m, force_N, tolerance, max_iterations, *, compiled: bool) -> Pressure:
    layers = CartilageLayers() if layers is None else layers
    cap = mesh.cap
    clearance = cap.sphere_radius_m - head_radius_m
    if not clearance > 0:
        raise GeometryError(f"head radius {1e3 * head_radius_m:.3f} mm must be below the glenoid sphere's {1e3 * cap.sphere_radius_m:.3f} mm")
    if (displacement_m is None) == (force_N is None):
        raise ValueError("give exactly one of displacement_m (the head's position) and force_N (the contact force to carry)")
    if displacement_m is not None:
        H = np.asarray(displacement_m, float)
        if compiled:
            p, force, _ = foundation_compiled(mesh, layers, head_radius_m, H)
            return _record_compiled(mesh, head_radius_m, H.copy(), p, force, 0)
        p, force, _ = foundation(mesh, layers, head_radius_m, H)
        return _record(mesh, layers, head_radius_m, H, p, force, 0)
    F = np.asarray(force_N, float)
    magnitude = float(np.linalg.norm(F))
    if magnitude == 0.0:
        return _record(mesh, layers, head_radius_m, np.zeros(3), np.zeros(len(mesh.areas_m2)), np.zeros(3), 0)
    u = -F / magnitude
    if not cap.contains(u):
        s = stability(cap, F)
        raise GeometryError(_off_cap_message(F, s.angle_rad[0], s.rim_angle_rad[0]))
    if compiled:
        return _match_compiled(mesh, layers, head_radius_m, F, tolerance, max_iterations)
    h = layers.thickness_m
    # 1-D start along u: the overlap δ0 at which the force magnitude matches (monotone in δ0).
    lo, hi = 0.0, _MAX_STRAIN * h
    _, f_hi, _ = foundation(mesh, layers, head_radius_m, u * (clearance + hi))
    if np.linalg.norm(f_hi) < magnitude:
        raise GeometryError(_strain_message(magnitude, h))
    # Safeguarded Newton on the overlap s along u: |F(u (c + s))| = |F*|, bracketed in [lo, hi].
    s = hi
    for _ in range(60):
        _, f_s, J_s = foundation(mesh, layers, head_radius_m, u * (clearance + s))
        g = np.linalg.norm(f_s) - magnitude
        if abs(g) <= 1e-3 * magnitude:
            break
        lo, hi = (s, hi) if g < 0 else (lo, s)
        slope = (f_s @ (J_s @ u)) / max(np.linalg.norm(f_s), 1e-300)
        s_new = s - g / slope if slope > 0 else 0.5 * (lo + hi)
        s = s_new if lo < s_new < hi else 0.5 * (lo + hi)
    hi = s
    H = u * (clearance + hi)
    p, force, J = foundation(mesh, layers, head_radius_m, H)
    found = _newton(mesh, layers, head_radius_m, F, H, p, force, J, tolerance, max_iterations)
    if found is None:
        raise GeometryError(_stalled_message(F, max_iterations))
    return found


def _newton(mesh, layers, head_radius_m, F, H, p, force, J, tolerance, max_iterations) -> Pressure | None:
    """Newton on the head centre H until the pressure's resultant is F to ``tolerance`` relative; None if it stalls.

    The numpy reference of the 3-D Newton of ``sh_pressure_match``.
    """
    h, magnitude = layers.thickness_m, float(np.linalg.norm(F))
    r = force - F
    for iteration in range(1, max_iterations + 1):
        if np.linalg.norm(r) <= tolerance * magnitude:
            return _record(mesh, layers, head_radius_m, H, p, force, iteration)
        step = np.linalg.lstsq(J, -r, rcond=None)[0]
        # Never move more than a quarter of the layers' thickness at once; halve until the residual falls.
        if np.linalg.norm(step) > 0.25 * h:
            step *= 0.25 * h / np.linalg.norm(step)
        for _ in range(30):
            p_new, force_new, J_new = foundation(mesh, layers, head_radius_m, H + step)
            if np.linalg.norm(force_new - F) < np.linalg.norm(r):
                break
            step *= 0.5
        else:
            return None  # no descent along the Newton direction: the force cannot be matched from here
        H, p, force, J = H + step, p_new, force_new, J_new
        r = force - F
    return None


class OffCap(enum.Enum):
    """What :func:`pressure_for_results` does with a frame whose reaction the cartilage cannot carry."""

    REPORT = "report"  # a row with on_cap / carried False and NaN pressure columns, said so
    RAISE = "raise"  # InfeasibleFrame naming the frame


def pressure_rows(geometry, forces, layers, mesh, *, label=None, off_cap=OffCap.RAISE):
    layers = CartilageLayers() if layers is None else layers
    head_radius_m = geometry.contact.head_radius_m
    rows = {k: [] for k in (
        "peak_MPa", "area_mm2", "centroid_anterior_mm", "centroid_superior_mm",
        "centroid_x_mm", "centroid_y_mm", "centroid_z_mm", "approach_mm", "edge_loaded", "force_N", "force_error_pct",
        "stability_ratio", "on_cap", "carried",
    )}  # fmt: skip
    # Each frame is what contact_pressure(mesh, layers, head_radius_m=…, force_N=F) gives, and the stability
    # ratio of F on geometry's cap. For the regular frames (F finite and non-zero, a head that fits the cap)
    # the work common to both is done once for all of them, elementwise, with the same results: the stability
    # of the frames (the ratio; the angles of the off-cap message) and whether each F points into the cap.
    # The others take the general path (contact_pressure raises or returns what it does for them).
    magnitudes = [math.sqrt(F.dot(F)) for F in forces]  # = float(np.linalg.norm(F)), as contact_pressure has it
    regular = np.isfinite(forces).all(axis=1) & (np.array(magnitudes) > 0)
    if not mesh.cap.sphere_radius_m - head_radius_m > 0:
        regular[:] = False
    slot = (np.cumsum(regular) - 1).tolist()
    compiled = _kernels()
    if regular.any():
        matcher = _matcher(mesh, layers, head_radius_m, _TOLERANCE, _MAX_ITERATIONS) if compiled else None
        F_regular = forces[regular]
        on_geometry_cap = stability(geometry.cap, F_regular)
        on_mesh_cap = on_geometry_cap if mesh.cap == geometry.cap else stability(mesh.cap, F_regular)
        ratios = on_geometry_cap.ratio.tolist()
        inside = mesh.cap.contains(-F_regular / np.array(magnitudes)[regular][:, None]).tolist()
    for k, (F, is_regular) in enumerate(zip(forces, regular.tolist())):
        magnitude = magnitudes[k]
        failure = None  # why F is not carried: the message, or a function that makes it (only to be raised)
        if is_regular:
            j = slot[k]
            ratio = ratios[j]
            if inside[j]:
                try:
                    if compiled:
                        res = _match_compiled(mesh, layers, head_radius_m, F, _TOLERANCE, _MAX_ITERATIONS, matcher)
                    else:
                        res = reference_contact_pressure(mesh, layers, head_radius_m=head_radius_m, force_N=F)
                except GeometryError as err:
                    failure = str(err)
            else:
                failure = functools.partial(_off_cap_message, F, on_mesh_cap.angle_rad[j], on_mesh_cap.rim_angle_rad[j])
        else:
            ratio = float(stability(geometry.cap, F).ratio[0]) if magnitude > 0 else 0.0
            try:
                res = contact_pressure(mesh, layers, head_radius_m=head_radius_m, force_N=F)
            except GeometryError as err:
                failure = str(err)
        if failure is not None:
            if off_cap is OffCap.RAISE:
                where = label(k) if label is not None else f"force {k}"
                raise InfeasibleFrame(f"{where}: {failure if isinstance(failure, str) else failure()}") from None
            for key in rows:
                rows[key].append(np.nan)
            rows["force_N"][-1], rows["stability_ratio"][-1] = magnitude, ratio
            rows["on_cap"][-1], rows["carried"][-1], rows["edge_loaded"][-1] = bool(ratio <= 1.0), False, True
            continue
        rows["peak_MPa"].append(1e-6 * res.peak_Pa)
        rows["area_mm2"].append(1e6 * res.area_m2)
        rows["centroid_anterior_mm"].append(1e3 * res.centroid_plane_m[0])
        rows["centroid_superior_mm"].append(1e3 * res.centroid_plane_m[1])
        for i, axis in enumerate("xyz"):
            rows[f"centroid_{axis}_mm"].append(1e3 * res.centroid_m[i])
        rows["approach_mm"].append(1e3 * res.approach_m if magnitude > 0 else 0.0)
        rows["edge_loaded"].append(res.edge_loaded)
        rows["force_N"].append(magnitude)
        error = res.force_N - F
        rows["force_error_pct"].append(100.0 * math.sqrt(error.dot(error)) / magnitude if magnitude > 0 else 0.0)
        rows["stability_ratio"].append(ratio)
        rows["on_cap"].append(True)
        rows["carried"].append(True)
    return rows
