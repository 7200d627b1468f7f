"""Deterministic output: numbers, JSON, binary STL, and writing the files.

Numbers are rounded to ten significant digits (values below 1e-14 become 0), JSON keys are sorted with an
indent of two and a final ``\\n``, STL files are little-endian binary with a fixed header. The same input
therefore gives the same bytes on every run and platform, which ``tests/test_import_das4.py`` checks against
the committed files.
"""

from __future__ import annotations

import json
import math
import struct
from pathlib import Path

import numpy as np

STL_HEADER = b"shoulder tools/import_das4.py: DAS4 bone surface, metres, ISB-oriented body frame"
ZERO_TOL = 1e-14


def num(x: float) -> float:
    """Round to ten significant digits (deterministic output); tiny values become 0."""
    x = float(x)
    if not math.isfinite(x):
        raise ValueError(f"non-finite value {x!r} in the output")
    if abs(x) < ZERO_TOL:
        return 0.0
    return float(f"{x:.10g}")


def fmt(x: float) -> str:
    return f"{num(x):.10g}"


def fmt_vec(v) -> str:
    return " ".join(fmt(x) for x in v)


def vec_list(v) -> list[float]:
    return [num(x) for x in v]


def json_bytes(doc: dict) -> bytes:
    """A JSON document as UTF-8: keys sorted, indent 2, one final newline."""
    return (json.dumps(doc, indent=2, sort_keys=True) + "\n").encode("utf-8")


def stl_bytes(verts: np.ndarray, tris: np.ndarray) -> bytes:
    """Binary little-endian STL with face normals from the vertices."""
    v = verts.astype(np.float32)
    a, b, c = (v[tris[:, k]].astype(np.float64) for k in range(3))
    n = np.cross(b - a, c - a)
    norm = np.linalg.norm(n, axis=1)
    n = np.where(norm[:, None] > 0, n / np.where(norm > 0, norm, 1.0)[:, None], 0.0)
    rec = np.zeros(len(tris), dtype=[("n", "<f4", 3), ("v", "<f4", (3, 3)), ("attr", "<u2")])
    rec["n"] = n.astype(np.float32)
    rec["v"] = np.stack([v[tris[:, k]] for k in range(3)], axis=1)
    header = STL_HEADER.ljust(80, b" ")[:80]
    return header + struct.pack("<I", len(tris)) + rec.tobytes()


def write_files(files: dict[str, bytes], root: Path) -> None:
    """Write each file (path relative to ``root`` -> bytes), making its folder as needed."""
    for rel, data in files.items():
        path = root / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(data)
