"""The pure scene of a motion: what the viewer draws at every frame, as arrays (no meshcat).

:func:`scene_frames` computes, from a model and a :class:`~shoulder.loadsharing.Results`, per frame
and as arrays, every bone's pose (position, quaternion, scale), every bundle's polyline and colour,
the GH force arrow, the head centre's path, the humerothoracic elevation, the face-on close-up of
the glenoid (:class:`~shoulder.viewer.glenoid.Closeup`) and, with ``pressure=True``, the cartilage
pressure on the glenoid (:class:`~shoulder.viewer.glenoid.PressureFrames`). Tests check it directly;
:mod:`shoulder.viewer.protocol` turns it into meshcat commands, :mod:`shoulder.viewer.html` into the
offline page.

Frames and conventions
----------------------
Everything is computed in the thorax (world) frame of the model: x anterior, y superior, z lateral.

* Bones: the URDF's visuals, each placed by Pinocchio's ``data.oMi`` of its body's joint (body frames
  coincide with joint frames; the thorax is joint 0) and scaled by ``model.length_scale``.
* Bundles: a polyline through the path points, the tangent points and the wrap arcs (a great circle
  on a sphere, a helix on a cylinder, for the thorax ellipsoid the chord projected radially onto the
  surface: the last one is for display only). A segment that does not wrap keeps its arc vertices,
  collapsed onto one point, so that each bundle has the same number of vertices at every frame; each
  piece is drawn as a thin tube.
* Colour of a bundle: its activation a on a fixed scale, rgb = (a, 0, 1 − a): 0 blue, 1 red
  (:func:`~shoulder.viewer.colours.activation_colour`). The scale does not adapt to the data, so two
  scenes compare.
* Glenoid sphere: semi-transparent, radius ``head_radius_m + clearance_m`` of the results' contact law,
  centred at the glenoid centre (the ``gh`` joint's placement on the scapula).
* GH force: an arrow from the head centre along the force of the glenoid on the humerus, of length
  ``force_scale_m_per_N`` × |f| (default 0.4 mm per N: 500 N → 20 cm).
* Inset (drawn by the live viewer only; the offline page has the close-up instead): beside the
  shoulder, the head centre's path relative to the glenoid centre in the scapula's ISB frame
  (anterior, superior, lateral drawn along the thorax's x, y, z), magnified × ``magnification``,
  inside the magnified clearance sphere, with the current position marked by a small sphere.
* ``focus``: the glenoid centre at the first frame, where the camera looks.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from shoulder import _resources
from shoulder.kinematics import humerothoracic_angles_deg
from shoulder.model import BODIES
from shoulder.muscles import path_state
from shoulder.viewer.colours import PRESSURE_MAX_MPA, activation_colour, pressure_colour
from shoulder.viewer.glenoid import (
    Closeup,
    PressureFrames,
    closeup_frames,
    pressure_frames,
)
from shoulder.viewer.poses import Poses, quaternion_y_to, quaternions


@dataclass(frozen=True)
class SceneFrames:
    """Everything one scene draws, per frame, in the thorax frame (metres).

    ``time_s`` (nf,) and ``frames`` (nf,) the results' frames shown; ``elevation_deg`` (nf,) the
    humerothoracic elevation; ``bones`` the pose of each visual by name, ``bone_meshes`` its mesh file;
    ``vertices[i]`` (nf, nvert_i, 3) the polyline of bundle ``bundles[i]``; ``activations`` (nf, nb)
    and ``colours`` (nf, nb, 3); ``glenoid`` the sphere's pose, ``glenoid_radius_m`` its radius;
    ``head_centre`` (nf, 3); ``force_N`` (nf, 3) the force of the glenoid on the humerus in the thorax
    frame; ``arrow`` its pose (the arrow's y axis along the force, y scale = length); ``inset_origin``
    (3,) where the live viewer's inset sits; ``inset_path`` (nf, 3) the magnified head translation in
    the inset (scapula ISB components along x, y, z); ``inset_radius_m`` the magnified clearance;
    ``focus`` (3,) the point the camera looks at; ``closeup`` the face-on view of the glenoid
    (:class:`~shoulder.viewer.glenoid.Closeup`); ``pressure`` the
    :class:`~shoulder.viewer.glenoid.PressureFrames` (None unless ``pressure=True``).
    """

    label: str
    time_s: np.ndarray
    frames: np.ndarray
    elevation_deg: np.ndarray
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
    closeup: Closeup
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



def wrap_arcs(kind: str, a, t1, t2, size, wraps, n: int) -> np.ndarray:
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
        arcs = wrap_arcs(kind, a, t1, t2, rows.size, state.wraps[kind], topo.n)
        arcs_w = np.einsum("nij,nmj->nmi", Rw, arcs) + tw[:, None, :]
        out += [tan[:, 0], arcs_w.reshape(-1, 3), tan[:, 1]]
    return np.concatenate(out)



@dataclass(frozen=True)
class _Kinematics:
    """Per-frame poses from forward kinematics, in the thorax frame."""

    bones: dict
    vertices: list
    glenoid_R: np.ndarray
    glenoid_t: np.ndarray
    head: np.ndarray
    R_scapula: np.ndarray


def _kinematics(model, results, frames, visuals, topo: _Topology) -> _Kinematics:
    """Bones, bundle polylines, glenoid, head centre and scapula rotation at the ``frames`` of ``results``."""
    ms, pm = model.muscle_set, model.pin_model
    nf = len(frames)
    data = model.create_data()
    pd = data.pin_data
    gh = pm.getJointId("gh")
    scapula_joint = pm.parents[gh]
    s = model.length_scale
    bone_R = {v[0]: np.zeros((nf, 3, 3)) for v in visuals}
    bone_t = {v[0]: np.zeros((nf, 3)) for v in visuals}
    vertices = [np.zeros((nf, len(ix), 3)) for ix in topo.index]
    glenoid_R, glenoid_t = np.zeros((nf, 3, 3)), np.zeros((nf, 3))
    head, R_scap = np.zeros((nf, 3)), np.zeros((nf, 3, 3))
    body_joint = dict(zip(BODIES, model.body_joint_ids))
    for i, k in enumerate(frames):
        state = path_state(model, data, results.q[k])  # leaves forward kinematics in data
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
    bones = {name: Poses(bone_t[name], quaternions(bone_R[name]), np.tile(s * scale, (nf, 1))) for name, _, _, _, scale in visuals}
    return _Kinematics(bones, vertices, glenoid_R, glenoid_t, head, R_scap)


def _check(model, results, magnification: float, pressure: bool, pressure_max_MPa: float) -> None:
    if model.muscle_set is None:
        raise ValueError("the viewer draws the muscles: load the model with muscles='quental' or 'delft'")
    if not np.isfinite(magnification) or magnification <= 0:
        raise ValueError(f"magnification={magnification!r}: must be a positive number")
    if pressure:
        pressure_colour(0.0, pressure_max_MPa)  # fail before the kinematics on a bad scale
    if results.q.shape[1] != model.nq or len(results.forces_N[0]) != len(model.bundles):
        raise ValueError("these results were not solved on this model (configuration or bundle count differs)")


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
        Factor on the head's translation in the inset and the close-up.
    force_scale_m_per_N : float
        Arrow length per newton of GH force.
    arc_samples : int
        Interior vertices on each wrap arc.
    max_frames : int or None
        Show at most this many frames, spread evenly (None: all).
    pressure : bool
        Also compute the glenoid's contact pressure (:func:`~shoulder.viewer.glenoid.pressure_frames`);
        off by default.
    pressure_max_MPa : float
        Top (red) of the fixed pressure colour scale, MPa (default 10).
    geometry, layers : JointGeometry, CartilageLayers, optional
        The cap and cartilage of the pressure and the close-up (defaults: those of
        :func:`~shoulder.analysis.pressure.pressure_for_results`).
    """
    _check(model, results, magnification, pressure, pressure_max_MPa)
    frames = frame_indices(len(results.t), max_frames)
    nf = len(frames)
    visuals = urdf_visuals(model)
    kin = _kinematics(model, results, frames, visuals, _Topology(model.muscle_set, arc_samples))
    head = kin.head
    contact = results.options.law
    force = np.einsum("nij,nj->ni", kin.R_scapula, results.gh_force_body_N[frames])
    magnitude = np.linalg.norm(force, axis=1)
    u = np.where(magnitude[:, None] > 1e-9, force / np.maximum(magnitude, 1e-300)[:, None], (0.0, 1.0, 0.0))
    arrow_scale = np.stack([np.ones(nf), np.maximum(force_scale_m_per_N * magnitude, 1e-6), np.ones(nf)], axis=1)
    activations = np.asarray(results.activations, float)[frames]
    pressure_part = None
    if pressure:
        pressure_part = pressure_frames(
            model, results, frames, origin_m=kin.glenoid_t, R_scapula=kin.R_scapula, pressure_max_MPa=pressure_max_MPa, geometry=geometry, layers=layers
        )
    return SceneFrames(
        label=label or results.gh.value,
        time_s=np.asarray(results.t, float)[frames],
        frames=frames,
        elevation_deg=humerothoracic_angles_deg(model, model.create_data(), results.q[frames])[:, 1],
        bones=kin.bones,
        bone_meshes={v[0]: v[3] for v in visuals},
        bundles=tuple(model.bundles),
        vertices=tuple(kin.vertices),
        activations=activations,
        colours=activation_colour(activations),
        glenoid=Poses(kin.glenoid_t, quaternions(kin.glenoid_R), np.ones((nf, 3))),
        glenoid_radius_m=float(contact.head_radius_m + contact.clearance_m),
        head_centre=head,
        force_N=force,
        arrow=Poses(head.copy(), quaternion_y_to(u), arrow_scale),
        inset_origin=head[0] + np.array([0.0, 0.22, -0.06]),
        inset_path=1e-3 * results.translation_mm.to_numpy()[frames] * magnification,
        inset_radius_m=float(contact.clearance_m * magnification),
        magnification=float(magnification),
        focus=kin.glenoid_t[0].copy(),
        closeup=closeup_frames(model, results, frames, magnification=magnification, pressure=pressure_part, geometry=geometry),
        pressure=pressure_part,
    )


def scenes_of(model, results, compare=None, **options) -> list[SceneFrames]:
    """The scenes of ``results`` and of each of ``compare`` (one Results or a sequence), labelled by GH law.

    A repeated law gets ``_2``, ``_3``, ... appended. ``options`` go to :func:`scene_frames`.
    """
    others = [] if compare is None else ([compare] if not isinstance(compare, (list, tuple)) else list(compare))
    scenes, labels = [], set()
    for r in [results, *others]:
        label = base = r.gh.value
        n = 1
        while label in labels:
            n += 1
            label = f"{base}_{n}"
        labels.add(label)
        scenes.append(scene_frames(model, r, label=label, **options))
    return scenes
