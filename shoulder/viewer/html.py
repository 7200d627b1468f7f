"""The offline page: one self-contained HTML file that plays a motion with no server and no network.

The page holds meshcat's JavaScript (inlined), its own player (``page.js``, inlined) and one payload:
a gzip-compressed, base64-encoded blob that the browser unpacks with its ``DecompressionStream``. The
blob is a JSON manifest followed by the arrays it names (float32 or uint8, 8-byte aligned):

* ``commands``: meshcat's msgpack commands that create the objects of **one** skeleton (the first
  scene's bones, muscle tubes, glenoid sphere, GH force arrow and, with pressure, the cap), its root
  transform, the camera and the background (:func:`~shoulder.viewer.protocol.object_commands`,
  :func:`~shoulder.viewer.protocol.view_commands`);
* ``laws``: per scene (per GH law), the frames' times and elevations, the pose of every moving object
  per frame (position, quaternion xyzw, scale), the bundles' polylines and colours, the colours of the
  pressure tiles and rim, and the close-up of the glenoid (:class:`~shoulder.viewer.glenoid.Closeup`).

The player poses the one skeleton from the chosen law's arrays at the frame of the time slider (one
switch for the laws), turns each bundle's polyline into tubes as
:func:`~shoulder.viewer.poses.segment_poses` does, and draws the close-up as SVG.
"""

from __future__ import annotations

import base64
import gzip
import json
import re
from pathlib import Path
from typing import Sequence

import numpy as np

from shoulder.viewer.colours import PRESSURE_LIFT_M, PRESSURE_MAX_MPA
from shoulder.viewer.meshes import display_mesh
from shoulder.viewer.poses import Poses
from shoulder.viewer.protocol import (
    DEFAULT_VIEW,
    RX90,
    VIEWS_M,
    matrix,
    object_commands,
    pack,
    require_meshcat,
    scene_paths,
    view_commands,
)
from shoulder.viewer.scene import SceneFrames, scenes_of

ARROW_MM_PER_N = 0.04
"""Length of the close-up's force arrow (the in-plane part of the GH force) per newton, mm."""


class _Blob:
    """Arrays laid end to end, each 8-byte aligned; ``spec`` names one as [dtype, byte offset, length]."""

    def __init__(self):
        self.parts: list[bytes] = []
        self.size = 0

    def add(self, array, dtype: str) -> list:
        a = np.ascontiguousarray(np.asarray(array).reshape(-1), {"f32": np.float32, "u8": np.uint8}[dtype])
        spec = [dtype, self.size, int(a.size)]
        raw = a.tobytes()
        self.parts.append(raw + b"\0" * (-len(raw) % 8))
        self.size += len(self.parts[-1])
        return spec


def _u8(colours) -> np.ndarray:
    return np.round(255 * np.clip(np.asarray(colours, float), 0.0, 1.0)).astype(np.uint8)


def _poses(p: Poses) -> np.ndarray:
    return np.concatenate([p.position, p.quaternion, p.scale], axis=1)


def _closeup(sc: SceneFrames, blob: _Blob) -> dict:
    c = sc.closeup
    out = {
        "magnification": c.magnification,
        "clearance_mm": c.clearance_mm,
        "arrow_mm_per_N": ARROW_MM_PER_N,
        "rim_mm": blob.add(c.rim_mm, "f32"),
        "trace_mm": blob.add(c.trace_mm, "f32"),
        "contact_mm": blob.add(c.contact_mm, "f32"),
        "on_cap": blob.add(c.on_cap, "u8"),
        "force_N": blob.add(c.force_N, "f32"),
        "tiles_mm": None,
    }
    if c.tiles_mm is not None:
        out.update(tiles_mm=blob.add(c.tiles_mm, "f32"), tile_colours=blob.add(_u8(c.tile_colours), "u8"), centroid_mm=blob.add(c.centroid_mm, "f32"))
    return out


def _law(sc: SceneFrames, paths: dict, blob: _Blob) -> dict:
    """One scene's per-frame arrays, keyed by the meshcat paths of the one skeleton (``paths``)."""
    poses = [[paths[f"bone/{n}"], blob.add(_poses(sc.bones[n]), "f32")] for n in sc.bones]
    poses += [[paths["glenoid"], blob.add(_poses(sc.glenoid), "f32")], [paths["arrow"], blob.add(_poses(sc.arrow), "f32")]]
    colours, lines = [], []
    if sc.pressure is not None:
        P = sc.pressure
        front = 1.0 - PRESSURE_LIFT_M / P.cap.sphere_radius_m
        marker = Poses(front * P.marker.position, P.marker.quaternion, P.marker.scale)
        poses += [[paths["pressure"], blob.add(_poses(P.pose), "f32")], [paths["pressure/centroid"], blob.add(_poses(marker), "f32")]]
        colours += [[f"{paths['pressure/tiles']}/{k}", blob.add(_u8(P.colours[:, k]), "u8")] for k in range(len(P.tiles))]
        colours.append([paths["pressure/rim"], blob.add(_u8(P.rim_colours), "u8")])
        line = P.path if len(P.path) >= 2 else np.repeat(P.path if len(P.path) else P.marker.position[:1], 2, axis=0)
        lines.append([paths["pressure/path"], blob.add(front * line, "f32")])
    return {
        "label": sc.label,
        "time_s": blob.add(sc.time_s, "f32"),
        "elevation_deg": blob.add(sc.elevation_deg, "f32"),
        "poses": poses,
        "colours": colours,
        "lines": lines,
        "bundles": {
            "paths": [paths[f"bundle/{n}"] for n in sc.bundles],
            "nv": [int(v.shape[1]) for v in sc.vertices],
            "vertices": blob.add(np.concatenate(sc.vertices, axis=1), "f32"),
            "colours": blob.add(_u8(sc.colours), "u8"),
        },
        "closeup": _closeup(sc, blob),
    }


def _check_one_skeleton(scenes: Sequence[SceneFrames]) -> None:
    first = scenes[0]
    for sc in scenes[1:]:
        same = sc.bundles == first.bundles and [v.shape[1] for v in sc.vertices] == [v.shape[1] for v in first.vertices]
        same = same and set(sc.bones) == set(first.bones) and (sc.pressure is None) == (first.pressure is None)
        if not same:
            raise ValueError(f"the scenes {first.label!r} and {sc.label!r} do not share one skeleton (bones, bundles or pressure differ): write one page each")


def payload(scenes: Sequence[SceneFrames], *, view: str = DEFAULT_VIEW, play: bool = True) -> tuple[dict, bytes]:
    """The page's manifest and the arrays it names (uncompressed). See the module's description."""
    _check_one_skeleton(scenes)
    first = scenes[0]
    paths = scene_paths(first, inset=False)
    blob = _Blob()
    meshes = {name: display_mesh(file, name) for name, file in first.bone_meshes.items()}
    commands = object_commands(first, root=matrix(RX90, -RX90 @ first.focus), inset=False, meshes={n: m for n, (m, _) in meshes.items()})
    commands += view_commands(view)
    manifest = {
        "commands": [blob.add(np.frombuffer(pack(c), np.uint8), "u8") for c in commands],
        "laws": [_law(sc, paths, blob) for sc in scenes],
        "views": {name: list(v) for name, v in VIEWS_M.items()},
        "play": bool(play),
        "faces": {name: [n_file, m.n_faces] for name, (m, n_file) in meshes.items()},
    }
    return manifest, b"".join(blob.parts)


def encode(manifest: dict, data: bytes) -> str:
    """The page's payload string: base64 of gzip(n as uint32, 4 zero bytes, the manifest's JSON padded to n, the arrays).

    n is a multiple of 8, so the arrays start 8-byte aligned, at byte 8 + n.
    """
    text = json.dumps(manifest, separators=(",", ":")).encode()
    text += b" " * (-len(text) % 8)
    blob = np.uint32(len(text)).tobytes() + b"\0" * 4 + text + data
    return base64.b64encode(gzip.compress(blob, compresslevel=9, mtime=0)).decode()


def decode(text: str) -> tuple[dict, bytes]:
    """The manifest and the arrays' bytes of a payload string (the inverse of :func:`encode`)."""
    blob = gzip.decompress(base64.b64decode(text))
    n = int(np.frombuffer(blob[:4], np.uint32)[0])
    return json.loads(blob[8 : 8 + n]), blob[8 + n :]


def array(data: bytes, spec: list) -> np.ndarray:
    """One array of a decoded payload, by its [dtype, offset, length] spec."""
    dtype = {"f32": np.float32, "u8": np.uint8}[spec[0]]
    return np.frombuffer(data, dtype, spec[2], spec[1])


def _legend(scenes: Sequence[SceneFrames]) -> str:
    text = "muscle activation 0 <span class=\"bar\"></span> 1 &nbsp;·&nbsp; yellow arrow: GH force on the humerus"
    with_pressure = [sc.pressure for sc in scenes if sc.pressure is not None]
    if with_pressure:
        top = with_pressure[0].pressure_max_MPa
        text += (
            f"<br>glenoid pressure 0 <span class=\"pbar\"></span> {top:g} MPa; black: centroid path, white: centroid; "
            "grey cap, magenta rim: no pressure field (head off the cap or load not carried)"
        )
    return text


def page(scenes: Sequence[SceneFrames], *, title: str | None = None, view: str = DEFAULT_VIEW, play: bool = True) -> str:
    """The self-contained HTML page of ``scenes`` (one skeleton, one switch for the scenes)."""
    import meshcat

    here = Path(__file__).parent
    mainjs = (Path(meshcat.__file__).parent / "viewer" / "dist" / "main.min.js").read_text()
    template = (here / "page.html").read_text()
    fills = {
        "title": title or f"shoulder: {', '.join(s.label for s in scenes)}",
        "legend": _legend(scenes),
        "magnification": f"{scenes[0].magnification:g}",
        "mainjs": mainjs,
        "pagejs": (here / "page.js").read_text(),
        "payload": encode(*payload(scenes, view=view, play=play)),
    }
    return re.sub(r"\{\{(\w+)\}\}", lambda m: fills[m.group(1)], template)  # one pass: nothing inserted is read again


def to_html(
    model,
    results,
    path,
    *,
    compare=None,
    magnification: float = 10.0,
    force_scale_m_per_N: float = 4e-4,
    max_frames: int | None = 120,
    pressure: bool = False,
    pressure_max_MPa: float = PRESSURE_MAX_MPA,
    play: bool = True,
    view: str = DEFAULT_VIEW,
) -> Path:
    """Write one self-contained, offline HTML page of the motion (no server, nothing fetched).

    ``compare`` (one Results or a sequence, e.g. the other GH law) adds a scene per results, shown on
    the same skeleton: a switch in the page chooses the law. The other options are those of
    :func:`~shoulder.viewer.server.view`; ``play=False`` opens the page paused on the first frame;
    ``view`` the camera's start (:data:`~shoulder.viewer.protocol.VIEWS_M`). Returns the path written.
    """
    require_meshcat()
    scenes = scenes_of(model, results, compare, magnification=magnification, force_scale_m_per_N=force_scale_m_per_N, max_frames=max_frames, pressure=pressure, pressure_max_MPa=pressure_max_MPa)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(page(scenes, view=view, play=play))
    return path


def write_page(model, results, path, **options) -> Path:
    """The page of one or several results on one model.

    ``results`` one Results, a sequence of them or a mapping of name to Results (one per GH law): the
    first is the scene the page opens on, the others are a switch away (each named by its law).
    Options as :func:`to_html`.
    """
    if hasattr(results, "gh"):
        results = [results]
    named = list(results.values()) if isinstance(results, dict) else list(results)
    if not named:
        raise ValueError("write_page needs at least one Results")
    first, *others = named
    return to_html(model, first, path, compare=others or None, **options)


def page_writer(**options):
    """A ``page(results_by_name, path)`` for :func:`shoulder.io.write_results`: :func:`write_page` with ``options``."""

    def page(named, path):
        first = next(iter(named.values()))
        return write_page(first.model, named, path, **options)

    return page
