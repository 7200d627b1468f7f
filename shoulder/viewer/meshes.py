"""Bone meshes for display: read a binary STL, weld it, decimate it by vertex clustering (pure numpy).

The viewer's camera sits on the shoulder, so the thorax needs far fewer triangles than the
scapula and humerus. :func:`cluster_decimate` snaps every vertex to a cubic grid of side
``cell_m``, replaces the vertices of one cell by their mean, and drops the triangles that
collapse (two corners in one cell) and the duplicates that result. It keeps the mesh's extent
to within one cell and never moves a vertex by more than a cell's diagonal. Normals are the
area-weighted means of the faces' normals at each vertex (smooth shading).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from shoulder.math.meshes import index_triangles, read_stl

DISPLAY_CELL_M = {"thorax_ribs": 0.010, "thorax_spine": 0.012}
"""Clustering cell per visual (m); visuals not listed (clavicle, scapula, humerus, ulna, radius) are kept whole."""


@dataclass(frozen=True)
class TriangleMesh:
    """An indexed triangle mesh: ``vertices`` (nv, 3) m, ``faces`` (nf, 3) int, ``normals`` (nv, 3) unit."""

    vertices: np.ndarray
    faces: np.ndarray
    normals: np.ndarray

    @property
    def n_faces(self) -> int:
        return len(self.faces)


def vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Area-weighted vertex normals (nv, 3) of an indexed mesh, unit.

    Where the faces' normals cancel (a fold left by decimation), a vertex takes the normal of one
    of its faces; where those are degenerate too, +z. Unit everywhere, so no vertex shades black.
    """
    p = vertices[faces]
    n = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])  # twice the area, along the face normal
    out = np.zeros_like(vertices)
    for k in range(3):
        np.add.at(out, faces[:, k], n)
    norm = np.linalg.norm(out, axis=1)
    fallback = np.tile((0.0, 0.0, 1.0), (len(vertices), 1))
    area = np.linalg.norm(n, axis=1)
    good = area > 0
    for k in range(3):
        fallback[faces[good, k]] = n[good] / area[good, None]
    bad = norm <= 1e-12 * max(float(norm.max(initial=0.0)), 1e-300)
    out[bad] = fallback[bad]
    return out / np.linalg.norm(out, axis=1, keepdims=True)


def _indexed(vertices: np.ndarray, faces: np.ndarray) -> TriangleMesh:
    """Drop degenerate and repeated faces and unused vertices; add normals."""
    faces = faces[(faces[:, 0] != faces[:, 1]) & (faces[:, 1] != faces[:, 2]) & (faces[:, 0] != faces[:, 2])]
    # a face and its rotations are one face: compare them with the smallest index first
    first = np.argmin(faces, axis=1)
    rolled = faces[np.arange(len(faces))[:, None], (first[:, None] + np.arange(3)) % 3]
    _, keep = np.unique(rolled, axis=0, return_index=True)
    faces = faces[np.sort(keep)]
    used, faces = np.unique(faces, return_inverse=True)
    vertices, faces = vertices[used], faces.reshape(-1, 3)
    return TriangleMesh(vertices, faces, vertex_normals(vertices, faces))


def weld(triangles: np.ndarray, tolerance_m: float = 1e-9) -> TriangleMesh:
    """The indexed mesh of triangles (nf, 3, 3): corners closer than ``tolerance_m`` are one vertex."""
    return _indexed(*index_triangles(triangles, tolerance_m))


def cluster_decimate(mesh: TriangleMesh, cell_m: float) -> TriangleMesh:
    """Decimate by vertex clustering on a grid of side ``cell_m`` (m): one vertex, the mean, per cell."""
    if not np.isfinite(cell_m) or cell_m <= 0:
        raise ValueError(f"cell_m={cell_m!r}: the clustering cell must be a positive length in metres")
    cells = np.floor((mesh.vertices - mesh.vertices.min(axis=0)) / cell_m).astype(np.int64)
    _, cluster, counts = np.unique(cells, axis=0, return_inverse=True, return_counts=True)
    cluster = cluster.reshape(-1)
    mean = np.zeros((len(counts), 3))
    np.add.at(mean, cluster, mesh.vertices)
    return _indexed(mean / counts[:, None], cluster[mesh.faces])


def display_mesh(path, name: str, scale=(1.0, 1.0, 1.0), cells: dict | None = None) -> tuple[TriangleMesh, int]:
    """The mesh of visual ``name`` as drawn, in metres after ``scale`` (3,), and the face count of the file.

    Decimated by :func:`cluster_decimate` with ``cells[name]`` (default :data:`DISPLAY_CELL_M`) when
    the visual is listed there, else only welded.
    """
    cells = DISPLAY_CELL_M if cells is None else cells
    triangles = read_stl(path) * np.asarray(scale, float)
    mesh = weld(triangles)
    if name in cells:
        mesh = cluster_decimate(mesh, cells[name])
    return mesh, len(triangles)
