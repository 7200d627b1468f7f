"""The bone surfaces: DAS4's ``Geometry/*.vtp`` to binary STL files in the ISB-oriented link frames.

Each ASCII VTK PolyData file is read (polygons fanned into triangles), placed in its DAS4 body frame by the
mesh's scale factors and offset frame, mapped by ``M`` into the link frame, and written as binary STL
(:func:`das4.writers.stl_bytes`). A file above :data:`MAX_STL_BYTES` would be decimated by vertex clustering
on the finest grid that fits; none of the seven DAS4 surfaces needs it.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from das4.osim import DataFileError, Osim
from das4.skeleton import LINKS, M
from das4.writers import stl_bytes

#: Meshes: output name -> (link, vtp file).
MESHES = {
    "thorax_ribs": ("thorax", "ground_ribs.vtp"),
    "thorax_spine": ("thorax", "ground_spine.vtp"),
    "clavicle": ("clavicle", "rclavicle.vtp"),
    "scapula": ("scapula", "rscapula.vtp"),
    "humerus": ("humerus", "rhumerus.vtp"),
    "ulna": ("ulna", "rulna.vtp"),
    "radius": ("radius", "rradius.vtp"),
}
#: Binary STL files larger than this are decimated by vertex clustering.
MAX_STL_BYTES = 1_000_000
#: Candidate clustering cell sizes (m), tried from the finest.
CLUSTER_CELLS_M = (0.002, 0.003, 0.004, 0.005, 0.006, 0.007, 0.008, 0.010, 0.012)


def visuals() -> dict[str, list[str]]:
    """The meshes of each link (link -> mesh names, in :data:`MESHES` order), for the URDF's visuals."""
    meshes_of: dict[str, list[str]] = {}
    for mname, (link, _) in MESHES.items():
        meshes_of.setdefault(link, []).append(mname)
    return meshes_of


def _vtp_array(piece: ET.Element, path: Path, section: str, name: str | None) -> np.ndarray:
    sec = piece.find(section)
    if sec is None:
        raise DataFileError(f"{path}: no <{section}> in the PolyData piece")
    for da in sec.findall("DataArray"):
        if name is None or da.get("Name") == name:
            if da.get("format", "ascii") != "ascii":
                raise DataFileError(f"{path}: <{section}> DataArray '{name}' is not ASCII")
            try:
                return np.array((da.text or "").split(), dtype=float)
            except ValueError:
                raise DataFileError(f"{path}: <{section}> DataArray '{name}' is not numeric") from None
    raise DataFileError(f"{path}: <{section}> has no DataArray '{name}'")


def read_vtp(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (n, 3) and triangles (m, 3) of an ASCII VTK XML PolyData file.

    Polygons with more than three vertices are split into a fan; normals are ignored.
    """
    if not path.is_file():
        raise DataFileError(f"{path}: mesh file not found")
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise DataFileError(f"{path}: not a readable VTK XML file ({exc})") from exc
    piece = root.find("PolyData/Piece")
    if piece is None:
        raise DataFileError(f"{path}: no <PolyData>/<Piece>")
    n_points = int(piece.get("NumberOfPoints", "-1"))
    n_polys = int(piece.get("NumberOfPolys", "-1"))
    pts = _vtp_array(piece, path, "Points", None)
    if pts.size != 3 * n_points:
        raise DataFileError(f"{path}: {pts.size} point coordinates for NumberOfPoints={n_points}")
    pts = pts.reshape(-1, 3)
    conn = _vtp_array(piece, path, "Polys", "connectivity").astype(np.int64)
    offsets = _vtp_array(piece, path, "Polys", "offsets").astype(np.int64)
    if offsets.size != n_polys or (offsets.size and offsets[-1] != conn.size):
        raise DataFileError(f"{path}: Polys offsets do not match connectivity / NumberOfPolys")
    if conn.size and (conn.min() < 0 or conn.max() >= n_points):
        raise DataFileError(f"{path}: Polys connectivity refers to a missing point")
    tris = []
    start = 0
    for end in offsets:
        poly = conn[start:end]
        if poly.size < 3:
            raise DataFileError(f"{path}: a polygon with {poly.size} vertices")
        for k in range(1, poly.size - 1):
            tris.append((poly[0], poly[k], poly[k + 1]))
        start = end
    return pts, np.array(tris, dtype=np.int64).reshape(-1, 3)


def cluster_decimate(verts: np.ndarray, tris: np.ndarray, cell: float) -> tuple[np.ndarray, np.ndarray]:
    """Vertex-clustering decimation on a grid of the given cell size (m); deterministic."""
    keys = np.floor(verts / cell).astype(np.int64)
    _, inverse = np.unique(keys, axis=0, return_inverse=True)
    inverse = inverse.reshape(-1)
    n = int(inverse.max()) + 1
    counts = np.bincount(inverse, minlength=n).astype(float)
    new_verts = np.stack([np.bincount(inverse, weights=verts[:, k], minlength=n) for k in range(3)], 1)
    new_verts /= counts[:, None]
    t = inverse[tris]
    keep = (t[:, 0] != t[:, 1]) & (t[:, 1] != t[:, 2]) & (t[:, 0] != t[:, 2])
    t = t[keep]
    _, first = np.unique(np.sort(t, axis=1), axis=0, return_index=True)
    t = t[np.sort(first)]
    return new_verts, t


def convert_mesh(osim: Osim, geometry_dir: Path, name: str) -> tuple[bytes, dict]:
    link, vtp = MESHES[name]
    verts, tris = read_vtp(geometry_dir / vtp)
    R, t, scale = osim.mesh_placement(LINKS[link], vtp)
    verts_body = (verts * scale) @ R.T + t  # mesh frame -> DAS4 body frame
    verts_isb = verts_body @ M.T
    info = {"vtp": vtp, "vertices": len(verts), "triangles": len(tris), "cell_m": None}
    data = stl_bytes(verts_isb, tris)
    if len(data) > MAX_STL_BYTES:
        for cell in CLUSTER_CELLS_M:
            v2, t2 = cluster_decimate(verts_isb, tris, cell)
            data = stl_bytes(v2, t2)
            if len(data) <= MAX_STL_BYTES:
                info.update(cell_m=cell, triangles_out=len(t2))
                break
        else:
            raise DataFileError(f"{geometry_dir / vtp}: could not decimate below {MAX_STL_BYTES} bytes")
    info.setdefault("triangles_out", len(tris))
    return data, info


def convert_meshes(osim: Osim, geometry_dir: Path) -> tuple[dict[str, bytes], dict[str, dict]]:
    """Every mesh of :data:`MESHES`: the STL files (``meshes/<name>.stl`` -> bytes) and their sizes."""
    files, info = {}, {}
    for mname in MESHES:
        data, info[mname] = convert_mesh(osim, geometry_dir, mname)
        files[f"meshes/{mname}.stl"] = data
    return files, info
