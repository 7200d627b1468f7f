"""Subject files: the body mass and stature ``shoulder scale`` fits (:mod:`shoulder.scaling`), for ``load_model``.

A JSON object with ``"format": "shoulder-subject-1"``, ``mass_kg`` and ``height_m``, and, as a record,
the fitted length scale, the per-body factors and the marker pairs they came from.
"""

from __future__ import annotations

import json
from pathlib import Path

from shoulder.errors import MotionError

__all__ = ["SUBJECT_FORMAT", "read_subject_file"]

SUBJECT_FORMAT = "shoulder-subject-1"


def read_subject_file(path: str | Path) -> tuple[float, float]:
    """(mass_kg, height_m) of a subject file; a :class:`~shoulder.errors.MotionError` names a bad file."""
    path = Path(path)
    try:
        raw = json.loads(path.read_text())
    except FileNotFoundError:
        raise MotionError(f"{path}: subject file not found") from None
    except (json.JSONDecodeError, UnicodeDecodeError):
        raise MotionError(f"{path}: not a subject file (JSON written by `shoulder scale`)") from None
    if not isinstance(raw, dict) or raw.get("format") != SUBJECT_FORMAT:
        found = raw.get("format") if isinstance(raw, dict) else None
        raise MotionError(f"{path}: not a subject file: its format is {found!r}, expected {SUBJECT_FORMAT!r}")
    try:
        return float(raw["mass_kg"]), float(raw["height_m"])
    except (KeyError, TypeError, ValueError):
        raise MotionError(f"{path}: the subject file needs numbers mass_kg and height_m") from None
