"""The meshcat viewer of a motion: bones, muscles, the glenoid, the GH force and the head's path.

Two layers:

* :func:`scene_frames` is pure: from a model and a :class:`~shoulder.loadsharing.Results` it computes,
  per frame and as arrays, every object's pose (position, quaternion, scale), every bundle's polyline
  and colour, the GH force arrow and the head centre's magnified path. No meshcat needed; tests check
  it directly.
* :func:`scene_commands` turns one or more :class:`SceneFrames` into meshcat commands (objects and one
  ``set_animation``); :func:`view` sends them to a meshcat server, :func:`to_html` writes them into one
  self-contained offline HTML page (meshcat's JavaScript inlined, no server needed).

Frames and conventions
----------------------
Everything is computed in the thorax (world) frame of the model: x anterior, y superior, z lateral.
Meshcat's world has z up, so each scene's root is rotated by +90° about x (thorax y → meshcat z) and
shifted so that the shoulder is at meshcat's origin, where the camera looks.

* Bones: the URDF's visuals, each placed by Pinocchio's ``data.oMi`` of its body's joint (body frames
  coincide with joint frames; the thorax is joint 0) and scaled by ``model.length_scale``.
* Bundles: a polyline through the path points, the tangent points and the wrap arcs (a great circle
  on a sphere, a helix on a cylinder, for the thorax ellipsoid the chord projected radially onto the
  surface: the last one is for display only). A segment that does not wrap keeps its arc vertices,
  collapsed onto one point, so that each bundle has the same number of vertices at every frame; each
  piece is drawn as a thin tube.
* Colour of a bundle: its activation a on a fixed scale, rgb = (a, 0, 1 − a): 0 blue, 1 red
  (:func:`activation_colour`). The scale does not adapt to the data, so two scenes compare.
* Glenoid sphere: semi-transparent, radius ``head_radius_m + clearance_m`` of the results' contact law,
  centred at the glenoid centre (the ``gh`` joint's placement on the scapula).
* GH force: an arrow from the head centre along the force of the glenoid on the humerus, of length
  ``force_scale_m_per_N`` × |f| (default 0.4 mm per N: 500 N → 20 cm).
* Inset: beside the shoulder, the head centre's path relative to the glenoid centre in the scapula's
  ISB frame (anterior, superior, lateral drawn along the thorax's x, y, z), magnified × ``magnification``,
  inside the magnified clearance sphere, with the current position marked by a small sphere.
* Contact pressure (``pressure=True``, off by default): the glenoid cap of
  :func:`shoulder.analysis.pressure.pressure_for_results` (the native rim on the results' sphere), fixed to the
  scapula, as tiles coloured per frame by the cartilage pressure at their centres on the fixed scale
  :func:`pressure_colour` (0 to ``pressure_max_MPa``), over a semi-transparent base; the pressure
  centroid's path over the motion (projected radially onto the cap) and the current centroid. A frame
  whose reaction points beyond the rim or that the cartilage cannot carry has no field: its tiles are
  grey and the rim turns magenta. See :class:`PressureFrames`.
"""

from __future__ import annotations

import atexit
import base64
import enum
import os
import subprocess
import sys
import weakref
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np
import pinocchio as pin

from shoulder import _resources
from shoulder.model import BODIES

ROOT = "/meshcat/shoulder"
"""Meshcat path under which every scene is drawn: ``ROOT/<label>/...``."""

BONE_COLOUR = 0xE8DCC4
GLENOID_COLOUR = 0x6FA8DC
ARROW_COLOUR = 0xFFC000
INSET_PATH_COLOUR = 0x202020
TUBE_RADIUS_M = 0.0015
PRESSURE_MAX_MPA = 10.0
"""Default top of the pressure colour scale, MPa (paper 001's peak at 90° abduction is 7.3 MPa)."""
PRESSURE_STOPS = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 1.0], [0.0, 1.0, 0.0], [1.0, 1.0, 0.0], [1.0, 0.0, 0.0]])
"""The pressure scale's colours at 0, ¼, ½, ¾ and 1 of ``pressure_max_MPa``: blue, cyan, green, yellow, red."""
NO_FIELD_COLOUR = np.array([0.8, 0.8, 0.8])
"""Tiles of a frame without a pressure field (off the cap, or not carried): light grey, uncoloured."""
RIM_COLOUR = np.array([0.25, 0.25, 0.25])
NO_FIELD_RIM_COLOUR = np.array([1.0, 0.0, 1.0])
"""The rim outline turns magenta in a frame without a pressure field: the mark of such frames."""
CAP_BASE_COLOUR = 0xBBBBBB
CENTROID_PATH_COLOUR = 0x000000
CENTROID_MARKER_COLOUR = 0xFFFFFF
CENTROID_MARKER_RADIUS_M = 0.001
PRESSURE_LIFT_M = 3e-4
"""Drawing offsets: the base lies this far behind the tiles (bone side), the centroid path and marker this far in front."""

_RX90 = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])  # thorax (y up) → meshcat (z up)


class Layout(enum.Enum):
    """How ``compare=`` scenes are shown: beside the first one, or at the same place, hidden, to toggle."""

    SIDE_BY_SIDE = "side_by_side"
    TOGGLE = "toggle"


def activation_colour(activation) -> np.ndarray:
    """The fixed colour scale of the bundles: rgb = (a, 0, 1 − a), a clipped to [0, 1]; shape (..., 3)."""
    a = np.clip(np.asarray(activation, float), 0.0, 1.0)
    return np.stack([a, np.zeros_like(a), 1.0 - a], axis=-1)


def pressure_colour(pressure_MPa, pressure_max_MPa: float = PRESSURE_MAX_MPA) -> np.ndarray:
    """The fixed pressure colour scale, shape (..., 3): 0 blue, ¼ cyan, ½ green, ¾ yellow, ``pressure_max_MPa`` red.

    Linear between the stops (:data:`PRESSURE_STOPS`); pressures are clipped to [0, ``pressure_max_MPa``];
    NaN (no field) gives :data:`NO_FIELD_COLOUR`.
    """
    if not np.isfinite(pressure_max_MPa) or pressure_max_MPa <= 0:
        raise ValueError(f"pressure_max_MPa={pressure_max_MPa!r}: must be a positive number")
    p = np.asarray(pressure_MPa, float)
    x = np.clip(np.nan_to_num(p, nan=0.0) / pressure_max_MPa, 0.0, 1.0)
    grid = np.linspace(0.0, 1.0, len(PRESSURE_STOPS))
    out = np.stack([np.interp(x, grid, PRESSURE_STOPS[:, c]) for c in range(3)], axis=-1)
    return np.where(np.isnan(p)[..., None], NO_FIELD_COLOUR, out)


# ----------------------------------------------------------------------------------------------
# Pure layer: per-frame arrays


@dataclass(frozen=True)
class Poses:
    """Poses of one object over the frames: ``position`` (nf, 3) m, ``quaternion`` (nf, 4) xyzw, ``scale`` (nf, 3)."""

    position: np.ndarray
    quaternion: np.ndarray
    scale: np.ndarray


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


@dataclass(frozen=True)
class SceneFrames:
    """Everything one scene draws, per frame, in the thorax frame (metres).

    ``time_s`` (nf,) and ``frames`` (nf,) the results' frames shown; ``bones`` the pose of each
    visual by name, ``bone_meshes`` its mesh file; ``vertices[i]`` (nf, nvert_i, 3) the polyline of
    bundle ``bundles[i]``; ``activations`` (nf, nb) and ``colours`` (nf, nb, 3); ``glenoid`` the
    sphere's pose, ``glenoid_radius_m`` its radius; ``head_centre`` (nf, 3); ``force_N`` (nf, 3) the
    force of the glenoid on the humerus in the thorax frame; ``arrow`` its pose (the arrow's y axis
    along the force, y scale = length); ``inset_origin`` (3,) where the inset sits; ``inset_path``
    (nf, 3) the magnified head translation in the inset (scapula ISB components along x, y, z);
    ``inset_radius_m`` the magnified clearance; ``focus`` (3,) the point the camera looks at;
    ``pressure`` the :class:`PressureFrames` (None unless ``pressure=True``).
    """

    label: str
    time_s: np.ndarray
    frames: np.ndarray
    bones: dict
    bone_meshes: dict
    bundles: tuple
    vertices: tuple
    activations: np.ndarray
    colours: np.ndarray
    glenoid: Poses
    glenoid_radius_m: float
    head_centre: np.ndarray
    force_N: np.ndarray
    arrow: Poses
    inset_origin: np.ndarray
    inset_path: np.ndarray
    inset_radius_m: float
    magnification: float
    focus: np.ndarray
    pressure: PressureFrames | None = None

    @property
    def n_frames(self) -> int:
        return len(self.time_s)


def frame_indices(n: int, max_frames: int | None) -> np.ndarray:
    """At most ``max_frames`` frame indices spread evenly over ``n`` frames, first and last included."""
    if max_frames is None or n <= max_frames:
        return np.arange(n)
    if max_frames < 2:
        raise ValueError(f"max_frames={max_frames}: show at least 2 frames (or None for all)")
    return np.unique(np.round(np.linspace(0, n - 1, max_frames)).astype(int))


def urdf_visuals(model) -> list[tuple[str, str, pin.SE3, Path, np.ndarray]]:
    """The URDF's mesh visuals: (name, body, placement in the body, mesh file, mesh scale (3,)).

    Mesh files are looked up next to the URDF first, then in the bundled ``meshes/`` folder.
    """
    urdf = Path(model.urdf_path)
    out = []
    for link in ET.parse(urdf).getroot().iter("link"):
        body = link.get("name")
        if body not in BODIES:
            continue
        for k, visual in enumerate(link.iter("visual")):
            mesh = visual.find("geometry/mesh")
            if mesh is None:
                continue
            origin = visual.find("origin")
            xyz = np.array((origin.get("xyz", "0 0 0") if origin is not None else "0 0 0").split(), float)
            rpy = np.array((origin.get("rpy", "0 0 0") if origin is not None else "0 0 0").split(), float)
            scale = np.array(mesh.get("scale", "1 1 1").split(), float)
            filename = mesh.get("filename").removeprefix("file://")
            path = (urdf.parent / filename).resolve()
            if not path.is_file():
                path = _resources.meshes_dir() / Path(filename).name
            if not path.is_file():
                raise FileNotFoundError(f"{urdf}: the mesh {filename!r} of link {body!r} is neither next to the URDF nor in {_resources.meshes_dir()}")
            name = visual.get("name") or f"{body}_{k}"
            out.append((name, body, pin.SE3(pin.rpy.rpyToMatrix(rpy), xyz), path, scale))
    return out


def _quaternions(R: np.ndarray) -> np.ndarray:
    """Quaternions xyzw of rotation matrices (n, 3, 3)."""
    return np.array([pin.Quaternion(r).coeffs() for r in R]).reshape(-1, 4)


def _quaternion_y_to(u: np.ndarray) -> np.ndarray:
    """Quaternions xyzw of the shortest rotations taking the y axis onto unit vectors u (..., 3)."""
    q = np.stack([u[..., 2], np.zeros(u.shape[:-1]), -u[..., 0], 1.0 + u[..., 1]], axis=-1)
    flip = q[..., 3] < 1e-9  # u ≈ −y: half a turn about x
    q[flip] = (1.0, 0.0, 0.0, 0.0)
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def segment_poses(vertices: np.ndarray) -> Poses:
    """Poses of the tubes joining consecutive vertices (nf, nv, 3): (nf·(nv−1)) rows, frame-major.

    A tube is a unit-height cylinder along y centred at the origin: it is moved to the midpoint,
    turned onto the segment and stretched along y by its length (at least 1 µm, never zero).
    """
    a, b = vertices[:, :-1], vertices[:, 1:]
    d = b - a
    length = np.linalg.norm(d, axis=-1)
    u = np.where(length[..., None] > 1e-12, d / np.maximum(length, 1e-300)[..., None], (0.0, 1.0, 0.0))
    scale = np.stack([np.ones_like(length), np.maximum(length, 1e-6), np.ones_like(length)], axis=-1)
    return Poses(position=0.5 * (a + b), quaternion=_quaternion_y_to(u), scale=scale)


def _arcs(kind: str, a, t1, t2, size, wraps, n: int) -> np.ndarray:
    """n interior samples (k, n, 3) of the wrap arcs from t1 to t2, obstacle coordinates.

    ``a`` (k, 3) is the segment's start, which gives the sense of travel at t1. Rows that do not wrap
    get t1 repeated.
    """
    s = (np.arange(1, n + 1) / (n + 1))[None, :, None]  # (1, n, 1)
    k = len(t1)
    if k == 0:
        return np.zeros((0, n, 3))
    if kind == "sphere":
        axis = np.cross(t1, t1 - a)
        norm = np.linalg.norm(axis, axis=1, keepdims=True)
        fallback = np.cross(t1, t2)  # shortest great circle when the sense is undefined
        axis = np.where(norm > 1e-12, axis, fallback)
        axis = axis / np.maximum(np.linalg.norm(axis, axis=1, keepdims=True), 1e-300)
        theta = np.mod(np.arctan2(np.einsum("ij,ij->i", axis, np.cross(t1, t2)), np.einsum("ij,ij->i", t1, t2)), 2 * np.pi)
        ang = theta[:, None, None] * s  # (k, n, 1)
        e, t = axis[:, None, :], t1[:, None, :]
        out = t * np.cos(ang) + np.cross(e, t) * np.sin(ang) + e * np.sum(e * t, axis=-1, keepdims=True) * (1 - np.cos(ang))
    elif kind == "cylinder":
        phi1, phi2 = np.arctan2(t1[:, 1], t1[:, 0]), np.arctan2(t2[:, 1], t2[:, 0])
        u = t1 - a
        sense = np.where(t1[:, 0] * u[:, 1] - t1[:, 1] * u[:, 0] >= 0, 1.0, -1.0)
        dphi = sense * np.mod(sense * (phi2 - phi1), 2 * np.pi)
        phi = phi1[:, None] + dphi[:, None] * s[..., 0]
        z = t1[:, None, 2] + (t2[:, None, 2] - t1[:, None, 2]) * s[..., 0]
        r = np.asarray(size, float).reshape(-1)[:, None]
        out = np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=-1)
    else:  # ellipsoid: the chord projected radially onto the surface (display only)
        chord = t1[:, None, :] + (t2 - t1)[:, None, :] * s
        radii = np.asarray(size, float).reshape(-1, 1, 3)
        out = chord / np.sqrt(np.sum((chord / radii) ** 2, axis=-1, keepdims=True))
    return np.where(np.asarray(wraps, bool)[:, None, None], out, t1[:, None, :])


class _Topology:
    """Which candidate vertex each bundle's polyline goes through, fixed for a whole motion."""

    def __init__(self, ms, arc_samples: int):
        self.n = arc_samples
        npts = len(ms.point_body)
        offsets, k0 = {}, npts
        for kind, rows in ms.obstacles.items():  # candidates: points | per type: t1 (k), arcs (k·n), t2 (k)
            m = len(rows.segment)
            offsets[kind] = (k0, k0 + m, k0 + m + m * arc_samples, m)
            k0 += m * (arc_samples + 2)
        self.offsets = offsets
        wrap_of = {}
        for kind, rows in ms.obstacles.items():
            for r, seg in enumerate(rows.segment):
                wrap_of[int(seg)] = (kind, r)
        self.index = []
        for b in range(ms.n_bundles):
            segs = np.flatnonzero(ms.segment_bundle == b)
            idx = [int(ms.segment_start[segs[0]])]
            for seg in segs:
                if int(seg) in wrap_of:
                    kind, r = wrap_of[int(seg)]
                    o1, oa, o2, _ = offsets[kind]
                    idx += [o1 + r, *range(oa + r * arc_samples, oa + (r + 1) * arc_samples), o2 + r]
                idx.append(int(ms.segment_start[seg]) + 1)
            self.index.append(np.array(idx))


def _candidates(ms, topo: _Topology, state, R_body, t_body) -> np.ndarray:
    """World positions of every candidate vertex at one frame."""
    out = [state.points]
    for kind, rows in ms.obstacles.items():
        if len(rows.segment) == 0:
            continue
        Rw = R_body[rows.body] @ rows.rotation
        tw = np.einsum("nij,nj->ni", R_body[rows.body], rows.translation) + t_body[rows.body]
        to_local = lambda p: np.einsum("nji,nj->ni", Rw, p - tw)  # noqa: E731
        tan = state.tangents[kind]
        a = to_local(state.points[ms.segment_start[rows.segment]])
        t1, t2 = to_local(tan[:, 0]), to_local(tan[:, 1])
        arcs = _arcs(kind, a, t1, t2, rows.size, state.wraps[kind], topo.n)
        arcs_w = np.einsum("nij,nmj->nmi", Rw, arcs) + tw[:, None, :]
        out += [tan[:, 0], arcs_w.reshape(-1, 3), tan[:, 1]]
    return np.concatenate(out)


def _cap_point(cap, s, phi) -> np.ndarray:
    """Points of the cap at elliptic-polar coordinates (s, φ) of the glenoid plane (as :func:`~shoulder.analysis.pressure.cap_mesh`), from O, ISB axes."""
    b, a = cap.semi_axes_m
    X, Y = b * s * np.cos(phi), a * s * np.sin(phi)
    Z = np.sqrt(cap.sphere_radius_m**2 - X**2 - Y**2)
    return np.stack([X, Y, -Z], axis=-1) @ cap.frame.T


def default_geometry(results):
    """The joint geometry the viewer's pressure uses by default: :data:`~shoulder.joint.glenoid.NATIVE`'s rim on the results' sphere (as :func:`~shoulder.analysis.pressure.pressure_for_results`)."""
    from shoulder.joint import NATIVE, GlenoidCap, JointGeometry

    contact, c = results.options.contact, NATIVE.cap
    cap = GlenoidCap.for_contact(contact, height_m=c.height_m, width_m=c.width_m, version_rad=c.version_rad, inclination_rad=c.inclination_rad)
    return JointGeometry(name="native rim on the results' sphere", contact=contact, cap=cap)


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
    from shoulder.joint.cartilage import cap_mesh, contact_pressure
    from shoulder.errors import GeometryError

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
    phi = np.linspace(0.0, 2 * np.pi, 97)
    rho = cap.rim_radius_m(phi)
    Z = np.sqrt(R**2 - rho**2)
    rim = np.stack([rho * np.cos(phi), rho * np.sin(phi), -Z], axis=-1) @ cap.frame.T
    R_cap = R_scapula @ A_s
    return PressureFrames(
        cap=cap,
        pressure_max_MPa=float(pressure_max_MPa),
        pose=Poses(np.asarray(origin_m, float).copy(), _quaternions(R_cap), np.ones((nf, 3))),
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


def scene_frames(
    model,
    results,
    *,
    label: str | None = None,
    magnification: float = 10.0,
    force_scale_m_per_N: float = 4e-4,
    arc_samples: int = 6,
    max_frames: int | None = 120,
    pressure: bool = False,
    pressure_max_MPa: float = PRESSURE_MAX_MPA,
    geometry=None,
    layers=None,
) -> SceneFrames:
    """Per-frame arrays of one scene (pure: no meshcat).

    Parameters
    ----------
    model : shoulder.Model
        The model the results were solved on (with its muscles).
    results : shoulder.loadsharing.Results
    label : str, optional
        Name of the scene (default: the GH law, ``"ideal"`` or ``"clearance"``).
    magnification : float
        Factor on the head's translation in the inset.
    force_scale_m_per_N : float
        Arrow length per newton of GH force.
    arc_samples : int
        Interior vertices on each wrap arc.
    max_frames : int or None
        Show at most this many frames, spread evenly (None: all).
    pressure : bool
        Also compute the glenoid's contact pressure (:func:`pressure_frames`); off by default.
    pressure_max_MPa : float
        Top (red) of the fixed pressure colour scale, MPa (default 10).
    geometry, layers : JointGeometry, CartilageLayers, optional
        The cap and cartilage of the pressure (defaults: those of
        :func:`~shoulder.analysis.pressure.pressure_for_results`).
    """
    from shoulder.muscles import path_state

    if model.muscle_set is None:
        raise ValueError("the viewer draws the muscles: load the model with muscles='quental' or 'delft'")
    if not np.isfinite(magnification) or magnification <= 0:
        raise ValueError(f"magnification={magnification!r}: must be a positive number")
    if pressure:
        pressure_colour(0.0, pressure_max_MPa)  # fail before the kinematics on a bad scale
    if results.q.shape[1] != model.nq or len(results.forces_N[0]) != len(model.bundles):
        raise ValueError("these results were not solved on this model (configuration or bundle count differs)")
    ms = model.muscle_set
    frames = frame_indices(len(results.t), max_frames)
    nf = len(frames)
    pm = model.pin_model
    data = model.create_data()
    pd = data.pin_data
    gh = pm.getJointId("gh")
    scapula_joint = pm.parents[gh]
    visuals = urdf_visuals(model)
    s = model.length_scale
    topo = _Topology(ms, arc_samples)
    bone_R = {v[0]: np.zeros((nf, 3, 3)) for v in visuals}
    bone_t = {v[0]: np.zeros((nf, 3)) for v in visuals}
    vertices = [np.zeros((nf, len(ix), 3)) for ix in topo.index]
    glenoid_R, glenoid_t = np.zeros((nf, 3, 3)), np.zeros((nf, 3))
    head, R_scap = np.zeros((nf, 3)), np.zeros((nf, 3, 3))
    body_joint = dict(zip(BODIES, model.body_joint_ids))
    for i, k in enumerate(frames):
        q = results.q[k]
        state = path_state(model, data, q)  # leaves forward kinematics in data
        R_body = np.stack([pd.oMi[j].rotation for j in model.body_joint_ids])
        t_body = np.stack([pd.oMi[j].translation for j in model.body_joint_ids])
        for name, body, placement, _, _ in visuals:
            M = pd.oMi[body_joint[body]] * pin.SE3(placement.rotation, s * placement.translation)
            bone_R[name][i], bone_t[name][i] = M.rotation, M.translation
        cand = _candidates(ms, topo, state, R_body, t_body)
        for b, ix in enumerate(topo.index):
            vertices[b][i] = cand[ix]
        G = pd.oMi[scapula_joint] * pm.jointPlacements[gh]
        glenoid_R[i], glenoid_t[i] = G.rotation, G.translation
        head[i] = pd.oMi[gh].translation
        R_scap[i] = pd.oMi[scapula_joint].rotation
    bones = {}
    for name, _, _, _, scale in visuals:
        bones[name] = Poses(bone_t[name], _quaternions(bone_R[name]), np.tile(s * scale, (nf, 1)))
    contact = results.options.contact
    force = np.einsum("nij,nj->ni", R_scap, results.gh_force_body_N[frames])
    magnitude = np.linalg.norm(force, axis=1)
    u = np.where(magnitude[:, None] > 1e-9, force / np.maximum(magnitude, 1e-300)[:, None], (0.0, 1.0, 0.0))
    arrow_scale = np.stack([np.ones(nf), np.maximum(force_scale_m_per_N * magnitude, 1e-6), np.ones(nf)], axis=1)
    activations = np.asarray(results.activations, float)[frames]
    focus = head[0] + np.array([0.0, -0.12, 0.12])  # between the shoulder and the abducted arm
    return SceneFrames(
        label=label or results.gh.value,
        time_s=np.asarray(results.t, float)[frames],
        frames=frames,
        bones=bones,
        bone_meshes={v[0]: v[3] for v in visuals},
        bundles=tuple(model.bundles),
        vertices=tuple(vertices),
        activations=activations,
        colours=activation_colour(activations),
        glenoid=Poses(glenoid_t, _quaternions(glenoid_R), np.ones((nf, 3))),
        glenoid_radius_m=float(contact.head_radius_m + contact.clearance_m),
        head_centre=head,
        force_N=force,
        arrow=Poses(head.copy(), _quaternion_y_to(u), arrow_scale),
        inset_origin=head[0] + np.array([0.0, 0.22, -0.06]),
        inset_path=1e-3 * results.translation_mm.to_numpy()[frames] * magnification,
        inset_radius_m=float(contact.clearance_m * magnification),
        magnification=float(magnification),
        focus=focus,
        pressure=(
            pressure_frames(model, results, frames, origin_m=glenoid_t, R_scapula=R_scap, pressure_max_MPa=pressure_max_MPa, geometry=geometry, layers=layers)
            if pressure
            else None
        ),
    )


# ----------------------------------------------------------------------------------------------
# Meshcat layer: commands


def _f32(x) -> "object":
    import umsgpack

    return umsgpack.Ext(0x17, np.ascontiguousarray(x, np.float32).tobytes())


def _track(name: str, jstype: str, times, values) -> dict:
    return {"name": name, "type": jstype, "times": _f32(times), "values": _f32(np.asarray(values).reshape(-1))}


def _pose_tracks(p: Poses, times, prefix: str = "") -> list[dict]:
    return [
        _track(prefix + ".position", "vector3", times, p.position),
        _track(prefix + ".quaternion", "quaternion", times, p.quaternion),
        _track(prefix + ".scale", "vector3", times, p.scale),
    ]


def _set_object(path: str, obj) -> dict:
    return {"type": "set_object", "path": path, "object": obj.lower() if hasattr(obj, "lower") else obj}


def _named(obj, name: str) -> dict:
    """Lower a meshcat object and name its three.js object, so that animation tracks can find it."""
    data = obj.lower()
    data["object"]["name"] = name
    return data


def _matrix(R=np.eye(3), t=(0.0, 0.0, 0.0)) -> list:
    M = np.eye(4)
    M[:3, :3], M[:3, 3] = R, t
    return list(M.T.flatten())


def scene_paths(scene: SceneFrames) -> dict[str, str]:
    """Meshcat path of every object of a scene, by role (``bone/<name>``, ``bundle/<name>``, ...)."""
    base = f"{ROOT}/{scene.label}"
    out = {f"bone/{n}": f"{base}/bones/{n}" for n in scene.bones}
    out.update({f"bundle/{n}": f"{base}/muscles/{n}" for n in scene.bundles})
    out.update(
        {
            "glenoid": f"{base}/glenoid",
            "arrow": f"{base}/gh_force",
            "inset": f"{base}/inset",
            "inset/path": f"{base}/inset/path",
            "inset/marker": f"{base}/inset/marker",
        }
    )
    if scene.pressure is not None:
        out.update({f"pressure{k}": f"{base}/pressure{k}" for k in ("", "/base", "/tiles", "/rim", "/path", "/centroid")})
    return out


def _overlay(obj, order: int, name: str | None = None) -> dict:
    """Lower an object of the pressure cap: drawn after the bones (``renderOrder``) and over them (its material has ``depthTest`` off)."""
    data = obj.lower()
    data["object"]["renderOrder"] = order
    if name is not None:
        data["object"]["name"] = name
    return data


def _pressure_commands(P: PressureFrames, paths: dict, times, duration: float, animate) -> list[dict]:
    """The cap (a group posed with the scapula), its base, tiles, rim, centroid path and marker.

    The humeral head sits in the glenoid and hides it from every side, so the cap is drawn as an
    overlay: after everything else (``renderOrder`` 1 to 4: base, tiles, rim and path, marker) and
    without the depth test, so that it shows through the bones.
    """
    import meshcat.geometry as g

    over = dict(depthTest=False, depthWrite=False, transparent=True)  # transparent: all in the pass after the opaque bones, by renderOrder
    out = []
    R = P.cap.sphere_radius_m
    animate(paths["pressure"], _pose_tracks(P.pose, times), duration)
    # The base: every tile's quad in one semi-transparent mesh, a little behind the tiles (bone side).
    quads = P.tiles * (1.0 + PRESSURE_LIFT_M / R)
    faces = np.array([[0, 1, 2], [0, 2, 3]])
    all_faces = (faces[None] + 4 * np.arange(len(quads))[:, None, None]).reshape(-1, 3)
    base = g.Mesh(g.TriangularMeshGeometry(quads.reshape(-1, 3), all_faces), g.MeshBasicMaterial(color=CAP_BASE_COLOUR, opacity=0.35, **over))
    out.append(_set_object(paths["pressure/base"] + "/<object>", _overlay(base, 1)))
    for k, quad in enumerate(P.tiles):
        path = f"{paths['pressure/tiles']}/{k}"
        tile = g.Mesh(g.TriangularMeshGeometry(quad, faces), g.MeshBasicMaterial(color=0xCCCCCC, opacity=0.85, **over))
        out.append(_set_object(path + "/<object>", _overlay(tile, 2, "tile")))
        animate(path, [_track("tile.material.color", "color", times, P.colours[:, k])], duration)
    rim = g.Line(g.PointsGeometry(P.rim.T), g.LineBasicMaterial(color=0x404040, **over))
    out.append(_set_object(paths["pressure/rim"] + "/<object>", _overlay(rim, 3, "rim")))
    animate(paths["pressure/rim"], [_track("rim.material.color", "color", times, P.rim_colours)], duration)
    front = 1.0 - PRESSURE_LIFT_M / R  # in front of the tiles, on the head's side
    # One frame or none with a field: a point (the object exists all the same, so the scene tree does not change).
    line = P.path if len(P.path) >= 2 else np.repeat(P.path if len(P.path) else P.marker.position[:1], 2, axis=0)
    out.append(_set_object(paths["pressure/path"] + "/<object>", _overlay(g.Line(g.PointsGeometry((front * line).T), g.LineBasicMaterial(color=CENTROID_PATH_COLOUR, **over)), 3)))
    marker = g.Mesh(g.Sphere(CENTROID_MARKER_RADIUS_M), g.MeshBasicMaterial(color=CENTROID_MARKER_COLOUR, **over))
    out.append(_set_object(paths["pressure/centroid"] + "/<object>", _overlay(marker, 4)))
    animate(paths["pressure/centroid"], [_track(".position", "vector3", times, front * P.marker.position), _track(".scale", "vector3", times, P.marker.scale)], duration)
    return out


def scene_commands(scenes: Sequence[SceneFrames], *, layout: Layout = Layout.SIDE_BY_SIDE, offset_m: float = 1.1, play: bool = True) -> list[dict]:
    """The meshcat commands (lowered, as dicts) that draw and animate ``scenes``.

    The first scene's shoulder is at meshcat's origin; with ``Layout.SIDE_BY_SIDE`` each further
    scene is ``offset_m`` further lateral, with ``Layout.TOGGLE`` at the same place and hidden (tick
    it in the viewer's scene tree to show it).
    """
    import meshcat.geometry as g

    commands: list[dict] = []
    animations: list[dict] = []

    def animate(path: str, tracks: list[dict], duration: float):
        animations.append({"path": path, "clip": {"fps": 1, "name": "default", "duration": duration, "tracks": tracks}})

    spread = offset_m * (len(scenes) - 1) if layout is Layout.SIDE_BY_SIDE else 0.0
    # The camera's orbit target is meshcat's origin: put the middle of the scenes there.
    focus = scenes[0].focus + np.array([0.0, 0.0, 0.5 * spread])
    duration = max(float(sc.time_s[-1] - sc.time_s[0]) for sc in scenes) or 1.0
    # Per-segment tubes share one geometry description; each needs its own material for its colour track.
    for n, sc in enumerate(scenes):
        times = sc.time_s - sc.time_s[0]
        paths = scene_paths(sc)
        base = f"{ROOT}/{sc.label}"
        shift = np.array([0.0, 0.0, offset_m * n]) if layout is Layout.SIDE_BY_SIDE else np.zeros(3)
        commands.append({"type": "set_transform", "path": base, "matrix": _matrix(_RX90, _RX90 @ (shift - focus))})
        if n > 0 and layout is Layout.TOGGLE:
            commands.append({"type": "set_property", "path": base, "property": "visible", "value": False})
        for name, mesh in sc.bone_meshes.items():
            obj = g.Mesh(g.StlMeshGeometry.from_file(str(mesh)), g.MeshLambertMaterial(color=BONE_COLOUR))
            commands.append(_set_object(paths[f"bone/{name}"] + "/<object>", obj))
            animate(paths[f"bone/{name}"], _pose_tracks(sc.bones[name], times), duration)
        for b, name in enumerate(sc.bundles):
            segs = segment_poses(sc.vertices[b])
            for j in range(segs.position.shape[1]):
                path = f"{paths[f'bundle/{name}']}/{j}"
                tube = g.Mesh(g.Cylinder(1.0, TUBE_RADIUS_M), g.MeshLambertMaterial(color=0x0000FF))
                tube.geometry.radialSegments = 6
                commands.append(_set_object(path + "/<object>", _named(tube, "tube")))
                one = Poses(segs.position[:, j], segs.quaternion[:, j], segs.scale[:, j])
                animate(path, _pose_tracks(one, times) + [_track("tube.material.color", "color", times, sc.colours[:, b])], duration)
        glenoid = g.Mesh(g.Sphere(sc.glenoid_radius_m), g.MeshLambertMaterial(color=GLENOID_COLOUR, opacity=0.35, transparent=True, depthWrite=False))
        commands.append(_set_object(paths["glenoid"] + "/<object>", glenoid))
        animate(paths["glenoid"], _pose_tracks(sc.glenoid, times), duration)
        shaft = g.Cylinder(0.8, 0.003)
        cone = g.Cylinder(0.2, radiusTop=0.0, radiusBottom=0.007)
        commands.append(_set_object(paths["arrow"] + "/shaft/<object>", g.Mesh(shaft, g.MeshLambertMaterial(color=ARROW_COLOUR))))
        commands.append({"type": "set_transform", "path": paths["arrow"] + "/shaft", "matrix": _matrix(np.eye(3), (0.0, 0.4, 0.0))})
        commands.append(_set_object(paths["arrow"] + "/head/<object>", g.Mesh(cone, g.MeshLambertMaterial(color=ARROW_COLOUR))))
        commands.append({"type": "set_transform", "path": paths["arrow"] + "/head", "matrix": _matrix(np.eye(3), (0.0, 0.9, 0.0))})
        animate(paths["arrow"], _pose_tracks(sc.arrow, times), duration)
        # The inset: static clearance sphere, axes and path; an animated marker.
        r = sc.inset_radius_m
        commands.append({"type": "set_transform", "path": paths["inset"], "matrix": _matrix(np.eye(3), sc.inset_origin)})
        commands.append(_set_object(paths["inset"] + "/clearance/<object>", g.Mesh(g.Sphere(r), g.MeshBasicMaterial(color=0x999999, wireframe=True, opacity=0.4, transparent=True))))
        axes = np.array([[0, 0, 0], [1, 0, 0], [0, 0, 0], [0, 1, 0], [0, 0, 0], [0, 0, 1]], float) * 1.6 * r
        colours = np.repeat(np.eye(3), 2, axis=0)  # anterior red, superior green, lateral blue
        commands.append(_set_object(paths["inset"] + "/axes/<object>", g.LineSegments(g.PointsGeometry(axes.T, colours.T), g.LineBasicMaterial(vertexColors=True))))
        commands.append(_set_object(paths["inset/path"] + "/<object>", g.Line(g.PointsGeometry(np.asarray(sc.inset_path).T), g.LineBasicMaterial(color=INSET_PATH_COLOUR))))
        commands.append(_set_object(paths["inset/marker"] + "/<object>", g.Mesh(g.Sphere(0.12 * r), g.MeshLambertMaterial(color=0xCC0000))))
        animate(paths["inset/marker"], [_track(".position", "vector3", times, sc.inset_path)], duration)
        if sc.pressure is not None:
            commands += _pressure_commands(sc.pressure, paths, times, duration, animate)
    # Look at the shoulder from the front, a little lateral and above (the default view, from the
    # thorax's front at 3 m, shows the trunk and hides the arm's motion). The camera's parent frame
    # "rotated" has the thorax's axes, so its position is in thorax axes relative to the focus.
    commands.append({"type": "set_property", "path": "/Cameras/default/rotated/<object>", "property": "position", "value": [0.55 + 0.9 * spread, 0.12 + 0.1 * spread, 0.3 + 0.2 * spread]})
    for hidden in ("/Grid", "/Axes"):
        commands.append({"type": "set_property", "path": hidden, "property": "visible", "value": False})
    # Stored under its own, last-created path, so that a browser connecting later gets it after the objects.
    commands.append({"type": "set_animation", "path": f"{ROOT}/~animation", "animations": animations, "options": {"play": play, "repetitions": 1}})
    return commands


def _pack(command: dict) -> bytes:
    import umsgpack

    return umsgpack.packb(command)


# ----------------------------------------------------------------------------------------------
# HTML export

_HTML = """<!DOCTYPE html>
<html>
<head>
<meta charset="utf-8">
<title>{title}</title>
<style>
body {{ margin: 0; }}
#meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}
#legend {{ position: absolute; left: 10px; bottom: 10px; font: 12px sans-serif; color: #fff;
  background: rgba(0, 0, 0, 0.45); padding: 6px 8px; border-radius: 4px; }}
#legend .bar {{ display: inline-block; width: 120px; height: 10px; vertical-align: middle;
  background: linear-gradient(to right, rgb(0, 0, 255), rgb(255, 0, 255), rgb(255, 0, 0)); }}
#legend .pbar {{ display: inline-block; width: 120px; height: 10px; vertical-align: middle;
  background: linear-gradient(to right, rgb(0, 0, 255), rgb(0, 255, 255), rgb(0, 255, 0), rgb(255, 255, 0), rgb(255, 0, 0)); }}
</style>
</head>
<body>
<div id="meshcat-pane"></div>
<div id="legend">{legend}</div>
<script>
{mainjs}
</script>
<script>
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
var commands = [
{commands}
];
for (const c of commands) {{
  const s = atob(c);
  const bytes = new Uint8Array(s.length);
  for (let i = 0; i < s.length; i++) bytes[i] = s.charCodeAt(i);
  viewer.handle_command_bytearray(bytes);
}}
</script>
</body>
</html>
"""


def _legend(scenes: Sequence[SceneFrames], layout: Layout) -> str:
    where = "side by side, lateral" if layout is Layout.SIDE_BY_SIDE else "toggle them in the scene tree"
    names = ", ".join(sc.label for sc in scenes)
    text = (
        f"activation 0 <span class=\"bar\"></span> 1 &nbsp;|&nbsp; scenes: {names} ({where}) &nbsp;|&nbsp; "
        f"yellow: GH force; inset above: head centre in the glenoid ×{scenes[0].magnification:g}"
    )
    with_pressure = [sc.pressure for sc in scenes if sc.pressure is not None]
    if with_pressure:
        top = with_pressure[0].pressure_max_MPa
        text += (
            f"<br>glenoid pressure 0 <span class=\"pbar\"></span> {top:g} MPa; black: centroid path, white: centroid; "
            "grey cap, magenta rim: no pressure field (head off the cap or load not carried)"
        )
    return text


def html_page(commands: list[dict], *, title: str = "shoulder viewer", legend: str = "") -> str:
    """One self-contained HTML page that runs ``commands`` in meshcat's viewer (JavaScript inlined)."""
    import meshcat

    mainjs = (Path(meshcat.__file__).parent / "viewer" / "dist" / "main.min.js").read_text()
    encoded = ",\n".join(f'"{base64.b64encode(_pack(c)).decode()}"' for c in commands)
    return _HTML.format(title=title, legend=legend, mainjs=mainjs, commands=encoded)


def _scenes(model, results, compare, **options) -> list[SceneFrames]:
    others = [] if compare is None else ([compare] if not isinstance(compare, (list, tuple)) else list(compare))
    scenes, labels = [], set()
    for r in [results, *others]:
        label = r.gh.value
        while label in labels:
            label += "_2"
        labels.add(label)
        scenes.append(scene_frames(model, r, label=label, **options))
    return scenes


def to_html(
    model,
    results,
    path,
    *,
    compare=None,
    magnification: float = 10.0,
    layout: Layout = Layout.SIDE_BY_SIDE,
    force_scale_m_per_N: float = 4e-4,
    max_frames: int | None = 120,
    offset_m: float = 1.1,
    pressure: bool = False,
    pressure_max_MPa: float = PRESSURE_MAX_MPA,
    play: bool = True,
) -> Path:
    """Write one self-contained, offline HTML page of the animated scene (no server needed).

    The options are those of :func:`view`; with ``play=False`` the page loads the animation without
    starting it (press *play* in its Animations panel). Returns the path written.
    """
    _require_meshcat()
    scenes = _scenes(model, results, compare, magnification=magnification, force_scale_m_per_N=force_scale_m_per_N, max_frames=max_frames, pressure=pressure, pressure_max_MPa=pressure_max_MPa)
    commands = scene_commands(scenes, layout=layout, offset_m=offset_m, play=play)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(html_page(commands, title=f"shoulder: {', '.join(s.label for s in scenes)}", legend=_legend(scenes, layout)))
    return path


# ----------------------------------------------------------------------------------------------
# Live viewer

_SERVER = r"""
import os, sys, warnings
warnings.simplefilter("ignore")
import tornado.ioloop
from meshcat.servers.zmqserver import ZMQWebSocketBridge
parent = int(sys.argv[1])
bridge = ZMQWebSocketBridge(zmq_url=sys.argv[2] if len(sys.argv) > 2 else None)
print("zmq_url=" + bridge.zmq_url, flush=True)
print("web_url=" + bridge.web_url, flush=True)
def watch():  # never outlive the process that started us, even if it was killed
    if os.getppid() != parent:
        bridge.ioloop.stop()
tornado.ioloop.PeriodicCallback(watch, 200).start()
bridge.run()
"""

_OPEN_VIEWERS: "weakref.WeakSet[Viewer]" = weakref.WeakSet()


def _require_meshcat():
    try:
        import meshcat  # noqa: F401
    except ImportError:
        raise ImportError("the viewer needs meshcat: pip install 'shoulder[viewer]'") from None


def _start_server() -> tuple[subprocess.Popen, str, str]:
    proc = subprocess.Popen(
        [sys.executable, "-u", "-c", _SERVER, str(os.getpid())],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        stdin=subprocess.DEVNULL,
        start_new_session=True,
    )
    try:
        urls = {}
        while len(urls) < 2:
            line = proc.stdout.readline().decode().strip()
            if not line:
                raise RuntimeError(f"the meshcat server exited before it started (exit code {proc.poll()}); is meshcat installed?")
            key, _, value = line.partition("=")
            urls[key] = value
    except BaseException:
        _stop(proc)
        raise
    return proc, urls["zmq_url"], urls["web_url"]


def _stop(proc: subprocess.Popen | None) -> None:
    if proc is None or proc.poll() is not None:
        if proc is not None and proc.stdout:
            proc.stdout.close()
        return
    proc.kill()
    proc.wait()
    if proc.stdout:
        proc.stdout.close()


class Viewer:
    """A live meshcat scene of one or more results; close it (or use ``with``) to stop its server.

    ``url`` is the page to open; ``paths`` the meshcat path of every object by role; ``scenes`` the
    :class:`SceneFrames` drawn. The server, if this viewer started it, stops on :meth:`close`, at the
    interpreter's exit, and by itself if this process dies.
    """

    def __init__(self, scenes, commands, *, zmq_url=None, layout=Layout.SIDE_BY_SIDE):
        import zmq

        self.scenes, self.layout, self._commands = scenes, layout, commands
        self._proc = None
        self._socket = None
        try:
            if zmq_url is None:
                self._proc, self.zmq_url, self.url = _start_server()
            else:
                self.zmq_url, self.url = zmq_url, None
            self._socket = zmq.Context.instance().socket(zmq.REQ)
            self._socket.setsockopt(zmq.LINGER, 0)
            self._socket.setsockopt(zmq.RCVTIMEO, 30_000)
            self._socket.connect(self.zmq_url)
            if self.url is None:
                self._socket.send(b"url")
                self.url = self._socket.recv().decode()
            for c in commands:
                self._send(c)
        except BaseException:
            self.close()
            raise
        _OPEN_VIEWERS.add(self)

    @property
    def server_pid(self) -> int | None:
        """Process id of the server this viewer started (None when it connected to another one)."""
        return None if self._proc is None else self._proc.pid

    @property
    def paths(self) -> dict:
        out = {}
        for sc in self.scenes:
            out.update({f"{sc.label}/{k}": v for k, v in scene_paths(sc).items()})
        return out

    @property
    def n_frames(self) -> int:
        return max(sc.n_frames for sc in self.scenes)

    def _send(self, command: dict) -> None:
        self._socket.send_multipart([command["type"].encode(), command["path"].encode(), _pack(command)])
        reply = self._socket.recv()
        if reply != b"ok":
            raise RuntimeError(f"the meshcat server refused a {command['type']} command on {command['path']}: {reply.decode()}")

    def static_html(self) -> str:
        """The server's own self-contained page of the scene."""
        self._socket.send(b"get_scene")
        return self._socket.recv().decode()

    def html(self) -> str:
        """A self-contained page of the scene built without the server (as :func:`to_html` writes)."""
        return html_page(self._commands, legend=_legend(self.scenes, self.layout))

    def jupyter_cell(self, height: int = 500):
        """The live viewer in a notebook cell (an iframe on the server's page)."""
        from IPython.display import HTML

        return HTML(f'<div style="height: {height}px; width: 100%;"><iframe src="{self.url}" style="width: 100%; height: 100%; border: none"></iframe></div>')

    def open(self) -> "Viewer":
        import webbrowser

        webbrowser.open(self.url, new=2)
        return self

    @property
    def closed(self) -> bool:
        return self._socket is None and (self._proc is None or self._proc.poll() is not None)

    def close(self) -> None:
        """Disconnect and stop the server this viewer started. Safe to call twice."""
        if self._socket is not None:
            self._socket.close(linger=0)
            self._socket = None
        _stop(self._proc)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def __del__(self):
        try:
            self.close()
        except Exception:
            pass

    def __repr__(self):
        state = "closed" if self.closed else self.url
        return f"<shoulder.viewer.Viewer of {', '.join(s.label for s in self.scenes)}: {state}>"


@atexit.register
def _close_all() -> None:
    for v in list(_OPEN_VIEWERS):
        v.close()


def view(
    model,
    results,
    *,
    compare=None,
    magnification: float = 10.0,
    open_browser: bool = False,
    zmq_url: str | None = None,
    layout: Layout = Layout.SIDE_BY_SIDE,
    force_scale_m_per_N: float = 4e-4,
    max_frames: int | None = 120,
    offset_m: float = 1.1,
    pressure: bool = False,
    pressure_max_MPa: float = PRESSURE_MAX_MPA,
) -> Viewer:
    """Open a meshcat scene of the motion and load its animation (scrub it in the page's Animations panel).

    Parameters
    ----------
    model : shoulder.Model
    results : shoulder.loadsharing.Results
    compare : Results or sequence of Results, optional
        Other results (e.g. the other GH law) shown beside the first (``Layout.SIDE_BY_SIDE``,
        ``offset_m`` apart laterally) or at the same place, hidden, to toggle (``Layout.TOGGLE``).
    magnification : float
        Factor on the head centre's translation in the glenoid inset (default ×10).
    open_browser : bool
        Open the page in the default browser.
    zmq_url : str, optional
        Use a running meshcat server instead of starting one (which the viewer then does not stop).
    force_scale_m_per_N : float
        Length of the GH force arrow per newton.
    max_frames : int or None
        Animate at most this many frames of the motion, spread evenly (None: all).
    pressure : bool
        Draw the glenoid's contact pressure (tiles coloured per frame), the centroid's path and the
        current centroid (off by default; see :class:`PressureFrames`).
    pressure_max_MPa : float
        Top (red) of the fixed pressure colour scale (default 10 MPa).

    Returns
    -------
    Viewer
        Close it (or use it in a ``with`` block) to stop the server; it stops at exit anyway.
    """
    _require_meshcat()
    scenes = _scenes(model, results, compare, magnification=magnification, force_scale_m_per_N=force_scale_m_per_N, max_frames=max_frames, pressure=pressure, pressure_max_MPa=pressure_max_MPa)
    commands = scene_commands(scenes, layout=layout, offset_m=offset_m)
    viewer = Viewer(scenes, commands, zmq_url=zmq_url, layout=layout)
    if open_browser:
        viewer.open()
    return viewer
