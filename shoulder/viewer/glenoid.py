"""The glenoid's part of a scene (pure): the contact pressure on the cap, and the face-on close-up.

Two views of one cap, the :class:`~shoulder.joint.glenoid.GlenoidCap` of :func:`default_geometry` (the
native rim on the results' sphere, as :func:`shoulder.analysis.pressure.pressure_for_results` uses):

* :class:`PressureFrames`, drawn in 3-D on the scapula: tiles coloured by the cartilage pressure,
  the centroid's path and the current centroid (``pressure=True``).
* :class:`Closeup`, drawn flat by the offline page: the glenoid seen face-on from the humeral head,
  in millimetres of the glenoid plane (anterior to the right, superior up), with the rim, the
  head centre's trace (magnified on the page), the contact point, the GH force and, with pressure,
  the tiles' colours.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from shoulder.errors import GeometryError
from shoulder.joint.cartilage import cap_mesh, contact_pressure
from shoulder.joint.glenoid import GlenoidCap
from shoulder.viewer.colours import (
    NO_FIELD_RIM_COLOUR,
    PRESSURE_MAX_MPA,
    RIM_COLOUR,
    pressure_colour,
)
from shoulder.viewer.poses import Poses, quaternions


@dataclass(frozen=True)
class PressureFrames:
    """The glenoid's contact pressure, per frame, on a cap fixed to the scapula.

    Geometry is in the cap's own frame: the scapula's ISB axes with the glenoid centre O (the sphere's
    centre) as origin, metres; ``pose`` places that frame in the thorax at every frame.

    ``cap`` the :class:`~shoulder.joint.glenoid.GlenoidCap`; ``tiles`` (nt, 4, 3) the corners of the
    display tiles (the elements of ``cap_mesh(cap, rings, sectors)``, ring-major), ``tile_centres``
    (nt, 3) their centres on the sphere; ``pressure_MPa`` (nf, nt) the pressure at the tile centres
    for the head position that carries the frame's GH reaction (NaN without a field); ``colours``
    (nf, nt, 3) by :func:`pressure_colour`; ``has_field`` (nf,); ``peak_MPa`` (nf,) the peak on the
    fine mesh of the solve; ``centroid`` (nf, 3) the centroid G projected radially onto the sphere
    (NaN without a field); ``path`` (k, 3) the centroids of the frames with a field, in order (the
    polyline); ``marker`` the current centroid (held at the nearest frame with a field, scale 0 in a
    frame without); ``rim`` (m, 3) the rim outline; ``rim_colours`` (nf, 3).
    """

    cap: object
    pressure_max_MPa: float
    pose: Poses
    tiles: np.ndarray
    tile_centres: np.ndarray
    pressure_MPa: np.ndarray
    colours: np.ndarray
    has_field: np.ndarray
    peak_MPa: np.ndarray
    centroid: np.ndarray
    path: np.ndarray
    marker: Poses
    rim: np.ndarray
    rim_colours: np.ndarray



def _cap_point(cap, s, phi) -> np.ndarray:
    """Points of the cap at elliptic-polar coordinates (s, φ) of the glenoid plane (as :func:`~shoulder.analysis.pressure.cap_mesh`), from O, ISB axes."""
    b, a = cap.semi_axes_m
    X, Y = b * s * np.cos(phi), a * s * np.sin(phi)
    Z = np.sqrt(cap.sphere_radius_m**2 - X**2 - Y**2)
    return np.stack([X, Y, -Z], axis=-1) @ cap.frame.T


def rim_outline(cap: GlenoidCap, n: int = 97) -> np.ndarray:
    """The rim of the cap as a closed polyline (n, 3) on its sphere, from O in the scapula's ISB axes (m)."""
    phi = np.linspace(0.0, 2 * np.pi, n)
    rho = cap.rim_radius_m(phi)
    Z = np.sqrt(cap.sphere_radius_m**2 - rho**2)
    return np.stack([rho * np.cos(phi), rho * np.sin(phi), -Z], axis=-1) @ cap.frame.T


def default_geometry(results):
    """The joint geometry the viewer's pressure uses by default: the solve's (``results.options.geometry``, as :func:`~shoulder.analysis.pressure.pressure_for_results`)."""
    return results.options.geometry


def pressure_frames(
    model,
    results,
    frames,
    *,
    origin_m: np.ndarray,
    R_scapula: np.ndarray,
    pressure_max_MPa: float = PRESSURE_MAX_MPA,
    geometry=None,
    layers=None,
    rings: int = 8,
    sectors: int = 24,
) -> PressureFrames:
    """The pressure part of a scene (pure): see :class:`PressureFrames`.

    ``frames`` (nf,) the results' frames shown; ``origin_m`` (nf, 3) the glenoid centre O and
    ``R_scapula`` (nf, 3, 3) the scapula body's rotation, in the thorax. Each frame's GH reaction
    (scapula ISB axes) is carried by the cartilage on the fine mesh of
    :func:`~shoulder.analysis.pressure.pressure_for_results` (24 × 72 elements): that gives the head position,
    the peak and the centroid; the tiles (``rings`` × ``sectors``) show the pressure at their centres for
    that head position. A frame where :func:`~shoulder.analysis.pressure.contact_pressure` fails (the reaction
    points beyond the rim, or the cartilage cannot carry it) has no field.
    """
    pressure_colour(0.0, pressure_max_MPa)  # checks the scale
    geometry = default_geometry(results) if geometry is None else geometry
    cap, r_head = geometry.cap, geometry.contact.head_radius_m
    R = cap.sphere_radius_m
    fine = cap_mesh(cap)
    tiles_mesh = cap_mesh(cap, rings=rings, sectors=sectors)
    # Tile corners: element (i, j) spans s in [i, i+1]/rings and φ in [j, j+1]·2π/sectors.
    si, pj = np.meshgrid(np.arange(rings), np.arange(sectors), indexing="ij")
    si, pj = si.ravel(), pj.ravel()
    corners = [(si, pj), (si + 1, pj), (si + 1, pj + 1), (si, pj + 1)]
    tiles = np.stack([_cap_point(cap, i / rings, 2 * np.pi * j / sectors) for i, j in corners], axis=1)
    A_s = np.asarray(model.isb_frames["scapula"].rotation)
    forces = np.asarray(results.gh_force_body_N, float)[frames] @ A_s  # f_isb = A_sᵀ f_body
    nf, nt = len(frames), len(tiles_mesh.areas_m2)
    pressure = np.full((nf, nt), np.nan)
    peak, centroid = np.full(nf, np.nan), np.full((nf, 3), np.nan)
    for i, F in enumerate(forces):
        try:
            res = contact_pressure(fine, layers, head_radius_m=r_head, force_N=F)
        except GeometryError:
            continue
        pressure[i] = 1e-6 * contact_pressure(tiles_mesh, layers, head_radius_m=r_head, displacement_m=res.displacement_m).pressure_Pa
        peak[i] = 1e-6 * res.peak_Pa
        g = res.centroid_m if np.linalg.norm(res.centroid_m) > 0 else -cap.axis  # no load: the cap's centre
        centroid[i] = R * g / np.linalg.norm(g)
    has = np.all(np.isfinite(pressure), axis=1)
    # The marker holds the nearest frame with a field (so it does not fly through O), hidden without one.
    held = centroid.copy()
    if has.any():
        valid = np.flatnonzero(has)
        nearest = valid[np.argmin(np.abs(np.arange(nf)[:, None] - valid[None, :]), axis=1)]
        held = centroid[nearest]
    else:
        held[:] = -R * cap.axis
    marker_scale = np.where(has[:, None], 1.0, 1e-6) * np.ones((nf, 3))
    rim = rim_outline(cap)
    R_cap = R_scapula @ A_s
    return PressureFrames(
        cap=cap,
        pressure_max_MPa=float(pressure_max_MPa),
        pose=Poses(np.asarray(origin_m, float).copy(), quaternions(R_cap), np.ones((nf, 3))),
        tiles=tiles,
        tile_centres=tiles_mesh.points_m,
        pressure_MPa=pressure,
        colours=pressure_colour(pressure, pressure_max_MPa),
        has_field=has,
        peak_MPa=peak,
        centroid=centroid,
        path=centroid[has],
        marker=Poses(held, np.tile((0.0, 0.0, 0.0, 1.0), (nf, 1)), marker_scale),
        rim=rim,
        rim_colours=np.where(has[:, None], RIM_COLOUR, NO_FIELD_RIM_COLOUR),
    )



@dataclass(frozen=True)
class Closeup:
    """The glenoid seen face-on from the humeral head, per frame, in millimetres of the glenoid plane.

    Coordinates ``(u, v)`` are the components along the cap's ``e_ap`` (anterior, drawn to the right)
    and ``e_si`` (superior, drawn up) of points given from the glenoid centre O: the view looks along
    −n, from the head onto the glenoid face, with the rim at its true size.

    ``rim_mm`` (m, 2) the rim; ``trace_mm`` (nf, 2) the head centre relative to O, true size (the page
    draws it × ``magnification`` about O); ``clearance_mm`` the radial clearance of the law (0 for the
    ideal joint, whose head stays at O); ``contact_mm`` (nf, 2) where the GH reaction's line through O
    meets the cap's sphere, O − R f/|f| (for the clearance law the deepest point of the Hertz contact);
    ``on_cap`` (nf,) whether that point lies inside the rim; ``force_N`` (nf, 3) the force of the
    glenoid on the humerus along (e_ap, e_si, n), n the glenoid axis (its third component is the
    compression); ``tiles_mm`` (nt, 4, 2), ``tile_colours`` (nf, nt, 3) and ``centroid_mm`` (nf, 2) the
    pressure tiles, their colours and the pressure centroid (None without ``pressure=True``; the
    centroid is NaN in frames without a field).
    """

    rim_mm: np.ndarray
    trace_mm: np.ndarray
    magnification: float
    clearance_mm: float
    sphere_radius_mm: float
    contact_mm: np.ndarray
    on_cap: np.ndarray
    force_N: np.ndarray
    tiles_mm: np.ndarray | None = None
    tile_colours: np.ndarray | None = None
    centroid_mm: np.ndarray | None = None


def closeup_frames(model, results, frames, *, magnification: float = 10.0, pressure: PressureFrames | None = None, geometry=None) -> Closeup:
    """The face-on close-up of the glenoid (pure): see :class:`Closeup`.

    ``frames`` (nf,) the results' frames shown; ``geometry`` the joint geometry whose cap is drawn
    (default :func:`default_geometry`, that of the pressure); ``pressure`` the scene's
    :class:`PressureFrames`, whose tiles and centroid are then drawn too (on the same cap).
    """
    if not np.isfinite(magnification) or magnification <= 0:
        raise ValueError(f"magnification={magnification!r}: must be a positive number")
    geometry = default_geometry(results) if geometry is None else geometry
    cap = geometry.cap if pressure is None else pressure.cap
    G = cap.frame  # columns e_ap, e_si, n in the scapula's ISB axes
    A_s = np.asarray(model.isb_frames["scapula"].rotation)
    frames = np.asarray(frames)
    force_isb = np.asarray(results.gh_force_body_N, float)[frames] @ A_s
    trace_isb = np.asarray(results.translation_body_m, float)[frames] @ A_s
    magnitude = np.linalg.norm(force_isb, axis=1, keepdims=True)
    direction = np.where(magnitude > 1e-9, force_isb / np.maximum(magnitude, 1e-300), np.nan)
    contact = -cap.sphere_radius_m * direction
    on_cap = np.isfinite(contact[:, 0]) & np.asarray(cap.contains(np.nan_to_num(contact)), bool)
    plane = lambda p: 1e3 * (np.asarray(p) @ G)[..., :2]  # noqa: E731 (ISB from O, m) -> (u, v) mm
    clearance = results.options.law.clearance_m if results.gh.value == "clearance" else 0.0
    tiles = colours = centroid = None
    if pressure is not None:
        tiles, colours, centroid = plane(pressure.tiles), pressure.colours, plane(pressure.centroid)
    return Closeup(
        rim_mm=plane(rim_outline(cap)),
        trace_mm=plane(trace_isb),
        magnification=float(magnification),
        clearance_mm=1e3 * float(clearance),
        sphere_radius_mm=1e3 * cap.sphere_radius_m,
        contact_mm=plane(contact),
        on_cap=on_cap,
        force_N=force_isb @ G,
        tiles_mm=tiles,
        tile_colours=colours,
        centroid_mm=centroid,
    )
