"""Meshcat commands of a scene: the objects, their animation, the camera (lowered, as dicts).

The live viewer (:mod:`shoulder.viewer.server`) sends :func:`scene_commands` to a meshcat server:
objects and one ``set_animation`` that meshcat plays. The offline page (:mod:`shoulder.viewer.html`)
replays only :func:`object_commands` and :func:`view_commands` and moves the objects itself, frame by
frame, from the same :class:`~shoulder.viewer.scene.SceneFrames`.

Meshcat's world has z up, so each scene's root is rotated by +90° about x (thorax y → meshcat z) and
shifted so that the focus (the glenoid centre) is at meshcat's origin, which the camera orbits.
Bones are sent as indexed meshes decimated for display (:mod:`shoulder.viewer.meshes`) with smooth
normals.
"""

from __future__ import annotations

import enum
import uuid
from typing import Sequence

import numpy as np

from shoulder.viewer.colours import (
    ARROW_COLOUR,
    BACKGROUND_BOTTOM,
    BACKGROUND_TOP,
    BONE_COLOUR,
    CAP_BASE_COLOUR,
    CENTROID_MARKER_COLOUR,
    CENTROID_MARKER_RADIUS_M,
    CENTROID_PATH_COLOUR,
    GLENOID_COLOUR,
    INSET_PATH_COLOUR,
    PRESSURE_LIFT_M,
    TUBE_RADIUS_M,
)
from shoulder.viewer.glenoid import PressureFrames
from shoulder.viewer.meshes import TriangleMesh, display_mesh
from shoulder.viewer.poses import Poses, segment_poses
from shoulder.viewer.scene import SceneFrames

ROOT = "/meshcat/shoulder"
"""Meshcat path under which every scene is drawn: ``ROOT/<label>/...``."""

RX90 = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
"""Thorax (y up) → meshcat (z up)."""

CAMERA_PATH = "/Cameras/default/rotated/<object>"
VIEWS_M = {
    "posterolateral": (-0.34, 0.12, 0.16),
    "lateral": (0.0, 0.08, 0.45),
    "anterior": (0.45, 0.08, 0.1),
    "posterior": (-0.45, 0.08, 0.0),
    "superior": (0.03, 0.45, 0.08),
}
"""Camera positions relative to the focus, in the thorax's axes (x anterior, y superior, z lateral), m.

The default, posterolateral and above, shows the scapula's back, the glenoid's side and the arm's
frontal-plane elevation across the view; straight lateral looks down the abducted arm.
"""
DEFAULT_VIEW = "posterolateral"


class Layout(enum.Enum):
    """How several scenes are placed in the live viewer: beside the first one, or at the same place, hidden, to toggle."""

    SIDE_BY_SIDE = "side_by_side"
    TOGGLE = "toggle"


def require_meshcat() -> None:
    """Fail with what to install when meshcat is missing."""
    try:
        import meshcat  # noqa: F401
    except ImportError:
        raise ImportError("the viewer needs meshcat: pip install 'shoulder[viewer]'") from None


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
    """Set the object of node ``path``: meshcat puts it at ``path/<object>``."""
    return {"type": "set_object", "path": path, "object": obj.lower() if hasattr(obj, "lower") else obj}


def _named(obj, name: str) -> dict:
    """Lower a meshcat object and name its three.js object, so that animation tracks can find it."""
    data = obj.lower()
    data["object"]["name"] = name
    return data


def matrix(R=np.eye(3), t=(0.0, 0.0, 0.0)) -> list:
    """A column-major 4 × 4 homogeneous matrix as meshcat's ``set_transform`` takes it."""
    M = np.eye(4)
    M[:3, :3], M[:3, 3] = R, t
    return list(M.T.flatten())


def pack(command: dict) -> bytes:
    """One command as meshcat's msgpack bytes."""
    import umsgpack

    return umsgpack.packb(command)


def scene_paths(scene: SceneFrames, *, inset: bool = True) -> dict[str, str]:
    """Meshcat path of every object of a scene, by role (``bone/<name>``, ``bundle/<name>``, ...)."""
    base = f"{ROOT}/{scene.label}"
    out = {f"bone/{n}": f"{base}/bones/{n}" for n in scene.bones}
    out.update({f"bundle/{n}": f"{base}/muscles/{n}" for n in scene.bundles})
    out.update({"glenoid": f"{base}/glenoid", "arrow": f"{base}/gh_force"})
    if inset:
        out.update({"inset": f"{base}/inset", "inset/path": f"{base}/inset/path", "inset/marker": f"{base}/inset/marker"})
    if scene.pressure is not None:
        out.update({f"pressure{k}": f"{base}/pressure{k}" for k in ("", "/base", "/tiles", "/rim", "/path", "/centroid")})
    return out


def mesh_geometry(mesh: TriangleMesh) -> dict:
    """A lowered three.js BufferGeometry of an indexed mesh with its vertex normals."""
    from meshcat.geometry import pack_numpy_array

    return {
        "uuid": str(uuid.uuid1()),
        "type": "BufferGeometry",
        "data": {
            "attributes": {
                "position": pack_numpy_array(np.asarray(mesh.vertices, np.float32).T),
                "normal": pack_numpy_array(np.asarray(mesh.normals, np.float32).T),
            },
            "index": pack_numpy_array(np.asarray(mesh.faces, np.uint32).T),
        },
    }


def _bone_object(mesh: TriangleMesh) -> dict:
    import meshcat.geometry as g

    material = g.MeshLambertMaterial(color=BONE_COLOUR)
    obj = g.Mesh(g.Box([1.0, 1.0, 1.0]), material).lower()  # the envelope: object, material; the geometry replaced
    obj["geometries"] = [mesh_geometry(mesh)]
    obj["object"]["geometry"] = obj["geometries"][0]["uuid"]
    return obj


def tube_count(scene: SceneFrames) -> int:
    """Number of tubes (segments of the bundles' polylines) of a scene."""
    return sum(v.shape[1] - 1 for v in scene.vertices)


def object_commands(scene: SceneFrames, *, root: list, inset: bool = True, meshes: dict | None = None) -> list[dict]:
    """The static objects of one scene, posed by their first frame; ``root`` the scene root's matrix.

    ``meshes`` maps each bone visual to its display :class:`~shoulder.viewer.meshes.TriangleMesh`
    (default: :func:`~shoulder.viewer.meshes.display_mesh` of the file).
    """
    import meshcat.geometry as g

    paths = scene_paths(scene, inset=inset)
    out = [{"type": "set_transform", "path": f"{ROOT}/{scene.label}", "matrix": root}]
    for name, file in scene.bone_meshes.items():
        mesh = meshes[name] if meshes is not None else display_mesh(file, name)[0]
        out.append(_set_object(paths[f"bone/{name}"], _bone_object(mesh)))
    for b, name in enumerate(scene.bundles):
        for j in range(scene.vertices[b].shape[1] - 1):
            tube = g.Mesh(g.Cylinder(1.0, TUBE_RADIUS_M), g.MeshLambertMaterial(color=0x0000FF))
            tube.geometry.radialSegments = 6
            out.append(_set_object(f"{paths[f'bundle/{name}']}/{j}", _named(tube, "tube")))
    glenoid = g.Mesh(g.Sphere(scene.glenoid_radius_m), g.MeshLambertMaterial(color=GLENOID_COLOUR, opacity=0.35, transparent=True, depthWrite=False))
    out.append(_set_object(paths["glenoid"], glenoid))
    shaft, cone = g.Cylinder(0.8, 0.003), g.Cylinder(0.2, radiusTop=0.0, radiusBottom=0.007)
    out.append(_set_object(paths["arrow"] + "/shaft", g.Mesh(shaft, g.MeshLambertMaterial(color=ARROW_COLOUR))))
    out.append({"type": "set_transform", "path": paths["arrow"] + "/shaft", "matrix": matrix(np.eye(3), (0.0, 0.4, 0.0))})
    out.append(_set_object(paths["arrow"] + "/head", g.Mesh(cone, g.MeshLambertMaterial(color=ARROW_COLOUR))))
    out.append({"type": "set_transform", "path": paths["arrow"] + "/head", "matrix": matrix(np.eye(3), (0.0, 0.9, 0.0))})
    if inset:
        out += _inset_objects(scene, paths)
    if scene.pressure is not None:
        out += _pressure_objects(scene.pressure, paths)
    return out


def _inset_objects(scene: SceneFrames, paths: dict) -> list[dict]:
    """The live viewer's inset: static clearance sphere, axes and path, and a marker (animated)."""
    import meshcat.geometry as g

    r = scene.inset_radius_m
    out = [{"type": "set_transform", "path": paths["inset"], "matrix": matrix(np.eye(3), scene.inset_origin)}]
    out.append(_set_object(paths["inset"] + "/clearance", g.Mesh(g.Sphere(r), g.MeshBasicMaterial(color=0x999999, wireframe=True, opacity=0.4, transparent=True))))
    axes = np.array([[0, 0, 0], [1, 0, 0], [0, 0, 0], [0, 1, 0], [0, 0, 0], [0, 0, 1]], float) * 1.6 * r
    colours = np.repeat(np.eye(3), 2, axis=0)  # anterior red, superior green, lateral blue
    out.append(_set_object(paths["inset"] + "/axes", g.LineSegments(g.PointsGeometry(axes.T, colours.T), g.LineBasicMaterial(vertexColors=True))))
    out.append(_set_object(paths["inset/path"], g.Line(g.PointsGeometry(np.asarray(scene.inset_path).T), g.LineBasicMaterial(color=INSET_PATH_COLOUR))))
    out.append(_set_object(paths["inset/marker"], g.Mesh(g.Sphere(0.12 * r), g.MeshLambertMaterial(color=0xCC0000))))
    return out


def _overlay(obj, order: int, name: str | None = None) -> dict:
    """Lower an object of the pressure cap: drawn after the bones (``renderOrder``) and over them (its material has ``depthTest`` off)."""
    data = obj.lower()
    data["object"]["renderOrder"] = order
    if name is not None:
        data["object"]["name"] = name
    return data


def _pressure_objects(P: PressureFrames, paths: dict) -> list[dict]:
    """The cap (a group posed with the scapula): its base, tiles, rim, centroid path and marker.

    The humeral head sits in the glenoid and hides it from every side, so the cap is drawn as an
    overlay: after everything else (``renderOrder`` 1 to 4: base, tiles, rim and path, marker) and
    without the depth test, so that it shows through the bones.
    """
    import meshcat.geometry as g

    over = dict(depthTest=False, depthWrite=False, transparent=True)  # transparent: all in the pass after the opaque bones, by renderOrder
    out = []
    R = P.cap.sphere_radius_m
    # The base: every tile's quad in one semi-transparent mesh, a little behind the tiles (bone side).
    quads = P.tiles * (1.0 + PRESSURE_LIFT_M / R)
    faces = np.array([[0, 1, 2], [0, 2, 3]])
    all_faces = (faces[None] + 4 * np.arange(len(quads))[:, None, None]).reshape(-1, 3)
    base = g.Mesh(g.TriangularMeshGeometry(quads.reshape(-1, 3), all_faces), g.MeshBasicMaterial(color=CAP_BASE_COLOUR, opacity=0.35, **over))
    out.append(_set_object(paths["pressure/base"], _overlay(base, 1)))
    for k, quad in enumerate(P.tiles):
        tile = g.Mesh(g.TriangularMeshGeometry(quad, faces), g.MeshBasicMaterial(color=0xCCCCCC, opacity=0.85, **over))
        out.append(_set_object(f"{paths['pressure/tiles']}/{k}", _overlay(tile, 2, "tile")))
    rim = g.Line(g.PointsGeometry(P.rim.T), g.LineBasicMaterial(color=0x404040, **over))
    out.append(_set_object(paths["pressure/rim"], _overlay(rim, 3, "rim")))
    front = 1.0 - PRESSURE_LIFT_M / R  # in front of the tiles, on the head's side
    # One frame or none with a field: a point (the object exists all the same, so the scene tree does not change).
    line = P.path if len(P.path) >= 2 else np.repeat(P.path if len(P.path) else P.marker.position[:1], 2, axis=0)
    out.append(_set_object(paths["pressure/path"], _overlay(g.Line(g.PointsGeometry((front * line).T), g.LineBasicMaterial(color=CENTROID_PATH_COLOUR, **over)), 3)))
    marker = g.Mesh(g.Sphere(CENTROID_MARKER_RADIUS_M), g.MeshBasicMaterial(color=CENTROID_MARKER_COLOUR, **over))
    out.append(_set_object(paths["pressure/centroid"], _overlay(marker, 4)))
    return out


def _pressure_animations(P: PressureFrames, paths: dict, times) -> list[tuple[str, list[dict]]]:
    R = P.cap.sphere_radius_m
    front = 1.0 - PRESSURE_LIFT_M / R
    out = [(paths["pressure"], _pose_tracks(P.pose, times))]
    out += [(f"{paths['pressure/tiles']}/{k}", [_track("tile.material.color", "color", times, P.colours[:, k])]) for k in range(len(P.tiles))]
    out.append((paths["pressure/rim"], [_track("rim.material.color", "color", times, P.rim_colours)]))
    out.append((paths["pressure/centroid"], [_track(".position", "vector3", times, front * P.marker.position), _track(".scale", "vector3", times, P.marker.scale)]))
    return out


def scene_animations(scene: SceneFrames, *, inset: bool = True) -> list[tuple[str, list[dict]]]:
    """(path, tracks) of every animated object of a scene, one key per frame (times from the first frame)."""
    times = scene.time_s - scene.time_s[0]
    paths = scene_paths(scene, inset=inset)
    out = [(paths[f"bone/{name}"], _pose_tracks(scene.bones[name], times)) for name in scene.bones]
    for b, name in enumerate(scene.bundles):
        segs = segment_poses(scene.vertices[b])
        for j in range(segs.position.shape[1]):
            one = Poses(segs.position[:, j], segs.quaternion[:, j], segs.scale[:, j])
            out.append((f"{paths[f'bundle/{name}']}/{j}", _pose_tracks(one, times) + [_track("tube.material.color", "color", times, scene.colours[:, b])]))
    out.append((paths["glenoid"], _pose_tracks(scene.glenoid, times)))
    out.append((paths["arrow"], _pose_tracks(scene.arrow, times)))
    if inset:
        out.append((paths["inset/marker"], [_track(".position", "vector3", times, scene.inset_path)]))
    if scene.pressure is not None:
        out += _pressure_animations(scene.pressure, paths, times)
    return out


def view_commands(view: str = DEFAULT_VIEW) -> list[dict]:
    """The camera (one of :data:`VIEWS_M`), a light background, no grid or axes."""
    if view not in VIEWS_M:
        raise ValueError(f"view={view!r}: choose one of {', '.join(VIEWS_M)}")
    # The camera's parent frame "rotated" has the thorax's axes (meshcat turns it as the scene's
    # roots are turned), so its position is in thorax axes relative to the focus.
    out = [{"type": "set_property", "path": CAMERA_PATH, "property": "position", "value": list(VIEWS_M[view])}]
    out += [{"type": "set_property", "path": hidden, "property": "visible", "value": False} for hidden in ("/Grid", "/Axes")]
    out.append({"type": "set_property", "path": "/Background", "property": "top_color", "value": list(BACKGROUND_TOP)})
    out.append({"type": "set_property", "path": "/Background", "property": "bottom_color", "value": list(BACKGROUND_BOTTOM)})
    return out


def scene_commands(
    scenes: Sequence[SceneFrames], *, layout: Layout = Layout.TOGGLE, offset_m: float = 1.1, play: bool = True, view: str = DEFAULT_VIEW, inset: bool = True
) -> list[dict]:
    """The meshcat commands (lowered, as dicts) that draw and animate ``scenes`` in the live viewer.

    The first scene's glenoid is at meshcat's origin; with ``Layout.TOGGLE`` (the default) every
    further scene is at the same place and hidden (tick it in the viewer's scene tree to show it),
    with ``Layout.SIDE_BY_SIDE`` each is ``offset_m`` further lateral.
    """
    commands: list[dict] = []
    animations: list[dict] = []
    duration = max(float(sc.time_s[-1] - sc.time_s[0]) for sc in scenes) or 1.0
    meshes = {name: display_mesh(file, name)[0] for name, file in scenes[0].bone_meshes.items()}
    focus = scenes[0].focus
    for n, sc in enumerate(scenes):
        shift = np.array([0.0, 0.0, offset_m * n]) if layout is Layout.SIDE_BY_SIDE else np.zeros(3)
        commands += object_commands(sc, root=matrix(RX90, RX90 @ (shift - focus)), inset=inset, meshes=meshes)
        if n > 0 and layout is Layout.TOGGLE:
            commands.append({"type": "set_property", "path": f"{ROOT}/{sc.label}", "property": "visible", "value": False})
        for path, tracks in scene_animations(sc, inset=inset):
            animations.append({"path": path, "clip": {"fps": 1, "name": "default", "duration": duration, "tracks": tracks}})
    commands += view_commands(view)
    # Stored under its own, last-created path, so that a browser connecting later gets it after the objects.
    commands.append({"type": "set_animation", "path": f"{ROOT}/~animation", "animations": animations, "options": {"play": play, "repetitions": 1}})
    return commands
