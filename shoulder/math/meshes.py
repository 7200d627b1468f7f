"""Triangle meshes: binary STL files and indexed meshes (numpy only)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from shoulder.errors import DataFileError

__all__ = ["index_triangles", "read_stl"]


def read_stl(path) -> np.ndarray:
    """The triangles of a binary STL file, (nf, 3, 3) in the file's units.

    Raises
    ------
    DataFileError
        A missing file, or one that is not a binary STL (an ASCII STL among them), named.
    """
    path = Path(path)
    if not path.is_file():
        raise DataFileError(f"{path}: mesh file not found")
    raw = path.read_bytes()
    if len(raw) < 84:
        raise DataFileError(f"{path}: not a binary STL file (only {len(raw)} bytes); write it as binary STL")
    n = int(np.frombuffer(raw, "<u4", 1, 80)[0])
    if n <= 0 or len(raw) != 84 + 50 * n:
        raise DataFileError(f"{path}: not a binary STL file ({len(raw)} bytes for {n} triangles); write it as binary STL")
    record = np.dtype([("normal", "<f4", 3), ("corners", "<f4", (3, 3)), ("attribute", "<u2")])
    return np.frombuffer(raw, record, n, 84)["corners"].astype(float)


def index_triangles(triangles, tolerance: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (n, 3) and faces (nf, 3) of triangles (nf, 3, 3): corners closer than ``tolerance`` are one vertex.

    With ``tolerance`` 0 only identical corners are merged. Each vertex is the first corner of its group.
    """
    corners = np.asarray(triangles, float).reshape(-1, 3)
    keys = corners if tolerance == 0.0 else np.round(corners / tolerance).astype(np.int64)
    _, first, inverse = np.unique(keys, axis=0, return_index=True, return_inverse=True)
    return corners[first], inverse.reshape(-1, 3)
